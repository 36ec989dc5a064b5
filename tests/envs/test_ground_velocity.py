"""The GPS ground-velocity observation channels (``env.observation="ground_velocity"``)."""

from __future__ import annotations

import math

import pytest
import torch

from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import AIRCRAFT_OBS_NAMES, aircraft_obs_names
from cz150_marl.physics import state as S
from cz150_marl.physics.airdata import ned_to_body

F64 = torch.float64


def _core(**changes) -> GameCore:
    return GameCore(EnvConfig.quiet(dtype="float64", **changes))


@pytest.mark.slow
def test_layouts_and_sizes() -> None:
    assert aircraft_obs_names("paper") == AIRCRAFT_OBS_NAMES and len(AIRCRAFT_OBS_NAMES) == 27
    names = aircraft_obs_names("ground_velocity")
    assert names[:27] == AIRCRAFT_OBS_NAMES
    assert names[27:] == ("err_vel_along", "err_vel_cross", "err_vel_down")
    assert _core().obs_dim["aircraft"] == 30
    assert _core(observation="paper").obs_dim["aircraft"] == 27
    with pytest.raises(ValueError, match="env.observation"):
        EnvConfig(observation="lidar")
    with pytest.raises(ValueError, match="gps_velocity_std"):
        DisturbanceConfig(gps_velocity_std=(0.1, -1.0, 0.2))


@pytest.mark.slow
def test_paper_channels_unchanged_by_the_extension() -> None:
    seeds, ep = torch.arange(6), torch.zeros(6, dtype=torch.long)
    full = GameCore(EnvConfig(uncertainty="stochastic", observation="ground_velocity"))
    paper = GameCore(EnvConfig(uncertainty="stochastic", observation="paper"))
    (sf, of), (sp, op) = full.fresh(seeds, ep), paper.fresh(seeds, ep)
    assert torch.equal(of["aircraft"][:, :27], op["aircraft"])
    for _ in range(30):
        a = torch.full((6, 4), 0.05)
        sf, of = full.step(sf, a)
        sp, op = paper.step(sp, a)
    assert torch.equal(of["aircraft"][:, :27], op["aircraft"])


@pytest.mark.parametrize("pattern", [0, 7, 13])
def test_channel_is_the_ground_velocity_error_in_the_path_frame(pattern: int) -> None:
    """At the trim the error is zero; a known NED velocity offset shows up rotated into the
    path frame (along the reference course, cross-track to its right, down)."""
    core = _core()
    n = 4
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long),
                               pattern=torch.full((n,), pattern))
    obs = core.observe(state)
    torch.testing.assert_close(obs["ground_velocity_error"], torch.zeros(n, 3, dtype=F64),
                               atol=1e-9, rtol=0)
    offset = torch.tensor([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, -0.5],
                           [1.5, -1.0, 0.3]], dtype=F64)
    ref = core.bank.lookup(state["pattern"], state["s"])
    x = state["x"].clone()
    v_ned = core.cfg.airspeed * ref.tangent + offset
    x[:, S.VEL] = ned_to_body(x[:, S.EULER], v_ned)
    obs = core.observe({**state, "x": x})
    c, s = torch.cos(ref.course), torch.sin(ref.course)
    want = torch.stack((c * offset[:, 0] + s * offset[:, 1], -s * offset[:, 0] + c * offset[:, 1],
                        offset[:, 2]), dim=-1)
    torch.testing.assert_close(obs["ground_velocity_error"], want)
    torch.testing.assert_close(obs["aircraft"][:, 27:],
                               (want / core.ground_velocity_scale).clamp(-1.0, 1.0))


def test_gps_noise_has_the_configured_spread() -> None:
    std = (0.1, 0.1, 0.2)
    cfg = EnvConfig.quiet(dtype="float64").replace(
        disturbances=DisturbanceConfig(wind=False, turbulence=False, sensor_noise=True,
                                       max_delay=0, gps_velocity_std=std))
    core = GameCore(cfg)
    n = 4000
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long),
                               pattern=torch.zeros(n, dtype=torch.long))
    err = core.observe(state)["ground_velocity_error"]
    # rotation by the course keeps the equal horizontal spread; down is not rotated
    torch.testing.assert_close(err.std(0), torch.tensor(std, dtype=F64), rtol=0.05, atol=0)
    assert err.mean(0).abs().max() < 4 * max(std) / math.sqrt(n)
