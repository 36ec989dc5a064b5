"""Switched UIC baseline: synthesis CLI, the shipped controller set and the batched policy.

Synthesis (docs/uic.md, paper appendix "Switched UIC Controller Design")::

    python -m cz150_marl.baselines.uic synthesize [--out DIR] [--jobs 2] [--models k,g ...]
    python -m cz150_marl.baselines.uic assemble [--out DIR]      # rebuild the set from parts
    python -m cz150_marl.baselines.uic verify [--path FILE] [--analysis]

``synthesize`` builds the 25 plants of :mod:`.uic_plants`, designs an N-eventually
time-invariant (N = 5) controller for each (:func:`.uic_synthesis.synthesize`: SDP 1 -> xi_min,
SDP 2 at 1.3 xi_min, controller reconstruction) in a process pool, runs the three verifications
of docs/uic.md on each design and writes one part file per model to ``DIR/parts/`` as soon as it is
done, then assembles every part found into ``DIR/uic_controllers.npz`` + ``.json`` (the set
shipped with the package, default ``DIR`` = ``cz150_marl/baselines/data``). Evaluation only
loads that file; no solver is needed. Without design flags it rebuilds the shipped set's design
(``DESIGN_*`` below); ``--paper-design`` gives the paper's appendix design, and
``--delta-c-weight``, ``--z-weight NAME=W`` (every model), ``--z-weight-at K,G:NAME=W`` (one
model) and ``--noise-factor NAME=F`` change single items.

Policy: :class:`SwitchedUIC` drives the aircraft of the batched env as a fixed opponent
(``uses_context = True``, see :mod:`cz150_marl.envs.torchrl_env`). Per step and per env:

- the subcontroller is the grid point (kappa_i, gamma_j) nearest to the reference's
  (kappa, gamma) (nearest along each axis, as the authors' simulation);
- when it changes, the time index restarts at k = 0 and then counts up to N (the tail);
- the controller state is carried over at a switch (``reset_on_switch=False``, default; the
  authors' setting) or zeroed (``reset_on_switch=True``); it is zeroed at episode start;
- dy = y_meas - y_ref (from the env's tracking error, position in the path frame, height
  h = -down), u = CK_k xK + DK_k dy, xK <- AK_k xK + BK_k dy;
- the env command is delta_cmd_ref + u, so the returned normalised action is
  u / action_half_range; the policy sets ``clip_action = False``, so the env does not clip it
  to [-1, 1] as it does an RL policy's, and only the command limits (docs/modelling.md,
  "Aircraft model") bound the command (``clip_to_half_range=True`` restores the RL clip, for
  comparison).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = [
    "DATA_DIR",
    "DESIGN_DELTA_C_WEIGHT",
    "DESIGN_NOISE_FACTORS",
    "DESIGN_Z_WEIGHTS",
    "DEFAULT_SET",
    "SwitchedUIC",
    "load_controller_set",
    "load_uic_policy",
    "main",
    "model_plant_options",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_SET = DATA_DIR / "uic_controllers.npz"
#: The shipped design's departures from the paper's appendix design (README, "Departures"),
#: the defaults of ``synthesize`` (``--paper-design`` drops them): the aerodynamic uncertainty
#: Delta_C as a design disturbance (weight x its bounds); angular-rate weights raised to 1
#: (printed 1/(2 pi)) and the bank-angle weight to 2.5 (printed 4/pi); aileron / rudder state
#: weights lowered to 1 / 2 (printed 5); heading noise weight x 3. The same for all 25 models
#: (``--z-weight-at`` changes single models).
DESIGN_DELTA_C_WEIGHT = 5.0
DESIGN_Z_WEIGHTS: dict[str, float] = {
    "p": 1.0, "q": 1.0, "r": 1.0, "phi": 2.5, "dA": 1.0, "dR": 2.0,
}
DESIGN_NOISE_FACTORS: dict[str, float] = {"psi": 3.0}
#: tracking_error columns (core.TRACKING_NAMES) making up y = [p q r V phi theta psi x y h]
_Y_COLS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9)
_H_COL = 9  # "down" in the tracking error; the plant measures h = -down


# ------------------------------------------------------------------------------------------------
# controller set I/O
# ------------------------------------------------------------------------------------------------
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


# ------------------------------------------------------------------------------------------------
# policy
# ------------------------------------------------------------------------------------------------
class SwitchedUIC:
    """Batched switched UIC controller as a fixed aircraft policy (see the module docstring).

    Args:
        controllers: a controller set (:func:`load_controller_set`).
        num_envs: batch size B.
        action_half_range: (4,) the env's ``EnvConfig.action_half_range``.
        device: torch device.
        reset_on_switch: zero the controller state at each switch (default False: carried).
        clip_to_half_range: also clip the action to [-1, 1] like an RL policy's (default False:
            the command delta_cmd_ref + u is limited by the command limits only, as the
            authors' simulation does; the env reads this through ``clip_action``).
        dtype: dtype of the controller arithmetic (float64 default; the action is returned in
            float32).
    """

    uses_context = True

    def __init__(
        self,
        controllers: Mapping[str, Any],
        num_envs: int,
        action_half_range: Sequence[float],
        device: torch.device | str = "cpu",
        *,
        reset_on_switch: bool = False,
        clip_to_half_range: bool = False,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        self.device = torch.device(device)
        self.dtype = dtype
        self.num_envs = int(num_envs)
        self.reset_on_switch = bool(reset_on_switch)
        #: read by the env (``GameCore.clips_action``): False = only the command limits apply
        self.clip_action = bool(clip_to_half_range)
        kap = np.asarray(controllers["kappa"], dtype=np.float64)
        gam = np.asarray(controllers["gamma"], dtype=np.float64)
        self.kappa_grid = np.unique(kap)
        self.gamma_grid = np.unique(gam)
        nk, ng = len(self.kappa_grid), len(self.gamma_grid)
        lookup = np.full((nk, ng), -1, dtype=np.int64)
        for m, (k, g) in enumerate(zip(kap, gam, strict=True)):
            lookup[np.searchsorted(self.kappa_grid, k), np.searchsorted(self.gamma_grid, g)] = m
        if (lookup < 0).any():
            missing = [(float(self.kappa_grid[i]), float(self.gamma_grid[j]))
                       for i, j in zip(*np.nonzero(lookup < 0), strict=True)]
            raise ValueError(f"controller set does not cover the grid; missing {missing}")

        def t(x: Any) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

        self._kg = t(self.kappa_grid)
        self._gg = t(self.gamma_grid)
        self._lookup = torch.as_tensor(lookup, device=self.device)
        self.AK, self.BK = t(controllers["AK"]), t(controllers["BK"])
        self.CK, self.DK = t(controllers["CK"]), t(controllers["DK"])
        self.N = int(self.AK.shape[1] - 1)
        self.nK = int(self.AK.shape[2])
        self.half = t(action_half_range)
        if self.half.shape != (4,):
            raise ValueError("action_half_range needs 4 values")
        b = self.num_envs
        self.xK = torch.zeros(b, self.nK, dtype=dtype, device=self.device)
        self.k = torch.zeros(b, dtype=torch.long, device=self.device)
        self.model = torch.full((b,), -1, dtype=torch.long, device=self.device)
        self.last_u = torch.zeros(b, 4, dtype=dtype, device=self.device)
        self.n_switches = torch.zeros(b, dtype=torch.long, device=self.device)

    # ------------------------------------------------------------------ API
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Zero controller state and switching memory of the envs in ``mask`` (B,) (all if None)."""
        if mask is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        mask = torch.as_tensor(mask, device=self.device).reshape(-1).bool()
        if mask.shape[0] != self.num_envs:
            raise ValueError(f"reset mask has {mask.shape[0]} entries, policy has {self.num_envs}")
        self.xK = torch.where(mask[:, None], torch.zeros_like(self.xK), self.xK)
        self.k = torch.where(mask, torch.zeros_like(self.k), self.k)
        self.model = torch.where(mask, torch.full_like(self.model, -1), self.model)
        self.n_switches = torch.where(mask, torch.zeros_like(self.n_switches), self.n_switches)

    def nearest(self, kappa: torch.Tensor, gamma: torch.Tensor) -> torch.Tensor:
        """Index (B,) of the subcontroller nearest to (kappa, gamma), per axis."""
        kappa = kappa.to(self.dtype).reshape(-1, 1)
        gamma = gamma.to(self.dtype).reshape(-1, 1)
        i = (kappa - self._kg).abs().argmin(-1)
        j = (gamma - self._gg).abs().argmin(-1)
        return self._lookup[i, j]

    @staticmethod
    def measurement(tracking_error: torch.Tensor) -> torch.Tensor:
        """Dy (B, 10) = [p q r V phi theta psi x y h] errors from the env's tracking error (13)."""
        y = tracking_error[:, list(_Y_COLS)].clone()
        y[:, _H_COL] = -y[:, _H_COL]
        return y

    def __call__(self, obs: torch.Tensor, context: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """One controller step for every env; returns the normalised action (B, 4)."""
        te = context["tracking_error"].to(self.device, self.dtype)
        if te.shape[0] != self.num_envs:
            raise ValueError(f"batch of {te.shape[0]} envs, policy built for {self.num_envs}")
        if "t" in context:  # an env at step 0 is always a fresh episode
            fresh = torch.as_tensor(context["t"], device=self.device).reshape(-1) == 0
            if bool(fresh.any()):
                self.reset(fresh)
        dy = self.measurement(te)
        m = self.nearest(context["kappa"].to(self.device), context["gamma"].to(self.device))
        switched = m != self.model
        self.n_switches = self.n_switches + (switched & (self.model >= 0)).long()
        self.k = torch.where(switched, torch.zeros_like(self.k), self.k)
        if self.reset_on_switch:
            self.xK = torch.where(switched[:, None], torch.zeros_like(self.xK), self.xK)
        self.model = m
        AK, BK = self.AK[m, self.k], self.BK[m, self.k]
        CK, DK = self.CK[m, self.k], self.DK[m, self.k]
        u = (CK @ self.xK.unsqueeze(-1) + DK @ dy.unsqueeze(-1)).squeeze(-1)
        self.xK = (AK @ self.xK.unsqueeze(-1) + BK @ dy.unsqueeze(-1)).squeeze(-1)
        self.k = torch.clamp(self.k + 1, max=self.N)
        # an env whose state went non-finite (terminated, awaiting reset) must not poison the
        # batch: zero its controller state and command u = 0 until the env resets it
        bad = ~(torch.isfinite(self.xK).all(-1) & torch.isfinite(u).all(-1))
        if bool(bad.any()):
            self.xK = torch.where(bad[:, None], torch.zeros_like(self.xK), self.xK)
            u = torch.where(bad[:, None], torch.zeros_like(u), u)
        self.last_u = u
        return (u / self.half).to(torch.float32)


def load_uic_policy(
    path: str | os.PathLike | None = None,
    *,
    num_envs: int,
    config: Any = None,
    aircraft: Any = None,
    device: torch.device | str = "cpu",
    reset_on_switch: bool = False,
    clip_to_half_range: bool = False,
) -> SwitchedUIC:
    """The switched UIC controller as a fixed aircraft policy for the batched env.

    Args:
        path: controller set (``.npz`` or directory); None = the shipped set.
        num_envs: batch size of the env it drives.
        config: the env's :class:`~cz150_marl.envs.config.EnvConfig` (for the action scaling and
            a check of dt); default ``EnvConfig()``.
        aircraft: aircraft parameters (unused: the set was designed for the default CZ-150;
            accepted for the trainer's call signature).
        device: torch device.
        reset_on_switch: zero the controller state at each switch (default: carried over).
        clip_to_half_range: clip the action to [-1, 1] as for an RL policy (default False:
            limited by the command limits only).

    Returns:
        A :class:`SwitchedUIC`.
    """
    del aircraft
    if config is None:
        from cz150_marl.envs.config import EnvConfig

        config = EnvConfig()
    ctrl = load_controller_set(path)
    dt = ctrl["meta"].get("dt")
    if dt is not None and not math.isclose(float(dt), float(config.dt), rel_tol=1e-9):
        raise ValueError(f"UIC set was designed for dt={dt}, env runs at dt={config.dt}")
    return SwitchedUIC(ctrl, num_envs, config.action_half_range, device,
                       reset_on_switch=reset_on_switch, clip_to_half_range=clip_to_half_range)


# ------------------------------------------------------------------------------------------------
# synthesis CLI
# ------------------------------------------------------------------------------------------------
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for mod in ("numpy", "scipy", "cvxpy", "clarabel", "torch"):
        try:
            out[mod] = str(__import__(mod).__version__)
        except Exception:  # noqa: BLE001
            out[mod] = "unavailable"
    return out


def _at_key(kappa: float, gamma: float) -> str:
    """JSON key of a grid point, e.g. ``"-0.02,0.21"``."""
    return f"{float(kappa):g},{float(gamma):g}"


def _plant_options(opts: Mapping[str, Any]) -> dict[str, Any]:
    """The design of a synthesis run, as stored with the set: the ``build_plant`` keywords
    common to all models plus ``z_weights_at`` ({"kappa,gamma": {name: weight}}), the per grid
    point changes of ``z_weights`` (:func:`_resolve_plant_options` gives one model's keywords).
    """
    out: dict[str, Any] = {"delta_c_weight": float(opts.get("delta_c_weight", 0.0))}
    if opts.get("surface_units", "rad") != "rad":
        out["surface_units"] = str(opts["surface_units"])
    for key in ("noise_factors", "z_weights"):
        if opts.get(key):
            out[key] = {str(k): float(v) for k, v in opts[key].items()}
    at = {_at_key(*kg): {str(n): float(w) for n, w in zw.items()}
          for kg, zw in (opts.get("z_weights_at") or {}).items() if zw}
    if at:
        out["z_weights_at"] = dict(sorted(at.items()))
    return out


def _resolve_plant_options(design: Mapping[str, Any], kappa: float, gamma: float
                           ) -> dict[str, Any]:
    """``build_plant`` keywords of the model at (kappa, gamma) under a stored ``design``
    (:func:`_plant_options`): its ``z_weights`` updated by the grid point's ``z_weights_at``.
    """
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in design.items()
           if k != "z_weights_at"}
    for key, zw in (design.get("z_weights_at") or {}).items():
        k, g = (float(v) for v in str(key).split(","))
        if math.isclose(k, kappa, abs_tol=1e-9) and math.isclose(g, gamma, abs_tol=1e-9):
            out["z_weights"] = {**out.get("z_weights", {}), **zw}
    return out


