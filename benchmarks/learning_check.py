"""Does training learn to fly? A run from scratch, then its aircraft vs the UIC on the same trials.

Trains a run with ``train.py`` (default: ``experiment=quick``, the quick recipe: stochastic
uncertainty, filtered errors, softsign, two runs side by side each delivering its best of 250
iterations on validation trials, flown as their ensemble; pass other Hydra overrides after
``--``, and then name ``experiment=quick`` too), then flies its final
deterministic aircraft policy, the switched UIC baseline and the zero-action controller on the
same ``--trials`` trials (stochastic uncertainty, full disturbances, common random numbers) and
prints, per controller, the raw MPE and MaxPE (means over trials, each trial over the steps it
flew), the failure rate (trials that ended early) and the full-episode MPE (an early end counts
the 50 m termination threshold for the rest of the nominal episode).

Target T1 (docs/learning.md): at most 10 min of training (``train_s``), MPE <= 3.0 m,
MaxPE <= 8 m, failures <= 2 % and an MPE below the UIC's on the same trials. The exit code is 0
when all hold, 1 otherwise; the figures are printed either way (``--json`` for a machine-
readable line).

Usage:
    python benchmarks/learning_check.py [--run-dir DIR] [--trials 300] [--json] [-- overrides]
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
#: T1 of docs/learning.md.
TARGETS = {"train_s": 600.0, "mpe_mean": 3.0, "maxpe_mean": 8.0, "failure_rate": 0.02}


def summarise(res: dict[str, np.ndarray], limit: float) -> dict[str, float]:
    from cz150_marl.evaluation.metrics import full_episode_mpe

    full = full_episode_mpe(res, limit)
    return {"mpe_mean": float(np.mean(res["mpe"])),
            "maxpe_mean": float(np.mean(res["maxpe"])),
            "failure_rate": float(np.mean(res["failed"])),
            "full_mpe_mean": float(np.mean(full)),
            "mpe_median": float(np.median(res["mpe"])),
            "maxpe_p95": float(np.percentile(res["maxpe"], 95)),
            "steps_mean": float(np.mean(res["steps"]))}


def evaluate(run_dir: Path, trials: int, seed: int, uic: bool = True,
             checkpoint: str = "final") -> dict[str, dict[str, float]]:
    import torch

    from cz150_marl.evaluation.policies import ZeroPolicy, load_group_policy, load_run_config
    from cz150_marl.evaluation.trials import make_core, run_trials, trial_seeds

    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    policy, iteration, _ = load_group_policy(run_dir, checkpoint, "aircraft", cfg=cfg)
    core = make_core(cfg.env, "stochastic", cfg.aircraft)
    seeds = trial_seeds(trials, seed)
    batch = min(trials, 500)
    limit = cfg.env.termination.max_path_error
    controllers = {"trained": policy, "zero": ZeroPolicy()}
    if uic:
        from cz150_marl.baselines.uic import load_uic_policy

        controllers["uic"] = load_uic_policy(None, num_envs=batch, config=core.cfg,
                                             aircraft=cfg.aircraft)
    out = {name: summarise(run_trials(core, pol, seeds, batch_size=batch), limit)
           for name, pol in controllers.items()}
    out["trained"]["iteration"] = iteration
    return out


def verdict(summary: dict) -> dict[str, bool]:
    tr = summary["trained"]
    checks = {f"{k} <= {v}": (summary["train_s"] if k == "train_s" else tr[k]) <= v
              for k, v in TARGETS.items()}
    if "uic" in summary:
        checks["mpe below the UIC's"] = tr["mpe_mean"] < summary["uic"]["mpe_mean"]
    return checks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=None, help="run directory (default: temp)")
    ap.add_argument("--skip-train", action="store_true", help="evaluate --run-dir as it is")
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--seed", type=int, default=10_000, help="first trial seed")
    ap.add_argument("--no-uic", action="store_true", help="skip the UIC baseline")
    ap.add_argument("--checkpoint", default="final",
                    help="weights to fly: final | last | iter_XXXX | <file> (with --skip-train)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for train.py")
    args = ap.parse_args()
    overrides = args.overrides or ["experiment=quick"]
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="learning_check_"))
    t0 = time.perf_counter()
    if not args.skip_train:
        subprocess.run([sys.executable, str(REPO / "train.py"), *overrides,
                        f"hydra.run.dir={run_dir}"], cwd=REPO, check=True)
        train_s = time.perf_counter() - t0
    else:
        overrides = ["(not trained here)"]
        population = run_dir / "population.json"
        if population.exists():  # train.population: the members side by side, all parts
            members = json.loads(population.read_text())["members"]
            train_s = max(float(m.get("train_s", m["wall_s"])) for m in members)
        else:  # the run's own training time: collection + updates + evaluations
            from cz150_marl.runs import train_seconds

            train_s = train_seconds(run_dir)
    res = evaluate(run_dir, args.trials, args.seed, uic=not args.no_uic,
                   checkpoint=args.checkpoint)
    summary = {"run_dir": str(run_dir), "overrides": overrides, "train_s": round(train_s, 1),
               "trials": args.trials, **res}
    checks = verdict(summary)
    summary["checks"] = checks
    summary["passed"] = all(checks.values())
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"run {run_dir} ({' '.join(overrides)}), trained in {train_s:.0f} s")
        print(f"stochastic uncertainty, full disturbances, {args.trials} trials "
              "(common random numbers):")
        for name in ("trained", "uic", "zero"):
            if name in res:
                r = res[name]
                print(f"  {name:8s} MPE {r['mpe_mean']:6.2f} m   MaxPE {r['maxpe_mean']:6.2f} m   "
                      f"failures {100 * r['failure_rate']:5.1f} %   full-episode MPE "
                      f"{r['full_mpe_mean']:6.2f} m   steps flown {r['steps_mean']:6.0f}")
        for name, ok in checks.items():
            print(f"  {'ok  ' if ok else 'FAIL'} {name}")
        print("PASS" if summary["passed"] else "FAIL", "(target T1, docs/learning.md)")
    sys.exit(0 if summary["passed"] else 1)


if __name__ == "__main__":
    main()
