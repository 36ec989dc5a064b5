"""Seconds per RARL iteration at the paper's configuration, ours vs stable-baselines3.

One RARL iteration = two phases, each collecting 8 envs x 2048 steps and running 10 epochs of
minibatch-64 PPO updates (paper Table III). Our trainer is run for ``--iters`` iterations with the
config of ``train.py`` (Hydra compose of ``conf/``, plus any overrides given on the command line);
one run, ``recipe=single``; the last iteration is reported (the first one includes ``torch.compile``
warm-up), split into collection and update.

When stable-baselines3 is installed (``pip install -e ".[bench]"``), SB3's PPO does the same work
on the same physics: the aircraft side of ``cz150_rarl_v1`` as a single-agent Gymnasium env
(:class:`cz150_marl.envs.gym_env.AircraftGymEnv`, its batch-of-one core step compiled like ours
unless ``--sb3-eager``) with a frozen adversary MLP (64-64 tanh, the
same size as ours, so both stacks pay for the opponent's inference), 8 envs in a DummyVecEnv,
``n_steps=2048, batch_size=64, n_epochs=10``; one ``learn(16384)`` is timed and doubled (the
two RARL phases cost the same).

Long-run mode (``--iterations N``): our trainer alone for N iterations; prints the mean
collection and update seconds of the first and last deciles of iterations (a flat run has the
same figures in both), the growth of live Python objects and of resident memory between them,
and a load probe: a fixed simulator workload timed after every iteration in the same process, so
that the collection / probe ratio stays flat under changing machine load unless the run itself
slows down.

Usage:
    python benchmarks/bench_train.py [--iters 2] [--no-sb3] [--json] [hydra overrides ...]
    python benchmarks/bench_train.py train.compile_update=false       # eager update
    python benchmarks/bench_train.py --iterations 200 [--json] [--run-dir DIR] [overrides ...]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

CONF = Path(__file__).resolve().parents[1] / "conf"


def ours(iters: int, overrides: list[str]) -> dict[str, float]:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from cz150_marl.config_store import register_configs
    from cz150_marl.training.config import run_config_from_dict
    from cz150_marl.training.rarl import Trainer

    register_configs()
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["recipe=single", f"train.n_iter={iters}",
                                           "logging.progress=false",
                                           "logging.tensorboard=false", *overrides])
    run_cfg = run_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        row = Trainer(run_cfg, tmp).run()
        total = time.perf_counter() - t0
    collect = sum(v for k, v in row.items() if k.endswith("/collect_s"))
    update = sum(v for k, v in row.items() if k.endswith("/update_s"))
    return {"collect_s": collect, "update_s": update, "iteration_s": collect + update,
            "total_s": total, "frames": run_cfg.train.n_envs * run_cfg.ppo.n_steps}


def long_run(iterations: int, overrides: list[str], run_dir: str | None = None
             ) -> dict[str, float]:
    """First vs last decile of per-iteration times over ``iterations`` iterations.

    ``run_dir``: train there (kept, and resumed when it holds a checkpoint) instead of in a
    temporary folder, so that a long benchmark run is also a usable training run; on a resumed
    run only the iterations of this process are compared.
    """
    import csv
    import gc
    import resource

    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from cz150_marl.config_store import register_configs
    from cz150_marl.training.config import run_config_from_dict
    from cz150_marl.training.rarl import Trainer

    register_configs()
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("config", overrides=["recipe=single", f"train.n_iter={iterations}",
                                           "logging.progress=false",
                                           "logging.tensorboard=false", *overrides])
    run_cfg = run_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    objects: list[int] = []
    rss: list[float] = []
    probe: list[float] = []
    # Load probe: the same fixed workload (10 eager simulator steps of 8 envs from one fixed
    # state) timed after every iteration in this process. Machine load slows it as much as the
    # collection; a slowdown of the run itself shows as a growing collection / probe ratio.
    from cz150_marl.envs.core import GameCore

    pcore = GameCore(run_cfg.env.replace(uncertainty="stochastic"), run_cfg.aircraft)
    pstate, _ = pcore.fresh(torch.arange(8), torch.zeros(8, dtype=torch.long))
    zero = torch.zeros(8, 4, dtype=pcore.dtype)

    def probe_s() -> float:

        st = pstate
        t0 = time.perf_counter()
        with torch.no_grad():
            for _ in range(10):
                st, _ = pcore.step_eager(st, zero)
        return time.perf_counter() - t0

    class Probe(Trainer):
        def _log(self, row):  # one sample per iteration
            super()._log(row)
            objects.append(len(gc.get_objects()))
            rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
            probe.append(probe_s())

    def train_and_read(folder: str) -> list[dict[str, str]]:
        Probe(run_cfg, folder).run()
        with open(Path(folder) / "metrics.csv", newline="") as fh:
            return list(csv.DictReader(fh))[-len(probe):]  # this process's iterations

    if run_dir:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        OmegaConf.save(cfg, Path(run_dir) / "config.yaml", resolve=True)  # as train.py does
        rows = train_and_read(run_dir)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            rows = train_and_read(tmp)

    def per_iter(suffix: str) -> np.ndarray:
        return np.array([sum(float(v) for k, v in r.items() if k.endswith(suffix) and v)
                         for r in rows])

    collect, update = per_iter("/collect_s"), per_iter("/update_s")
    episodes = per_iter("/episodes")  # finished episodes = resets inside the collection
    k = max(1, len(rows) // 10)
    first, last = slice(1, 1 + k), slice(len(rows) - k, len(rows))  # skip the compile iteration
    # seconds per reset: least-squares slope of collection time on the number of resets
    x, y = episodes[1:], collect[1:]
    slope = float(np.polyfit(x, y, 1)[0]) if len(x) > 2 and np.ptp(x) > 0 else float("nan")
    ratio = collect / np.array(probe[:len(collect)])
    return {"iterations": len(rows),
            "probe_first_decile_s": float(np.mean(probe[first])),
            "probe_last_decile_s": float(np.mean(probe[last])),
            "collect_over_probe_first_decile": float(ratio[first].mean()),
            "collect_over_probe_last_decile": float(ratio[last].mean()),
            "episodes_first_decile": float(episodes[first].mean()),
            "episodes_last_decile": float(episodes[last].mean()),
            "collect_s_per_episode": slope,
            "collect_first_decile_s": float(collect[first].mean()),
            "collect_last_decile_s": float(collect[last].mean()),
            "update_first_decile_s": float(update[first].mean()),
            "update_last_decile_s": float(update[last].mean()),
            "python_objects_first": int(np.mean(objects[first])),
            "python_objects_last": int(np.mean(objects[last])),
            "max_rss_first_mb": float(np.mean(rss[first])),
            "max_rss_last_mb": float(np.mean(rss[last]))}


class _FrozenMLP:
    """Random 64-64 tanh MLP: the frozen adversary of the SB3 run (numpy, float32)."""

    def __init__(self, n_in: int, n_out: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        sizes = [n_in, 64, 64, n_out]
        self.w = [rng.normal(0, 1 / np.sqrt(a), (a, b)).astype(np.float32)
                  for a, b in zip(sizes[:-1], sizes[1:], strict=True)]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        h = obs
        for w in self.w[:-1]:
            h = np.tanh(h @ w)
        return np.clip(h @ self.w[-1], -1.0, 1.0)


def sb3(n_envs: int = 8, n_steps: int = 2048, compile: bool = True) -> float | None:
    """Seconds of one SB3 RARL iteration (2 x learn(n_envs * n_steps)), None without SB3."""
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        return None
    import torch

    from cz150_marl.envs.gym_env import AircraftGymEnv

    torch.set_num_threads(1)  # as ours (train.num_threads); SB3's own default would oversubscribe
    venv = DummyVecEnv([lambda i=i: AircraftGymEnv(_FrozenMLP(19, 6, i), fast=compile,
                                                   uncertainty="adversarial")
                        for i in range(n_envs)])
    if compile:  # pay the compile outside the timing, as for ours
        venv.reset()
        venv.step(np.zeros((n_envs, 4), dtype=np.float32))
    venv.seed(0)
    model = PPO(
        "MlpPolicy", venv, n_steps=n_steps, batch_size=64, n_epochs=10, learning_rate=3e-4,
        device="cpu", verbose=0, policy_kwargs={"net_arch": [64, 64]})
    t0 = time.perf_counter()
    model.learn(total_timesteps=n_envs * n_steps)
    return 2.0 * (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=2, help="iterations of our trainer (last timed)")
    ap.add_argument("--no-sb3", action="store_true", help="skip the SB3 comparison")
    ap.add_argument("--sb3-only", action="store_true", help="only the SB3 side")
    ap.add_argument("--sb3-eager", action="store_true", help="SB3's env core not compiled")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--iterations", type=int, default=None,
                    help="long-run mode: first vs last decile over this many iterations")
    ap.add_argument("--run-dir", default=None,
                    help="long-run mode: train in this folder (kept, resumable) instead of a "
                         "temporary one")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides for our trainer")
    args = ap.parse_args()
    if args.iterations is not None:
        res = long_run(args.iterations, args.overrides, args.run_dir)
        if args.json:
            print(json.dumps(res))
            return
        print(f"{res['iterations']} iterations, first vs last decile (per iteration):")
        for name in ("collect", "update"):
            print(f"  {name}: {res[f'{name}_first_decile_s']:.3f} s -> "
                  f"{res[f'{name}_last_decile_s']:.3f} s")
        print(f"  finished episodes (= resets): {res['episodes_first_decile']:.0f} -> "
              f"{res['episodes_last_decile']:.0f}; collection s per reset (fit): "
              f"{res['collect_s_per_episode']:.2e}")
        print(f"  load probe (fixed simulator workload): {res['probe_first_decile_s']:.4f} s -> "
              f"{res['probe_last_decile_s']:.4f} s; collection / probe "
              f"{res['collect_over_probe_first_decile']:.1f} -> "
              f"{res['collect_over_probe_last_decile']:.1f} (flat = no slowdown of the run)")
        print(f"  live Python objects: {res['python_objects_first']} -> "
              f"{res['python_objects_last']}; max RSS {res['max_rss_first_mb']:.0f} -> "
              f"{res['max_rss_last_mb']:.0f} MB")
        return
    if args.sb3_only:
        sb = sb3(compile=not args.sb3_eager)
        print(json.dumps({"sb3_iteration_s": sb}) if args.json else f"SB3: {sb} s per iteration")
        return
    res = ours(args.iters, args.overrides)
    sb = None if args.no_sb3 else sb3(compile=not args.sb3_eager)
    out = {k: round(v, 3) for k, v in res.items() if k != "frames"}
    out["sb3_iteration_s"] = None if sb is None else round(sb, 3)
    out["ratio"] = None if sb is None else round(sb / res["iteration_s"], 3)
    if args.json:
        print(json.dumps(out))
        return
    print(f"RARL iteration at the paper config ({res['frames']} frames per phase, last of "
          f"{args.iters} iterations)")
    print(f"  ours: collect {res['collect_s']:.2f} s + update {res['update_s']:.2f} s = "
          f"{res['iteration_s']:.2f} s")
    if sb is None:
        print("  SB3: not installed (pip install -e '.[bench]')" if not args.no_sb3 else "")
    else:
        ratio = sb / res["iteration_s"]
        print(f"  SB3 PPO, same work: {sb:.2f} s per iteration -> ours is {ratio:.2f}x faster")


if __name__ == "__main__":
    main()
