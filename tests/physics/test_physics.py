"""Physics core: batching, symmetry, kinematics, aerodynamics, actuators, density and RK4.

Reference values are computed here independently, in plain numpy / Python floats, from the
formulas printed in the paper (section II-C and Appendix A) and the settings of
docs/modelling.md, "Aircraft model", not by calling the library's helpers.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import (
    actuator_rates,
    air_data,
    air_density,
    body_to_ned,
    clip_command,
    command_limits,
    command_to_pwm,
    euler_rates,
    loads,
    ned_to_body,
    pwm_to_command,
    relative_velocity,
    rk4_step,
    specific_force,
    state_derivative,
)
from cz150_marl.physics.aerodynamics import aero_coefficients
from cz150_marl.trim import TrimError, trim

F64 = torch.float64
PARAMS = AircraftParams()

# Mirror image in the body x-z plane: y, v, phi, psi, p, r, dA, dR change sign (state order
# x y z u v w phi theta psi p q r dE dA dR dT).
MIRROR = torch.tensor(
    [1, -1, 1, 1, -1, 1, -1, 1, -1, -1, 1, -1, 1, -1, -1, 1], dtype=F64
)
MIRROR_CMD = torch.tensor([1, -1, -1, 1], dtype=F64)
MIRROR_VEC = torch.tensor([1, -1, 1], dtype=F64)  # NED wind / body gust
MIRROR_DC = torch.tensor([1, -1, 1, -1, 1, -1], dtype=F64)  # X Y Z L M N


def _random_inputs(n: int, seed: int = 0):
    """States near the level trim, commands near the trim commands, wind, gust and Delta_C."""
    g = torch.Generator().manual_seed(seed)
    tr = trim(0.0, 0.0)
    x0 = torch.tensor(tr.state, dtype=F64)
    scale = torch.tensor(
        [50, 50, 20, 2, 1.5, 1.5, 0.3, 0.15, 3.0, 0.3, 0.3, 0.3, 0.05, 0.05, 0.05, 10],
        dtype=F64,
    )
    x = x0 + scale * (2 * torch.rand(n, 16, generator=g, dtype=F64) - 1)
    u0 = torch.tensor(tr.delta_cmd, dtype=F64)
    u = u0 + torch.tensor([0.1, 0.1, 0.1, 20.0], dtype=F64) * (
        2 * torch.rand(n, 4, generator=g, dtype=F64) - 1
    )
    wind = torch.randn(n, 3, generator=g, dtype=F64) * torch.tensor([5.0, 5.0, 0.5], dtype=F64)
    gust = 2.0 * torch.randn(n, 3, generator=g, dtype=F64)
    dc = 0.02 * torch.randn(n, 6, generator=g, dtype=F64)
    return x, u, wind, gust, dc


# ---------------------------------------------------------------------------------------------
# batching
# ---------------------------------------------------------------------------------------------


def test_state_derivative_batch_equals_single_calls():
    x, u, wind, gust, dc = _random_inputs(8)
    batch = state_derivative(x, u, PARAMS, wind_ned=wind, gust_body=gust, delta_c=dc)
    assert batch.shape == (8, 16) and batch.dtype == F64
    for i in range(8):
        single = state_derivative(x[i], u[i], PARAMS, wind_ned=wind[i], gust_body=gust[i],
                                  delta_c=dc[i])
        assert single.shape == (16,)
        torch.testing.assert_close(batch[i], single, rtol=1e-13, atol=1e-12)


def test_rk4_step_batch_equals_single_calls_and_extra_leading_dims():
    x, u, wind, gust, dc = _random_inputs(6, seed=1)
    lims = command_limits(PARAMS)
    batch = rk4_step(x, u, PARAMS, 0.04, wind_ned=wind, gust_body=gust, delta_c=dc, limits=lims)
    for i in range(6):
        single = rk4_step(x[i], u[i], PARAMS, 0.04, wind_ned=wind[i], gust_body=gust[i],
                          delta_c=dc[i], limits=lims)
        torch.testing.assert_close(batch[i], single, rtol=1e-13, atol=1e-11)
    # Any leading dims: (2, 3, 16) gives the same numbers as (6, 16).
    nested = rk4_step(x.reshape(2, 3, 16), u.reshape(2, 3, 4), PARAMS, 0.04,
                      wind_ned=wind.reshape(2, 3, 3), gust_body=gust.reshape(2, 3, 3),
                      delta_c=dc.reshape(2, 3, 6), limits=lims)
    torch.testing.assert_close(nested.reshape(6, 16), batch, rtol=0, atol=0)


def test_float32_agrees_with_float64():
    x, u, wind, gust, dc = _random_inputs(4, seed=2)
    d64 = state_derivative(x, u, PARAMS, wind, gust, dc)
    d32 = state_derivative(x.float(), u.float(), PARAMS, wind.float(), gust.float(), dc.float())
    assert d32.dtype == torch.float32
    torch.testing.assert_close(d32.double(), d64, rtol=1e-4, atol=1e-4)


# ---------------------------------------------------------------------------------------------
# symmetry
# ---------------------------------------------------------------------------------------------


def _symmetric_params() -> AircraftParams:
    # The only lateral-directional offsets of the model are C_Y0, C_L0, C_N0; with them zeroed
    # every C_Y, C_L, C_N term is odd in (beta, p, r, dA, dR) and C_X, C_Z, C_M are even.
    aero = dataclasses.replace(PARAMS.aero, cy_0=0.0, cl_0=0.0, cn_0=0.0)
    return PARAMS.replace(aero=aero)


def test_mirrored_state_gives_mirrored_derivative():
    params = _symmetric_params()
    x, u, wind, gust, dc = _random_inputs(16, seed=3)
    d = state_derivative(x, u, params, wind, gust, dc)
    dm = state_derivative(x * MIRROR, u * MIRROR_CMD, params, wind * MIRROR_VEC,
                          gust * MIRROR_VEC, dc * MIRROR_DC)
    torch.testing.assert_close(dm, d * MIRROR, rtol=1e-12, atol=1e-12)
    # ... and the RK4 step as well.
    s = rk4_step(x, u, params, 0.04, wind, gust, dc)
    sm = rk4_step(x * MIRROR, u * MIRROR_CMD, params, 0.04, wind * MIRROR_VEC,
                  gust * MIRROR_VEC, dc * MIRROR_DC)
    torch.testing.assert_close(sm, s * MIRROR, rtol=1e-12, atol=1e-11)


def test_default_params_are_not_mirror_symmetric():
    """C_Y0 = 0.0214 (and C_L0, C_N0) break the symmetry: the test above is not vacuous."""
    x, u, *_ = _random_inputs(4, seed=4)
    d = state_derivative(x, u, PARAMS)
    dm = state_derivative(x * MIRROR, u * MIRROR_CMD, PARAMS)
    assert (dm - d * MIRROR).abs().max() > 1e-3


def test_symmetric_state_has_no_lateral_response():
    """A wings-level, zero-sideslip state of the symmetric model stays in its symmetry plane."""
    params = _symmetric_params()
    tr = trim(0.0, 0.0)
    x = torch.tensor(tr.state, dtype=F64).clone()
    x[[1, 4, 6, 8, 9, 11, 13, 14]] = 0.0
    u = torch.tensor(tr.delta_cmd, dtype=F64).clone()
    u[[1, 2]] = 0.0
    d = state_derivative(x, u, params)
    lateral = d[[1, 4, 6, 8, 9, 11, 13, 14]]
    assert lateral.abs().max() < 1e-14


# ---------------------------------------------------------------------------------------------
# PWM maps and command limits
# ---------------------------------------------------------------------------------------------


def _poly_cmd(channel: int, pwm: float) -> float:
    """The printed maps: rad = pi/180 sum c_k pwm^k (surfaces), rev/s = (c1 pwm + c0)/60."""
    c = PARAMS.actuators.pwm_coeffs[channel]
    if channel == 3:
        return (c[1] * pwm + c[0]) / 60.0
    return math.pi / 180.0 * sum(ck * pwm**k for k, ck in enumerate(c))


def test_pwm_to_command_matches_printed_polynomials():
    g = torch.Generator().manual_seed(5)
    lims = torch.tensor(PARAMS.actuators.pwm_limits, dtype=F64)
    pwm = lims[:, 0] + (lims[:, 1] - lims[:, 0]) * torch.rand(20, 4, generator=g, dtype=F64)
    cmd = pwm_to_command(pwm, PARAMS)
    for i in range(20):
        for ch in range(4):
            assert cmd[i, ch].item() == pytest.approx(_poly_cmd(ch, pwm[i, ch].item()),
                                                      rel=1e-13, abs=1e-15)
    # Throttle PWM 0 and 1 give 2910 rpm = 48.5 rev/s and 9470 rpm = 157.83 rev/s.
    t = pwm_to_command(torch.tensor([[0, 0, 0, 0.0], [0, 0, 0, 1.0]], dtype=F64), PARAMS)
    assert t[0, 3].item() == pytest.approx(48.5, abs=1e-12)
    assert t[1, 3].item() == pytest.approx(9470.0 / 60.0, abs=1e-12)


def test_maps_are_monotone_inside_the_limits():
    for ch, (lo, hi) in enumerate(PARAMS.actuators.pwm_limits):
        pwm = torch.zeros(2001, 4, dtype=F64)
        pwm[:, ch] = torch.linspace(lo, hi, 2001, dtype=F64)
        d = torch.diff(pwm_to_command(pwm, PARAMS)[:, ch])
        assert (d > 0).all() or (d < 0).all(), ch
    # The aileron map decreases (c1 < 0), the others increase.
    pwm = torch.tensor([[-100.0, -100.0, -100.0, 0.2], [100.0, 100.0, 100.0, 0.8]], dtype=F64)
    cmd = pwm_to_command(pwm, PARAMS)
    assert (cmd[1] - cmd[0] > 0).tolist() == [True, False, True, True]


def test_command_to_pwm_round_trips_inside_the_limits():
    g = torch.Generator().manual_seed(6)
    lims = torch.tensor(PARAMS.actuators.pwm_limits, dtype=F64)
    pwm = lims[:, 0] + (lims[:, 1] - lims[:, 0]) * torch.rand(500, 4, generator=g, dtype=F64)
    pwm = torch.cat([pwm, lims.T, torch.zeros(1, 4, dtype=F64)])  # the limits and centre too
    back = command_to_pwm(pwm_to_command(pwm, PARAMS), PARAMS)
    err = (back - pwm).abs()
    assert err[:, :3].max() < 1e-9  # microseconds
    assert err[:, 3].max() < 1e-12  # normalised throttle
    # ... and the other way round: commands -> PWM -> the same commands.
    cmd = pwm_to_command(pwm, PARAMS)
    torch.testing.assert_close(pwm_to_command(command_to_pwm(cmd, PARAMS), PARAMS), cmd,
                               rtol=0, atol=1e-12)


def test_command_to_pwm_saturates_outside_the_limits():
    lo, hi = command_limits(PARAMS)
    below = command_to_pwm((lo - 0.5).unsqueeze(0), PARAMS)[0]
    above = command_to_pwm((hi + 0.5).unsqueeze(0), PARAMS)[0]
    # Increasing maps (E, R, T) send too-small commands to the lower PWM limit; the aileron
    # map decreases, so its too-small command goes to +400 us.
    torch.testing.assert_close(below, torch.tensor([-400.0, 400.0, -300.0, 0.0], dtype=F64),
                               rtol=0, atol=1e-9)
    torch.testing.assert_close(above, torch.tensor([400.0, -400.0, 300.0, 1.0], dtype=F64),
                               rtol=0, atol=1e-9)


def test_command_limits_are_sorted_images_of_pwm_limits():
    lo, hi = command_limits(PARAMS)
    assert lo.shape == hi.shape == (4,) and lo.dtype == F64
    for ch, (pl, ph) in enumerate(PARAMS.actuators.pwm_limits):
        a, b = _poly_cmd(ch, pl), _poly_cmd(ch, ph)
        assert lo[ch].item() == pytest.approx(min(a, b), rel=1e-14)
        assert hi[ch].item() == pytest.approx(max(a, b), rel=1e-14)
    assert (lo < hi).all()
    # Hand values: elevator at +400 us: -0.887 + 28.84 - 1.5264 - 5.2736 = 21.1530 deg.
    assert hi[0].item() == pytest.approx(math.radians(21.153), abs=1e-6)
    # Aileron maximum comes from -400 us: -0.256 + 24.96 + 0.001728 + 2.5472 = 27.2529 deg.
    assert hi[1].item() == pytest.approx(math.radians(27.252928), abs=1e-7)
    assert lo[3].item() == pytest.approx(48.5) and hi[3].item() == pytest.approx(9470 / 60)
    lo32, hi32 = command_limits(PARAMS, dtype=torch.float32)
    assert lo32.dtype == torch.float32
    torch.testing.assert_close(lo32.double(), lo, rtol=1e-6, atol=0)


def test_rk4_clips_commands_outside_the_limits():
    x, _, wind, gust, dc = _random_inputs(5, seed=7)
    lims = command_limits(PARAMS)
    span = lims[1] - lims[0]
    g = torch.Generator().manual_seed(8)
    # Commands well outside the box on both sides (and some inside).
    u = lims[0] + span * (3 * torch.rand(5, 4, generator=g, dtype=F64) - 1)
    clipped = torch.minimum(torch.maximum(u, lims[0]), lims[1])
    assert not torch.equal(u, clipped)
    torch.testing.assert_close(clip_command(u, *lims), clipped, rtol=0, atol=0)
    a = rk4_step(x, u, PARAMS, 0.04, wind, gust, dc, limits=lims)
    b = rk4_step(x, clipped, PARAMS, 0.04, wind, gust, dc)
    c = rk4_step(x, u, PARAMS, 0.04, wind, gust, dc)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert (a - c).abs().max() > 1e-3  # without limits the raw command acts


def test_actuator_lags_use_channel_time_constants():
    delta = torch.tensor([0.1, -0.1, 0.05, 100.0], dtype=F64)
    cmd = torch.tensor([0.2, 0.1, -0.05, 110.0], dtype=F64)
    rates = actuator_rates(delta, cmd, PARAMS)
    expected = torch.tensor([0.1 / 0.071, 0.2 / 0.083, -0.1 / 0.071, 10.0 / 0.082], dtype=F64)
    torch.testing.assert_close(rates, expected, rtol=1e-14, atol=0)


# ---------------------------------------------------------------------------------------------
# RK4 convergence
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_rk4_global_error_is_fourth_order():
    """Halving dt divides the global error by ~2^4 = 16 (classical RK4)."""
    tr = trim(0.012, 0.11)
    x0 = torch.tensor(tr.state, dtype=F64).clone()
    x0 += torch.tensor([0, 0, 0, 1.0, 0, -0.5, 0.05, 0, 0, 0.2, 0.1, -0.05, 0, 0, 0, 0],
                       dtype=F64)
    u = torch.tensor(tr.delta_cmd, dtype=F64) + torch.tensor([0.02, -0.01, 0.01, 3.0], dtype=F64)
    horizon = 2.0

    def run(dt: float) -> torch.Tensor:
        x = x0.clone()
        for _ in range(int(round(horizon / dt))):
            x = rk4_step(x, u, PARAMS, dt)
        return x

    ref = run(0.04 / 16)
    e1 = (run(0.04) - ref).abs().max().item()
    e2 = (run(0.02) - ref).abs().max().item()
    assert e1 > 1e-8  # the perturbation is large enough to show a truncation error
    assert 12.0 < e1 / e2 < 20.0, (e1, e2, e1 / e2)


# ---------------------------------------------------------------------------------------------
# atmosphere
# ---------------------------------------------------------------------------------------------


def test_air_density_isa_at_field_elevation():
    h = torch.tensor([0.0, 100.0, -630.0, 500.0], dtype=F64)
    rho = air_density(h, PARAMS)
    # docs/modelling.md, "Aircraft model": rho(0) = 1.225 (1 - 2.25577e-5 * 630)^4.2559 = 1.1526.
    assert rho[0].item() == pytest.approx(1.1526, abs=1e-4)
    assert rho[0].item() == pytest.approx(1.225 * (1 - 2.25577e-5 * 630.0) ** 4.2559, rel=1e-14)
    assert rho[2].item() == pytest.approx(1.225, rel=1e-14)  # h = -H0 is sea level
    assert rho[0] > rho[1] > rho[3]  # decreasing with height
    assert rho[1].item() == pytest.approx(1.225 * (1 - 2.25577e-5 * 730.0) ** 4.2559, rel=1e-14)


def test_constant_density_holds_the_field_value():
    params = PARAMS.replace(constant_density=True)
    h = torch.tensor([0.0, 100.0, -300.0, 2000.0], dtype=F64)
    rho = air_density(h, params)
    torch.testing.assert_close(rho, torch.full_like(h, air_density(h[:1], PARAMS).item()),
                               rtol=1e-15, atol=0)


# ---------------------------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------------------------


def _r_ib(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_Ib as printed (paper section II-C)."""
    sf, cf, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                              math.sin(psi), math.cos(psi))
    return np.array([
        [ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss],
        [ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs],
        [-st, sf * ct, cf * ct],
    ])


