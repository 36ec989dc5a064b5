"""cz150_marl.simulate: shapes, batching, limits, wind and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import cz150_marl as cz
from cz150_marl.physics import command_limits
from cz150_marl.physics import state as S


@pytest.fixture(scope="module")
def level():
    return cz.trim(0.0, 0.0)


def test_shapes_and_types(level) -> None:
    cmd = np.tile(level.delta_cmd, (25, 1))
    xs = cz.simulate(level.state, cmd)
    assert isinstance(xs, np.ndarray) and xs.shape == (26, 16)
    np.testing.assert_array_equal(xs[0], level.state)
    xb = cz.simulate(np.stack([level.state] * 3), torch.as_tensor(np.stack([cmd] * 3)))
    assert isinstance(xb, torch.Tensor) and xb.shape == (3, 26, 16)
    np.testing.assert_allclose(xb[1].numpy(), xs, rtol=0, atol=1e-12)


def test_trim_is_held(level) -> None:
    xs = cz.simulate(level.state, np.tile(level.delta_cmd, (250, 1)))
    # straight and level at 21 m/s, heading north: x grows by 21 m/s * 10 s, all else constant
    assert abs(xs[-1, 0] - xs[0, 0] - 210.0) < 0.05
    np.testing.assert_allclose(xs[-1, 3:], xs[0, 3:], atol=1e-6)


@pytest.mark.slow
def test_wind_drifts_the_aircraft(level) -> None:
    cmd = np.tile(level.delta_cmd, (125, 1))
    calm = cz.simulate(level.state, cmd)
    windy = cz.simulate(level.state, cmd, wind_ned=[0.0, 5.0, 0.0])
    # a wind blowing east at 5 m/s, switched on at t = 0, accelerates the aircraft eastwards
    # (side force from the sideslip) towards the wind's speed: it drifts east, less than 5 m/s * 5 s
    drift = windy[-1, 1] - calm[-1, 1]
    assert 2.0 < drift < 25.0
    assert windy[-1, 4] > calm[-1, 4] or abs(windy[-1, 8] - calm[-1, 8]) > 1e-3


@pytest.mark.slow
def test_commands_are_clipped_to_the_limits(level) -> None:
    lo, hi = (t.numpy() for t in command_limits(cz.AircraftParams(), torch.float64))
    big = np.tile(hi + 10.0, (200, 1))
    xs = cz.simulate(level.state, big)
    dev = xs[:, S.ACT]
    assert (dev <= hi + 1e-9).all()
    clipped = cz.simulate(level.state, np.tile(hi, (200, 1)))
    np.testing.assert_allclose(xs, clipped, rtol=0, atol=1e-12)


def test_delta_c_changes_the_response(level) -> None:
    cmd = np.tile(level.delta_cmd, (50, 1))
    base = cz.simulate(level.state, cmd)
    pert = cz.simulate(level.state, cmd, delta_c=[0, 0, 0, 0, 0.01, 0])
    assert np.abs(pert[-1, 10] - base[-1, 10]) > 1e-4 or np.abs(
        pert[-1, 7] - base[-1, 7]) > 1e-4


@pytest.mark.parametrize("x0, cmd, match", [
    (np.zeros(15), np.zeros((5, 4)), "x0"),
    (np.zeros(16), np.zeros((5, 3)), "delta_cmd"),
    (np.zeros(16), np.zeros(4), "delta_cmd"),
    (np.zeros((2, 16)), np.zeros((3, 5, 4)), "batch"),
    (np.full(16, np.nan), np.zeros((5, 4)), "non-finite"),
    (np.zeros(16), np.full((5, 4), np.inf), "non-finite"),
])
def test_bad_input_raises(x0, cmd, match) -> None:
    with pytest.raises(ValueError, match=match):
        cz.simulate(x0, cmd)
