"""The design of the switched UIC controller set: the shipped design's departures from the
paper's appendix design (``DESIGN_*``, the defaults of ``synthesize``) and the design as stored
with a set, resolved to the ``build_plant`` keywords of each model (:func:`model_plant_options`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = [
    "DESIGN_DELTA_C_WEIGHT",
    "DESIGN_NOISE_FACTORS",
    "DESIGN_Z_WEIGHTS",
    "model_plant_options",
]

#: The shipped design's departures from the paper's appendix design (README, "Departures"),
#: the defaults of ``synthesize`` (``--paper-design`` drops them): the aerodynamic uncertainty
#: Delta_C as a design disturbance (weight x its bounds); angular-rate weights raised to 1
#: (printed 1/(2 pi)) and the bank-angle weight to 2.5 (printed 4/pi); aileron / rudder state
#: weights lowered to 1 / 2 (printed 5); heading noise weight x 3. The same for all 25 models
#: (``--z-weight-at`` changes single models).
DESIGN_DELTA_C_WEIGHT = 5.0
DESIGN_Z_WEIGHTS: dict[str, float] = {
    "p": 1.0, "q": 1.0, "r": 1.0, "phi": 2.5, "dA": 1.0, "dR": 2.0,
}
DESIGN_NOISE_FACTORS: dict[str, float] = {"psi": 3.0}


def _at_key(kappa: float, gamma: float) -> str:
    """JSON key of a grid point, e.g. ``"-0.02,0.21"``."""
    return f"{float(kappa):g},{float(gamma):g}"


def _plant_options(opts: Mapping[str, Any]) -> dict[str, Any]:
    """The design of a synthesis run, as stored with the set: the ``build_plant`` keywords
    common to all models plus ``z_weights_at`` ({"kappa,gamma": {name: weight}}), the per grid
    point changes of ``z_weights`` (:func:`_resolve_plant_options` gives one model's keywords).
    """
    out: dict[str, Any] = {"delta_c_weight": float(opts.get("delta_c_weight", 0.0))}
    if opts.get("surface_units", "rad") != "rad":
        out["surface_units"] = str(opts["surface_units"])
    for key in ("noise_factors", "z_weights"):
        if opts.get(key):
            out[key] = {str(k): float(v) for k, v in opts[key].items()}
    at = {_at_key(*kg): {str(n): float(w) for n, w in zw.items()}
          for kg, zw in (opts.get("z_weights_at") or {}).items() if zw}
    if at:
        out["z_weights_at"] = dict(sorted(at.items()))
    return out


def _resolve_plant_options(design: Mapping[str, Any], kappa: float, gamma: float
                           ) -> dict[str, Any]:
    """``build_plant`` keywords of the model at (kappa, gamma) under a stored ``design``
    (:func:`_plant_options`): its ``z_weights`` updated by the grid point's ``z_weights_at``.
    """
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in design.items()
           if k != "z_weights_at"}
    for key, zw in (design.get("z_weights_at") or {}).items():
        k, g = (float(v) for v in str(key).split(","))
        if math.isclose(k, kappa, abs_tol=1e-9) and math.isclose(g, gamma, abs_tol=1e-9):
            out["z_weights"] = {**out.get("z_weights", {}), **zw}
    return out


def model_plant_options(controllers: Mapping[str, Any], m: int) -> dict[str, Any]:
    """``build_plant`` keywords model ``m`` of a loaded set was designed with (so that a check
    rebuilds exactly its plant): stored per model, or resolved from the set's design.
    """
    meta = controllers["meta"]
    models = meta.get("models") or []
    if m < len(models) and "plant_options" in models[m]:
        return dict(models[m]["plant_options"])
    return _resolve_plant_options(meta.get("plant_options", {}),
                                  float(controllers["kappa"][m]), float(controllers["gamma"][m]))
