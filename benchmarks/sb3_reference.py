"""Our trainer against a reference with no code of ours in the learning loop: SB3's PPO.

Both learn the aircraft's side of the game under stochastic uncertainty with the same settings,
from the same number of samples, and both final deterministic policies then fly the same trials
(stochastic uncertainty, full disturbances, common random numbers):

* **ours**: ``train.py train=stochastic`` (TorchRL collector + ClipPPOLoss) with the settings
  below;
* **SB3**: ``stable_baselines3.PPO`` on ``n_envs`` copies of
  :class:`cz150_marl.envs.AircraftGymEnv` in a ``DummyVecEnv`` (the PettingZoo env under a
  single-agent Gymnasium view; SB3's own rollout buffer, GAE, loss and optimiser).

The shared configuration is one SB3 can express exactly: the paper's Table III (8 envs x 2048
steps, minibatch 64, 10 epochs, lr 3e-4, clip 0.2, GAE 0.95, value coefficient 0.5, one global
gradient norm 0.5, separate 64-64 tanh actor and critic, orthogonal init) with the recipe's
discount 0.995, initial log-std 0 (both libraries' default) and the GPS ground-velocity
observation. Agreement within
seed-to-seed spread says the trainer is PPO as SB3 implements it.

Usage:
    python benchmarks/sb3_reference.py [--iters 60] [--trials 300] [--json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from learning_check import summarise  # noqa: E402

SHARED = {"gamma": 0.995, "log_std_init": 0.0, "observation": "ground_velocity"}


def ours(run_dir: Path, iters: int, n_envs: int, n_steps: int, seed: int) -> float:
    overrides = ["train=stochastic", "ppo=paper", f"ppo.gamma={SHARED['gamma']}",
                 f"ppo.log_std_init={SHARED['log_std_init']}", "ppo.separate_grad_clip=false",
                 f"env.observation={SHARED['observation']}", f"train.n_iter={iters}",
                 f"train.n_envs={n_envs}", f"ppo.n_steps={n_steps}", f"seed={seed}",
                 "train.eval_every=0", f"hydra.run.dir={run_dir}"]
    t0 = time.perf_counter()
    subprocess.run([sys.executable, str(REPO / "train.py"), *overrides], cwd=REPO, check=True)
    return time.perf_counter() - t0


def sb3(iters: int, n_envs: int, n_steps: int, seed: int):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv
    from torch import nn

    from cz150_marl.envs.gym_env import AircraftGymEnv

    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: AircraftGymEnv(uncertainty="stochastic",
                                               observation=SHARED["observation"])
                        for _ in range(n_envs)])
    venv.seed(seed)
    model = PPO(
        "MlpPolicy", venv, n_steps=n_steps, batch_size=64, n_epochs=10, learning_rate=3e-4,
        gamma=SHARED["gamma"], gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
        max_grad_norm=0.5, seed=seed, device="cpu", verbose=0,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]},
                       "activation_fn": nn.Tanh, "log_std_init": SHARED["log_std_init"],
                       "ortho_init": True})
    t0 = time.perf_counter()
    model.learn(total_timesteps=iters * n_envs * n_steps)
    return model, time.perf_counter() - t0


class SB3Policy:
    """The SB3 policy's mean action as a batched callable for the trial runner."""

    def __init__(self, model) -> None:
        self.policy = model.policy

    def __call__(self, obs):
        import torch

        with torch.no_grad():
            return self.policy._predict(obs.float(), deterministic=True).to(obs.dtype)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=60, help="PPO updates (x n_envs x n_steps)")
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--n-steps", type=int, default=2048)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--trial-seed", type=int, default=10_000)
    ap.add_argument("--run-dir", type=Path, default=None, help="our run (default: temp)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    import torch

    from cz150_marl.evaluation.policies import load_group_policy, load_run_config
    from cz150_marl.evaluation.trials import make_core, run_trials, trial_seeds

    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="sb3_reference_"))
    ours_s = ours(run_dir, args.iters, args.n_envs, args.n_steps, args.seed)
    model, sb3_s = sb3(args.iters, args.n_envs, args.n_steps, args.seed)
    torch.set_num_threads(1)
    cfg = load_run_config(run_dir)
    core = make_core(cfg.env, "stochastic", cfg.aircraft)
    seeds = trial_seeds(args.trials, args.trial_seed)
    limit = cfg.env.termination.max_path_error
    policy, _, _ = load_group_policy(run_dir, "final", "aircraft", cfg=cfg)
    out = {"samples": args.iters * args.n_envs * args.n_steps, "trials": args.trials,
           "ours": {"train_s": round(ours_s, 1),
                    **summarise(run_trials(core, policy, seeds, batch_size=300), limit)},
           "sb3": {"train_s": round(sb3_s, 1),
                   **summarise(run_trials(core, SB3Policy(model), seeds, batch_size=300),
                               limit)},
           "run_dir": str(run_dir)}
    if args.json:
        print(json.dumps(out))
        return
    print(f"{out['samples']:,} aircraft samples each, {args.trials} stochastic trials:")
    for name in ("ours", "sb3"):
        r = out[name]
        print(f"  {name:5s} MPE {r['mpe_mean']:6.2f} m  MaxPE {r['maxpe_mean']:6.2f} m  failures "
              f"{100 * r['failure_rate']:5.1f} %  full-episode MPE {r['full_mpe_mean']:6.2f} m  "
              f"(trained in {r['train_s']:.0f} s)")


if __name__ == "__main__":
    main()
