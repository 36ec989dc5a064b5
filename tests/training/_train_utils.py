from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_train(*overrides: str, timeout: float = 300, check: bool = True
              ) -> subprocess.CompletedProcess:
    """Run train.py in a subprocess with the given Hydra overrides."""
    cmd = [sys.executable, str(REPO / "train.py"), *overrides, "logging.progress=false"]
    env = dict(os.environ, PYTHONHASHSEED="0")
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"train.py failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc




#: One iteration of 4 envs x 32 steps, eager, no learning curve: the Trainer-level tests' run.
TINY = {
    "train": {"mode": "stochastic", "n_iter": 1, "n_envs": 4, "compile_env": False,
              "compile_update": False, "compile_policy": False, "eval_every": 0},
    "ppo": {"n_steps": 32, "minibatch_size": 32, "n_epochs": 1},
    "logging": {"csv": True, "tensorboard": False, "progress": False},
}


def tiny_config(seed: int = 0, env: dict | None = None, ppo: dict | None = None, **train):
    """A :data:`TINY` RunConfig with ``train`` (and ``env`` / ``ppo``) keys changed."""
    from cz150_marl.training.config import run_config_from_dict

    return run_config_from_dict({**TINY, "seed": seed,
                                 "train": {**TINY["train"], **train},
                                 "ppo": {**TINY["ppo"], **(ppo or {})},
                                 **({"env": env} if env else {})})


def train_run(cfg, run: Path) -> Path:
    """Train ``cfg`` in ``run`` and write its config.yaml, as train.py does (the run readers
    need it)."""
    import json

    import yaml

    from cz150_marl.training.rarl import Trainer

    Trainer(cfg, run).run()
    (run / "config.yaml").write_text(yaml.safe_dump(json.loads(json.dumps(cfg.to_dict()))))
    return run


def same_tensors(a, b) -> bool:
    """Equal tensor lists, element by element."""
    import torch

    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