def _epsilon(phi: float, theta: float) -> np.ndarray:
    """The printed Euler-rate matrix epsilon(phi, theta)."""
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])


def _random_euler(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    e = torch.rand(n, 3, generator=g, dtype=F64)
    return torch.stack([(2 * e[:, 0] - 1) * math.pi, (2 * e[:, 1] - 1) * 1.4,
                        (2 * e[:, 2] - 1) * math.pi], dim=-1)


def test_rotations_are_inverse_orthonormal_and_match_printed_matrix():
    euler = _random_euler(12, 9)
    eye = torch.eye(3, dtype=F64)
    for e in euler:
        cols = torch.stack([body_to_ned(e, eye[k]) for k in range(3)], dim=-1)  # R_Ib
        rows = torch.stack([ned_to_body(e, eye[k]) for k in range(3)], dim=-1)  # R_Ib^T
        r = _r_ib(*e.tolist())
        np.testing.assert_allclose(cols.numpy(), r, atol=1e-14)
        np.testing.assert_allclose(rows.numpy(), r.T, atol=1e-14)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-14)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
    g = torch.Generator().manual_seed(10)
    v = torch.randn(12, 3, generator=g, dtype=F64)
    torch.testing.assert_close(ned_to_body(euler, body_to_ned(euler, v)), v, rtol=0, atol=1e-14)
    torch.testing.assert_close(body_to_ned(euler, ned_to_body(euler, v)), v, rtol=0, atol=1e-14)
    # Norm preserved.
    torch.testing.assert_close(body_to_ned(euler, v).norm(dim=-1), v.norm(dim=-1))


