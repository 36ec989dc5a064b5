"""Aerodynamic coefficients (paper appendix, with the propeller centring) and body loads.

The propeller centring is explained in docs/modelling.md, "Aircraft model".

Body axes: X forward, Y right, Z down; L roll, M pitch, N yaw moments (right-hand about x, y, z).
The adversary's / stochastic perturbation Delta_C (..., 6), order X, Y, Z, L, M, N, is added to
the total coefficients.
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import AircraftParams


def aero_coefficients(
    airspeed: torch.Tensor,
    alpha: torch.Tensor,
    beta: torch.Tensor,
    omega: torch.Tensor,
    delta: torch.Tensor,
    params: AircraftParams,
    delta_c: torch.Tensor | None = None,
) -> torch.Tensor:
    """Force and moment coefficients C_X, C_Y, C_Z, C_L, C_M, C_N.

    Args:
        airspeed: (...) V_r [m/s].
        alpha, beta: (...) angle of attack and sideslip [rad].
        omega: (..., 3) body rates [p, q, r] [rad/s].
        delta: (..., 4) actuator states [dE, dA, dR] [rad] and dT [rev/s].
        params: aircraft parameters.
        delta_c: optional (..., 6) additive perturbation of the six coefficients.

    Returns:
        (..., 6) coefficients. The propeller term uses the inverse advance ratio
        J = dT D_prop / V_r centred as Jc = J - J0 (J0 = 0 is the printed formula; see
        docs/modelling.md, "Aircraft model").
    """
    a = params.aero
    p, q, r = omega.unbind(-1)
    de, da, dr, dt = delta.unbind(-1)
    inv_2v = 0.5 / airspeed
    p_hat = p * params.span * inv_2v
    q_hat = q * params.cbar * inv_2v
    r_hat = r * params.span * inv_2v
    jc = dt * params.d_prop / airspeed - params.j0
    cx = a.cx_alpha2 * alpha * alpha + a.cx_j * jc + a.cx_j2 * jc * jc + a.cx_de_alpha * de * alpha
    cx = cx + a.cx_0
    cy = a.cy_beta * beta + a.cy_p * p_hat + a.cy_r * r_hat + a.cy_da * da + a.cy_dr * dr + a.cy_0
    cz = a.cz_alpha * alpha + a.cz_q * q_hat + a.cz_de * de + a.cz_0
    cl = a.cl_beta * beta + a.cl_p * p_hat + a.cl_r * r_hat + a.cl_da * da + a.cl_0
    cm = (
        a.cm_alpha * alpha
        + a.cm_alpha3 * alpha * alpha * alpha
        + a.cm_q * q_hat
        + a.cm_de * de
        + a.cm_q_de * q_hat * de
        + a.cm_0
    )
    cn = a.cn_beta * beta + a.cn_p * p_hat + a.cn_r * r_hat + a.cn_da * da + a.cn_dr * dr + a.cn_0
    coeffs = torch.stack((cx, cy, cz, cl, cm, cn), dim=-1)
    if delta_c is not None:
        coeffs = coeffs + delta_c
    return coeffs


def body_loads(
    coeffs: torch.Tensor, qbar: torch.Tensor, params: AircraftParams
) -> tuple[torch.Tensor, torch.Tensor]:
    """Body-axis force F [N] and moment M [N m] from the six coefficients.

    Args:
        coeffs: (..., 6) [C_X, C_Y, C_Z, C_L, C_M, C_N].
        qbar: (...) dynamic pressure 0.5 rho V_r^2 [Pa].
        params: aircraft parameters (S, b, cbar).

    Returns:
        F (..., 3) = qbar S [C_X, C_Y, C_Z]; M (..., 3) = qbar S [b C_L, cbar C_M, b C_N].
    """
    qs = (qbar * params.area).unsqueeze(-1)
    scale = coeffs.new_tensor([params.span, params.cbar, params.span])
    return qs * coeffs[..., :3], qs * coeffs[..., 3:] * scale
