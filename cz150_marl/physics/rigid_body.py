"""Rigid-body equations of motion of the paper (section II-C), exactly as printed.

    p_dot     = R_Ib(Theta) v
    Theta_dot = epsilon(phi, theta) omega
    v_dot     = v x omega + R_Ib^T [0, 0, g] + F / m
    omega_dot = J^-1 (J omega x omega + M)

with J = [[Jxx, 0, -Jxz], [0, Jyy, 0], [-Jxz, 0, Jzz]].
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import AircraftParams


def translational_acceleration(
    v: torch.Tensor, omega: torch.Tensor, euler: torch.Tensor, force: torch.Tensor,
    params: AircraftParams,
) -> torch.Tensor:
    """v_dot (..., 3) [m/s^2] in body axes: v x omega + gravity in body axes + F / m."""
    u, vv, w = v.unbind(-1)
    p, q, r = omega.unbind(-1)
    phi, theta, _ = euler.unbind(-1)
    fx, fy, fz = force.unbind(-1)
    g, inv_m = params.g, 1.0 / params.mass
    ct = torch.cos(theta)
    udot = vv * r - w * q - g * torch.sin(theta) + fx * inv_m
    vdot = w * p - u * r + g * torch.sin(phi) * ct + fy * inv_m
    wdot = u * q - vv * p + g * torch.cos(phi) * ct + fz * inv_m
    return torch.stack((udot, vdot, wdot), dim=-1)


def angular_acceleration(
    omega: torch.Tensor, moment: torch.Tensor, params: AircraftParams
) -> torch.Tensor:
    """omega_dot (..., 3) [rad/s^2] = J^-1 (J omega x omega + M)."""
    p, q, r = omega.unbind(-1)
    ml, mm, mn = moment.unbind(-1)
    jxx, jyy, jzz, jxz = params.jxx, params.jyy, params.jzz, params.jxz
    # h = J omega
    hx = jxx * p - jxz * r
    hy = jyy * q
    hz = jzz * r - jxz * p
    # h x omega + M
    tx = hy * r - hz * q + ml
    ty = hz * p - hx * r + mm
    tz = hx * q - hy * p + mn
    gam = jxx * jzz - jxz * jxz
    pdot = (jzz * tx + jxz * tz) / gam
    qdot = ty / jyy
    rdot = (jxz * tx + jxx * tz) / gam
    return torch.stack((pdot, qdot, rdot), dim=-1)