def test_rotation_conventions_by_hand():
    # Yaw 90 deg: body x (nose) points east.
    e = torch.tensor([0.0, 0.0, math.pi / 2], dtype=F64)
    x = torch.tensor([1.0, 0.0, 0.0], dtype=F64)
    torch.testing.assert_close(body_to_ned(e, x), torch.tensor([0.0, 1.0, 0.0], dtype=F64))
    # Pitch up 90 deg: nose points up (NED -z).
    e = torch.tensor([0.0, math.pi / 2, 0.0], dtype=F64)
    torch.testing.assert_close(body_to_ned(e, x), torch.tensor([0.0, 0.0, -1.0], dtype=F64))
    # Roll right 90 deg: the right wing (body y) points down.
    e = torch.tensor([math.pi / 2, 0.0, 0.0], dtype=F64)
    y = torch.tensor([0.0, 1.0, 0.0], dtype=F64)
    torch.testing.assert_close(body_to_ned(e, y), torch.tensor([0.0, 0.0, 1.0], dtype=F64))


def test_euler_rates_match_printed_epsilon():
    euler = _random_euler(12, 11)
    g = torch.Generator().manual_seed(12)
    omega = torch.randn(12, 3, generator=g, dtype=F64)
    rates = euler_rates(euler, omega)
    for i in range(12):
        expected = _epsilon(euler[i, 0].item(), euler[i, 1].item()) @ omega[i].numpy()
        np.testing.assert_allclose(rates[i].numpy(), expected, rtol=1e-12, atol=1e-13)


