"""The air-data observation channels (``env.air_data``): measured angle of attack and sideslip."""

from __future__ import annotations

import math

import pytest
import torch

from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import AIR_DATA_NAMES, aircraft_obs_names
from cz150_marl.physics.airdata import air_data
from cz150_marl.physics.dynamics import relative_velocity

F64 = torch.float64


def _fresh(core: GameCore, n: int):
    return core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))


def test_layout_and_validation() -> None:
    names = aircraft_obs_names("ground_velocity", ("V_r",), air_data=True)
    assert names[-2:] == AIR_DATA_NAMES == ("alpha", "beta")
    assert names[:-2] == aircraft_obs_names("ground_velocity", ("V_r",))
    assert GameCore(EnvConfig(air_data=True)).obs_dim["aircraft"] == 32
    with pytest.raises(ValueError, match="air_data_scale"):
        EnvConfig(air_data=True, air_data_scale=(0.35,))
    with pytest.raises(ValueError, match="air_data_scale"):
        EnvConfig(air_data=True, air_data_scale=(0.35, 0.0))
    with pytest.raises(ValueError, match="env.air_data must be"):
        EnvConfig(air_data="yes")
    with pytest.raises(ValueError, match="air_data_std"):
        DisturbanceConfig(air_data_std=(0.01, -0.01))


def test_channels_are_the_true_angles_without_noise() -> None:
    """Noise off: alpha and beta of the air-relative velocity (wind and gust included), divided
    by their scale and squashed like the error channels; the raw observation holds them in rad."""
    cfg = EnvConfig(uncertainty="stochastic", dtype="float64", air_data=True,
                    obs_squash="softsign")
    cfg = cfg.replace(disturbances=DisturbanceConfig(sensor_noise=False))
    core = GameCore(cfg)
    state = _fresh(core, 8)
    for _ in range(20):
        state, _ = core.step_eager(state, torch.full((8, 4), 0.1, dtype=F64))
    obs = core.observe(state)
    _, alpha, beta = air_data(relative_velocity(state["x"], state["wind"], core.gust(state)))
    want = torch.stack((alpha, beta), dim=-1)
    torch.testing.assert_close(obs["air_data"], want)
    z = want / torch.tensor(cfg.air_data_scale, dtype=F64)
    torch.testing.assert_close(obs["aircraft"][:, -2:], z / (1.0 + z.abs()))
    torch.testing.assert_close(core.raw_observation(state, obs)[:, -2:], want)


def test_probe_noise_has_the_configured_spread() -> None:
    std = (0.0175, 0.03)
    base = EnvConfig(uncertainty="stochastic", dtype="float64", air_data=True)
    quiet = GameCore(base.replace(disturbances=DisturbanceConfig(sensor_noise=False)))
    noisy = GameCore(base.replace(disturbances=DisturbanceConfig(air_data_std=std)))
    n = 4000
    state = _fresh(noisy, n)
    err = noisy.air_data(state, noisy=True) - quiet.air_data(state, noisy=False)
    torch.testing.assert_close(err.std(0), torch.tensor(std, dtype=F64), rtol=0.05, atol=0)
    assert err.mean(0).abs().max() < 4 * max(std) / math.sqrt(n)


def test_switching_it_on_changes_nothing_else() -> None:
    """The same trial with and without the air data: the same world (states, rewards) and the
    same other observation channels, since the probe noise has its own random channel."""
    seeds, ep = torch.arange(6), torch.zeros(6, dtype=torch.long)
    on = GameCore(EnvConfig(uncertainty="stochastic", air_data=True))
    off = GameCore(EnvConfig(uncertainty="stochastic"))
    (s1, o1), (s0, o0) = on.fresh(seeds, ep), off.fresh(seeds, ep)
    assert torch.equal(o1["aircraft"][:, :-2], o0["aircraft"])
    for _ in range(30):
        a = torch.full((6, 4), 0.05)
        s1, o1 = on.step(s1, a)
        s0, o0 = off.step(s0, a)
    assert torch.equal(s1["x"], s0["x"])
    assert torch.equal(o1["aircraft"][:, :-2], o0["aircraft"])
    assert torch.equal(o1["reward"], o0["reward"])

