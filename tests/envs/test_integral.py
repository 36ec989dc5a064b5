"""The filtered tracking-error channels (``env.integral_channels``)."""

from __future__ import annotations

import pytest
import torch
from _compare import aircraft_observations_match

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import TRACKING_NAMES, aircraft_obs_names

CHANNELS = ("V_r", "cross", "down")


def _cfg(**changes) -> EnvConfig:
    base = dict(uncertainty="stochastic", integral_channels=CHANNELS,
                integral_scale=(2.0, 2.0, 2.0))
    base.update(changes)
    return EnvConfig(**base)


def test_names_sizes_and_default_off() -> None:
    assert aircraft_obs_names("ground_velocity", CHANNELS)[-3:] == (
        "int_V_r", "int_cross", "int_down")
    core = GameCore(_cfg())
    assert core.obs_dim["aircraft"] == 33
    assert GameCore(_cfg(observation="paper")).obs_dim["aircraft"] == 30
    plain = GameCore(EnvConfig(uncertainty="stochastic"))
    state, _ = plain.fresh(torch.arange(2), torch.zeros(2, dtype=torch.long))
    assert "integ" not in state and plain.obs_dim["aircraft"] == 30
    # default scales: the channels' tracking scales
    cfg = _cfg(integral_scale=())
    assert cfg.integral_scales == tuple(cfg.tracking_scale[TRACKING_NAMES.index(c)]
                                        for c in CHANNELS)


@pytest.mark.parametrize("changes, match", [
    (dict(integral_channels=("airspeed",)), "integral_channels"),
    (dict(integral_channels=("cross", "cross"), integral_scale=()), "integral_channels"),
    (dict(integral_tau=0.0), "integral_tau"),
    (dict(integral_tau=float("nan")), "integral_tau"),
    (dict(integral_mode="integral"), "integral_mode"),
    (dict(integral_scale=(1.0,)), "integral_scale"),
    (dict(integral_scale=(1.0, -1.0, 1.0)), "integral_scale"),
])
def test_bad_config_raises(changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        _cfg(**changes)


def test_filter_is_the_moving_average_of_the_measured_errors() -> None:
    """m_0 = 0, m_k+1 = m_k + dt / tau (e_k+1 - m_k) on the measured (noisy) errors; the
    observation at step k shows m_k / scale clipped, the other channels are unchanged."""
    cfg = _cfg(integral_tau=0.5)
    core, plain = GameCore(cfg), GameCore(cfg.replace(integral_channels=(), integral_scale=()))
    n = 4
    seeds, ep = torch.arange(n), torch.zeros(n, dtype=torch.long)
    (state, obs), (ps, po) = core.fresh(seeds, ep), plain.fresh(seeds, ep)
    assert torch.equal(state["integ"], torch.zeros(n, 3))
    assert torch.equal(obs["aircraft"][:, :30], po["aircraft"])
    idx = [TRACKING_NAMES.index(c) for c in CHANNELS]
    g = cfg.dt / cfg.integral_tau
    m = torch.zeros(n, 3)
    for _ in range(40):
        a = torch.full((n, 4), 0.1)
        state, obs = core.step(state, a)
        ps, po = plain.step(ps, a)
        assert torch.equal(obs["aircraft"][:, :30], po["aircraft"])
        torch.testing.assert_close(obs["integral_error"], m)
        torch.testing.assert_close(obs["aircraft"][:, 30:], (m / 2.0).clamp(-1, 1))
        m = m + g * (obs["tracking_error"][:, idx] - m)
        torch.testing.assert_close(state["integ"], m)
    assert m.abs().max() > 0.1


def test_leaky_mode_integrates_the_measured_errors() -> None:
    """integral_mode=leaky: m_k+1 = m_k + dt (e_k+1 - m_k / tau), m_0 = 0; the observation at
    step k shows m_k / scale (softsign here)."""
    cfg = _cfg(integral_tau=2.0, integral_mode="leaky", integral_scale=(4.0, 4.0, 4.0),
               obs_squash="softsign")
    core = GameCore(cfg)
    n = 3
    state, obs = core.fresh(torch.arange(n), torch.zeros(n, dtype=torch.long))
    idx = [TRACKING_NAMES.index(c) for c in CHANNELS]
    m = torch.zeros(n, 3)
    for _ in range(30):
        state, obs = core.step(state, torch.full((n, 4), 0.1))
        torch.testing.assert_close(obs["integral_error"], m)
        z = m / 4.0
        torch.testing.assert_close(obs["aircraft"][:, 30:], z / (1 + z.abs()))
        m = m + cfg.dt * (obs["tracking_error"][:, idx] - m / cfg.integral_tau)
        torch.testing.assert_close(state["integ"], m)
    assert m.abs().max() > 0.1


@pytest.mark.parametrize("mode", ["filter", "leaky"])
def test_pettingzoo_equals_the_native_env_with_the_filter(mode) -> None:
    options = dict(uncertainty="stochastic", integral_channels=CHANNELS, integral_mode=mode)
    steps = aircraft_observations_match(options, seed=5, action=0.02, max_steps=30, obs_dim=33)
    assert steps > 5