def test_air_data_by_hand():
    v = torch.tensor([[20.0, 1.0, 2.0], [-5.0, 0.0, -5.0]], dtype=F64)
    airspeed, alpha, beta = air_data(v)
    assert airspeed[0].item() == pytest.approx(math.sqrt(405.0))
    assert alpha[0].item() == pytest.approx(math.atan(2.0 / 20.0))
    assert beta[0].item() == pytest.approx(math.asin(1.0 / math.sqrt(405.0)))
    # Flying backwards: quadrant-safe atan2 (alpha = -135 deg).
    assert alpha[1].item() == pytest.approx(-0.75 * math.pi)


# ---------------------------------------------------------------------------------------------
# aerodynamics and the assembled model, by hand
# ---------------------------------------------------------------------------------------------

# One evaluation point: V_r = 20 m/s, alpha = 0.1, beta = 0.05, p, q, r = 0.2, -0.1, 0.05 rad/s,
# dE, dA, dR = 0.05, -0.02, 0.03 rad, dT = 100 rev/s.
PT = dict(V=20.0, alpha=0.1, beta=0.05, p=0.2, q=-0.1, r=0.05, dE=0.05, dA=-0.02, dR=0.03,
          dT=100.0)


def _hand_coefficients(pt: dict, j0: float = 2.0) -> list[float]:
    """Appendix A formulas with Table VI values, J = dT D / V - J0 (docs/modelling.md)."""
    b, c, d = 2.12, 0.320, 0.406
    ph = pt["p"] * b / (2 * pt["V"])
    qh = pt["q"] * c / (2 * pt["V"])
    rh = pt["r"] * b / (2 * pt["V"])
    a, be, de, da, dr = pt["alpha"], pt["beta"], pt["dE"], pt["dA"], pt["dR"]
    jc = pt["dT"] * d / pt["V"] - j0  # 100 * 0.406 / 20 - 2 = 0.03
    cx = 3.82 * a**2 + 0.111 * jc + 0.0575 * jc**2 + 1.08 * de * a - 0.00680
    cy = -0.613 * be - 0.136 * ph - 0.284 * rh - 0.131 * da + 0.0481 * dr + 0.0214
    cz = -4.925 * a + 16.9 * qh - 0.161 * de + 0.0296
    cl = -0.0530 * be - 0.215 * ph + 0.0326 * rh - 0.0758 * da - 0.0002
    cm = -0.356 * a + 1.85 * a**3 - 1.59 * qh - 0.197 * de + 9.71 * qh * de + 0.0340
    cn = 0.0390 * be + 0.00470 * ph - 0.0991 * rh + 0.0150 * da - 0.0259 * dr + 0.00004
    return [cx, cy, cz, cl, cm, cn]


