"""The assembled 6DOF model: state derivative, specific force and the RK4 step.

Data flow (one module per concern): air data (:mod:`.airdata`) -> aerodynamic coefficients +
Delta_C (:mod:`.aerodynamics`) -> body loads -> rigid-body derivatives (:mod:`.rigid_body`) and
actuator lags (:mod:`.actuators`) -> classical RK4 at dt (this module).

All functions are pure and batched over any leading dimensions ``...``; disturbances enter as
inputs: ``wind_ned`` (..., 3) is the steady wind in NED [m/s] and ``gust_body`` (..., 3) the
turbulence velocity in body axes [m/s]; the air-relative velocity is
``v_r = v - R_Ib^T wind_ned - gust_body``. Commands, wind and Delta_C are held constant over a
step (docs/modelling.md, "Aircraft model" and "Disturbances").
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import state as S
from cz150_marl.physics.actuators import actuator_rates, clip_command
from cz150_marl.physics.aerodynamics import aero_coefficients, body_loads
from cz150_marl.physics.airdata import air_data, body_to_ned, euler_rates, ned_to_body
from cz150_marl.physics.atmosphere import air_density
from cz150_marl.physics.rigid_body import angular_acceleration, translational_acceleration


def relative_velocity(
    x: torch.Tensor, wind_ned: torch.Tensor | None = None, gust_body: torch.Tensor | None = None
) -> torch.Tensor:
    """Air-relative body velocity v_r (..., 3) = v - R_Ib^T wind_ned - gust_body [m/s]."""
    v_rel = x[..., S.VEL]
    if wind_ned is not None:
        v_rel = v_rel - ned_to_body(x[..., S.EULER], wind_ned)
    if gust_body is not None:
        v_rel = v_rel - gust_body
    return v_rel


def loads(
    x: torch.Tensor,
    params: AircraftParams,
    wind_ned: torch.Tensor | None = None,
    gust_body: torch.Tensor | None = None,
    delta_c: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Body force F (..., 3) [N], moment M (..., 3) [N m] and airspeed V_r (...) [m/s] at x."""
    v_rel = relative_velocity(x, wind_ned, gust_body)
    airspeed, alpha, beta = air_data(v_rel)
    coeffs = aero_coefficients(
        airspeed, alpha, beta, x[..., S.RATES], x[..., S.ACT], params, delta_c
    )
    qbar = 0.5 * air_density(-x[..., 2], params) * airspeed * airspeed
    force, moment = body_loads(coeffs, qbar, params)
    return force, moment, airspeed


def specific_force(
    x: torch.Tensor,
    params: AircraftParams,
    wind_ned: torch.Tensor | None = None,
    gust_body: torch.Tensor | None = None,
    delta_c: torch.Tensor | None = None,
) -> torch.Tensor:
    """Specific force f_b = F / m (..., 3) [m/s^2] in body axes (what accelerometers sense)."""
    force, _, _ = loads(x, params, wind_ned, gust_body, delta_c)
    return force / params.mass


def state_derivative(
    x: torch.Tensor,
    delta_cmd: torch.Tensor,
    params: AircraftParams,
    wind_ned: torch.Tensor | None = None,
    gust_body: torch.Tensor | None = None,
    delta_c: torch.Tensor | None = None,
) -> torch.Tensor:
    """x_dot (..., 16) of the 6DOF model (state order of :mod:`cz150_marl.physics.state`).

    Args:
        x: (..., 16) state.
        delta_cmd: (..., 4) actuator commands [rad, rad, rad, rev/s] (not clipped here).
        params: aircraft parameters.
        wind_ned, gust_body, delta_c: optional disturbances, see the module docstring.
    """
    force, moment, _ = loads(x, params, wind_ned, gust_body, delta_c)
    v, euler, omega = x[..., S.VEL], x[..., S.EULER], x[..., S.RATES]
    return torch.cat(
        (
            body_to_ned(euler, v),
            translational_acceleration(v, omega, euler, force, params),
            euler_rates(euler, omega),
            angular_acceleration(omega, moment, params),
            actuator_rates(x[..., S.ACT], delta_cmd, params),
        ),
        dim=-1,
    )


def rk4_step(
    x: torch.Tensor,
    delta_cmd: torch.Tensor,
    params: AircraftParams,
    dt: float,
    wind_ned: torch.Tensor | None = None,
    gust_body: torch.Tensor | None = None,
    delta_c: torch.Tensor | None = None,
    limits: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """One classical RK4 step of length dt [s] with inputs held over the step.

    Args:
        x: (..., 16) state at t_k.
        delta_cmd: (..., 4) command; clipped to ``limits = (delta_min, delta_max)`` first when
            given (docs/modelling.md, "Aircraft model"), then held.
        params: aircraft parameters.
        dt: step [s] (0.04 in the paper).
        wind_ned, gust_body, delta_c: disturbances held over the step.
        limits: optional command limits, each (4,).

    Returns:
        (..., 16) state at t_k + dt.
    """
    if limits is not None:
        delta_cmd = clip_command(delta_cmd, limits[0], limits[1])

    def f(xs: torch.Tensor) -> torch.Tensor:
        return state_derivative(xs, delta_cmd, params, wind_ned, gust_body, delta_c)

    k1 = f(x)
    k2 = f(x + (0.5 * dt) * k1)
    k3 = f(x + (0.5 * dt) * k2)
    k4 = f(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
