"""How strong is the evaluation adversary? Controllers under it with the Delta_C box scaled.

The paper's adversarial condition costs its UIC 20 % of MPE (4.98 -> 5.96 m); ours, with the
same amplitude and rate bounds, costs the shipped UIC 88 % and a third of its trials
(docs/learning.md, section 5, "How strong the evaluation adversary is"). This script measures
that dose-response: for each amplitude scale s it flies the given runs and the UIC under the
evaluation adversary with the Delta_C amplitude box scaled by s (``aircraft.uncertainty.
delta_min`` / ``delta_max``; the rate bounds and the adversary's policy are unchanged: it acts
in normalised units, so the same policy plays the same strategy in the smaller box), once more
under stochastic uncertainty with the full box for the UIC's reference, and prints per scale
and controller the MPE, MaxPE and failure rate, the UIC's adversarial / stochastic MPE ratio,
and the scale at which that ratio equals the paper's (linear interpolation between scales).
Each point is one ``evaluate.py`` run (its outputs under ``--out``); the shipped policies are
evaluated at their ``--checkpoint``. A benchmark, not a test: it prints figures and asserts
nothing.

Usage:
    python benchmarks/adversary_strength.py --runs results/runs/kpath05_hold_corners_airspeed_s0 \
        --checkpoint iter_0200 [--scales 0.25 0.5 0.75 1.0] [--trials 1000] [--json] \
        [-- protection=env env.alpha_limiter=true env.speed_protection=true ...]
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: The paper's UIC, section IV: MPE under its evaluation adversary over MPE under stochastic
#: uncertainty (5.96 m / 4.98 m).
PAPER_UIC_RATIO = 5.96 / 4.98


def scaled_box(scale: float) -> tuple[list[float], list[float]]:
    """The default amplitude box (``UncertaintyBounds``) scaled by ``scale`` (> 0)."""
    from cz150_marl.aircraft import UncertaintyBounds

    if not scale > 0:
        raise ValueError(f"--scales must be positive, got {scale!r}")
    b = UncertaintyBounds().scaled(scale)
    return list(b.delta_min), list(b.delta_max)


def per_controller(per_policy_csv: Path) -> dict[str, dict[str, float]]:
    """MPE, MaxPE and failure rate per controller and condition, from evaluate.py's
    ``tables/per_policy.csv``."""
    with open(per_policy_csv, newline="") as f:
        return {f"{r['controller']} / {r['condition']}": {
                    "mpe": float(r["mpe"]), "maxpe": float(r["maxpe"]),
                    "failure_rate": float(r["failure_rate"]), "trials": int(r["trials"])}
                for r in csv.DictReader(f)}


def crossing(scales: list[float], ratios: list[float], target: float) -> float | None:
    """The first scale where ``ratios`` (ordered by scale) reaches ``target``, interpolated."""
    pts = sorted(zip(scales, ratios, strict=True))
    for (s0, r0), (s1, r1) in zip(pts, pts[1:], strict=False):
        if (r0 - target) * (r1 - target) <= 0 and r1 != r0:
            return s0 + (target - r0) * (s1 - s0) / (r1 - r0)
    return None


def evaluate(out: Path, runs: list[str], checkpoint: str, condition: str, trials: int,
             adversary: str, overrides: list[str],
             box: tuple[list[float], list[float]] | None) -> dict:
    """One ``evaluate.py`` run of ``runs`` and the UIC; its per-controller means."""
    cmd = [sys.executable, str(REPO / "evaluate.py"), f"runs=[{','.join(runs)}]",
           "baselines=[uic]", f"conditions=[{condition}]", f"n_trials={trials}",
           f"adversary.run={adversary}",
           "figures=false", "progress=false", "example.enabled=false",
           f"hydra.run.dir={out}", *overrides]
    if runs:
        cmd.append(f"checkpoint={checkpoint}")
    if box is not None:
        cmd += [f"aircraft.uncertainty.delta_min=[{','.join(f'{v:.6g}' for v in box[0])}]",
                f"aircraft.uncertainty.delta_max=[{','.join(f'{v:.6g}' for v in box[1])}]"]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)
    return per_controller(out / "tables" / "per_policy.csv")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="*", default=[], help="run directories to evaluate")
    ap.add_argument("--checkpoint", default="final")
    ap.add_argument("--scales", nargs="+", type=float, default=[0.25, 0.5, 0.75, 1.0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--adversary", default=str(REPO / "results/runs/adversary_vs_uic"),
                    help="the evaluation adversary's run (default: the shipped one)")
    ap.add_argument("--out", type=Path, default=Path("outputs/adversary_strength"))
    ap.add_argument("--json", action="store_true", help="print one JSON line at the end")
    ap.add_argument("overrides", nargs="*", help="evaluate.py overrides (after --)")
    args = ap.parse_args()
    boxes = {s: scaled_box(s) for s in args.scales}  # validates the scales before any run
    reference = evaluate(args.out / "stochastic", [], args.checkpoint, "stochastic",
                         args.trials, args.adversary, args.overrides, None)
    uic_stoch = next(v for k, v in reference.items() if k.startswith("UIC"))
    table = {s: evaluate(args.out / f"scale_{s:g}", args.runs, args.checkpoint, "adversarial",
                         args.trials, args.adversary, args.overrides, boxes[s])
             for s in args.scales}
    ratios = [next(v for k, v in table[s].items() if k.startswith("UIC"))["mpe"]
              / uic_stoch["mpe"] for s in args.scales]
    print(f"\nUIC under stochastic uncertainty (full box): MPE {uic_stoch['mpe']:.2f} m, MaxPE "
          f"{uic_stoch['maxpe']:.2f} m, failures {100 * uic_stoch['failure_rate']:.1f} %")
    print(f"{'scale':>6}  {'controller':<52} {'MPE':>6} {'MaxPE':>6} {'failed':>7}")
    for s, ratio in zip(args.scales, ratios, strict=True):
        for name, m in table[s].items():
            print(f"{s:6.2f}  {name:<52} {m['mpe']:6.2f} {m['maxpe']:6.2f} "
                  f"{100 * m['failure_rate']:6.1f}%")
        print(f"{'':6}  UIC adversarial / stochastic MPE: {ratio:.2f}")
    paper_scale = crossing(args.scales, ratios, PAPER_UIC_RATIO)
    print(f"scale at which the UIC loses what the paper's loses ({PAPER_UIC_RATIO:.2f}): "
          + (f"{paper_scale:.2f}" if paper_scale is not None else "not bracketed"))
    if args.json:
        print(json.dumps({"uic_stochastic": uic_stoch,
                          "uic_ratio": dict(zip(args.scales, ratios, strict=True)),
                          "paper_equivalent_scale": paper_scale,
                          "by_scale": {str(s): table[s] for s in args.scales}}))


if __name__ == "__main__":
    main()