def _pt_tensors(pt: dict):
    t = lambda v: torch.tensor(v, dtype=F64)  # noqa: E731
    return (t(pt["V"]), t(pt["alpha"]), t(pt["beta"]), t([pt["p"], pt["q"], pt["r"]]),
            t([pt["dE"], pt["dA"], pt["dR"], pt["dT"]]))


def test_aero_coefficients_by_hand():
    coeffs = aero_coefficients(*_pt_tensors(PT), PARAMS)
    np.testing.assert_allclose(coeffs.numpy(), _hand_coefficients(PT), rtol=1e-13, atol=1e-16)
    # Hand arithmetic for C_X at this point: 3.82 * 0.01 + 0.111 * 0.03 + 0.0575 * 0.0009
    # + 1.08 * 0.005 - 0.0068 = 0.0382 + 0.00333 + 0.00005175 + 0.0054 - 0.0068 = 0.04018175.
    assert coeffs[0].item() == pytest.approx(0.04018175, abs=1e-12)
    # The printed formula (J0 = 0) uses J = 2.03 instead of Jc = 0.03.
    coeffs0 = aero_coefficients(*_pt_tensors(PT), PARAMS.replace(j0=0.0))
    np.testing.assert_allclose(coeffs0.numpy(), _hand_coefficients(PT, j0=0.0), rtol=1e-13)
    # Delta_C is added to the totals.
    dc = torch.tensor([0.01, -0.02, 0.03, -0.004, 0.005, -0.006], dtype=F64)
    coeffs_dc = aero_coefficients(*_pt_tensors(PT), PARAMS, delta_c=dc)
    torch.testing.assert_close(coeffs_dc - coeffs, dc, rtol=0, atol=1e-15)


