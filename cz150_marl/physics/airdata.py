"""Kinematics and air data: rotations, Euler rates, airspeed, angle of attack, sideslip.

Conventions: R_Ib rotates body-frame vectors into the NED inertial frame (3-2-1 Euler angles
phi, theta, psi); wind velocities are given in NED (steady wind) or body axes (gusts).
Everything is written componentwise so that it runs fast eagerly and fuses under
``torch.compile``; every function broadcasts over leading dimensions.
"""

from __future__ import annotations

import torch


def body_to_ned(euler: torch.Tensor, vec_body: torch.Tensor) -> torch.Tensor:
    """Rotate body-axis vectors into NED: ``R_Ib(euler) @ vec``.

    Args:
        euler: (..., 3) [phi, theta, psi] in rad.
        vec_body: (..., 3) vector in body axes.

    Returns:
        (..., 3) the vector in NED.
    """
    phi, theta, psi = euler.unbind(-1)
    a, b, c = vec_body.unbind(-1)
    sf, cf = torch.sin(phi), torch.cos(phi)
    st, ct = torch.sin(theta), torch.cos(theta)
    ss, cs = torch.sin(psi), torch.cos(psi)
    x = ct * cs * a + (sf * st * cs - cf * ss) * b + (cf * st * cs + sf * ss) * c
    y = ct * ss * a + (sf * st * ss + cf * cs) * b + (cf * st * ss - sf * cs) * c
    z = -st * a + sf * ct * b + cf * ct * c
    return torch.stack((x, y, z), dim=-1)


def ned_to_body(euler: torch.Tensor, vec_ned: torch.Tensor) -> torch.Tensor:
    """Rotate NED vectors into body axes: ``R_Ib(euler)^T @ vec``.

    Args:
        euler: (..., 3) [phi, theta, psi] in rad.
        vec_ned: (..., 3) vector in NED.

    Returns:
        (..., 3) the vector in body axes.
    """
    phi, theta, psi = euler.unbind(-1)
    a, b, c = vec_ned.unbind(-1)
    sf, cf = torch.sin(phi), torch.cos(phi)
    st, ct = torch.sin(theta), torch.cos(theta)
    ss, cs = torch.sin(psi), torch.cos(psi)
    x = ct * cs * a + ct * ss * b - st * c
    y = (sf * st * cs - cf * ss) * a + (sf * st * ss + cf * cs) * b + sf * ct * c
    z = (cf * st * cs + sf * ss) * a + (cf * st * ss - sf * cs) * b + cf * ct * c
    return torch.stack((x, y, z), dim=-1)


def euler_rates(euler: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """Euler angle rates ``epsilon(phi, theta) @ omega``.

    Args:
        euler: (..., 3) [phi, theta, psi] in rad.
        omega: (..., 3) body rates [p, q, r] in rad/s.

    Returns:
        (..., 3) [phi_dot, theta_dot, psi_dot] in rad/s (singular at theta = +-90 deg).
    """
    phi, theta, _ = euler.unbind(-1)
    p, q, r = omega.unbind(-1)
    sf, cf = torch.sin(phi), torch.cos(phi)
    ct = torch.cos(theta)
    qr = q * sf + r * cf
    return torch.stack((p + qr * torch.tan(theta), q * cf - r * sf, qr / ct), dim=-1)


def air_data(v_rel: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Airspeed, angle of attack and sideslip from the air-relative body velocity.

    Args:
        v_rel: (..., 3) [u_r, v_r, w_r] = v - R_Ib^T v_w in m/s.

    Returns:
        (V_r, alpha, beta): airspeed [m/s], alpha = atan2(w_r, u_r) [rad] (the paper's
        arctan(w_r / u_r), quadrant-safe), beta = arcsin(v_r / V_r) [rad].
    """
    ur, vr, wr = v_rel.unbind(-1)
    airspeed = torch.sqrt(ur * ur + vr * vr + wr * wr)
    alpha = torch.atan2(wr, ur)
    beta = torch.asin(torch.clamp(vr / airspeed, -1.0, 1.0))
    return airspeed, alpha, beta
