"""Evaluation throughput: wall time of N trials (default 1000) for one controller under one
condition, through :func:`cz150_marl.evaluation.trials.run_trials` (what ``evaluate.py`` runs).

Prints the build + compile time (once per condition and batch size, not counted), the wall
time of the trials, the env-steps simulated, env-steps/s, and the time projected for N trials
that all fly their full nominal length (a controller that never fails; a weak controller's
trials end early and run faster). Target: 1000 trials within 60 s on 2 cores.

Usage: python benchmarks/bench_eval.py [--run RUN_DIR | --controller zero|uic] [--trials 1000]
       [--batch 500 ...] [--condition stochastic] [--no-compile] [--threads 1] [--full-length]
       [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from cz150_marl.envs.config import EnvConfig
from cz150_marl.evaluation.policies import baseline_controller, controller_from_run
from cz150_marl.evaluation.trials import make_core, run_trials, trial_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default="", help="run dir of the controller (default: --controller)")
    ap.add_argument("--controller", default="zero", help="baseline when no --run: zero | uic")
    ap.add_argument("--adversary-run", default="", help="run dir with an adversary policy")
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--batch", type=int, nargs="+", default=[500])
    ap.add_argument("--condition", default="stochastic")
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1 is fastest on a shared 2-core machine; 0 = default)")
    ap.add_argument("--full-length", action="store_true",
                    help="disable termination so every trial flies its full nominal length")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    ctrl = controller_from_run(args.run) if args.run else baseline_controller(args.controller)
    adversary = None
    if args.condition == "adversarial":
        from cz150_marl.evaluation.policies import load_group_policy

        if not args.adversary_run:
            raise SystemExit("--condition adversarial needs --adversary-run")
        adversary = load_group_policy(args.adversary_run, "final", "adversary")[0]
    seeds = trial_seeds(args.trials, 1_000_000)
    results = []
    for b in args.batch:
        t0 = time.perf_counter()
        env = EnvConfig()
        if args.full_length:
            from cz150_marl.envs.config import TerminationConfig

            env = env.replace(termination=TerminationConfig(1e9, 0.0, 1e9, 1e9, 1e9))
        core = make_core(env, args.condition, compile=not args.no_compile)
        st = core.initial_state(torch.arange(min(b, args.trials)),
                                torch.zeros(min(b, args.trials), dtype=torch.long))
        with torch.no_grad():
            core.step(st, torch.zeros(st["x"].shape[0], 4), torch.zeros(st["x"].shape[0], 6))
        build = time.perf_counter() - t0
        policy = ctrl.factory(min(b, args.trials), core.cfg, None, core.device)
        t1 = time.perf_counter()
        res = run_trials(core, policy, seeds, adversary=adversary, batch_size=b)
        wall = time.perf_counter() - t1
        steps = int(res["steps"].sum())
        full = int(res["nominal_steps"].sum())
        rate = steps / wall
        row = {"controller": ctrl.name, "condition": args.condition, "trials": args.trials,
               "batch": b, "compile": not args.no_compile, "build_compile_s": build,
               "wall_s": wall, "env_steps": steps, "env_steps_per_s": rate,
               "full_length_env_steps": full, "projected_full_length_s": full / rate,
               "failure_rate": float(res["failed"].mean()),
               "threads": torch.get_num_threads()}
        results.append(row)
        if not args.json:
            print(f"batch {b:>5}: {args.trials} trials ({ctrl.name}, {args.condition}) in "
                  f"{wall:6.1f} s  [{steps:,} env-steps, {rate:,.0f} env-steps/s, "
                  f"{100 * row['failure_rate']:.0f}% failed; build+compile {build:.1f} s]\n"
                  f"             projected for {args.trials} full-length trials "
                  f"({full:,} env-steps): {full / rate:6.1f} s", flush=True)
    if args.json:
        print(json.dumps(results))


if __name__ == "__main__":
    main()
