"""``ppo.critic_observation=privileged``: the critics read the observation and the game's hidden
variables; the actors, and every policy a run delivers, read the observation alone."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from _train_utils import tiny_config

from cz150_marl.envs.channels import PRIVILEGED_NAMES
from cz150_marl.training.models import load_policy
from cz150_marl.training.rarl import Trainer

PRIVILEGED = {"critic_observation": "privileged"}


def _first_layer(module: torch.nn.Module) -> torch.nn.Linear:
    return next(m for m in module.modules() if isinstance(m, torch.nn.Linear))


def test_privileged_rarl_run_trains_both_critics_on_the_hidden_variables(tmp_path) -> None:
    t = Trainer(tiny_config(mode="rarl", ppo=PRIVILEGED), tmp_path / "run")
    core = t.env.core
    for g in ("aircraft", "adversary"):
        od = core.obs_dim[g]
        assert _first_layer(t.critic[g]).in_features == od + len(PRIVILEGED_NAMES)
        assert _first_layer(t.actor[g]).in_features == od
        assert t.env.observation_spec[g, "critic_observation"].shape[-1] == od + 13
    before = _first_layer(t.critic["aircraft"]).weight.detach().clone()
    t.run()
    after = _first_layer(t.critic["aircraft"]).weight.detach()
    # the columns of the hidden variables were trained too
    assert not torch.equal(before[:, -13:], after[:, -13:])
    # what the run delivers flies on the observation alone
    pol = load_policy(tmp_path / "run" / "policies" / "aircraft.pt")
    assert pol.net.obs_dim == core.obs_dim["aircraft"]
    # and it resumes: the checkpoint holds the wider critic
    again = Trainer(tiny_config(mode="rarl", n_iter=2, ppo=PRIVILEGED), tmp_path / "run")
    again.load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert torch.equal(_first_layer(again.critic["aircraft"]).weight, after)


def test_a_plain_critic_widens_into_a_privileged_one_with_the_same_values(tmp_path) -> None:
    source: Path = tmp_path / "source"
    Trainer(tiny_config(seed=3), source).run()
    plain = Trainer(tiny_config(seed=3), tmp_path / "probe")
    plain.load_checkpoint(source / "checkpoints" / "last.pt")
    warm = Trainer(tiny_config(seed=4, mode="rarl", ppo=PRIVILEGED), tmp_path / "warm")
    assert warm.init_weights(str(source)) == ["aircraft"]
    w = _first_layer(warm.critic["aircraft"]).weight.detach()
    assert torch.equal(w[:, -13:], torch.zeros_like(w[:, -13:]))
    # the same values on any observation, whatever the hidden variables read
    od = plain.env.core.obs_dim["aircraft"]
    obs = torch.rand(5, 1, od) * 2 - 1
    hidden = torch.rand(5, 1, 13) * 2 - 1
    v_plain = plain.critic["aircraft"].module(obs)
    v_warm = warm.critic["aircraft"].module(torch.cat((obs, hidden), -1))
    assert torch.allclose(v_plain, v_warm, atol=1e-6)
    for a, b in zip(plain.actor["aircraft"].parameters(), warm.actor["aircraft"].parameters(),
                    strict=True):
        assert torch.equal(a, b)


def test_bad_critic_observation_is_refused() -> None:
    with pytest.raises(ValueError, match="ppo.critic_observation"):
        tiny_config(ppo={"critic_observation": "state"})
