"""Environment throughput: env-steps per second with random actions, adapters vs the bare core.

Rows: the PettingZoo env ``cz150_rarl_v1`` and the single-agent ``AircraftGymEnv`` (numpy in /
out, one env, their AOT-compiled batch-of-one step, :mod:`cz150_marl.envs.aot`) and the bare
eager ``GameCore.step`` at batch 1; TorchRL's ``PettingZooWrapper`` around the PettingZoo env;
the batched vector envs at 8 envs (``gym_vector_8``: ``AircraftVectorEnv``, ``sb3_vec_8``:
``make_sb3_vec_env``) against SB3's ``SubprocVecEnv`` of 8 ``AircraftGymEnv`` processes
(``sb3_subproc_8``); the native batched TorchRL env at 8 and 1024 envs (env-steps = num_envs x
steps; finished sub-envs are reset by ``step_and_maybe_reset`` inside the timing, as in a
collector); and the bare ``GameCore.step`` of the 1024-env native env. Default: adversarial
mode, every pattern, all disturbances; actions uniform on [-1, 1] (``--action-scale`` shrinks
them, so fewer episodes end in departures and resets).

``pettingzoo_first_1000_s``: a fresh process with an empty package cache constructs
``parallel_env()``, resets it and runs 1,000 steps (the compile runs in the background
meanwhile; imports excluded, reported as ``pettingzoo_import_s``). The steady-state rows use
the cached packages (built here first if missing, ``aot_build_s``).

One torch thread by default (fastest for these small tensors, and not disturbed by other load);
``--threads 0`` keeps torch's default.

Usage: python benchmarks/bench_env.py [--no-compile] [--json] [--steps-pz 3000]
       [--steps-native 300] [--action-scale 1.0] [--threads 1] [--skip-cold] [--skip-subproc]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from cz150_marl.envs import aot
from cz150_marl.envs.gym_env import AircraftGymEnv
from cz150_marl.envs.pettingzoo_env import parallel_env
from cz150_marl.envs.torchrl_env import make_torchrl_env
from cz150_marl.envs.vector import AircraftVectorEnv, make_sb3_vec_env

_COLD = r"""
import os, sys, time
t0 = time.perf_counter()
import numpy as np, torch
torch.set_num_threads(1)
from cz150_marl.envs.pettingzoo_env import parallel_env
t1 = time.perf_counter()
env = parallel_env()
rng = np.random.default_rng(0)
env.reset(seed=0)
for _ in range(1000):
    if not env.agents:
        env.reset()
    env.step({a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32)
              for a in env.agents})
t2 = time.perf_counter()
print(t1 - t0, t2 - t1, flush=True)
lock = env._core_step.path.with_suffix(".lock")
if lock.exists():  # stop the background compile of this throw-away cache
    try:
        os.killpg(int(lock.read_text()), 9)
    except (OSError, ValueError):
        pass
