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

__all__ = ["Trim", "trim", "TrimError", "HoldingMargin", "holding_margin"]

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


@dataclass(frozen=True)
class HoldingMargin:
    """What :func:`holding_margin` finds for each row (tensors with the rows' leading shape).

    Attributes:
        margin: the best relative command margin over the sideslip grid: the distance of the
            command nearest its limit to that limit, over the command range (0.5 at the range's
            middle, < 0 outside it); -inf where no sideslip gives a converged trim with
            |alpha| <= 0.35 rad.
        channel: index (dE, dA, dR, dT) of the command that binds at the best sideslip.
        beta: the best sideslip [rad].
    """

    margin: torch.Tensor
    channel: torch.Tensor
    beta: torch.Tensor


def holding_margin(kappa: torch.Tensor, gamma: torch.Tensor, delta_c: torch.Tensor,
                   airspeed: float = 21.0, params: AircraftParams | None = None,
                   betas: torch.Tensor | None = None, iterations: int = 60) -> HoldingMargin:
    """Can the aircraft hold the steady segment (kappa, gamma) with its coefficients perturbed
    by a constant Delta_C, and with how much command to spare?

    For each row (kappa (N,), gamma (N,), delta_c (N, 6)) and each sideslip of ``betas``
    (default 15 values in [-0.35, 0.35] rad: a crab is allowed), the seven trim equations of
    the module docstring are solved by batched Newton (float64) for alpha, phi, theta and the
    four commands, starting from the unperturbed trim. A steady trim is necessary, not
    sufficient: a negative margin says no controller can hold the segment for long with that
    Delta_C; a positive one does not make the segment easy (turbulence and manoeuvres need the
    rest of the range). ``benchmarks/worst_case_trims.py`` applies it to the corners of the
    Delta_C box; docs/learning.md, section 5, to the Delta_C the evaluation adversary held.
    """
    from torch.func import jacfwd, vmap

    params = params or AircraftParams()
    f64 = torch.float64
    kappa, gamma = (torch.as_tensor(v, dtype=f64).reshape(-1) for v in (kappa, gamma))
    delta_c = torch.as_tensor(delta_c, dtype=f64).reshape(-1, 6)
    if not kappa.shape == gamma.shape == delta_c.shape[:1]:
        raise ValueError(f"kappa {tuple(kappa.shape)}, gamma {tuple(gamma.shape)} and delta_c "
                         f"{tuple(delta_c.shape)} must have the same number of rows")
    betas = (torch.linspace(-0.35, 0.35, 15, dtype=f64) if betas is None
             else torch.as_tensor(betas, dtype=f64).reshape(-1))
    n, m = int(kappa.shape[0]), int(betas.shape[0])
    lo, hi = (t.to(f64) for t in command_limits(params))
    speed = float(airspeed)

    def residual(z, beta, kap, gam, dc):
        a, phi, th = z[0], z[1], z[2]
        turn = kap * speed * torch.cos(gam)
        zero = torch.zeros_like(a)
        x = torch.stack([zero, zero, zero, speed * torch.cos(a) * torch.cos(beta),
                         speed * torch.sin(beta), speed * torch.sin(a) * torch.cos(beta),
                         phi, th, zero, -torch.sin(th) * turn,
                         torch.sin(phi) * torch.cos(th) * turn,
                         torch.cos(phi) * torch.cos(th) * turn, z[3], z[4], z[5], z[6]])
        xd = state_derivative(x, x[S.ACT], params, delta_c=dc)
        return torch.cat([xd[S.VEL], xd[S.RATES], (xd[2] + speed * torch.sin(gam)).reshape(1)])

    res, jac = vmap(residual), vmap(jacfwd(residual))
    starts = {}
    for k, g in {(float(k), float(g)) for k, g in zip(kappa.tolist(), gamma.tolist(),
                                                       strict=True)}:
        t = trim(k if abs(k) > 1e-9 else 1e-9, g, airspeed=speed, params=params)
        starts[(k, g)] = torch.tensor([t.alpha, t.phi, t.theta, *t.delta_cmd], dtype=f64)
    z0 = torch.stack([starts[(k, g)] for k, g in zip(kappa.tolist(), gamma.tolist(),
                                                     strict=True)])
    rep = lambda t: t.repeat_interleave(m, dim=0)  # noqa: E731  (rows x betas)
    z, kap, gam, dc = rep(z0).clone(), rep(kappa), rep(gamma), rep(delta_c)
    beta = betas.repeat(n)
    step_limit = torch.tensor([0.1] * 6 + [10.0], dtype=f64)
    with torch.no_grad():
        for _ in range(iterations):
            step = torch.linalg.lstsq(jac(z, beta, kap, gam, dc),
                                      -res(z, beta, kap, gam, dc).unsqueeze(-1)).solution
            z = z + torch.maximum(torch.minimum(step.squeeze(-1), step_limit), -step_limit)
        ok = ((res(z, beta, kap, gam, dc).norm(dim=-1) < 1e-7) & (z[:, 0].abs() <= 0.35)
              & torch.isfinite(z).all(-1))
    cmd = z[:, 3:]
    per = torch.minimum(cmd - lo, hi - cmd) / (hi - lo)  # (N m, 4)
    worst, chan = per.min(-1)
    worst = torch.where(ok, worst, torch.tensor(float("-inf"), dtype=f64)).view(n, m)
    best = worst.argmax(-1)
    rows = torch.arange(n)
    return HoldingMargin(margin=worst[rows, best], channel=chan.view(n, m)[rows, best],
                         beta=betas[best])
