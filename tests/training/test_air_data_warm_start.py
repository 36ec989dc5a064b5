"""``train.init_from`` into a run that observes the air data (``env.air_data``)."""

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