def _hand_derivative(x: np.ndarray, u: np.ndarray, wind: np.ndarray, gust: np.ndarray,
                     dc: np.ndarray) -> np.ndarray:
    """The full 6DOF right-hand side of the paper and docs/modelling.md in numpy."""
    m, S, b, c = 4.90, 0.680, 2.12, 0.320
    J = np.array([[0.546, 0, -0.066], [0, 0.430, 0], [-0.066, 0, 0.801]])
    phi, theta, psi = x[6:9]
    R = _r_ib(phi, theta, psi)
    v, omega, act = x[3:6], x[9:12], x[12:16]
    vr = v - R.T @ wind - gust
    V = float(np.linalg.norm(vr))
    pt = dict(V=V, alpha=math.atan2(vr[2], vr[0]), beta=math.asin(vr[1] / V), p=omega[0],
              q=omega[1], r=omega[2], dE=act[0], dA=act[1], dR=act[2], dT=act[3])
    C = np.array(_hand_coefficients(pt)) + dc
    rho = 1.225 * (1 - 2.25577e-5 * (630.0 - x[2])) ** 4.2559
    qbar = 0.5 * rho * V**2
    F = qbar * S * C[:3]
    M = qbar * S * np.array([b * C[3], c * C[4], b * C[5]])
    out = np.empty(16)
    out[0:3] = R @ v
    out[3:6] = np.cross(v, omega) + R.T @ np.array([0, 0, 9.81]) + F / m
    out[6:9] = _epsilon(phi, theta) @ omega
    out[9:12] = np.linalg.solve(J, np.cross(J @ omega, omega) + M)
    out[12:16] = (u - act) / np.array([0.071, 0.083, 0.071, 0.082])
    return out


