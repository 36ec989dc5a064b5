"""Linearisation about a trim and its zero-order-hold discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import torch

from cz150_marl import discretize_zoh, linearize, simulate
from cz150_marl.aircraft import AircraftParams
from cz150_marl.linearize import LinearModel
from cz150_marl.physics import state_derivative
from cz150_marl.trim import trim

F64 = torch.float64
PARAMS = AircraftParams()
DT = 0.04


@pytest.mark.parametrize("frame", ["path", "ned"])
def test_shapes(frame):
    tr = trim(0.012, 0.11)
    m = linearize(tr, frame=frame)
    assert m.A.shape == (16, 16) and m.B.shape == (16, 4)
    assert m.B_wind.shape == (16, 3) and m.B_dc.shape == (16, 6)
    assert m.dt is None and m.frame == frame and m.trim is tr
    d = discretize_zoh(m, DT)
    assert d.A.shape == (16, 16) and d.B.shape == (16, 4)
    assert d.B_wind.shape == (16, 3) and d.B_dc.shape == (16, 6)
    assert d.dt == DT and d.frame == frame
    for arr in (m.A, m.B, m.B_wind, m.B_dc, d.A, d.B, d.B_wind, d.B_dc):
        assert arr.dtype == np.float64 and np.all(np.isfinite(arr))


def test_jacobians_match_central_differences():
    """Forward-mode Jacobians against central differences of state_derivative (float64)."""
    tr = trim(-0.02, -0.11)
    m = linearize(tr, frame="ned")
    x0 = torch.tensor(tr.state, dtype=F64)
    u0 = torch.tensor(tr.delta_cmd, dtype=F64)
    w0 = torch.zeros(3, dtype=F64)
    c0 = torch.zeros(6, dtype=F64)

    def fd(which: int, n: int, h: float) -> np.ndarray:
        eye = torch.eye(n, dtype=F64) * h
        args_p = [x0.expand(n, 16), u0.expand(n, 4), w0.expand(n, 3), c0.expand(n, 6)]
        args_m = list(args_p)
        args_p[which] = args_p[which] + eye
        args_m[which] = args_m[which] - eye
        fp = state_derivative(args_p[0], args_p[1], PARAMS, wind_ned=args_p[2], delta_c=args_p[3])
        fm = state_derivative(args_m[0], args_m[1], PARAMS, wind_ned=args_m[2], delta_c=args_m[3])
        return ((fp - fm) / (2 * h)).T.numpy()

    np.testing.assert_allclose(m.A, fd(0, 16, 1e-6), atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(m.B, fd(1, 4, 1e-6), atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(m.B_wind, fd(2, 3, 1e-6), atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(m.B_dc, fd(3, 6, 1e-6), atol=1e-6, rtol=1e-6)


def test_actuator_rows_are_the_lags():
    m = linearize(trim(0.0, 0.0), frame="ned")
    tau = np.array([0.071, 0.083, 0.071, 0.082])
    np.testing.assert_allclose(m.A[12:16, 12:16], -np.diag(1 / tau), rtol=1e-14)
    np.testing.assert_allclose(m.B[12:16], np.diag(1 / tau), rtol=1e-14)
    assert np.all(m.B[:12] == 0.0)  # commands act only through the actuator states
    assert np.all(m.B_dc[12:] == 0.0) and np.all(m.B_dc[:3] == 0.0)


def _perturbed_response(tr, eps: float, steps: int = 5):
    dx = eps * np.array([0, 0, 10.0, 10.0, -3.0, 5.0, 1.0, -0.5, 0.8, 1.0, 1.0, -1.0,
                         0.5, -0.5, 0.5, 100.0])
    du = eps * np.array([1.0, -1.0, 1.0, 100.0])
    u = np.tile(tr.delta_cmd, (steps, 1))
    nominal = simulate(tr.state, u, dt=DT)
    perturbed = simulate(tr.state + dx, u + du, dt=DT)
    return dx, du, perturbed - nominal


def test_discrete_model_matches_nonlinear_response_to_second_order():
    """Along straight flight the model is invariant in x, y and psi, so the ZOH model predicts
    the deviation from the nominal trim trajectory; the mismatch is O(eps^2)."""
    tr = trim(0.0, 0.0)
    d = discretize_zoh(linearize(tr, frame="ned"), DT)
    errs = []
    for eps in (1e-2, 5e-3):
        dx, du, dev = _perturbed_response(tr, eps)
        lin = [dx]
        for _ in range(dev.shape[0] - 1):
            lin.append(d.A @ lin[-1] + d.B @ du)
        err = np.abs(dev - np.array(lin)).max()
        assert err < 0.01 * np.abs(dev).max()
        errs.append(err)
    # Second order: halving the perturbation divides the mismatch by ~4.
    assert 3.5 < errs[0] / errs[1] < 4.5, errs


def test_path_frame_adds_turn_rate_couplings():
    tr = trim(0.02, 0.11)
    a_path, a_ned = linearize(tr, frame="path").A, linearize(tr, frame="ned").A
    diff = a_path - a_ned
    assert diff[0, 1] == pytest.approx(tr.psi_dot, rel=1e-15)
    assert diff[1, 0] == pytest.approx(-tr.psi_dot, rel=1e-15)
    diff[0, 1] = diff[1, 0] = 0.0
    assert np.all(diff == 0.0)
    # Straight flight: both frames coincide.
    level = trim(0.0, 0.0)
    np.testing.assert_array_equal(linearize(level, frame="path").A,
                                  linearize(level, frame="ned").A)


def test_path_frame_model_predicts_path_frame_error_in_a_turn():
    """In a steady right turn, an aircraft offset by e0 flies a translated circle, so its NED
    error p - p_ref stays e0 while the path-frame error Rz(psi_ref)^T e0 rotates at -psi_dot;
    the path-frame linear model predicts exactly that (and a heading/velocity perturbation to
    second order)."""
    tr = trim(0.02, 0.0)
    d = discretize_zoh(linearize(tr, frame="path"), DT)
    steps = 10
    u = np.tile(tr.delta_cmd, (steps, 1))
    nominal = simulate(tr.state, u, dt=DT)
    t = DT * np.arange(steps + 1)

    def path_error(traj: np.ndarray) -> np.ndarray:
        e = traj - nominal
        psi_ref = tr.psi_dot * t
        c, s = np.cos(psi_ref), np.sin(psi_ref)
        out = e.copy()
        out[:, 0] = c * e[:, 0] + s * e[:, 1]
        out[:, 1] = -s * e[:, 0] + c * e[:, 1]
        return out

    # Pure horizontal offset: the response is exact (no density change, no dynamics).
    dx = np.zeros(16)
    dx[0:2] = [3.0, -2.0]
    ep = path_error(simulate(tr.state + dx, u, dt=DT))
    lin = [dx]
    for _ in range(steps):
        lin.append(d.A @ lin[-1])
    np.testing.assert_allclose(ep, np.array(lin), atol=1e-8)
    # ... which is a rotation at -psi_dot: e_x' = +psi_dot e_y, e_y' = -psi_dot e_x.
    ang = -tr.psi_dot * t[-1]
    expected = [math.cos(ang) * 3.0 + math.sin(ang) * 2.0,
                math.sin(ang) * 3.0 - math.cos(ang) * 2.0]
    np.testing.assert_allclose(ep[-1, 0:2], expected, atol=1e-8)
    # The plain NED model would leave the path-frame error constant: clearly wrong here.
    assert np.abs(ep[-1, 0:2] - dx[0:2]).max() > 0.1
    # A heading + speed perturbation: second-order agreement.
    errs = []
    for eps in (1e-2, 5e-3):
        dx = np.zeros(16)
        dx[[3, 8, 0]] = [10 * eps, eps, 10 * eps]
        ep = path_error(simulate(tr.state + dx, u, dt=DT))
        lin = [dx]
        for _ in range(steps):
            lin.append(d.A @ lin[-1])
        errs.append(np.abs(ep - np.array(lin)).max())
        assert errs[-1] < 0.01 * np.abs(ep).max()
    assert 3.5 < errs[0] / errs[1] < 4.5, errs


def _dummy_model(a: np.ndarray, b: np.ndarray) -> LinearModel:
    n = a.shape[0]
    bb = np.zeros((n, 4))
    bb[:, : b.shape[1]] = b
    return LinearModel(A=a, B=bb, B_wind=np.zeros((n, 3)), B_dc=np.zeros((n, 6)),
                       trim=trim(0.0, 0.0), frame="ned")


@pytest.mark.parametrize("a", [-2.5, 0.7])
def test_zoh_of_scalar_system(a):
    """x' = a x + b u: Ad = e^(a dt), Bd = b (e^(a dt) - 1) / a."""
    b, dt = 1.7, 0.04
    d = discretize_zoh(_dummy_model(np.array([[a]]), np.array([[b]])), dt)
    assert d.A[0, 0] == pytest.approx(math.exp(a * dt), rel=1e-14)
    assert d.B[0, 0] == pytest.approx(b * math.expm1(a * dt) / a, rel=1e-12)
    assert np.all(d.B[0, 1:] == 0.0) and np.all(d.B_wind == 0.0) and np.all(d.B_dc == 0.0)


