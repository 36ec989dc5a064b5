"""Trim solutions (paper III-B): steady coordinated turns, climbs and straight flight.

See docs/modelling.md, "Trims and paths".

A trim (kappa, gamma, V_r) is a steady motion with airspeed V_r, zero wind, sideslip beta = 0,
flight-path angle gamma (gamma > 0 climbs, z_dot = -V_r sin gamma) and turn rate
psi_dot = kappa V_r cos(gamma) (kappa > 0 turns right). The unknowns

    alpha, phi, theta, dE, dA, dR, dT

solve seven equations: v_dot = 0 (3), omega_dot = 0 (3) and z_dot = -V_r sin gamma, with the
body rates fixed by the turn, omega = epsilon^-1 [0, 0, psi_dot], so phi_dot = theta_dot = 0
exactly, and actuator states equal to their commands. They are solved in float64 by
``scipy.optimize.least_squares`` (Levenberg-Marquardt, analytic Jacobian from torch) to a
residual norm below 1e-9, at h = 0 (the density at the field elevation, docs/modelling.md,
"Aircraft model").
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import least_squares

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import body_to_ned, command_limits, specific_force, state_derivative
from cz150_marl.physics import state as S

__all__ = ["Trim", "trim", "TrimError"]

RESIDUAL_TOL = 1e-9


class TrimError(ValueError):
    """Raised when no admissible trim exists for the requested (kappa, gamma, airspeed)."""


@dataclass(frozen=True)
class Trim:
    """A trim point.

    Attributes:
        kappa: horizontal path curvature [1/m] (> 0 turns right).
        gamma: flight-path angle [rad] (> 0 climbs).
        airspeed: V_r [m/s].
        state: (16,) float64 state at the trim (order of :mod:`cz150_marl.physics.state`)
            with x = y = z = psi = 0.
        delta_cmd: (4,) commands [rad, rad, rad, rev/s] (equal to the actuator states).
        residual: Euclidean norm of the seven trim equations at the solution.
        alpha: angle of attack [rad]; beta is 0 by construction.
        psi_dot: turn rate [rad/s] = kappa V_r cos(gamma).
        specific_force: (3,) f_b = F / m at the trim [m/s^2].
        velocity_ned: (3,) inertial velocity in NED at psi = 0 [m/s].
    """

    kappa: float
    gamma: float
    airspeed: float
    state: np.ndarray
    delta_cmd: np.ndarray
    residual: float
    alpha: float
    psi_dot: float
    specific_force: np.ndarray
    velocity_ned: np.ndarray

    @property
    def phi(self) -> float:
        return float(self.state[6])

    @property
    def theta(self) -> float:
        return float(self.state[7])


def _trim_state(z: torch.Tensor, kappa: float, gamma: float, airspeed: float) -> torch.Tensor:
    alpha, phi, theta = z[0], z[1], z[2]
    psi_dot = kappa * airspeed * math.cos(gamma)
    zero = torch.zeros((), dtype=z.dtype)
    return torch.stack(
        [
            zero, zero, zero,
            airspeed * torch.cos(alpha), zero, airspeed * torch.sin(alpha),
            phi, theta, zero,
            -torch.sin(theta) * psi_dot,
            torch.sin(phi) * torch.cos(theta) * psi_dot,
            torch.cos(phi) * torch.cos(theta) * psi_dot,
            z[3], z[4], z[5], z[6],
        ]
    )


def _residuals(
    z: torch.Tensor, kappa: float, gamma: float, airspeed: float, params: AircraftParams
) -> torch.Tensor:
    x = _trim_state(z, kappa, gamma, airspeed)
    xdot = state_derivative(x, x[S.ACT], params)
    climb = xdot[2] + airspeed * math.sin(gamma)
    return torch.cat([xdot[S.VEL], xdot[S.RATES], climb.reshape(1)])


@functools.lru_cache(maxsize=512)
def _solve(kappa: float, gamma: float, airspeed: float, params: AircraftParams) -> Trim:
    def fun(z: np.ndarray) -> np.ndarray:
        return _residuals(torch.from_numpy(z), kappa, gamma, airspeed, params).numpy()

    def jac(z: np.ndarray) -> np.ndarray:
        jz = torch.func.jacfwd(lambda t: _residuals(t, kappa, gamma, airspeed, params))
        return jz(torch.from_numpy(z)).numpy()

    g = params.g
    psi_dot = kappa * airspeed * math.cos(gamma)
    z0 = np.array(
        [0.06, math.atan(airspeed * psi_dot / g), 0.06 + gamma, 0.066, 0.0, 0.0, 106.0]
    )
    sol = least_squares(
        fun, z0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000
    )
    z = sol.x
    residual = float(np.linalg.norm(fun(z)))
    x = _trim_state(torch.from_numpy(z), kappa, gamma, airspeed)
    lo, hi = command_limits(params)
    cmd = x[S.ACT].numpy().copy()
    if not (residual < RESIDUAL_TOL and np.all(np.isfinite(z))):
        raise TrimError(
            f"no trim for kappa={kappa}, gamma={gamma}, airspeed={airspeed}: "
            f"residual {residual:.3e} >= {RESIDUAL_TOL}"
        )
    if np.any(cmd < lo.numpy() - 1e-12) or np.any(cmd > hi.numpy() + 1e-12):
        raise TrimError(
            f"trim for kappa={kappa}, gamma={gamma}, airspeed={airspeed} needs commands "
            f"{np.round(cmd, 4).tolist()} outside the limits [{lo.numpy().round(4).tolist()}, "
            f"{hi.numpy().round(4).tolist()}] (rad, rad, rad, rev/s)"
        )
    if abs(z[0]) > 0.35 or abs(z[1]) > math.radians(60):
        raise TrimError(
            f"trim for kappa={kappa}, gamma={gamma} is outside the model's range "
            f"(alpha={z[0]:.3f} rad, phi={z[1]:.3f} rad)"
        )
    xn = x.numpy().copy()
    xn.setflags(write=False)
    cmd.setflags(write=False)
    f_b = specific_force(x, params).numpy().copy()
    v_ned = body_to_ned(x[S.EULER], x[S.VEL]).numpy().copy()
    for arr in (f_b, v_ned):
        arr.setflags(write=False)
    return Trim(
        kappa=kappa,
        gamma=gamma,
        airspeed=airspeed,
        state=xn,
        delta_cmd=cmd,
        residual=residual,
        alpha=float(z[0]),
        psi_dot=psi_dot,
        specific_force=f_b,
        velocity_ned=v_ned,
    )


def trim(
    kappa: float, gamma: float, airspeed: float = 21.0, params: AircraftParams | None = None
) -> Trim:
    """Solve (or fetch from the cache) the trim for curvature kappa and flight-path angle gamma.

    Args:
        kappa: horizontal curvature [1/m], > 0 turns right.
        gamma: flight-path angle [rad], > 0 climbs.
        airspeed: V_r [m/s].
        params: aircraft parameters (default :class:`AircraftParams`).

    Returns:
        The :class:`Trim`.

    Raises:
        TrimError: (a ValueError) for non-finite inputs, a residual above 1e-9, or a trim whose
            commands fall outside the command limits (docs/modelling.md, "Aircraft model").
    """
    params = params or AircraftParams()
    values = (kappa, gamma, airspeed)
    if not all(isinstance(v, (int, float, np.floating, np.integer)) for v in values):
        raise TrimError(f"kappa, gamma, airspeed must be real numbers, got {values}")
    if not all(math.isfinite(float(v)) for v in values):
        raise TrimError(f"kappa, gamma, airspeed must be finite, got {values}")
    if airspeed <= 0:
        raise TrimError(f"airspeed must be positive, got {airspeed}")
    if abs(gamma) >= math.pi / 2 or abs(kappa) * 1.0 > 1.0:
        raise TrimError(f"(kappa={kappa}, gamma={gamma}) is outside what a trim can reach")
    return _solve(float(kappa), float(gamma), float(airspeed), params)
