"""``train.init_from``: a run starts from another run's actor and critic weights."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from _train_utils import same_tensors, tiny_config

from cz150_marl.training.rarl import Trainer


def _config(**train):
    return tiny_config(seed=5, **train)


def _weights(trainer: Trainer, g: str = "aircraft") -> list[torch.Tensor]:
    return [p.detach().clone() for m in (trainer.actor[g], trainer.critic[g])
            for p in m.parameters()]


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
    assert not same_tensors(_weights(fresh), want)
    warm = Trainer(_config(mode="rarl", init_from=str(source_run)), tmp_path / "warm")
    adversary_before = _weights(warm, "adversary")
    assert warm.init_weights(str(source_run)) == ["aircraft"]  # the adversary starts fresh
    assert same_tensors(_weights(warm), want)
    assert same_tensors(_weights(warm, "adversary"), adversary_before)
    # run() applies it itself on a fresh start, trains from there and counts from 0
    run = tmp_path / "warm_run"
    t = Trainer(_config(mode="rarl", init_from=str(source_run)), run)
    t.run()
    assert t.iteration == 1
    assert not same_tensors(_weights(t), want)  # it trained on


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
    assert same_tensors(_weights(again), after_first)
    again.run()
    assert again.iteration == 2


def test_bad_sources_are_refused(source_run: Path, tmp_path) -> None:
    t = Trainer(_config(), tmp_path / "t")
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        t.init_weights(str(tmp_path / "missing.pt"))
    (tmp_path / "empty_run").mkdir()
    with pytest.raises(FileNotFoundError, match="no checkpoints/best.pt"):
        t.init_weights(str(tmp_path / "empty_run"))
    wide = Trainer(tiny_config(seed=5, ppo={"hidden": [32]}),
                   tmp_path / "wide")
    with pytest.raises(ValueError, match="do not fit"):
        wide.init_weights(str(source_run))
