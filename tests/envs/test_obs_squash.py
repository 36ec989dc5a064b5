"""``env.obs_squash="softsign"``: error channels z / (1 + |z|) in the env and in the export."""

from __future__ import annotations

import pytest
import torch

from cz150_marl import export as E
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.training.models import GaussianPolicyNet

CH = ("V_r", "cross", "down")


def _run(core: GameCore, n: int = 6, steps: int = 60):
    state, obs = core.fresh(torch.arange(n), torch.zeros(n, dtype=torch.long))
    out = [(state, obs)]
    for _ in range(steps):
        state, obs = core.step(state, torch.full((n, 4), 0.5))
        out.append((state, obs))
    return out


@pytest.mark.slow
def test_softsign_keeps_large_errors_visible_and_leaves_the_rest() -> None:
    clip = GameCore(EnvConfig(uncertainty="stochastic", integral_channels=CH))
    soft = GameCore(EnvConfig(uncertainty="stochastic", integral_channels=CH,
                              obs_squash="softsign"))
    err_idx = list(range(13)) + list(range(27, 33))
    other = [i for i in range(33) if i not in err_idx]
    saw_large = False
    for (_, oc), (_, os_) in zip(_run(clip), _run(soft), strict=True):
        z = torch.cat((oc["tracking_error"] / clip.track_scale,
                       oc["ground_velocity_error"] / clip.ground_velocity_scale,
                       oc["integral_error"] / clip.integral_scale), dim=-1)
        zc = z.clamp(-1e6, 1e6)
        want = torch.nan_to_num(zc / (1 + zc.abs()), 0.0)  # a departed state observes 0
        torch.testing.assert_close(os_["aircraft"][:, err_idx], want)
        assert torch.equal(os_["aircraft"][:, other], oc["aircraft"][:, other])
        saw_large |= bool((z.nan_to_num(0.0).abs() > 1).any())
        assert (os_["aircraft"][:, err_idx].abs() < 1).all()
    assert saw_large  # the comparison covered errors beyond the clip


def test_export_normalises_like_the_env_with_softsign() -> None:
    core = GameCore(EnvConfig(uncertainty="stochastic", integral_channels=CH,
                              obs_squash="softsign"))
    net = GaussianPolicyNet(core.obs_dim["aircraft"], 4)
    module = E.FlightPolicy(net, core)
    for state, obs in _run(core, steps=40)[::5]:
        raw = E.raw_observation(core, state, obs)
        torch.testing.assert_close(module.normalise(raw), obs["aircraft"], rtol=0, atol=1e-6)


def test_bad_squash_raises() -> None:
    with pytest.raises(ValueError, match="obs_squash"):
        EnvConfig(obs_squash="tanh")
