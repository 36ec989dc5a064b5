"""Which iterate should a run deliver? Every saved iterate on validation and test trials.

Flies each ``checkpoints/iter_XXXX.pt`` of a run (train it with ``train.save_every=10`` to keep
every learning-curve iterate) on

* ``--val`` validation trials: the learning curve's own trials and more (env seeds
  ``EVAL_BASE_SEED + k``, patterns cycled); the first ``train.eval_trials`` of them are exactly
  the ones ``train.select_best`` ranked during training;
* ``--test`` test trials: ``benchmarks/learning_check.py``'s (seeds 10000+, patterns drawn);

then prints, per iterate, MPE / MaxPE / failures on both, and which iterate each selection rule
(validation size 200 / ``--val``; the score ``train.select_best`` uses, or the worst of the three
target ratios) would pick and what it scores on the test trials (the T1 check of
docs/learning.md, training time aside). Per-trial results go to ``--out`` (npz) when given.

A population (``train.population``, the quick recipe's two members) keeps its iterates in its
members' run directories: pass one of those (``runs/q1/members/m0_seed1``).

Usage:
    python train.py experiment=quick seed=1 train.save_every=10 hydra.run.dir=runs/q1
    python benchmarks/iterate_study.py runs/q1/members/m0_seed1 [--val 1000] [--test 300]
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

from cz150_marl.training.rarl import SELECT_SCALE  # the T1 targets, kept in one place

#: ``train.select_best``'s scales under run_trials' per-trial keys.
SCALE = {{"eval/mpe": "mpe", "eval/maxpe": "maxpe", "eval/failure_rate": "failed"}[k]: v
         for k, v in SELECT_SCALE.items()}


def fly_iterates(run_dir: Path, n_val: int, n_test: int) -> dict[int, dict[str, dict]]:
    import torch

    from cz150_marl.evaluation.policies import load_group_policy, load_run_config
    from cz150_marl.evaluation.trials import make_core, run_trials, trial_patterns, trial_seeds
    from cz150_marl.training.rarl import EVAL_BASE_SEED

    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    core = make_core(cfg.env, "stochastic", cfg.aircraft, compile=cfg.train.compile_env)
    val = (trial_seeds(n_val, EVAL_BASE_SEED), trial_patterns(core, n_val, "cycle"))
    test = trial_seeds(n_test, 10_000)
    batch = min(n_val, n_test, 300)  # one slot count: one compiled graph
    out = {}
    names = sorted((run_dir / "checkpoints").glob("iter_*.pt"))
    if not names:
        raise SystemExit(f"{run_dir}/checkpoints has no iter_XXXX.pt (train with "
                         "train.save_every=10)")
    for path in names:
        it = int(re.findall(r"\d+", path.stem)[0])
        t0 = time.perf_counter()
        pol, _, _ = load_group_policy(run_dir, path.stem, "aircraft", cfg=cfg)
        v = run_trials(core, pol, val[0], patterns=val[1], batch_size=batch)
        t = run_trials(core, pol, test, batch_size=batch)
        out[it] = {"val": {k: np.asarray(v[k]) for k in SCALE},
                   "test": {k: np.asarray(t[k]) for k in SCALE}}
        print(f"  {path.stem} flown in {time.perf_counter() - t0:.0f} s", flush=True)
    return out


def means(res: dict[str, np.ndarray], n: int | None = None) -> dict[str, float]:
    return {k: float(res[k][:n].mean()) for k in SCALE}


def score(m: dict[str, float], rule: str) -> float:
    ratios = [m[k] / v for k, v in SCALE.items()]
    return sum(ratios) if rule == "sum" else max(ratios)


def passes(m: dict[str, float]) -> bool:
    return all(m[k] <= v for k, v in SCALE.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--val", type=int, default=1000)
    ap.add_argument("--test", type=int, default=300)
    ap.add_argument("--out", type=Path, default=None, help="per-trial results (npz)")
    args = ap.parse_args()
    res = fly_iterates(args.run_dir, args.val, args.test)
    if args.out is not None:
        np.savez(args.out, **{f"{s}_{k}_{it}": a for it, r in res.items()
                              for s, d in r.items() for k, a in d.items()})
    fmt = "{mpe:5.2f} m {maxpe:5.2f} m {pct:5.1f} %"
    small = min(200, args.val)  # the recipe's train.eval_trials
    print(f"{'iterate':>7s} | {f'validation {small}':^22s} | {f'validation {args.val}':^22s} | "
          f"{f'test {args.test}':^22s}")
    for it, r in res.items():
        cols = [means(r["val"], small), means(r["val"]), means(r["test"])]
        print(f"{it:7d} | " + " | ".join(fmt.format(**m, pct=100 * m["failed"]) for m in cols)
              + ("  T1" if passes(cols[2]) else ""))
    for n in sorted({small, args.val}):
        for rule in ("sum", "max"):
            best = min(res, key=lambda i, n=n, rule=rule: score(means(res[i]["val"], n), rule))
            m = means(res[best]["test"])
            print(f"select on {n} validation trials by the {rule} of the target ratios: iterate "
                  f"{best} -> test " + fmt.format(**m, pct=100 * m["failed"])
                  + ("  T1" if passes(m) else ""))


if __name__ == "__main__":
    main()
