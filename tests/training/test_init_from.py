"""``train.init_from``: a run starts from another run's actor and critic weights."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cz150_marl.training.config import run_config_from_dict
from cz150_marl.training.rarl import Trainer

# one iteration of 4 envs x 32 steps, eager, no learning curve
TINY = {
    "seed": 5,
    "train": {"mode": "stochastic", "n_iter": 1, "n_envs": 4, "compile_env": False,
              "compile_update": False, "compile_policy": False, "eval_every": 0},
    "ppo": {"n_steps": 32, "minibatch_size": 32, "n_epochs": 1},
    "logging": {"csv": True, "tensorboard": False, "progress": False},
}


def _config(**train):
    return run_config_from_dict({**TINY, "train": {**TINY["train"], **train}})


def _weights(trainer: Trainer, g: str = "aircraft") -> list[torch.Tensor]:
    return [p.detach().clone() for m in (trainer.actor[g], trainer.critic[g])
            for p in m.parameters()]


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.fixture(scope="module")
def source_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("source")
    Trainer(_config(), run).run()
    return run


def test_rarl_run_starts_from_a_stochastic_runs_aircraft(source_run: Path, tmp_path) -> None:
    src = Trainer(_config(), tmp_path / "probe")
    src.load_checkpoint(source_run / "checkpoints" / "last.pt")
    want = _weights(src)
    # a RARL run with a different seed: without init_from its aircraft differs
    fresh = Trainer(_config(mode="rarl"), tmp_path / "fresh")
    assert not _same(_weights(fresh), want)
    warm = Trainer(_config(mode="rarl", init_from=str(source_run)), tmp_path / "warm")
    adversary_before = _weights(warm, "adversary")
    assert warm.init_weights(str(source_run)) == ["aircraft"]  # the adversary starts fresh
    assert _same(_weights(warm), want)
    assert _same(_weights(warm, "adversary"), adversary_before)
    # run() applies it itself on a fresh start, trains from there and counts from 0
    run = tmp_path / "warm_run"
    t = Trainer(_config(mode="rarl", init_from=str(source_run)), run)
    t.run()
    assert t.iteration == 1
    assert not _same(_weights(t), want)  # it trained on


def test_a_checkpoint_file_works_and_resume_ignores_init_from(source_run: Path,
                                                               tmp_path) -> None:
    ckpt = source_run / "checkpoints" / "last.pt"
    run = tmp_path / "run"
    first = Trainer(_config(n_iter=1, init_from=str(ckpt)), run)
    first.run()
    after_first = _weights(first)
    # resuming the same run (n_iter raised) continues from its own checkpoint, not init_from
    again = Trainer(_config(n_iter=2, init_from=str(ckpt)), run)
    again.load_checkpoint(run / "checkpoints" / "last.pt")
    assert _same(_weights(again), after_first)
    again.run()
    assert again.iteration == 2


def test_bad_sources_are_refused(source_run: Path, tmp_path) -> None:
    t = Trainer(_config(), tmp_path / "t")
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        t.init_weights(str(tmp_path / "missing.pt"))
    (tmp_path / "empty_run").mkdir()
    with pytest.raises(FileNotFoundError, match="no checkpoints/best.pt"):
        t.init_weights(str(tmp_path / "empty_run"))
    wide = Trainer(run_config_from_dict({**TINY, "ppo": {**TINY["ppo"], "hidden": [32]}}),
                   tmp_path / "wide")
    with pytest.raises(ValueError, match="do not fit"):
        wide.init_weights(str(source_run))
