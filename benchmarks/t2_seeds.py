"""T2 over seeds: one row per budget policy, the four bars, and a figure.

Reads T2 evaluations of budget policies (evaluation directories whose policies, one per
seed, were flown on T2's trials in both conditions: one policy each, as
``benchmarks/t2_check.py`` writes them, or several from one ``evaluate.py runs=[...]``
call) and prints, per seed, the adversarial MPE / MaxPE / failures and the stochastic MPE
against T2's bars, which bars the seed misses, and the counts and means over seeds; then the
means over disjoint groups of ``--group`` seeds in seed order (4 by default), each against the
bars: the paper's own protocol, whose 4.21 m and 6.46 m are the means of four policies of one
configuration (its Table IV: MaxPE 6.66, 6.62, 5.78 and 6.76 m). ``--figure PATH`` draws the
four figures per seed beside their bars (matplotlib). By default it reads the shipped
evaluations of the robust recipe's policies as ``python train.py`` delivers them
(mirror-averaged; ``--plain``: the trained nets themselves, seeds 0-27; docs/learning.md,
section 5).

Usage:
    python benchmarks/t2_seeds.py [--figure t2_seeds.png] [--json]
    python benchmarks/t2_seeds.py outputs/t2_s*/evaluation          # your own t2_check runs
    python benchmarks/t2_seeds.py --group 5                         # groups of five seeds
    python benchmarks/t2_seeds.py --plain                           # before the mirror
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from t2_check import TARGETS  # noqa: E402  (the bars: one home)

#: Seeds trained by the default recipe after it began to deliver the mirror-averaged policy.
FRESH_MIRROR = tuple(range(28, 36))

#: The shipped T2 evaluations of the robust recipe's policies as their trained nets (1000 test
#: trials per condition, base seed 1,000,000, flight_computer=recommended), seeds 0-27; seeds
#: 20-27 trained by ``python train.py seed=S`` through t2_check.py (thirty-first session).
#: ``--plain`` reads these.
SHIPPED_PLAIN = ([f"results/evaluations/eval_attitude_lead/test_lead05_s{s}" for s in range(10)]
                 + [f"results/evaluations/eval_attitude_lead/t2_check_s{s}" for s in range(10, 14)]
                 + [f"results/evaluations/eval_staged/t2_check_s{s}" for s in range(14, 20)]
                 + [f"results/evaluations/eval_default/t2_check_s{s}" for s in range(20, 28)])
#: The same policies as the default recipe delivers them since the thirty-second session,
#: mirror-averaged (one ``evaluate.py mirror=true`` call, the same trials), and the fresh
#: seeds trained after that choice by ``python train.py seed=S`` through t2_check.py: the
#: default.
SHIPPED = (["results/evaluations/eval_mirror/test_s0-27"]
           + [f"results/evaluations/eval_default/t2_check_s{s}" for s in FRESH_MIRROR])
LABELS = {("adversarial", "mpe_mean"): "adv. MPE", ("adversarial", "maxpe_mean"): "adv. MaxPE",
          ("adversarial", "failure_rate"): "adv. failures",
          ("stochastic", "mpe_mean"): "stoch. MPE"}


def load(eval_dir: Path) -> list[dict]:
    """The T2 rows of one evaluation: one per policy, with its seed, trials and the figures
    TARGETS names per condition (several policies: read from its ``tables/per_policy.csv``).
    """
    record = json.loads((eval_dir / "evaluation.json").read_text())
    head = {"dir": str(eval_dir), "trials": record["n_trials"], "base_seed": record["base_seed"]}
    if len(record["controllers"]) == 1:
        per_seed = {record["controllers"][0]["seed"]: {row["condition"]: row
                                                       for row in record["summary"]}}
    else:
        per_seed = {}
        with open(eval_dir / "tables" / "per_policy.csv", newline="") as f:
            for row in csv.DictReader(f):
                per_seed.setdefault(int(row["seed"]), {})[row["condition"]] = {
                    "mpe_mean": row["mpe"], "maxpe_mean": row["maxpe"],
                    "failure_rate": row["failure_rate"]}
        if len(per_seed) != len(record["controllers"]):
            raise ValueError(f"{eval_dir}: {len(record['controllers'])} policies but "
                             f"{len(per_seed)} seeds: one policy per seed expected")
    out = []
    for seed, rows in per_seed.items():
        missing = {cond for cond, _, _ in TARGETS} - set(rows)
        if missing:
            raise ValueError(f"{eval_dir}: no {sorted(missing)} condition")
        out.append({**head, "seed": seed, **{f"{cond}/{metric}": float(rows[cond][metric])
                                             for cond, metric, _ in TARGETS}})
    return out


def score(rows: list[dict]) -> dict:
    """Per-seed misses, the seeds meeting each bar and all four, and the means over seeds."""
    for row in rows:
        row["missed"] = [f"{c}/{m}" for c, m, bound in TARGETS if row[f"{c}/{m}"] > bound]
    n = len(rows)
    return {"seeds": n, "all_four": sum(not r["missed"] for r in rows),
            "per_bar": {f"{c}/{m}": sum(r[f"{c}/{m}"] <= b for r in rows) for c, m, b in TARGETS},
            "mean": {f"{c}/{m}": sum(r[f"{c}/{m}"] for r in rows) / n for c, m, _ in TARGETS}}


def groups(rows: list[dict], size: int) -> list[dict]:
    """Means over consecutive disjoint groups of ``size`` rows (in the rows' order; a last,
    smaller group is left out), each with the bars it misses: the paper's Table IV protocol
    for ``size`` = 4 (its figures are means of four policies)."""
    out = []
    for i in range(0, len(rows) - size + 1, size):
        part = rows[i:i + size]
        mean = {f"{c}/{m}": sum(r[f"{c}/{m}"] for r in part) / size for c, m, _ in TARGETS}
        out.append({"seeds": [r["seed"] for r in part], "mean": mean,
                    "missed": [f"{c}/{m}" for c, m, b in TARGETS if mean[f"{c}/{m}"] > b]})
    return out


#: Above this many sets of seeds, :func:`subset_share` draws this many at random instead.
MAX_SUBSETS = 200_000


def subset_share(rows: list[dict], size: int) -> float:
    """The share of all sets of ``size`` rows whose means meet all four bars: how often a draw
    of that many seeds would (the group means are one partition of them). Exact up to
    :data:`MAX_SUBSETS` sets, else estimated from that many random ones (fixed seed); NaN
    when there are fewer rows than ``size``."""
    import math
    import random
    from itertools import combinations

    if len(rows) < size:
        return float("nan")
    if math.comb(len(rows), size) <= MAX_SUBSETS:
        parts = combinations(rows, size)
    else:
        rng = random.Random(0)
        parts = (rng.sample(rows, size) for _ in range(MAX_SUBSETS))
    hits = total = 0
    for part in parts:
        total += 1
        hits += all(sum(r[f"{c}/{m}"] for r in part) / size <= b for c, m, b in TARGETS)
    return hits / total


def _cells(values: dict, names: list[str]) -> list[str]:
    return [f"{100 * values[n]:.1f} %" if n.endswith("failure_rate") else f"{values[n]:.2f}"
            for n in names]


def figure(rows: list[dict], path: Path, grouped: list[dict] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(TARGETS), figsize=(3.2 * len(TARGETS), 3.4))
    seeds = [r["seed"] for r in rows]
    for ax, (cond, metric, bound) in zip(axes, TARGETS, strict=True):
        scale = 100.0 if metric == "failure_rate" else 1.0
        vals = [scale * r[f"{cond}/{metric}"] for r in rows]
        colors = ["tab:blue" if v <= scale * bound else "tab:red" for v in vals]
        ax.scatter(seeds, vals, c=colors, s=22, zorder=3)
        ax.axhline(scale * bound, color="k", lw=1, ls="--", label="T2 bar")
        ax.axhline(sum(vals) / len(vals), color="tab:gray", lw=1, label="mean over seeds")
        for i, g in enumerate(grouped or []):
            v = g["mean"][f"{cond}/{metric}"]
            ax.hlines(scale * v, g["seeds"][0] - 0.4, g["seeds"][-1] + 0.4, lw=2.5,
                      color="tab:green" if v <= bound else "tab:orange",
                      label=f"mean of {len(g['seeds'])} seeds" if i == 0 else None)
        ax.set_title(LABELS[(cond, metric)])
        ax.set_xlabel("seed")
        ax.set_ylabel("%" if metric == "failure_rate" else "m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    title = (f"T2 per seed ({sum(not r['missed'] for r in rows)} of {len(rows)} meet all four "
             "bars; red: a bar missed)")
    if grouped:
        title += (f"; groups of {len(grouped[0]['seeds'])}: "
                  f"{sum(not g['missed'] for g in grouped)} of {len(grouped)} meet all four")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", nargs="*", type=Path,
                    help="evaluation directories, one policy each (default: the shipped seeds)")
    ap.add_argument("--figure", type=Path, help="write the per-seed figure (PNG) here")
    ap.add_argument("--group", type=int, default=4,
                    help="seeds per group for the group means (the paper's Table IV: 4)")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--plain", action="store_true",
                    help="the shipped seeds 0-27 as their trained nets, not mirror-averaged")
    args = ap.parse_args(argv)
    if args.group < 1:
        ap.error(f"--group must be at least 1, got {args.group}")
    if args.plain and args.evals:
        ap.error("--plain picks the shipped evaluations: give no directories with it")
    dirs = args.evals or [REPO / d for d in (SHIPPED_PLAIN if args.plain else SHIPPED)]
    rows = sorted((r for d in dirs for r in load(d)), key=lambda r: r["seed"])
    seeds = [r["seed"] for r in rows]
    if len(set(seeds)) != len(seeds):
        ap.error(f"a seed appears twice among the evaluations: {seeds}")
    totals = score(rows)
    grouped = groups(rows, args.group)
    share = subset_share(rows, args.group)
    if args.figure:
        figure(rows, args.figure, grouped)
    if args.json:
        print(json.dumps({"rows": rows, **totals, "group": args.group, "groups": grouped,
                          "subset_share": share}))
        return 0
    names = [f"{c}/{m}" for c, m, _ in TARGETS]
    print("| seed | " + " | ".join(LABELS[tuple(n.split("/"))] for n in names) + " | missed |")
    print("|---" * (len(names) + 2) + "|")
    for r in rows:
        print(f"| {r['seed']} | " + " | ".join(_cells(r, names))
              + f" | {', '.join(r['missed']) or '-'} |")
    mean = totals["mean"]
    print(f"\n{totals['all_four']} of {totals['seeds']} seeds meet all four bars; per bar: "
          + ", ".join(f"{LABELS[tuple(n.split('/'))]} {k}" for n, k in totals["per_bar"].items()))
    print("mean over seeds: " + ", ".join(
        f"{LABELS[tuple(n.split('/'))]} " + (f"{100 * v:.2f} %" if n.endswith("failure_rate")
                                             else f"{v:.2f} m") for n, v in mean.items()))
    if grouped:
        print(f"\nmeans over groups of {args.group} seeds (the paper's Table IV protocol for 4):")
        print("| seeds | " + " | ".join(LABELS[tuple(n.split("/"))] for n in names)
              + " | missed |")
        print("|---" * (len(names) + 2) + "|")
        for g in grouped:
            seeds = f"{g['seeds'][0]}-{g['seeds'][-1]}" if len(g["seeds"]) > 1 else g["seeds"][0]
            print(f"| {seeds} | " + " | ".join(_cells(g["mean"], names))
                  + f" | {', '.join(g['missed']) or '-'} |")
        print(f"{sum(not g['missed'] for g in grouped)} of {len(grouped)} groups meet all four "
              f"bars; of all sets of {args.group} of these seeds, {100 * share:.1f} % do")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
