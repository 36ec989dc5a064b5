"""T2 at its budget: the robust recipe in 500 iterations, then the T2 trials.

Trains the default recipe, the robust recipe's three stages (docs/learning.md, section 3) as
one staged run, ``python train.py seed=S`` (docs/training.md, "Staged runs"), at T2's
budget of 500 iterations (by default 50 stochastic + 350 RARL + 100 RARL with the
integrating trim, the best split measured, docs/learning.md, section 5, "Where the budget's
iterations go"; every iteration at the paper's 16,384 samples per phase, and a stochastic
iteration has one phase where a RARL iteration has two), then flies the stage-3 policy with
the recommended flight computer (``evaluate.py flight_computer=recommended``) on T2's 1000
test trials per condition (seeds 1,000,000 on, the evaluation adversary trained against the
UIC) and prints MPE, MaxPE and failures against T2's bars:

- adversarial: MPE <= 4.21 m, MaxPE <= 6.46 m, failures <= 0.5 %;
- stochastic: MPE <= 2.29 m.

The exit code is 0 when all four hold, 1 otherwise; the figures are printed either way
(``--json`` for one machine-readable line). ``train_s`` is the training call's wall time.
The run resumes: rerunning the same command skips the finished stages and continues a killed
one from its ``checkpoints/last.pt``; ``--skip-train`` also evaluates a run trained by the
earlier three separate calls (``stage1/``, ``stage2/``, ``stage3/`` without a staged
``config.yaml``).

Usage:
    python benchmarks/t2_check.py --run-dir outputs/t2_s0 --seed 0 [--json]
    python benchmarks/t2_check.py --run-dir outputs/t2_s0 --skip-train      # evaluate only
    python benchmarks/t2_check.py --run-dir outputs/t2_s0 --stages 150 250 100   # another split
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: T2 of docs/learning.md: (condition, metric, bound).
TARGETS = (("adversarial", "mpe_mean", 4.21), ("adversarial", "maxpe_mean", 6.46),
           ("adversarial", "failure_rate", 0.005), ("stochastic", "mpe_mean", 2.29))
BUDGET = 500


def train_overrides(seed: int, stages: tuple[int, int, int]) -> list[str]:
    """The one ``train.py`` call's overrides: the default recipe (``conf/recipe/rarl.yaml``, as
    ``experiment=robust_staged``) with its iterations and shares set to ``stages`` (50 / 350 /
    100 is the recipe's own split of 500)."""
    total = sum(stages)
    shares = [f"stages.{i}.share={n / total!r}" for i, n in enumerate(stages)]
    return [f"train.n_iter={total}", *shares, f"seed={seed}", "logging.progress=false"]


def train(run_dir: Path, seed: int, stages: tuple[int, int, int]) -> float:
    t0 = time.perf_counter()
    cmd = [sys.executable, "train.py", *train_overrides(seed, stages),
           f"hydra.run.dir={run_dir}"]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, check=True)
    return time.perf_counter() - t0


def delivered(run_dir: Path) -> Path:
    """What to fly: the staged run, or an older three-call layout's ``stage3/``."""
    sys.path.insert(0, str(REPO))
    from cz150_marl.runs import stage_names

    return run_dir if stage_names(run_dir) else run_dir / "stage3"


def trained_seed(run_dir: Path) -> int | None:
    """The seed a trained run ran with (its delivering stage's ``config.yaml``), None when it
    holds none: with ``--skip-train`` the report names the run's seed, not the flag's default."""
    from cz150_marl.runs import delivering_dir

    path = delivering_dir(run_dir) / "config.yaml"
    if not path.exists():
        return None
    import yaml

    seed = (yaml.safe_load(path.read_text()) or {}).get("seed")
    return None if seed is None else int(seed)


def evaluate(policy_dir: Path, out: Path, trials: int) -> dict[str, dict[str, float]]:
    cmd = [sys.executable, "evaluate.py", f"runs=[{policy_dir}]", "baselines=[]",
           "adversary.run=results/runs/adversary_vs_uic", "flight_computer=recommended",
           f"n_trials={trials}", "figures=false", "progress=false", "example.enabled=false",
           f"hydra.run.dir={out}"]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, check=True)
    summary = json.loads((out / "evaluation.json").read_text())["summary"]
    return {row["condition"]: {k: float(row[k]) for k in ("mpe_mean", "maxpe_mean",
                                                           "failure_rate", "maxpe_p95")}
            for row in summary}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, required=True,
                    help="the staged run's directory (its stages: stage1/, stage2/, stage3/)")
    ap.add_argument("--seed", type=int, default=0,
                    help="the stages' seed (with --skip-train the report reads the run's own)")
    ap.add_argument("--stages", type=int, nargs=3, default=(50, 350, 100),
                    metavar=("STOCHASTIC", "RARL", "TRIM"),
                    help="iterations of the three stages (their sum is T2's budget, 500)")
    ap.add_argument("--trials", type=int, default=1000, help="trials per condition")
    ap.add_argument("--skip-train", action="store_true", help="evaluate the trained run only")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args(argv)
    stages = tuple(args.stages)
    if min(stages) < 1:
        ap.error(f"--stages must be positive, got {list(stages)}")
    if sum(stages) > BUDGET:
        print(f"warning: {sum(stages)} iterations exceed T2's budget of {BUDGET}",
              file=sys.stderr)
    run_dir = args.run_dir.resolve()
    train_s = None if args.skip_train else train(run_dir, args.seed, stages)
    policy = delivered(run_dir)
    seed = trained_seed(policy) if args.skip_train else args.seed
    figures = evaluate(policy, run_dir / "evaluation", args.trials)
    checks = {f"{cond}/{metric} <= {bound:g}": figures[cond][metric] <= bound
              for cond, metric, bound in TARGETS}
    result = {"run_dir": str(run_dir), "seed": seed, "stages": list(stages),
              "iterations": sum(stages), "train_s": train_s, "trials": args.trials,
              **{cond: figures[cond] for cond in ("stochastic", "adversarial")},
              "checks": checks, "passed": all(checks.values())}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"T2 at its budget: {sum(stages)} iterations {list(stages)}, seed {seed}, "
              f"{args.trials} trials per condition, flight_computer=recommended")
        for cond in ("stochastic", "adversarial"):
            f = figures[cond]
            print(f"  {cond:12s} MPE {f['mpe_mean']:.2f} m  MaxPE {f['maxpe_mean']:.2f} m  "
                  f"failures {100 * f['failure_rate']:.1f} %")
        for name, ok in checks.items():
            print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
