"""The switched UIC controller set on disk: where the shipped set lives, loading a set, the
per-model part files that ``synthesize`` writes and their assembly into ``uic_controllers.npz``
+ ``.json``.
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DATA_DIR",
    "DEFAULT_SET",
    "assemble",
    "load_controller_set",
    "write_part",
]

#: the shipped set: package data of ``cz150_marl`` (pyproject.toml, ``baselines/data/*``)
DATA_DIR = Path(__file__).resolve().parent.parent / "data"
DEFAULT_SET = DATA_DIR / "uic_controllers.npz"


def _part_name(i: int, j: int) -> str:
    return f"uic_k{i}_g{j}.npz"


def load_controller_set(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """Load a controller set (npz written by ``assemble``) as numpy arrays + metadata.

    Args:
        path: the ``.npz`` file or a directory holding ``uic_controllers.npz`` (default: the
            shipped set).

    Returns:
        dict with ``kappa, gamma`` (M,), ``AK`` (M, N+1, nK, nK), ``BK``, ``CK``, ``DK``,
        ``delta_cmd_trim`` (M, 4), ``trim_state`` (M, 16), ``xi_min``, ``xi`` (M,), ``N`` and
        ``meta`` (the JSON metadata when present).
    """
    p = Path(path) if path else DEFAULT_SET
    if p.is_dir():
        p = p / "uic_controllers.npz"
    if not p.exists():
        raise FileNotFoundError(
            f"UIC controller set {p} not found; build it with "
            "`python -m cz150_marl.baselines.uic synthesize`"
        )
    with np.load(p, allow_pickle=False) as d:
        out = {k: np.array(d[k]) for k in d.files}
    out["N"] = int(out["AK"].shape[1] - 1)
    meta_path = p.with_suffix(".json")
    out["meta"] = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    return out


def write_part(out_dir: str | os.PathLike, i: int, j: int, arrays: Mapping[str, Any]) -> Path:
    """Write the part file of grid point (i, j) to ``out_dir/parts/`` (via a temporary file, so
    that a part found there is complete); returns its path.
    """
    parts = Path(out_dir) / "parts"
    parts.mkdir(parents=True, exist_ok=True)
    tmp = parts / (_part_name(i, j) + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(parts / _part_name(i, j))
    return parts / _part_name(i, j)


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for mod in ("numpy", "scipy", "cvxpy", "clarabel", "torch"):
        try:
            out[mod] = str(__import__(mod).__version__)
        except Exception:  # noqa: BLE001
            out[mod] = "unavailable"
    return out


def assemble(out_dir: str | os.PathLike, opts: Mapping[str, Any] | None = None,
             total_wall_s: float | None = None) -> Path | None:
    """Combine every part in ``out_dir/parts`` into ``out_dir/uic_controllers.npz`` + ``.json``."""
    from cz150_marl.baselines.uic.plants import MEAS_NAMES, UIC_STATE_NAMES
    from cz150_marl.paths import GAMMA_CON, K_CON

    out_dir = Path(out_dir)
    parts = sorted((out_dir / "parts").glob("uic_k*_g*.npz"))
    parts = [p for p in parts if ".tmp" not in p.name]
    if not parts:
        return None
    loaded = []
    for p in parts:
        with np.load(p, allow_pickle=False) as d:
            loaded.append({k: np.array(d[k]) for k in d.files})
    loaded.sort(key=lambda d: (float(d["kappa"]), float(d["gamma"])))
    keys = ("AK", "BK", "CK", "DK", "P", "trim_state", "delta_cmd_trim", "kappa", "gamma",
            "xi_min", "xi", "level_target")
    arrays = {k: np.stack([d[k] for d in loaded]) for k in keys}
    metas = [json.loads(str(d["meta_json"])) for d in loaded]
    grid = {(round(k, 9), round(g, 9)) for k in K_CON for g in GAMMA_CON}
    have = {(round(float(d["kappa"]), 9), round(float(d["gamma"]), 9)) for d in loaded}
    opts = dict(opts or {})
    designs = [m.get("design", m.get("plant_options", {"delta_c_weight": 0.0})) for m in metas]
    if any(d != designs[0] for d in designs):
        raise ValueError(f"{out_dir / 'parts'}: parts synthesised with different designs "
                         f"({sorted({json.dumps(d, sort_keys=True) for d in designs})}); "
                         "synthesise them again with one setting")
    meta = {
        "description": "switched UIC controller set (cz150_marl.baselines.uic)",
        "dt": metas[0].get("dt", opts.get("dt", 0.04)),
        "N": int(arrays["AK"].shape[1] - 1),
        "relax": metas[0]["synthesis"].get("relax"),
        "plant_options": designs[0],
        "solver": metas[0]["synthesis"].get("solver"),
        "n_models": len(loaded),
        "complete": have >= grid,
        "missing": sorted(grid - have),
        "all_verified": all(m["verification"]["ok"] for m in metas),
        "xi_min_range": [float(arrays["xi_min"].min()), float(arrays["xi_min"].max())],
        "synthesis_wall_s": total_wall_s,
        "versions": _versions(),
        "state_order": list(UIC_STATE_NAMES),
        "measurement": list(MEAS_NAMES),
        "models": [
            {k: m[k] for k in ("kappa", "gamma", "index", "xi_min", "xi", "level_target",
                               "delta_cmd_trim", "trim_state", "course_offset", "open_loop_rho",
                               "wall_s")}
            | {"plant_options": m.get("plant_options", designs[0])}
            | {"verification": {k: m["verification"].get(k) for k in
                                ("ok", "ok_level", "ok_stable", "ok_lower", "xi_method",
                                 "xi_target", "xi_analysis", "rho_tail", "rho_k",
                                 "lower_bound", "errors")},
               "sdp_wall_s": [m["synthesis"]["sdp1"]["wall_s"], m["synthesis"]["sdp2"]["wall_s"],
                              m["synthesis"]["controller"]["wall_s"]]}
            for m in metas
        ],
    }
    meta["dt"] = opts.get("dt", 0.04) if meta["dt"] is None else meta["dt"]
    out = out_dir / "uic_controllers.npz"
    np.savez_compressed(out, **arrays)
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    return out
