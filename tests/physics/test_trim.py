"""Trims (paper III-B): residuals, check values, admissibility, steadiness, caching.

Each trim is re-verified here with the model itself (``state_derivative``), not only through the
residual the solver reports, and the steady motions are flown open loop with ``simulate``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cz150_marl import simulate
from cz150_marl.aircraft import AircraftParams
from cz150_marl.paths import GAMMA_CON, GAMMA_REF, K_CON, K_REF
from cz150_marl.physics import air_data, command_to_pwm, euler_rates, state_derivative
from cz150_marl.physics.dynamics import specific_force
from cz150_marl.trim import RESIDUAL_TOL, Trim, TrimError, trim

F64 = torch.float64
PARAMS = AircraftParams()
V = 21.0
CON_GRID = [(k, g) for k in K_CON for g in GAMMA_CON]  # 25 trims (UIC baseline)
REF_GRID = [(k, g) for k in K_REF for g in GAMMA_REF] + [(0.0, 0.0)]  # 20 turns + straight


def _check_trim_equations(tr: Trim, params: AircraftParams = PARAMS) -> None:
    """The trim is a steady coordinated motion of the model (independent of the solver)."""
    x = torch.tensor(tr.state, dtype=F64)
    u = torch.tensor(tr.delta_cmd, dtype=F64)
    xd = state_derivative(x, u, params).numpy()
    assert np.abs(xd[3:6]).max() < 1e-9  # v_dot = 0
    assert np.abs(xd[9:12]).max() < 1e-9  # omega_dot = 0
    assert np.abs(xd[12:16]).max() == 0.0  # actuator states equal the commands
    psi_dot = tr.kappa * V * math.cos(tr.gamma)
    np.testing.assert_allclose(xd[6:9], [0.0, 0.0, psi_dot], atol=1e-12)
    assert xd[2] == pytest.approx(-V * math.sin(tr.gamma), abs=1e-9)  # z_dot = -V sin(gamma)
    airspeed, alpha, beta = air_data(x[3:6])
    assert airspeed.item() == pytest.approx(V, abs=1e-12)
    assert abs(beta.item()) < 1e-15  # coordinated
    assert alpha.item() == pytest.approx(tr.alpha, abs=1e-14)
    # Bookkeeping of the Trim record.
    assert tr.state[[0, 1, 2, 8]].tolist() == [0.0, 0.0, 0.0, 0.0]
    np.testing.assert_array_equal(tr.state[12:16], tr.delta_cmd)
    assert tr.psi_dot == pytest.approx(psi_dot, rel=1e-15, abs=0)
    np.testing.assert_allclose(tr.velocity_ned, xd[0:3], atol=1e-12)
    np.testing.assert_allclose(tr.specific_force, specific_force(x, params).numpy(), atol=1e-12)


@pytest.mark.parametrize("kappa,gamma", CON_GRID)
def test_con_grid_trims_solve_below_tolerance(kappa, gamma):
    tr = trim(kappa, gamma)
    assert tr.residual < 1e-9 and RESIDUAL_TOL == 1e-9
    assert (tr.kappa, tr.gamma, tr.airspeed) == (kappa, gamma, V)
    _check_trim_equations(tr)


@pytest.mark.parametrize("kappa,gamma", REF_GRID)
def test_ref_grid_trims_solve_below_tolerance(kappa, gamma):
    tr = trim(kappa, gamma)
    assert tr.residual < 1e-9
    _check_trim_equations(tr)


def test_straight_and_level_check_values():
    """Check values of docs/modelling.md, "Trims and paths", to the printed digits (half a unit
    in the last digit)."""
    tr = trim(0.0, 0.0)
    assert tr.alpha == pytest.approx(0.0601, abs=5e-5)
    assert tr.phi == pytest.approx(-0.0784, abs=5e-5)  # C_Y0 banks the aircraft slightly left
    assert tr.theta == pytest.approx(0.0599, abs=5e-5)
    assert tr.delta_cmd[0] == pytest.approx(0.0661, abs=5e-5)
    assert tr.delta_cmd[3] == pytest.approx(105.89, abs=5e-3)
    pwm = command_to_pwm(torch.tensor(tr.delta_cmd, dtype=F64), PARAMS)
    assert pwm[3].item() == pytest.approx(0.525, abs=5e-4)
    # Level flight with beta = 0: z_dot = V (-sin(theta) cos(alpha) + cos(phi) cos(theta)
    # sin(alpha)) = 0, i.e. tan(theta) = cos(phi) tan(alpha).
    assert math.tan(tr.theta) == pytest.approx(math.cos(tr.phi) * math.tan(tr.alpha), abs=1e-12)


def test_all_con_trims_need_admissible_throttle():
    """All 25 trims need 60-128 rev/s, i.e. throttle PWM 0.10-0.73 (printed digits of
    docs/modelling.md, "Aircraft model")."""
    pwm, dt = [], []
    for k, g in CON_GRID:
        tr = trim(k, g)
        pwm.append(command_to_pwm(torch.tensor(tr.delta_cmd, dtype=F64), PARAMS)[3].item())
        dt.append(float(tr.delta_cmd[3]))
    assert 0.095 <= min(pwm) and max(pwm) < 0.735, (min(pwm), max(pwm))
    assert 59.5 <= min(dt) and max(dt) < 128.5, (min(dt), max(dt))
    # More throttle to climb: at each kappa the motor speed increases with gamma.
    for i in range(len(K_CON)):
        row = dt[i * len(GAMMA_CON):(i + 1) * len(GAMMA_CON)]
        assert all(a < b for a, b in zip(row[:-1], row[1:], strict=True))


def test_all_con_trims_have_surface_commands_inside_pwm_limits():
    for k, g in CON_GRID:
        tr = trim(k, g)
        pwm = command_to_pwm(torch.tensor(tr.delta_cmd, dtype=F64), PARAMS)
        assert abs(pwm[0]) < 400 and abs(pwm[1]) < 400 and abs(pwm[2]) < 300


@pytest.mark.parametrize("gamma", [-0.11, 0.0, 0.21])
def test_turn_direction(gamma):
    right, left = trim(0.02, gamma), trim(-0.02, gamma)
    assert right.psi_dot > 0 and right.phi > 0  # right turn: psi increasing, right wing down
    assert left.psi_dot < 0 and left.phi < 0
    assert right.psi_dot == pytest.approx(0.02 * V * math.cos(gamma))
    # Coordinated turn bank: tan(phi) ~ V psi_dot / g = 0.899 at kappa = 0.02 (~42 deg),
    # up to the small alpha/theta and C_Y0 corrections.
    assert math.tan(right.phi) == pytest.approx(V * right.psi_dot / 9.81, rel=0.15)
    # Rates are fixed by the turn: epsilon(phi, theta) omega = [0, 0, psi_dot].
    rates = euler_rates(torch.tensor(right.state[6:9]), torch.tensor(right.state[9:12]))
    np.testing.assert_allclose(rates.numpy(), [0, 0, right.psi_dot], atol=1e-14)


# ---------------------------------------------------------------------------------------------
# open-loop flight at the trims
# ---------------------------------------------------------------------------------------------

STEPS, DT = 250, 0.04  # 10 s


def _fly(trims: list[Trim], params: AircraftParams) -> np.ndarray:
    x0 = np.stack([t.state for t in trims])
    u = np.stack([np.tile(t.delta_cmd, (STEPS, 1)) for t in trims])
    traj = simulate(x0, u, dt=DT, params=params)
    assert traj.shape == (len(trims), STEPS + 1, 16)
    return traj


def _airspeed(traj: np.ndarray) -> np.ndarray:
    return np.linalg.norm(traj[..., 3:6], axis=-1)


@pytest.fixture(scope="module")
def level_flights():
    trims = [trim(0.0, 0.0), trim(0.02, 0.0), trim(-0.012, 0.0)]
    return trims, _fly(trims, PARAMS)


def test_level_trim_holds_for_10_s(level_flights):
    trims, traj = level_flights
    tr, x = trims[0], traj[0]
    t = DT * np.arange(STEPS + 1)
    assert np.abs(_airspeed(x) - V).max() < 1e-8
    assert np.abs(x[:, 6:9] - tr.state[6:9]).max() < 1e-9  # phi, theta, psi
    assert np.abs(x[:, 9:12]).max() < 1e-9  # no rates
    assert np.abs(x[:, 2]).max() < 1e-7  # altitude
    np.testing.assert_allclose(x[:, 12:16], np.tile(tr.delta_cmd, (STEPS + 1, 1)), atol=1e-9)
    # Position advances at the trim's NED velocity (~21 m/s north, slight drift east).
    np.testing.assert_allclose(x[:, 0:2], np.outer(t, tr.velocity_ned[:2]), atol=1e-6)
    assert x[-1, 0] == pytest.approx(210.0, abs=0.1)


@pytest.mark.parametrize("i", [1, 2])
def test_level_turn_holds_for_10_s(level_flights, i):
    trims, traj = level_flights
    tr, x = trims[i], traj[i]
    t = DT * np.arange(STEPS + 1)
    assert np.abs(_airspeed(x) - V).max() < 1e-8
    assert np.abs(x[:, 6:8] - tr.state[6:8]).max() < 1e-9  # phi, theta constant
    assert np.abs(x[:, 8] - tr.psi_dot * t).max() < 1e-8  # psi = psi_dot t
    assert np.abs(x[:, 9:12] - tr.state[9:12]).max() < 1e-9  # constant body rates
    assert np.abs(x[:, 2]).max() < 1e-7
    # The horizontal track is a circle of radius 1/|kappa| with its centre on the inside of the
    # turn (to the right of the course for kappa > 0).
    vn = tr.velocity_ned[:2]
    chi = math.atan2(vn[1], vn[0])
    radius = 1.0 / abs(tr.kappa)
    side = math.copysign(1.0, tr.kappa)
    centre = side * radius * np.array([-math.sin(chi), math.cos(chi)])
    dist = np.linalg.norm(x[:, 0:2] - centre, axis=-1)
    assert np.abs(dist - radius).max() < 1e-6


@pytest.fixture(scope="module")
def climbing_flights():
    params = PARAMS.replace(constant_density=True)
    trims = [trim(0.0, 0.21, params=params), trim(0.0, -0.11, params=params),
             trim(0.012, 0.11, params=params), trim(-0.02, -0.21, params=params)]
    return params, trims, _fly(trims, params)


@pytest.mark.parametrize("i", [0, 1, 2, 3])
def test_climbing_trim_holds_with_constant_density(climbing_flights, i):
    params, trims, traj = climbing_flights
    tr, x = trims[i], traj[i]
    assert tr.residual < 1e-9
    _check_trim_equations(tr, params)
    t = DT * np.arange(STEPS + 1)
    assert np.abs(_airspeed(x) - V).max() < 1e-8
    assert np.abs(x[:, 6:8] - tr.state[6:8]).max() < 1e-9
    assert np.abs(x[:, 8] - tr.psi_dot * t).max() < 1e-8
    assert np.abs(x[:, 9:12] - tr.state[9:12]).max() < 1e-9
    # Climb at V sin(gamma): z = -V sin(gamma) t (z is down).
    np.testing.assert_allclose(x[:, 2], -V * math.sin(tr.gamma) * t, atol=1e-6)


def test_variable_density_climb_is_not_steady(climbing_flights):
    """Why constant_density exists: climbing through the ISA gradient changes the loads."""
    _, _, traj_const = climbing_flights
    tr = trim(0.0, 0.21)  # variable-density trim at h = 0
    x = _fly([tr], PARAMS)[0]
    drift = np.abs(_airspeed(x) - V).max()
    assert drift > 1e-4 > np.abs(_airspeed(traj_const[0]) - V).max()
    # Variable and constant density agree at h = 0, so the trims coincide.
    np.testing.assert_allclose(tr.state, trim(0.0, 0.21, params=PARAMS.replace(
        constant_density=True)).state, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# caching and bad input
# ---------------------------------------------------------------------------------------------


def test_trims_are_cached():
    a = trim(0.012, -0.11)
    assert trim(0.012, -0.11) is a
    assert trim(0.012, -0.11, 21.0, AircraftParams()) is a  # an equal params object
    assert trim(0, 0) is trim(0.0, 0.0)  # ints and floats share the cache entry
    assert trim(0.0, 0.0, params=PARAMS.replace(constant_density=True)) is not trim(0.0, 0.0)


def test_cached_trim_arrays_are_read_only():
    """A cached Trim is shared by every caller; none of its arrays may be writable."""
    tr = trim(0.0, 0.0)
    for name in ("state", "delta_cmd", "specific_force", "velocity_ned"):
        arr = getattr(tr, name)
        assert not arr.flags.writeable, f"Trim.{name} of a cached trim is writable"


@pytest.mark.parametrize(
    "args",
    [
        (math.nan, 0.0),
        (0.0, math.nan),
        (math.inf, 0.0),
        (0.0, -math.inf),
        (0.01, 0.0, math.nan),
    ],
)
def test_non_finite_input_raises_trim_error(args):
    with pytest.raises(TrimError, match="finite"):
        trim(*args)


def test_trim_error_is_a_value_error():
    assert issubclass(TrimError, ValueError)
    with pytest.raises(ValueError):
        trim(math.nan, 0.0)


@pytest.mark.parametrize(
    "kappa,gamma",
    [
        (0.5, 0.0),  # 2 m turn radius: ~87 deg bank, far outside the commands' reach
        (-0.5, 0.0),
        (2.0, 0.0),
        (0.0, math.pi / 2),
        (0.0, -math.pi / 2),
        (0.0, 2.0),
        (0.0, 0.8),  # 46 deg climb: needs more thrust than the motor gives
    ],
)
@pytest.mark.slow
def test_unreachable_trims_raise(kappa, gamma):
    with pytest.raises(TrimError):
        trim(kappa, gamma)


@pytest.mark.parametrize("airspeed", [0.0, -21.0])
def test_non_positive_airspeed_raises(airspeed):
    with pytest.raises(TrimError, match="airspeed"):
        trim(0.0, 0.0, airspeed)


def test_non_numeric_input_raises():
    with pytest.raises(TrimError):
        trim("0.01", 0.0)  # type: ignore[arg-type]


def test_holding_margin_nominal_and_a_corner_the_descending_turn_cannot_hold() -> None:
    import itertools

    from cz150_marl.aircraft import AircraftParams
    from cz150_marl.trim import holding_margin

    u = AircraftParams().uncertainty
    corners = torch.tensor(list(itertools.product(*zip(u.delta_min, u.delta_max, strict=True))),
                           dtype=torch.float64)
    # nominal: the straight leg and a level turn hold with room to spare, the sideslip free
    nominal = holding_margin(torch.tensor([0.0, 0.02]), torch.tensor([0.0, 0.0]),
                             torch.zeros(2, 6))
    assert (nominal.margin > 0.1).all() and (nominal.margin <= 0.5).all()
    # every corner of the box in the steep descending turn: some cannot be held at all
    # (benchmarks/worst_case_trims.py: 60 of 64), and the rudder binds at the worst one
    n = len(corners)
    hold = holding_margin(torch.full((n,), 0.02), torch.full((n,), -0.21), corners)
    assert int((hold.margin >= 0).sum()) == 60
    worst = int(hold.margin.argmin())
    assert hold.margin[worst] < -0.3 and int(hold.channel[worst]) == 2  # dR
    assert hold.beta.abs().max() <= 0.35 + 1e-12
    with pytest.raises(ValueError, match="same number of rows"):
        holding_margin(torch.zeros(2), torch.zeros(3), torch.zeros(2, 6))
