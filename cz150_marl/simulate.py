"""Open-loop simulation for users and tests: noise-free RK4 with command limits and lags."""

from __future__ import annotations

import numpy as np
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.physics import command_limits, rk4_step

__all__ = ["simulate"]


def _as_tensor(name: str, value, dtype: torch.dtype) -> torch.Tensor:
    if isinstance(value, torch.Tensor):
        t = value.to(dtype)
    else:
        # a copy: the input may be a read-only array (e.g. Trim.state)
        t = torch.tensor(np.array(value, dtype=np.float64), dtype=dtype)
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains non-finite values")
    return t


def simulate(
    x0,
    delta_cmd,
    *,
    wind_ned=None,
    delta_c=None,
    dt: float = 0.04,
    params: AircraftParams | None = None,
    dtype: torch.dtype = torch.float64,
):
    """Integrate the 6DOF model open loop from x0 under a command history.

    Args:
        x0: (16,) or (B, 16) initial state (order of :mod:`cz150_marl.physics.state`).
        delta_cmd: (T, 4) or (B, T, 4) commands [rad, rad, rad, rev/s], held over each step and
            clipped to the command limits before the actuator lags (docs/modelling.md,
            "Aircraft model").
        wind_ned: optional steady wind, (3,) or (B, 3) NED [m/s], constant over the run.
        delta_c: optional Delta_C, (6,), (B, 6) constant, or (T, 6) / (B, T, 6) per step.
        dt: step [s]. params: aircraft parameters. dtype: computation dtype.

    Returns:
        States (T+1, 16) or (B, T+1, 16), the same type as ``delta_cmd`` (numpy array or
        torch tensor), starting with x0.

    Raises:
        ValueError: on wrong shapes, mismatched batch sizes or non-finite inputs.
    """
    params = params or AircraftParams()
    as_numpy = not isinstance(delta_cmd, torch.Tensor)
    x = _as_tensor("x0", x0, dtype)
    u = _as_tensor("delta_cmd", delta_cmd, dtype)
    if u.dim() not in (2, 3) or u.shape[-1] != 4:
        raise ValueError(f"delta_cmd must have shape (T, 4) or (B, T, 4), got {tuple(u.shape)}")
    batched = u.dim() == 3
    if not batched:
        u = u.unsqueeze(0)
    b, steps = u.shape[0], u.shape[1]
    if x.shape[-1] != 16 or x.dim() > 2:
        raise ValueError(f"x0 must have shape (16,) or (B, 16), got {tuple(x.shape)}")
    x = x.reshape(-1, 16)
    if x.shape[0] == 1 and b > 1:
        x = x.expand(b, 16)
    if x.shape[0] != b:
        raise ValueError(f"x0 batch {x.shape[0]} does not match delta_cmd batch {b}")
    wind = None
    if wind_ned is not None:
        wind = _as_tensor("wind_ned", wind_ned, dtype)
        if wind.shape[-1] != 3 or wind.dim() > 2:
            raise ValueError(f"wind_ned must have shape (3,) or (B, 3), got {tuple(wind.shape)}")
        wind = wind.reshape(-1, 3).expand(b, 3)
    dc = None
    if delta_c is not None:
        dc = _as_tensor("delta_c", delta_c, dtype)
        if dc.shape[-1] != 6:
            raise ValueError(f"delta_c must end with 6 entries, got {tuple(dc.shape)}")
        if dc.dim() == 1:
            dc = dc.expand(b, steps, 6)
        elif dc.dim() == 2 and dc.shape[0] == steps and not (batched and dc.shape[0] == b):
            dc = dc.unsqueeze(0).expand(b, steps, 6)
        elif dc.dim() == 2:
            dc = dc.unsqueeze(1).expand(b, steps, 6)
        if dc.shape != (b, steps, 6):
            raise ValueError(f"delta_c shape {tuple(delta_c.shape)} does not fit {b} x {steps}")
    limits = command_limits(params, dtype)
    out = [x]
    for k in range(steps):
        x = rk4_step(x, u[:, k], params, dt, wind_ned=wind,
                     delta_c=None if dc is None else dc[:, k], limits=limits)
        out.append(x)
    traj = torch.stack(out, dim=1)
    if not batched:
        traj = traj[0]
    return traj.numpy() if as_numpy else traj
