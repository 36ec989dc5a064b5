"""Air density: ISA troposphere at the field elevation H0 plus the height h = -z.

See docs/modelling.md, "Aircraft model".
"""

from __future__ import annotations

import torch

from cz150_marl.aircraft import AircraftParams


def air_density(h: torch.Tensor, params: AircraftParams) -> torch.Tensor:
    """ISA troposphere density.

    Args:
        h: height above the field (..., ) [m], h = -z.
        params: aircraft parameters (``rho_sl``, ``field_elevation``, ``constant_density``).

    Returns:
        rho (..., ) [kg/m^3]: ``rho_sl (1 - 2.25577e-5 (H0 + h))^4.2559``; with
        ``constant_density`` the value at h = 0 everywhere.
    """
    if params.constant_density:
        h = torch.zeros_like(h)
    return params.rho_sl * (1.0 - 2.25577e-5 * (params.field_elevation + h)) ** 4.2559
