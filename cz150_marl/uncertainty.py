"""Aerodynamic uncertainty process Delta_C (paper III-A/C; docs/modelling.md, "Coefficient
process").

The amplitude bounds Delta_minus <= Delta_C <= Delta_plus and the rate bounds nu_minus, nu_plus
come from the aircraft's system identification. The rate bounds are **per second**, so the
per-step change is bounded by nu * dt (the authors' own generator does this). Each step the
feasible interval per channel is

    lo_k = max(Delta_C_{k-1} + nu_minus dt, Delta_minus)
    hi_k = min(Delta_C_{k-1} + nu_plus  dt, Delta_plus)

and an action a_k in [-1, 1]^6 (clipped; NaN counts as 0) maps affinely onto it:

    Delta_C_k = lo_k + (a_k + 1) / 2 (hi_k - lo_k)

so both boxes hold for any action, and every action value stays useful at a bound (no dead
zone from clipping). The adversary chooses a_k; the ``stochastic`` mode draws a_k i.i.d. uniform
on [-1, 1]^6, i.e. Delta_C_k uniform on [lo_k, hi_k]; ``none`` keeps Delta_C = 0. Delta_C_0 is
drawn uniform in the amplitude box from the episode's seed (:meth:`UncertaintyProcess.initial`).

``rate_per="step"`` (``aircraft.uncertainty.rate_per=step``) reads the rate bounds per 0.04 s
step instead: a much harsher game in which Delta_C is nearly white noise at full amplitude.
Order of the six entries: X, Y, Z, L, M, N.
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import UncertaintyBounds

MODES = ("adversarial", "stochastic", "none")


class UncertaintyProcess:
    """Bounds as tensors plus the pure update.

    Args:
        bounds: amplitude and rate bounds (``bounds.rate_per`` says per second or per step).
        mode: one of ``MODES``. dtype, device: tensors.
        dt: control step [s]; the per-step rate box is nu * dt (nu itself with
            ``rate_per="step"``).

    Attributes:
        delta_min, delta_max: amplitude box (6,). step_min, step_max: per-step change box (6,).
    """

    def __init__(self, bounds: UncertaintyBounds, mode: str = "adversarial",
                 dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu",
                 dt: float = 0.04) -> None:
        if mode not in MODES:
            raise ValueError(f"uncertainty mode must be one of {MODES}, got {mode!r}")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        self.mode = mode
        self.rate_per = bounds.rate_per
        self.initial_zero = bounds.initial == "zero"
        scale = dt if bounds.rate_per == "second" else 1.0

        def t(v: tuple[float, ...], s: float = 1.0) -> torch.Tensor:
            return torch.tensor([s * x for x in v], dtype=dtype, device=device)

        self.delta_min, self.delta_max = t(bounds.delta_min), t(bounds.delta_max)
        self.step_min, self.step_max = t(bounds.rate_min, scale), t(bounds.rate_max, scale)

    def interval(self, delta_c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Feasible interval [lo_k, hi_k] (each (..., 6)) after Delta_C_{k-1} = ``delta_c``."""
        lo = torch.maximum(delta_c + self.step_min, self.delta_min)
        hi = torch.minimum(delta_c + self.step_max, self.delta_max)
        return lo, hi

    def step(self, delta_c: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Delta_C_k (..., 6) from Delta_C_{k-1} and the action a_k (..., 6)."""
        if self.mode == "none":
            return torch.zeros_like(delta_c)
        a = torch.nan_to_num(action, 0.0).clamp(-1.0, 1.0)
        lo, hi = self.interval(delta_c)
        return lo + 0.5 * (a + 1.0) * (hi - lo)

    def initial(self, u: torch.Tensor) -> torch.Tensor:
        """Delta_C_0 (B, 6) uniform in the amplitude box from uniforms ``u`` (B, 6) in (0, 1);
        zero in mode ``none`` and with ``initial="zero"``.
        """
        if self.mode == "none" or self.initial_zero:
            return torch.zeros_like(u)
        return self.delta_min + u * (self.delta_max - self.delta_min)

    def normalise(self, delta_c: torch.Tensor) -> torch.Tensor:
        """Delta_C scaled to [-1, 1] by the amplitude box (for observations)."""
        mid = 0.5 * (self.delta_max + self.delta_min)
        half = 0.5 * (self.delta_max - self.delta_min)
        return (delta_c - mid) / half
