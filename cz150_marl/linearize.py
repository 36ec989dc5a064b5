"""Linearisation of the 6DOF model about a trim, and its zero-order-hold discretisation.

About a trim (:mod:`cz150_marl.trim`) the model x_dot = f(x, delta_cmd, wind_ned, Delta_C) gives

    dx_dot = A dx + B du + B_wind dw + B_dc dDelta_C

with A (16x16), B (16x4), B_wind (16x3, steady NED wind) and B_dc (16x6) as exact Jacobians
(forward-mode autodiff in float64), evaluated at the trim state with psi = 0 and position 0.

``frame="path"`` expresses the position error in the path frame rotating with the reference
heading, e_p = Rz(psi_ref)^T (p - p_ref): then e_p_dot gains -omega_ref x e_p with
omega_ref = [0, 0, psi_dot], i.e. rows x: +psi_dot e_y, y: -psi_dot e_x, and the error
dynamics along a turn are time invariant (what the UIC baseline needs). ``frame="ned"`` is the
plain Jacobian at psi = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import state_derivative
from cz150_marl.trim import Trim

__all__ = ["LinearModel", "linearize", "discretize_zoh"]


@dataclass(frozen=True)
class LinearModel:
    """Continuous (``dt is None``) or discrete linear model about a trim, float64 arrays.

    Attributes:
        A: (16, 16) state matrix. B: (16, 4) command input. B_wind: (16, 3) NED wind input.
        B_dc: (16, 6) Delta_C input. dt: sampling period [s] or None. trim: the trim.
        frame: "path" or "ned" (see the module docstring).
    """

    A: np.ndarray
    B: np.ndarray
    B_wind: np.ndarray
    B_dc: np.ndarray
    trim: Trim
    frame: str
    dt: float | None = None


def linearize(trim: Trim, params: AircraftParams | None = None, frame: str = "path") -> LinearModel:
    """Exact Jacobians of the 6DOF model at a trim (see the module docstring)."""
    if frame not in ("path", "ned"):
        raise ValueError(f"frame must be 'path' or 'ned', got {frame!r}")
    params = params or AircraftParams()
    x0 = torch.tensor(trim.state, dtype=torch.float64)
    u0 = torch.tensor(trim.delta_cmd, dtype=torch.float64)
    w0 = torch.zeros(3, dtype=torch.float64)
    c0 = torch.zeros(6, dtype=torch.float64)

    def f(x: torch.Tensor, u: torch.Tensor, w: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return state_derivative(x, u, params, wind_ned=w, delta_c=c)

    jac = torch.func.jacfwd(f, argnums=(0, 1, 2, 3))(x0, u0, w0, c0)
    a, b, bw, bc = (j.numpy().copy() for j in jac)
    if frame == "path":
        a[0, 1] += trim.psi_dot
        a[1, 0] -= trim.psi_dot
    return LinearModel(A=a, B=b, B_wind=bw, B_dc=bc, trim=trim, frame=frame)


def discretize_zoh(model: LinearModel, dt: float = 0.04) -> LinearModel:
    """Zero-order-hold discretisation at dt [s]: x+ = Ad x + Bd u (all inputs held).

    Uses the block matrix exponential expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]].
    """
    if model.dt is not None:
        raise ValueError("model is already discrete")
    n = model.A.shape[0]
    inputs = np.hstack([model.B, model.B_wind, model.B_dc])
    m = inputs.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = model.A
    big[:n, n:] = inputs
    e = scipy.linalg.expm(big * dt)
    ad, bd = e[:n, :n], e[:n, n:]
    return LinearModel(
        A=ad, B=bd[:, :4], B_wind=bd[:, 4:7], B_dc=bd[:, 7:], trim=model.trim,
        frame=model.frame, dt=dt,
    )