"""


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


def rate_gym(env, steps: int, scale: float) -> float:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    shape = env.action_space.shape
    acts = [(scale * rng.uniform(-1, 1, shape)).astype(np.float32) for _ in range(16)]
    for k in range(20):
        if env.step(acts[k % 16])[2:4] != (False, False):
            env.reset()
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(acts[k % 16])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def rate_vector(envs, steps: int, scale: float, sb3: bool) -> float:
    """Env-steps per second of a Gymnasium (``sb3=False``) or SB3 vector env."""
    rng = np.random.default_rng(0)
    n = envs.num_envs
    acts = [(scale * rng.uniform(-1, 1, (n, 4))).astype(np.float32) for _ in range(16)]
    if sb3:
        envs.seed(0)
        envs.reset()
    else:
        envs.reset(seed=0)
    for k in range(10):
        envs.step(acts[k % 16])
    t0 = time.perf_counter()
    for k in range(steps):
        envs.step(acts[k % 16])
    return n * steps / (time.perf_counter() - t0)


def _gym_env_factory():  # module level: SubprocVecEnv pickles it (spawn / forkserver)
    return AircraftGymEnv()


def cold_start() -> tuple[float, float]:
    """(import s, construct + reset + 1,000 steps s) of a fresh process with an empty cache."""
    import os
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, CZ150_CACHE_DIR=tmp, CZ150_AOT="1")
        out = subprocess.run([sys.executable, "-c", _COLD], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def ensure_package(core, batch: int) -> float:
    """Build the AOT package of ``core`` at ``batch`` unless cached; returns seconds spent."""
    t0 = time.perf_counter()
    if aot.aot_enabled() and not aot.package_path(core, batch).exists():
        aot.build_package(core, batch)
    return time.perf_counter() - t0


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
    ap.add_argument("--steps-pz", type=int, default=3000)
    ap.add_argument("--steps-native", type=int, default=300)
    ap.add_argument("--action-scale", type=float, default=1.0)
    ap.add_argument("--no-compile", action="store_true", help="eager everywhere")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (0: torch default)")
    ap.add_argument("--skip-cold", action="store_true", help="no cold-start subprocess")
    ap.add_argument("--skip-subproc", action="store_true", help="no SubprocVecEnv row")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    from torchrl.envs import PettingZooWrapper

    compile_ = not args.no_compile
    rates: dict[str, float] = {}
    extra: dict[str, float] = {}

    def run(name, fn):
        t0 = time.perf_counter()
        rates[name] = fn()
        if not args.json:
            print(f"  {name:<20} {rates[name]:>12,.0f} env-steps/s  "
                  f"(incl. build/warm-up {time.perf_counter() - t0:.1f} s)", flush=True)

    if not args.skip_cold and compile_:
        extra["pettingzoo_import_s"], extra["pettingzoo_first_1000_s"] = cold_start()
        if not args.json:
            print(f"  cold start: imports {extra['pettingzoo_import_s']:.1f} s, construct + "
                  f"reset + 1,000 steps {extra['pettingzoo_first_1000_s']:.1f} s", flush=True)
    scale = args.action_scale
    pz = parallel_env(fast=compile_)
    extra["aot_build_s"] = ensure_package(pz.core, 1) if compile_ else 0.0
    pz = parallel_env(fast=compile_)
    run("pettingzoo", lambda: rate_pettingzoo(pz, args.steps_pz, scale))
    run("gym", lambda: rate_gym(AircraftGymEnv(fast=compile_), args.steps_pz, scale))
    run("core_1", lambda: rate_core(pz.core, 1, args.steps_pz, scale))
    run("pettingzoo_wrapper", lambda: rate_torchrl(
        PettingZooWrapper(parallel_env(fast=compile_), seed=0), args.steps_pz // 2, 20, scale))
    gv = AircraftVectorEnv(8, fast=False)
    extra["aot_build_s"] += ensure_package(gv.engine.core, 8) if compile_ else 0.0
    run("gym_vector_8", lambda: rate_vector(AircraftVectorEnv(8, fast=compile_),
                                            args.steps_pz // 2, scale, sb3=False))
    run("sb3_vec_8", lambda: rate_vector(make_sb3_vec_env(8, fast=compile_),
                                         args.steps_pz // 2, scale, sb3=True))
    if not args.skip_subproc:
        from stable_baselines3.common.vec_env import SubprocVecEnv

        sub = SubprocVecEnv([_gym_env_factory] * 8)
        run("sb3_subproc_8", lambda: rate_vector(sub, args.steps_pz // 4, scale, sb3=True))
        sub.close()
    native = {}
    for n in (8, 1024):
        native[n] = make_torchrl_env(n, seed=0, compile_core=compile_)
        steps = args.steps_native * (4 if n == 8 else 1)
        run(f"native_{n}", lambda n=n, steps=steps: rate_torchrl(native[n], steps, 5, scale))
    run("core_1024", lambda: rate_core(native[1024].core, 1024, args.steps_native, scale))
    meta = {"compile": compile_, "threads": torch.get_num_threads(), "torch": torch.__version__,
            "action_scale": scale, "pettingzoo_compiled": bool(pz._core_step.compiled)}
    if args.json:
        print(json.dumps({**rates, **extra, "meta": meta}))
        return
    print()
    print(f"{'env':<22}{'num_envs':>10}{'env-steps/s':>16}")
    for name, r in rates.items():
        size = 1024 if name.endswith("1024") else 8 if name.endswith("_8") else 1
        print(f"{name:<22}{size:>10}{r:>16,.0f}")
    if "sb3_subproc_8" in rates:
        sub = rates["sb3_subproc_8"]
        print(f"\ngym_vector_8 / sb3_subproc_8 = {rates['gym_vector_8'] / sub:.1f}x, "
              f"sb3_vec_8 / sb3_subproc_8 = {rates['sb3_vec_8'] / sub:.1f}x")
    print(f"native_1024 / core_1024 = {rates['native_1024'] / rates['core_1024']:.2f}")
    print(f"torch {meta['torch']}, threads {meta['threads']}, compile={compile_}, "
          f"action scale {scale}")


if __name__ == "__main__":
    main()
