"""Does training learn? A short run, then its aircraft vs the zero-action controller.

Trains a short run with ``train.py`` (default: ``experiment=fast train.n_iter=150``, RARL, ~4 min
of training on 2 cores; pass
other Hydra overrides after ``--``), then evaluates its final aircraft policy and the zero-action
controller (reference inputs delta_cmd_ref only) on the same ``--trials`` trials under
stochastic uncertainty with full disturbances (common random numbers), and prints both mean
path errors, failure rates and the verdict.

The zero-action controller departs within a few seconds (about 90 of ~1000 steps), so its raw
MPE is an average over a short, still-close-to-the-path life and rewards failing early. The
bar therefore uses the *full-episode* MPE: a trial that terminates early counts the termination
threshold (``env.termination.max_path_error``, 50 m) for each of its remaining nominal steps.
The trained policy passes when its mean full-episode MPE is clearly (``--margin``, default 25 %)
below the zero-action controller's. Raw MPE and failure rates are printed too.

Usage:
    python benchmarks/learning_check.py [--run-dir DIR] [--trials 200] [--json] [-- overrides]
    python benchmarks/learning_check.py --run-dir outputs/rarl/ --skip-train   # evaluate only
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def evaluate(run_dir: Path, trials: int, seed: int) -> dict[str, dict[str, float]]:
    import torch

    from cz150_marl.evaluation.policies import ZeroPolicy, load_group_policy, load_run_config
    from cz150_marl.evaluation.trials import make_core, run_trials, trial_seeds

    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    policy, iteration, path = load_group_policy(run_dir, "final", "aircraft", cfg=cfg)
    core = make_core(cfg.env, "stochastic", cfg.aircraft)
    seeds = trial_seeds(trials, seed)
    limit = cfg.env.termination.max_path_error
    out = {}
    for name, pol in (("trained", policy), ("zero", ZeroPolicy())):
        res = run_trials(core, pol, seeds, batch_size=min(trials, 500))
        steps, nominal = res["steps"].astype(float), res["nominal_steps"].astype(float)
        full = (res["mpe"] * steps + limit * np.maximum(nominal - steps, 0.0)) / nominal
        out[name] = {"full_mpe_mean": float(np.mean(full)),
                     "mpe_mean": float(np.mean(res["mpe"])),
                     "maxpe_mean": float(np.mean(res["maxpe"])),
                     "failure_rate": float(np.mean(res["failed"])),
                     "steps_mean": float(np.mean(steps))}
    out["trained"]["iteration"] = iteration
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=None, help="run directory (default: temp)")
    ap.add_argument("--skip-train", action="store_true", help="evaluate --run-dir as it is")
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10_000, help="first trial seed")
    ap.add_argument("--margin", type=float, default=0.25, help="required relative improvement")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for train.py")
    args = ap.parse_args()
    overrides = args.overrides or ["experiment=fast", "train.n_iter=150"]
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="learning_check_"))
    t0 = time.perf_counter()
    if not args.skip_train:
        subprocess.run([sys.executable, str(REPO / "train.py"), *overrides,
                        f"hydra.run.dir={run_dir}"], cwd=REPO, check=True)
    train_s = time.perf_counter() - t0
    res = evaluate(run_dir, args.trials, args.seed)
    tr, zero = res["trained"], res["zero"]
    ok = tr["full_mpe_mean"] < (1.0 - args.margin) * zero["full_mpe_mean"]
    if args.skip_train:
        overrides = ["(not trained here)"]
    summary = {"run_dir": str(run_dir), "overrides": overrides, "train_s": round(train_s, 1),
               "trials": args.trials, "trained": tr, "zero": zero, "passed": ok}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"run {run_dir} ({' '.join(overrides)}), trained in {train_s:.0f} s")
        print(f"stochastic uncertainty, {args.trials} trials (common random numbers):")
        for name, r in res.items():
            print(f"  {name:8s} full-episode MPE {r['full_mpe_mean']:6.2f} m   raw MPE "
                  f"{r['mpe_mean']:6.2f} m   MaxPE {r['maxpe_mean']:6.2f} m   failures "
                  f"{100 * r['failure_rate']:5.1f} %   steps flown {r['steps_mean']:6.0f}")
        print("PASS" if ok else "FAIL", f"(needs trained < {1 - args.margin:.2f} x zero)")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