def test_state_derivative_matches_hand_model():
    x, u, wind, gust, dc = _random_inputs(5, seed=13)
    d = state_derivative(x, u, PARAMS, wind, gust, dc)
    for i in range(5):
        expected = _hand_derivative(x[i].numpy(), u[i].numpy(), wind[i].numpy(),
                                    gust[i].numpy(), dc[i].numpy())
        np.testing.assert_allclose(d[i].numpy(), expected, rtol=1e-11, atol=1e-11)


def test_wind_and_gust_enter_only_through_relative_velocity():
    x, u, wind, gust, _ = _random_inputs(4, seed=14)
    v_rel = relative_velocity(x, wind, gust)
    expected = x[:, 3:6] - ned_to_body(x[:, 6:9], wind) - gust
    torch.testing.assert_close(v_rel, expected, rtol=0, atol=1e-14)
    # Loads with wind/gust equal the loads of a still-air state moving at v_r.
    x_still = x.clone()
    x_still[:, 3:6] = v_rel
    f1, m1, v1 = loads(x, PARAMS, wind, gust)
    f2, m2, v2 = loads(x_still, PARAMS)
    torch.testing.assert_close(f1, f2, rtol=1e-14, atol=1e-13)
    torch.testing.assert_close(m1, m2, rtol=1e-14, atol=1e-13)
    torch.testing.assert_close(v1, v_rel.norm(dim=-1))
    # Kinematics use the inertial velocity: p_dot does not see the wind.
    d_wind = state_derivative(x, u, PARAMS, wind, gust)
    d_still = state_derivative(x, u, PARAMS)
    torch.testing.assert_close(d_wind[:, 0:3], d_still[:, 0:3], rtol=0, atol=0)
    torch.testing.assert_close(specific_force(x, PARAMS, wind, gust), f1 / PARAMS.mass)


