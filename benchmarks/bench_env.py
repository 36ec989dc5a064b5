"""Environment throughput: env-steps per second with random actions, adapters vs the bare core.

Rows: the PettingZoo env ``cz150_rarl_v1`` alone (numpy in/out, one env) and the bare eager
``GameCore.step`` at batch 1 that it wraps; TorchRL's ``PettingZooWrapper`` around it (one
group per agent, the default for these agent names); the native batched TorchRL env at 8 and
1024 envs (env-steps = num_envs x steps; finished sub-envs are reset by
``step_and_maybe_reset`` inside the timing, as in a collector); and the bare ``GameCore.step``
of the 1024-env native env (no adapter, no resets) for the "native within 3x of the core"
comparison. Default: adversarial mode, every pattern, all disturbances; actions uniform on
[-1, 1] (``--action-scale`` shrinks them, so fewer episodes end in departures and resets).

Usage: python benchmarks/bench_env.py [--no-compile] [--json] [--steps-pz 2000]
       [--steps-native 300] [--action-scale 1.0] [--threads N]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from cz150_marl.envs.pettingzoo_env import parallel_env
from cz150_marl.envs.torchrl_env import make_torchrl_env


def rate_pettingzoo(env, steps: int, scale: float) -> float:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    dims = {a: env.action_space(a).shape for a in env.possible_agents}
    for _ in range(20):  # warm-up
        env.step({a: (scale * rng.uniform(-1, 1, dims[a])).astype(np.float32)
                  for a in env.agents})
        if not env.agents:
            env.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: (scale * rng.uniform(-1, 1, dims[a])).astype(np.float32)
                  for a in env.agents})
    return steps / (time.perf_counter() - t0)


def rate_torchrl(env, steps: int, warmup: int, scale: float) -> float:
    """Env-steps per second of ``step_and_maybe_reset`` with random actions."""
    gen = torch.Generator(device=env.device).manual_seed(0)
    n = int(np.prod(env.batch_size)) if len(env.batch_size) else 1
    acts = env.full_action_spec

    def act(td):
        for key in acts.keys(True, True):
            shape = acts[key].shape
            td[key] = scale * (2 * torch.rand(shape, generator=gen, device=env.device) - 1)
        return td

    td = env.reset()
    for _ in range(warmup):
        _, td = env.step_and_maybe_reset(act(td))
    t0 = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(act(td))
    return n * steps / (time.perf_counter() - t0)


def rate_core(core, batch: int, steps: int, scale: float) -> float:
    """Env-steps per second of the bare (already compiled) ``core.step`` at this batch."""
    gen = torch.Generator(device=core.device).manual_seed(0)
    state = core.initial_state(torch.arange(batch, device=core.device),
                               torch.zeros(batch, dtype=torch.long, device=core.device))
    acts = [(scale * (2 * torch.rand(batch, 4, generator=gen, device=core.device) - 1),
             scale * (2 * torch.rand(batch, 6, generator=gen, device=core.device) - 1))
            for _ in range(8)]
    state, _ = core.step(state, *acts[0])
    t0 = time.perf_counter()
    for k in range(steps):
        state, _ = core.step(state, *acts[k % 8])
    return batch * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps-pz", type=int, default=2000)
    ap.add_argument("--steps-native", type=int, default=300)
    ap.add_argument("--action-scale", type=float, default=1.0)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    from torchrl.envs import PettingZooWrapper

    compile_ = not args.no_compile
    rates: dict[str, float] = {}
    timing: dict[str, float] = {}

    def run(name, fn):
        t0 = time.perf_counter()
        rates[name] = fn()
        timing[name] = time.perf_counter() - t0
        if not args.json:
            print(f"  {name:<20} {rates[name]:>12,.0f} env-steps/s  "
                  f"(incl. build/warm-up {timing[name]:.1f} s)", flush=True)

    scale = args.action_scale
    pz = parallel_env()
    run("pettingzoo", lambda: rate_pettingzoo(pz, args.steps_pz, scale))
    run("core_1", lambda: rate_core(pz.core, 1, args.steps_pz, scale))
    run("pettingzoo_wrapper", lambda: rate_torchrl(
        PettingZooWrapper(parallel_env(), seed=0), args.steps_pz // 2, 20, scale))
    native = {}
    for n in (8, 1024):
        native[n] = make_torchrl_env(n, seed=0, compile_core=compile_)
        steps = args.steps_native * (4 if n == 8 else 1)
        run(f"native_{n}", lambda n=n, steps=steps: rate_torchrl(native[n], steps, 5, scale))
    run("core_1024", lambda: rate_core(native[1024].core, 1024, args.steps_native, scale))
    meta = {"compile": compile_, "threads": torch.get_num_threads(), "torch": torch.__version__,
            "action_scale": scale}
    if args.json:
        print(json.dumps({**rates, "meta": meta}))
        return
    print()
    print(f"{'env':<22}{'num_envs':>10}{'env-steps/s':>16}")
    sizes = {"pettingzoo": 1, "core_1": 1, "pettingzoo_wrapper": 1, "native_8": 8,
             "native_1024": 1024, "core_1024": 1024}
    for name, r in rates.items():
        print(f"{name:<22}{sizes[name]:>10}{r:>16,.0f}")
    print(f"\nnative_1024 / core_1024 = {rates['native_1024'] / rates['core_1024']:.2f} "
          f"(core is {rates['core_1024'] / rates['native_1024']:.2f}x faster)")
    print(f"torch {meta['torch']}, threads {meta['threads']}, compile={compile_}, "
          f"action scale {scale}")


if __name__ == "__main__":
    main()
