"""Actuators (paper appendix): PWM maps, their inverses, command limits, first-order lags.

The PWM and command limits are explained in docs/modelling.md, "Aircraft model".

Channel order is (E, A, R, T). Surface PWM is in centred microseconds, throttle PWM normalised to
[0, 1]; commands are rad (surfaces) and rev/s (motor speed).
"""

from __future__ import annotations

import math

import torch

from cz150_marl.aircraft import AircraftParams

_DEG = math.pi / 180.0


def _channel_map(coeffs: tuple[float, ...], pwm: torch.Tensor, surface: bool) -> torch.Tensor:
    if surface:
        c0, c1, c2, c3 = coeffs
        return _DEG * (((c3 * pwm + c2) * pwm + c1) * pwm + c0)
    c0, c1 = coeffs
    return (c1 * pwm + c0) / 60.0


def pwm_to_command(pwm: torch.Tensor, params: AircraftParams) -> torch.Tensor:
    """Map PWM (..., 4) to commands (..., 4): rad for E, A, R (cubic), rev/s for T (linear)."""
    coeffs = params.actuators.pwm_coeffs
    return torch.stack(
        [_channel_map(coeffs[i], pwm[..., i], i < 3) for i in range(4)], dim=-1
    )


def command_limits(
    params: AircraftParams, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"
) -> tuple[torch.Tensor, torch.Tensor]:
    """delta_min, delta_max (4,) each: images of the PWM limits under the maps, sorted per channel.

    The aileron map is decreasing, so its maximum deflection comes from the minimum PWM.
    """
    lims = torch.tensor(params.actuators.pwm_limits, dtype=torch.float64)  # (4, 2)
    img = torch.stack([pwm_to_command(lims[:, 0], params), pwm_to_command(lims[:, 1], params)])
    lo, hi = img.min(dim=0).values, img.max(dim=0).values
    return lo.to(dtype=dtype, device=device), hi.to(dtype=dtype, device=device)


def command_to_pwm(delta_cmd: torch.Tensor, params: AircraftParams, iters: int = 60
                   ) -> torch.Tensor:
    """Invert the PWM maps: commands (..., 4) -> PWM (..., 4), inside the PWM limits.

    Commands outside [delta_min, delta_max] map to the nearest PWM limit. The surface maps are
    monotone inside the limits (docs/modelling.md, "Aircraft model"), so bisection converges
    to the unique root (60 halvings of an 800 us interval: below 1e-15 us).
    """
    out = []
    coeffs = params.actuators.pwm_coeffs
    for i, (lo_pwm, hi_pwm) in enumerate(params.actuators.pwm_limits):
        target = delta_cmd[..., i]
        if i == 3:
            c0, c1 = coeffs[3]
            out.append(torch.clamp((60.0 * target - c0) / c1, lo_pwm, hi_pwm))
            continue
        lo = torch.full_like(target, lo_pwm)
        hi = torch.full_like(target, hi_pwm)
        increasing = _channel_map(coeffs[i], hi, True) > _channel_map(coeffs[i], lo, True)
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            above = (_channel_map(coeffs[i], mid, True) > target) == increasing
            hi = torch.where(above, mid, hi)
            lo = torch.where(above, lo, mid)
        out.append(0.5 * (lo + hi))
    return torch.stack(out, dim=-1)


def clip_command(
    delta_cmd: torch.Tensor, delta_min: torch.Tensor, delta_max: torch.Tensor
) -> torch.Tensor:
    """Clip commands (..., 4) to the limits, before the actuator lag (docs/modelling.md)."""
    return torch.minimum(torch.maximum(delta_cmd, delta_min), delta_max)


def actuator_rates(
    delta: torch.Tensor, delta_cmd: torch.Tensor, params: AircraftParams
) -> torch.Tensor:
    """First-order lags: delta_dot (..., 4) = (delta_cmd - delta) / tau per channel."""
    inv_tau = delta.new_tensor([1.0 / t for t in params.actuators.tau])
    return (delta_cmd - delta) * inv_tau
