"""``train.init_from`` into a run that observes more trailing channels: the air data
(``env.air_data``) and the path preview (``env.path_preview``)."""

from __future__ import annotations

import torch
from _train_utils import tiny_config

from cz150_marl.training.rarl import Trainer


def test_a_policy_without_air_data_widens_into_one_with_it(tmp_path) -> None:
    """``train.init_from`` a run without the air data: the two new input columns of the actor
    and the critic start at zero, so the warm-started policy acts and values as the source did
    whatever alpha and beta read (also into a privileged critic)."""
    source = tmp_path / "source"
    Trainer(tiny_config(seed=3), source).run()
    plain = Trainer(tiny_config(seed=3), tmp_path / "probe")
    plain.load_checkpoint(source / "checkpoints" / "last.pt")
    od = plain.env.core.obs_dim["aircraft"]
    obs = torch.rand(5, 1, od) * 2 - 1
    ab = torch.rand(5, 1, 2) * 2 - 1
    for ppo, hidden in (({}, 0), ({"critic_observation": "privileged"}, 13)):
        warm = Trainer(tiny_config(seed=4, mode="rarl", env={"air_data": True}, ppo=ppo),
                       tmp_path / f"warm{hidden}")
        assert warm.env.core.obs_dim["aircraft"] == od + 2
        assert warm.init_weights(str(source)) == ["aircraft"]
        a_plain = plain.actor["aircraft"].module[0].module(obs)
        a_warm = warm.actor["aircraft"].module[0].module(torch.cat((obs, ab), -1))
        torch.testing.assert_close(a_plain, a_warm)
        extra = torch.rand(5, 1, hidden) * 2 - 1
        v_plain = plain.critic["aircraft"].module(obs)
        v_warm = warm.critic["aircraft"].module(torch.cat((obs, ab, extra), -1))
        torch.testing.assert_close(v_plain, v_warm, atol=1e-6, rtol=0)


def test_a_policy_widens_into_the_path_preview(tmp_path) -> None:
    """From a source without the preview (with or without the air data) the preview's three
    input columns start at zero: the warm-started actor acts as the source did."""
    for env in ({}, {"air_data": True}):
        source = tmp_path / f"source{len(env)}"
        Trainer(tiny_config(seed=3, env=env), source).run()
        plain = Trainer(tiny_config(seed=3, env=env), tmp_path / f"probe{len(env)}")
        plain.load_checkpoint(source / "checkpoints" / "last.pt")
        od = plain.env.core.obs_dim["aircraft"]
        warm = Trainer(tiny_config(seed=4, env={"air_data": True, "path_preview": True}),
                       tmp_path / f"warm{len(env)}")
        new = warm.env.core.obs_dim["aircraft"] - od
        assert new == (3 if env else 5)
        assert warm.init_weights(str(source)) == ["aircraft"]
        obs = torch.rand(5, 1, od) * 2 - 1
        extra = torch.rand(5, 1, new) * 2 - 1
        torch.testing.assert_close(plain.actor["aircraft"].module[0].module(obs),
                                   warm.actor["aircraft"].module[0].module(
                                       torch.cat((obs, extra), -1)))
        torch.testing.assert_close(plain.critic["aircraft"].module(obs),
                                   warm.critic["aircraft"].module(torch.cat((obs, extra), -1)),
                                   atol=1e-6, rtol=0)


def test_a_policy_widens_into_the_oracle_channels(tmp_path) -> None:
    """``env.oracle_delta_c`` (a diagnostic) widens the same way: six zero columns, last."""
    source = tmp_path / "source"
    Trainer(tiny_config(seed=3), source).run()
    plain = Trainer(tiny_config(seed=3), tmp_path / "probe")
    plain.load_checkpoint(source / "checkpoints" / "last.pt")
    od = plain.env.core.obs_dim["aircraft"]
    warm = Trainer(tiny_config(seed=4, env={"oracle_delta_c": True}), tmp_path / "warm")
    assert warm.env.core.obs_dim["aircraft"] == od + 6
    assert warm.init_weights(str(source)) == ["aircraft"]
    obs, extra = torch.rand(5, 1, od) * 2 - 1, torch.rand(5, 1, 6) * 2 - 1
    torch.testing.assert_close(plain.actor["aircraft"].module[0].module(obs),
                               warm.actor["aircraft"].module[0].module(torch.cat((obs, extra), -1)))


def test_a_policy_widens_into_wider_hidden_layers(tmp_path) -> None:
    """``ppo.hidden`` wider than the source's, with or without new trailing inputs: the new
    units' outgoing weights start at zero, so the warm-started actor and critic compute what
    the source did; their incoming weights keep this run's initialisation, so they are not
    dead. A narrower run than the source is refused with a clear error."""
    import pytest

    source = tmp_path / "source"
    Trainer(tiny_config(seed=3), source).run()
    plain = Trainer(tiny_config(seed=3), tmp_path / "probe")
    plain.load_checkpoint(source / "checkpoints" / "last.pt")
    od = plain.env.core.obs_dim["aircraft"]
    for env, new in (({}, 0), ({"path_preview": True}, 3)):
        warm = Trainer(tiny_config(seed=4, env=env, ppo={"hidden": [96, 80]}),
                       tmp_path / f"warm{new}")
        assert warm.init_weights(str(source)) == ["aircraft"]
        obs = torch.rand(5, 1, od) * 2 - 1
        x = torch.cat((obs, torch.rand(5, 1, new) * 2 - 1), -1)
        torch.testing.assert_close(plain.actor["aircraft"].module[0].module(obs),
                                   warm.actor["aircraft"].module[0].module(x))
        torch.testing.assert_close(plain.critic["aircraft"].module(obs),
                                   warm.critic["aircraft"].module(x), atol=1e-6, rtol=0)
        first = warm.actor["aircraft"].module[0].module.mean[0].weight
        assert first.shape == (96, od + new)
        assert first[64:, :od].abs().sum() > 0  # the new units read the old inputs
        assert first[:, od:].abs().sum() == 0  # nothing reads the new inputs yet
        assert warm.actor["aircraft"].module[0].module.mean[2].weight[:, 64:].abs().sum() == 0
    narrow = Trainer(tiny_config(seed=4, ppo={"hidden": [32, 32]}), tmp_path / "narrow")
    with pytest.raises(ValueError, match="ppo.hidden"):
        narrow.init_weights(str(source))
