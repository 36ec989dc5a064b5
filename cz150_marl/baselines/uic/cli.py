"""Command line of the switched UIC baseline: synthesise, assemble and verify the controller set.

Synthesis (docs/uic.md, paper appendix "Switched UIC Controller Design")::

    python -m cz150_marl.baselines.uic synthesize [--out DIR] [--jobs 2] [--models k,g ...]
    python -m cz150_marl.baselines.uic assemble [--out DIR]      # rebuild the set from parts
    python -m cz150_marl.baselines.uic verify [--path FILE] [--analysis]

``synthesize`` builds the 25 plants of :mod:`.plants`, designs an N-eventually time-invariant
(N = 5) controller for each (:func:`.synthesis.synthesize`: SDP 1 -> xi_min, SDP 2 at 1.3 xi_min,
controller reconstruction) in a process pool, runs the three verifications of docs/uic.md on each
design (:func:`.certification.verify`) and writes one part file per model to ``DIR/parts/`` as
soon as it is done, then assembles every part found into ``DIR/uic_controllers.npz`` + ``.json``
(:func:`.controller_set.assemble`; the set shipped with the package, default ``DIR`` =
``cz150_marl/baselines/data``). Evaluation only loads that file; no solver is needed. Without
design flags it rebuilds the shipped set's design (``DESIGN_*`` of :mod:`.design`);
``--paper-design`` gives the paper's appendix design, and ``--delta-c-weight``, ``--z-weight
NAME=W`` (every model), ``--z-weight-at K,G:NAME=W`` (one model) and ``--noise-factor NAME=F``
change single items. The synthesis and verification need the ``uic`` extra (cvxpy, Clarabel).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cz150_marl.baselines.uic.controller_set import (
    DATA_DIR,
    _part_name,
    assemble,
    load_controller_set,
    write_part,
)
from cz150_marl.baselines.uic.design import (
    DESIGN_DELTA_C_WEIGHT,
    DESIGN_NOISE_FACTORS,
    DESIGN_Z_WEIGHTS,
    _plant_options,
    _resolve_plant_options,
    model_plant_options,
)

__all__ = ["main"]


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
    from cz150_marl.baselines.uic.plants import noise_factor_vector

    return _parse_named(specs, "--noise-factor", noise_factor_vector)


def _parse_z_weights(specs: Sequence[str] | None) -> dict[str, float]:
    """``--z-weight NAME=WEIGHT`` items -> dict."""
    from cz150_marl.baselines.uic.plants import z_weight_vector

    return _parse_named(specs, "--z-weight", z_weight_vector)


def _synth_one(job: tuple[int, int, float, float, dict[str, Any], str]) -> dict[str, Any]:
    """Worker: synthesise, verify and save one model; returns a summary (never raises)."""
    i, j, kappa, gamma, opts, out_dir = job
    from cz150_marl.baselines.uic.plants import build_plant
    from cz150_marl.baselines.uic.synthesis import synthesize
    from cz150_marl.baselines.uic.systems import _jsonable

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
        write_part(out_dir, i, j, arrays)
        summary.update(ok=bool(ver["ok"]), xi_min=ctrl.xi_min, xi=ctrl.xi,
                       rho_tail=ver["rho_tail"], lower_bound=ver["lower_bound"],
                       errors=ver["errors"])
    except Exception as exc:  # noqa: BLE001 - report per model, keep the pool going
        summary.update(ok=False, error=repr(exc))
    summary["wall_s"] = time.perf_counter() - t0
    return summary


_NEG_MODEL = re.compile(r"^-\d*\.?\d+,\s*-?\d*\.?\d+(:.*)?$")


def _parse_models(specs: Sequence[str] | None) -> list[tuple[int, int, float, float]]:
    from cz150_marl.baselines.uic.plants import model_grid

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
    from cz150_marl.baselines.uic.certification import verify
    from cz150_marl.baselines.uic.plants import build_plant
    from cz150_marl.baselines.uic.systems import UICController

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
                   help="replace one performance weight of z (names: uic.plants.Z_NAMES), e.g. "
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