def test_delta_c_scales_into_forces_and_moments():
    x, *_ = _random_inputs(3, seed=15)
    dc = torch.tensor([0.01, -0.02, 0.03, -0.004, 0.005, -0.006], dtype=F64).expand(3, 6)
    f0, m0, airspeed = loads(x, PARAMS)
    f1, m1, _ = loads(x, PARAMS, delta_c=dc)
    qs = (0.5 * air_density(-x[:, 2], PARAMS) * airspeed**2 * PARAMS.area).unsqueeze(-1)
    torch.testing.assert_close(f1 - f0, qs * dc[:, :3], rtol=1e-11, atol=1e-12)
    scale = torch.tensor([PARAMS.span, PARAMS.cbar, PARAMS.span], dtype=F64)
    torch.testing.assert_close(m1 - m0, qs * dc[:, 3:] * scale, rtol=1e-11, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# the printed propeller term (docs/modelling.md, "Aircraft model")
# ---------------------------------------------------------------------------------------------


def test_printed_propeller_formula_has_no_usable_trim():
    """With J0 = 0 (the formula as printed) the straight-and-level trim needs a motor speed of
    about 2.4 rev/s, far below the 48.5 rev/s that throttle PWM 0 gives: trim refuses it."""
    printed = AircraftParams(j0=0.0)
    with pytest.raises(TrimError) as err:
        trim(0.0, 0.0, params=printed)
    msg = str(err.value)
    assert "outside the limits" in msg
    # The message lists the needed commands: the last one is the motor speed.
    needed = [float(v) for v in msg.split("commands [")[1].split("]")[0].split(",")]
    assert 0.0 < needed[3] < 5.0
    with pytest.raises(TrimError):
        trim(0.0, -0.21, params=printed)


def test_printed_propeller_formula_needs_backwards_motor_when_descending():
    """Widen the throttle PWM range (so negative motor speeds are admissible) to see the
    printed formula's trims: straight flight ~2.4 rev/s (2.2 at sea-level density, the
    number in docs/modelling.md), and descending needs the motor turning backwards."""
    act = dataclasses.replace(PARAMS.actuators, pwm_limits_throttle=(-3.0, 1.0))
    printed = AircraftParams(j0=0.0, actuators=act)
    level = trim(0.0, 0.0, params=printed)
    assert 1.5 < level.delta_cmd[3] < 3.0
    descent = trim(0.0, -0.21, params=printed)
    assert descent.delta_cmd[3] < 0.0
    sea_level = trim(0.0, 0.0, params=printed.replace(field_elevation=0.0))
    assert round(float(sea_level.delta_cmd[3]), 1) == 2.2
    # With the centring J0 = 2 the same widened limits give the ~106 rev/s trim of
    # docs/modelling.md, "Trims and paths".
    centred = trim(0.0, 0.0, params=PARAMS.replace(actuators=act))
    assert centred.delta_cmd[3] == pytest.approx(105.89, abs=0.005)