def test_zoh_of_double_integrator():
    """x'' = u: Ad = [[1, dt], [0, 1]], Bd = [dt^2 / 2, dt]."""
    dt = 0.1
    d = discretize_zoh(_dummy_model(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
                       dt)
    np.testing.assert_allclose(d.A, [[1.0, dt], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(d.B[:, 0], [dt**2 / 2, dt], atol=1e-15)


def test_zoh_splits_inputs_consistently():
    """Each input block of the discrete model equals the ZOH of that block alone."""
    m = linearize(trim(0.012, 0.0), frame="path")
    d = discretize_zoh(m, DT)
    for b_cont, b_disc in ((m.B, d.B), (m.B_wind, d.B_wind), (m.B_dc, d.B_dc)):
        n, k = b_cont.shape
        big = np.zeros((n + k, n + k))
        big[:n, :n], big[:n, n:] = m.A, b_cont
        e = scipy.linalg.expm(big * DT)
        np.testing.assert_allclose(b_disc, e[:n, n:], atol=1e-13)
        np.testing.assert_allclose(d.A, e[:n, :n], atol=1e-13)


def test_discretize_twice_and_bad_frame_raise():
    m = linearize(trim(0.0, 0.0))
    with pytest.raises(ValueError):
        discretize_zoh(discretize_zoh(m))
    with pytest.raises(ValueError, match="frame"):
        linearize(trim(0.0, 0.0), frame="body")