def model_plant_options(controllers: Mapping[str, Any], m: int) -> dict[str, Any]:
    """``build_plant`` keywords model ``m`` of a loaded set was designed with (so that a check
    rebuilds exactly its plant): stored per model, or resolved from the set's design.
    """
    meta = controllers["meta"]
    models = meta.get("models") or []
    if m < len(models) and "plant_options" in models[m]:
        return dict(models[m]["plant_options"])
    return _resolve_plant_options(meta.get("plant_options", {}),
                                  float(controllers["kappa"][m]), float(controllers["gamma"][m]))


def _parse_named(specs: Sequence[str] | None, flag: str, check) -> dict[str, float]:
    """``--flag NAME=VALUE`` items -> dict, checked by ``check`` (as ``build_plant`` will)."""
    out: dict[str, str] = {}
    for spec in specs or ():
        name, sep, val = spec.partition("=")
        if not sep:
            raise SystemExit(f"{flag} {spec!r}: want NAME=VALUE")
        out[name] = val
    try:
        check(out)
    except ValueError as exc:
        raise SystemExit(f"{flag}: {exc}") from exc
    return {k: float(v) for k, v in out.items()}


def _design_options(args: argparse.Namespace) -> dict[str, Any]:
    """Plant design options of ``synthesize``: the shipped design (``DESIGN_*``) or, with
    ``--paper-design``, the paper's; then the explicit ``--delta-c-weight``, ``--z-weight``
    (every model), ``--z-weight-at K,G:NAME=W`` (one model, on top of ``--z-weight``) and
    ``--noise-factor`` items on top.
    """
    paper = bool(getattr(args, "paper_design", False))
    dcw = args.delta_c_weight
    if dcw is None:
        dcw = 0.0 if paper else DESIGN_DELTA_C_WEIGHT
    if not (math.isfinite(dcw) and dcw >= 0):
        raise SystemExit(f"--delta-c-weight must be >= 0, got {dcw}")
    noise = {} if paper else dict(DESIGN_NOISE_FACTORS)
    noise.update(_parse_noise_factors(args.noise_factor))
    zw = {} if paper else dict(DESIGN_Z_WEIGHTS)
    zw.update(_parse_z_weights(args.z_weight))
    at: dict[tuple[float, float], dict[str, float]] = {}
    for spec in getattr(args, "z_weight_at", None) or ():
        point, sep, item = spec.partition(":")
        if not sep:
            raise SystemExit(f"--z-weight-at {spec!r}: want K,G:NAME=WEIGHT")
        (_, _, k, g), = _parse_models([point.strip()])
        at.setdefault((k, g), {}).update(_parse_z_weights([item]))
    return {"delta_c_weight": float(dcw), "noise_factors": noise, "z_weights": zw,
            "z_weights_at": at}


