"""Aerodynamic uncertainty process Delta_C (paper III-A/C, SPEC 6).

Delta_C_0 = 0 and, each step,

    rate_k    = nu_minus + (a_k + 1) / 2 (nu_plus - nu_minus),   a_k in [-1, 1]^6 (clipped)
    Delta_C_k = clip(Delta_C_{k-1} + rate_k, Delta_minus, Delta_plus)

so both the amplitude box and the rate box always hold. The adversary chooses a_k; the
``stochastic`` mode draws a_k i.i.d. uniform on [-1, 1]^6; ``none`` keeps Delta_C = 0.
Order of the six entries: X, Y, Z, L, M, N.
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import UncertaintyBounds

MODES = ("adversarial", "stochastic", "none")


class UncertaintyProcess:
    """Bounds as tensors plus the pure update.

    Args:
        bounds: amplitude and rate bounds. mode: one of ``MODES``. dtype, device: tensors.
    """

    def __init__(self, bounds: UncertaintyBounds, mode: str = "adversarial",
                 dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu") -> None:
        if mode not in MODES:
            raise ValueError(f"uncertainty mode must be one of {MODES}, got {mode!r}")
        self.mode = mode

        def t(v: tuple[float, ...]) -> torch.Tensor:
            return torch.tensor(v, dtype=dtype, device=device)

        self.delta_min, self.delta_max = t(bounds.delta_min), t(bounds.delta_max)
        self.rate_min, self.rate_max = t(bounds.rate_min), t(bounds.rate_max)

    def rate(self, action: torch.Tensor) -> torch.Tensor:
        """Affine map of a (..., 6) in [-1, 1] (clipped) onto [nu_minus, nu_plus]."""
        a = action.clamp(-1.0, 1.0)
        return self.rate_min + 0.5 * (a + 1.0) * (self.rate_max - self.rate_min)

    def step(self, delta_c: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Delta_C_k (..., 6) from Delta_C_{k-1} and the action a_k (..., 6)."""
        if self.mode == "none":
            return torch.zeros_like(delta_c)
        new = delta_c + self.rate(action)
        return torch.minimum(torch.maximum(new, self.delta_min), self.delta_max)

    def normalise(self, delta_c: torch.Tensor) -> torch.Tensor:
        """Delta_C scaled to [-1, 1] by the amplitude box (for observations)."""
        mid = 0.5 * (self.delta_max + self.delta_min)
        half = 0.5 * (self.delta_max - self.delta_min)
        return (delta_c - mid) / half
