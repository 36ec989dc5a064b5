"""Simulator-core throughput: env-steps per second of one full game step.

One step = command + input delay + Delta_C update + RK4 (4 derivative evaluations, wind and
Dryden gust) + Dryden filter update + virtual-vehicle projection + observations and rewards of
both agents. Actions are small random ones (so the aircraft stays in its envelope); the batch is
re-initialised between timed windows (outside the timing).

Usage: python benchmarks/bench_sim.py [--batch 1 8 1024 4096] [--no-compile] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.core import GameCore


def measure(core: GameCore, batch: int, steps: int, windows: int) -> float:
    gen = torch.Generator().manual_seed(0)
    best = 0.0
    for w in range(windows + 1):
        state = core.initial_state(torch.arange(batch) + w * batch,
                                   torch.zeros(batch, dtype=torch.long))
        acts = [(0.1 * (2 * torch.rand(batch, 4, generator=gen) - 1),
                 2 * torch.rand(batch, 6, generator=gen) - 1) for _ in range(8)]
        state, _ = core.step(state, *acts[0])  # warm-up / compile
        t0 = time.perf_counter()
        for k in range(steps):
            state, out = core.step(state, *acts[k % 8])
        elapsed = time.perf_counter() - t0
        if w > 0:
            best = max(best, batch * steps / elapsed)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 8, 1024, 4096])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--windows", type=int, default=3)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    core = GameCore(EnvConfig(), compile=not args.no_compile)
    rates = {}
    for b in args.batch:
        t0 = time.perf_counter()
        rates[str(b)] = measure(core, b, args.steps, args.windows)
        if not args.json:
            print(f"B={b:>5}: {rates[str(b)]:>12,.0f} env-steps/s   "
                  f"(incl. warm-up {time.perf_counter() - t0:.1f} s)", flush=True)
    if args.json:
        print(json.dumps({"steps_per_s": rates, "compile": not args.no_compile,
                          "threads": torch.get_num_threads()}))
    else:
        print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
              f"compile={not args.no_compile}")


if __name__ == "__main__":
    main()
