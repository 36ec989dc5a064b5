"""Which perturbations cost the path error? Trials binned by how much command the held Delta_C
leaves.

Under the evaluation adversary each trial records the mean Delta_C it flew in (``dc_X`` ...
``dc_N`` in ``trials.csv``; docs/evaluation.md, "Per-trial Delta_C"). For each trial this script
asks whether the aircraft could hold its pattern's three steady segments (the straight legs,
the turn (kappa, gamma) and the turn (-kappa, -gamma)) with that Delta_C held constant, and
with how much command to spare (:func:`cz150_marl.trim.holding_margin`: a steady trim with the
sideslip free; the margin of the tightest segment, over the command range; below 0 no
steady trim exists inside the command limits). It then prints, per controller, the trials'
MPE, MaxPE and failures in margin bins, so one sees whether the large errors come where the
held perturbation leaves the controller little authority.

The margin is computed from the trial's *mean* Delta_C, which is the held corner when the
adversary holds one and a weaker summary when it moves.

Usage:
    python evaluate.py ... 'conditions=[adversarial]' hydra.run.dir=OUT
    python benchmarks/corner_cost.py OUT/trials.csv [--condition adversarial] [--json]
    python benchmarks/corner_cost.py results/evaluations/eval_corner_cost/corner_pi/trials.csv.gz
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
from pathlib import Path

import numpy as np
import torch

from cz150_marl.evaluation.metrics import COEFFICIENTS
from cz150_marl.trim import holding_margin

EDGES = (-np.inf, 0.0, 0.02, 0.05, 0.10, np.inf)
CHANNELS = ("dE", "dA", "dR", "dT")


def read_trials(path: Path, condition: str) -> dict[str, dict[str, np.ndarray]]:
    """Per controller, the columns this script needs (numpy arrays, trial order)."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["condition"] == condition]
    if not rows:
        raise SystemExit(f"{path}: no trials under the condition {condition!r}")
    missing = [f"dc_{c}" for c in COEFFICIENTS if f"dc_{c}" not in rows[0]]
    if missing:
        raise SystemExit(f"{path} has no {missing} columns: evaluate again with this version")
    out: dict[str, dict[str, list]] = {}
    for r in rows:
        d = out.setdefault(r["controller"], {k: [] for k in ("trial", "kappa", "gamma", "mpe",
                                                            "maxpe", "failed", "dc")})
        d["trial"].append(int(r["trial"]))
        for k in ("kappa", "gamma", "mpe", "maxpe"):
            d[k].append(float(r[k]))
        d["failed"].append(r["failed"] in ("True", "true", "1"))
        d["dc"].append([float(r[f"dc_{c}"]) for c in COEFFICIENTS])
    return {c: {k: np.asarray(v) for k, v in d.items()} for c, d in out.items()}


def trial_margin(kappa: np.ndarray, gamma: np.ndarray, dc: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The tightest segment's holding margin (N,) and its binding channel (N,)."""
    n = len(kappa)
    kap = np.concatenate([np.zeros(n), kappa, -kappa])
    gam = np.concatenate([np.zeros(n), gamma, -gamma])
    hold = holding_margin(torch.as_tensor(kap), torch.as_tensor(gam),
                          torch.as_tensor(np.tile(dc, (3, 1))))
    m = hold.margin.numpy().reshape(3, n)
    ch = hold.channel.numpy().reshape(3, n)
    seg = m.argmin(0)
    return m[seg, np.arange(n)], ch[seg, np.arange(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trials", type=Path, help="trials.csv (or .csv.gz) of an evaluate.py run")
    ap.add_argument("--condition", default="adversarial")
    ap.add_argument("--json", action="store_true", help="also print the figures as JSON")
    args = ap.parse_args()
    torch.set_num_threads(1)
    data = read_trials(args.trials, args.condition)
    report: dict[str, list[dict]] = {}
    for name, d in data.items():
        margin, chan = trial_margin(d["kappa"], d["gamma"], d["dc"])
        rows = []
        print(f"\n{name} ({args.condition}, {len(margin)} trials): MPE / MaxPE / failures by the "
              "holding margin of the trial's mean Delta_C")
        print(f"{'margin':>16s} {'trials':>7s} {'MPE':>7s} {'MaxPE':>7s} {'failed':>7s}  binds")
        for lo, hi in zip(EDGES[:-1], EDGES[1:], strict=True):
            sel = (margin >= lo) & (margin < hi)
            k = int(sel.sum())
            if not k:
                continue
            binds = np.bincount(chan[sel], minlength=4)
            row = {"lo": lo, "hi": hi, "trials": k, "mpe": float(d["mpe"][sel].mean()),
                   "maxpe": float(d["maxpe"][sel].mean()),
                   "failed": float(d["failed"][sel].mean()),
                   "binds": {CHANNELS[i]: int(binds[i]) for i in range(4)}}
            rows.append(row)
            label = f"[{lo:+.2f}, {hi:+.2f})".replace("inf", "inf ")
            top = ", ".join(f"{CHANNELS[i]} {binds[i]}" for i in np.argsort(-binds)[:2]
                            if binds[i])
            print(f"{label:>16s} {k:7d} {row['mpe']:7.2f} {row['maxpe']:7.2f} "
                  f"{100 * row['failed']:6.1f}%  {top}")
        print(f"{'all':>16s} {len(margin):7d} {d['mpe'].mean():7.2f} {d['maxpe'].mean():7.2f} "
              f"{100 * d['failed'].mean():6.1f}%")
        report[name] = rows
    if args.json:
        print(json.dumps(report, default=float))


if __name__ == "__main__":
    main()