def _parse_noise_factors(specs: Sequence[str] | None) -> dict[str, float]:
    """``--noise-factor NAME=FACTOR`` items -> dict."""
    from cz150_marl.baselines.uic_plants import noise_factor_vector

    return _parse_named(specs, "--noise-factor", noise_factor_vector)


def _parse_z_weights(specs: Sequence[str] | None) -> dict[str, float]:
    """``--z-weight NAME=WEIGHT`` items -> dict."""
    from cz150_marl.baselines.uic_plants import z_weight_vector

    return _parse_named(specs, "--z-weight", z_weight_vector)


def _synth_one(job: tuple[int, int, float, float, dict[str, Any], str]) -> dict[str, Any]:
    """Worker: synthesise, verify and save one model; returns a summary (never raises)."""
    i, j, kappa, gamma, opts, out_dir = job
    from cz150_marl.baselines.uic_plants import build_plant
    from cz150_marl.baselines.uic_synthesis import _jsonable, synthesize

    t0 = time.perf_counter()
    summary: dict[str, Any] = {"index": [i, j], "kappa": kappa, "gamma": gamma}
    try:
        design = _plant_options(opts)
        plant_opts = _resolve_plant_options(design, kappa, gamma)
        plant, info = build_plant(kappa, gamma, index=(i, j), dt=opts["dt"], **plant_opts)
        ctrl = synthesize(plant, N=opts["N"], relax=opts["relax"], solver=opts["solver"],
                          check=True, analysis=opts["analysis"], horizon=opts["horizon"])
        ver = ctrl.info["verification"]
        meta = {
            **info.to_json(),
            "xi_min": ctrl.xi_min,
            "xi": ctrl.xi,
            "level_target": ctrl.level_target,
            "N": ctrl.N,
            "verification": ver,
            "synthesis": {k: v for k, v in ctrl.info.items() if k != "verification"},
            "wall_s": time.perf_counter() - t0,
            "plant_options": plant_opts,
            "design": design,
        }
        arrays = {
            "AK": ctrl.AK, "BK": ctrl.BK, "CK": ctrl.CK, "DK": ctrl.DK, "P": ctrl.P,
            "trim_state": info.trim_state, "delta_cmd_trim": info.delta_cmd_trim,
            "kappa": np.array(kappa), "gamma": np.array(gamma),
            "xi_min": np.array(ctrl.xi_min), "xi": np.array(ctrl.xi),
            "level_target": np.array(ctrl.level_target),
            "meta_json": np.array(json.dumps(_jsonable(meta))),
        }
        parts = Path(out_dir) / "parts"
        parts.mkdir(parents=True, exist_ok=True)
        tmp = parts / (_part_name(i, j) + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(parts / _part_name(i, j))
        summary.update(ok=bool(ver["ok"]), xi_min=ctrl.xi_min, xi=ctrl.xi,
                       rho_tail=ver["rho_tail"], lower_bound=ver["lower_bound"],
                       errors=ver["errors"])
    except Exception as exc:  # noqa: BLE001 - report per model, keep the pool going
        summary.update(ok=False, error=repr(exc))
    summary["wall_s"] = time.perf_counter() - t0
    return summary


def assemble(out_dir: str | os.PathLike, opts: Mapping[str, Any] | None = None,
             total_wall_s: float | None = None) -> Path | None:
    """Combine every part in ``out_dir/parts`` into ``out_dir/uic_controllers.npz`` + ``.json``."""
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
        "state_order": list(__import__("cz150_marl.baselines.uic_plants",
                                       fromlist=["x"]).UIC_STATE_NAMES),
        "measurement": list(__import__("cz150_marl.baselines.uic_plants",
                                       fromlist=["x"]).MEAS_NAMES),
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


_NEG_MODEL = re.compile(r"^-\d*\.?\d+,\s*-?\d*\.?\d+(:.*)?$")


def _parse_models(specs: Sequence[str] | None) -> list[tuple[int, int, float, float]]:
    from cz150_marl.baselines.uic_plants import model_grid

    grid = model_grid()
    if not specs:
        return grid
    out = []
    for spec in specs:
        k, g = (float(v) for v in spec.split(","))
        match = [m for m in grid if math.isclose(m[2], k, abs_tol=1e-9)
                 and math.isclose(m[3], g, abs_tol=1e-9)]
        if not match:
            raise SystemExit(f"--models {spec}: not a grid point of K_con x Gamma_con")
        out.extend(match)
    return out


def _cmd_synthesize(args: argparse.Namespace) -> int:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    out_dir = Path(args.out)
    models = _parse_models(args.models)
    if args.skip_existing:
        models = [m for m in models if not (out_dir / "parts" / _part_name(m[0], m[1])).exists()]
    opts = {"N": args.N, "relax": args.relax, "solver": args.solver, "analysis": args.analysis,
            "horizon": args.horizon, "dt": 0.04, **_design_options(args),
            "surface_units": args.surface_units}
    jobs = [(i, j, k, g, opts, str(out_dir)) for i, j, k, g in models]
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    print(f"synthesising {len(jobs)} UIC controllers (N={args.N}, relax={args.relax}, "
          f"{args.solver}, {args.jobs} jobs) -> {out_dir}", flush=True)
    print(f"  design: {json.dumps(_plant_options(opts), sort_keys=True)}", flush=True)
    t0 = time.perf_counter()
    results = []
    if args.jobs <= 1:
        it = map(_synth_one, jobs)
        for r in tqdm(it, total=len(jobs), file=sys.stdout):
            results.append(r)
            _print_result(r)
    else:
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = [ex.submit(_synth_one, jb) for jb in jobs]
            for f in tqdm(as_completed(futs), total=len(futs), file=sys.stdout):
                r = f.result()
                results.append(r)
                _print_result(r)
    wall = time.perf_counter() - t0
    path = assemble(out_dir, opts, total_wall_s=wall)
    n_ok = sum(r.get("ok", False) for r in results)
    xs = [r["xi_min"] for r in results if "xi_min" in r]
    print(f"done: {n_ok}/{len(results)} verified, wall {wall:.0f} s"
          + (f", xi_min in [{min(xs):.2f}, {max(xs):.2f}]" if xs else ""), flush=True)
    print(f"controller set: {path}", flush=True)
    return 0 if n_ok == len(results) else 1


def _print_result(r: Mapping[str, Any]) -> None:
    head = f"  kappa={r['kappa']:+.3f} gamma={r['gamma']:+.2f}:"
    if "error" in r:
        print(f"{head} FAILED {r['error']}", flush=True)
        return
    print(f"{head} xi_min={r['xi_min']:.3f} xi={r['xi']:.3f} rho_tail={r['rho_tail']:.4f} "
          f"lower={r['lower_bound']:.3f} {'ok' if r['ok'] else 'NOT VERIFIED'} "
          f"({r['wall_s']:.0f} s)", flush=True)


def _cmd_assemble(args: argparse.Namespace) -> int:
    path = assemble(args.out)
    print(f"controller set: {path}")
    return 0 if path else 1


def _cmd_verify(args: argparse.Namespace) -> int:
    """Re-verify a stored set against freshly built plants."""
    from cz150_marl.baselines.uic_plants import build_plant
    from cz150_marl.baselines.uic_synthesis import UICController, verify

    cs = load_controller_set(args.path)
    bad = 0
    for m in range(len(cs["kappa"])):
        k, g = float(cs["kappa"][m]), float(cs["gamma"][m])
        plant, _ = build_plant(k, g, **model_plant_options(cs, m))
        ctrl = UICController(AK=cs["AK"][m], BK=cs["BK"][m], CK=cs["CK"][m], DK=cs["DK"][m],
                             xi_min=float(cs["xi_min"][m]), xi=float(cs["xi"][m]),
                             level_target=float(cs["level_target"][m]), P=cs["P"][m])
        res = verify(plant, ctrl, analysis=args.analysis, horizon=args.horizon)
        bad += not res["ok"]
        print(f"kappa={k:+.3f} gamma={g:+.2f}: xi_min={ctrl.xi_min:.3f} "
              f"{res['xi_method']}={res['xi_analysis']:.3f} target={res['xi_target']:.3f} "
              f"rho_tail={res['rho_tail']:.4f} lower={res['lower_bound']:.3f} "
              f"{'ok' if res['ok'] else 'FAILED'}", flush=True)
    return 1 if bad else 0


def _fmt_named(d: Mapping[str, float]) -> str:
    return " ".join(f"{k}={v:g}" for k, v in d.items())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cz150_marl.baselines.uic",
                                 description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("synthesize", help="synthesise (a subset of) the 25 subcontrollers")
    s.add_argument("--out", default=str(DATA_DIR), help="output directory (default: shipped)")
    s.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    s.add_argument("--models", nargs="*", default=None, metavar="K,G",
                   help="grid points kappa,gamma (default: all 25)")
    s.add_argument("--N", type=int, default=5, help="horizon of the N-eventually TI controller")
    s.add_argument("--relax", type=float, default=1.3, help="SDP 2 level factor")
    s.add_argument("--solver", default="CLARABEL", choices=("CLARABEL", "SCS"))
    s.add_argument("--analysis", action="store_true",
                   help="verify (a) with the analysis SDP (~7 min/model) instead of the "
                        "floating-point re-check of the synthesis certificate")
    s.add_argument("--horizon", type=int, default=300, help="lower-bound horizon (steps)")
    s.add_argument("--skip-existing", action="store_true", help="skip models with a part file")
    s.add_argument("--paper-design", action="store_true",
                   help="the paper's appendix design (wind + noise disturbances only, printed z "
                        "weights, 3 sigma noise weights) instead of the shipped set's design")
    s.add_argument("--delta-c-weight", type=float, default=None,
                   help="weight (x the Delta_C bounds) of the aerodynamic uncertainty as a design "
                        f"disturbance (default {DESIGN_DELTA_C_WEIGHT:g}, 0 with --paper-design)")
    s.add_argument("--noise-factor", action="append", default=None, metavar="NAME=FACTOR",
                   help="factor on one measurement's design noise weight (3 sigma), e.g. psi=3; "
                        f"repeatable (default {_fmt_named(DESIGN_NOISE_FACTORS)})")
    s.add_argument("--z-weight", action="append", default=None, metavar="NAME=WEIGHT",
                   help="replace one performance weight of z (names: uic_plants.Z_NAMES), e.g. "
                        f"p=1, for every model; repeatable (default "
                        f"{_fmt_named(DESIGN_Z_WEIGHTS)})")
    s.add_argument("--z-weight-at", action="append", default=None, metavar="K,G:NAME=WEIGHT",
                   help="replace one performance weight at one grid point only (on top of "
                        "--z-weight), e.g. 0.02,0.21:p=3; repeatable")
    s.add_argument("--surface-units", default="rad", choices=("rad", "pwm"),
                   help="unit of the surface actuator states in the design (their weight 5 and "
                        "Lambda's 0.2 apply per rad, or per ms of PWM as in the authors' design)")
    s.set_defaults(func=_cmd_synthesize)
    a = sub.add_parser("assemble", help="combine part files into the controller set")
    a.add_argument("--out", default=str(DATA_DIR))
    a.set_defaults(func=_cmd_assemble)
    v = sub.add_parser("verify", help="re-run the three verifications on a stored set")
    v.add_argument("--path", default=None)
    v.add_argument("--analysis", action="store_true", help="use the analysis SDP (slow)")
    v.add_argument("--horizon", type=int, default=300)
    v.set_defaults(func=_cmd_verify)
    argv = list(sys.argv[1:] if argv is None else argv)
    # argparse reads "-0.012,0" as an option flag; a leading space keeps it a value
    argv = [" " + a if _NEG_MODEL.match(a) else a for a in argv]
    args = ap.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
