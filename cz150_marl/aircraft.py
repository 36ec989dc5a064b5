"""CZ-150 aircraft parameters: the typed container behind ``conf/aircraft/cz150.yaml``.

Every number of the paper's appendix (Tables V-VII and the Delta_C / nu_C bounds) lives here,
once, as a dataclass default; ``conf/aircraft/cz150.yaml`` extends the Hydra node built from
these defaults (:mod:`cz150_marl.config_store`), ``python train.py --cfg job`` prints them. Library
code takes an :class:`AircraftParams`; Hydra configs are turned into one with
:func:`aircraft_from_dict` in the entry scripts.

Units are SI and radians, except where the paper's own maps use other units: PWM commands are in
centred microseconds (surfaces) or normalised [0, 1] (throttle), the polynomial maps give
degrees (surfaces) or rpm (throttle) before the conversion printed in the appendix, and the
motor speed dT is in revolutions per second.

Settings that this project adds to the paper (propeller centring, field elevation, PWM limits,
inertia sign) are explained in docs/modelling.md, "Aircraft model".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "AeroCoefficients",
    "ActuatorParams",
    "AircraftParams",
    "UncertaintyBounds",
    "aircraft_from_dict",
    "load_aircraft",
]


@dataclass(frozen=True)
class AeroCoefficients:
    """Aerodynamic derivatives of the CZ-150 (paper Table VI), nondimensional.

    Regressors: alpha, beta in rad; p_hat = p b / (2 V_r), q_hat = q cbar / (2 V_r),
    r_hat = r b / (2 V_r); surface deflections in rad; Jc = dT D_prop / V_r - J0.
    """

    # C_X (body x force)
    cx_alpha2: float = 3.82
    cx_j: float = 0.111
    cx_j2: float = 0.0575
    cx_de_alpha: float = 1.08
    cx_0: float = -0.00680
    # C_Y (body y force)
    cy_beta: float = -0.613
    cy_p: float = -0.136
    cy_r: float = -0.284
    cy_da: float = -0.131
    cy_dr: float = 0.0481
    cy_0: float = 0.0214
    # C_Z (body z force)
    cz_alpha: float = -4.925
    cz_q: float = 16.9
    cz_de: float = -0.161
    cz_0: float = 0.0296
    # C_L (rolling moment)
    cl_beta: float = -0.0530
    cl_p: float = -0.215
    cl_r: float = 0.0326
    cl_da: float = -0.0758
    cl_0: float = -0.0002
    # C_M (pitching moment)
    cm_alpha: float = -0.356
    cm_alpha3: float = 1.85
    cm_q: float = -1.59
    cm_de: float = -0.197
    cm_q_de: float = 9.71
    cm_0: float = 0.0340
    # C_N (yawing moment)
    cn_beta: float = 0.0390
    cn_p: float = 0.00470
    cn_r: float = -0.0991
    cn_da: float = 0.0150
    cn_dr: float = -0.0259
    cn_0: float = 0.00004


@dataclass(frozen=True)
class ActuatorParams:
    """PWM maps, command limits and first-order lags (paper Table VII; docs/modelling.md).

    Surface maps: delta_cmd [rad] = pi/180 * sum_k c_k pwm^k, pwm in centred microseconds.
    Throttle map: dT_cmd [rev/s] = (c_1 pwm + c_0) / 60, pwm normalised to [0, 1].
    Coefficient lists are ordered by power, ``[c0, c1, c2, c3]`` (surfaces) and ``[c0, c1]``.
    """

    pwm_coeffs_elevator: tuple[float, ...] = (-8.87e-1, 7.21e-2, -9.54e-6, -8.24e-8)  # deg/us^k
    pwm_coeffs_aileron: tuple[float, ...] = (-2.56e-1, -6.24e-2, 1.08e-8, -3.98e-8)  # deg/us^k
    pwm_coeffs_rudder: tuple[float, ...] = (-7.40e-1, 1.16e-1, 7.58e-6, -2.72e-7)  # deg/us^k
    pwm_coeffs_throttle: tuple[float, ...] = (2.91e3, 6.56e3)  # rpm
    # PWM limits (authors' settings, docs/modelling.md): servo ranges 1100-1900 us (E, A) and
    # 1200-1800 us (R), centred; the cubic maps are monotone inside them.
    pwm_limits_elevator: tuple[float, float] = (-400.0, 400.0)  # us
    pwm_limits_aileron: tuple[float, float] = (-400.0, 400.0)  # us
    pwm_limits_rudder: tuple[float, float] = (-300.0, 300.0)  # us
    pwm_limits_throttle: tuple[float, float] = (0.0, 1.0)  # normalised
    # first-order lags [s]
    tau_elevator: float = 0.071
    tau_aileron: float = 0.083
    tau_rudder: float = 0.071
    tau_throttle: float = 0.082

    @property
    def tau(self) -> tuple[float, float, float, float]:
        """Time constants [s] in channel order (E, A, R, T)."""
        return (self.tau_elevator, self.tau_aileron, self.tau_rudder, self.tau_throttle)

    @property
    def pwm_coeffs(self) -> tuple[tuple[float, ...], ...]:
        """PWM polynomial coefficients in channel order (E, A, R, T)."""
        return (
            self.pwm_coeffs_elevator,
            self.pwm_coeffs_aileron,
            self.pwm_coeffs_rudder,
            self.pwm_coeffs_throttle,
        )

    @property
    def pwm_limits(self) -> tuple[tuple[float, float], ...]:
        """PWM limits in channel order (E, A, R, T)."""
        return (
            self.pwm_limits_elevator,
            self.pwm_limits_aileron,
            self.pwm_limits_rudder,
            self.pwm_limits_throttle,
        )


@dataclass(frozen=True)
class UncertaintyBounds:
    """Amplitude and rate bounds of Delta_C (paper appendix), order X, Y, Z, L, M, N.

    ``rate_min`` / ``rate_max`` are nu_minus / nu_plus in 1/s: the per-step change is bounded by
    nu * dt. ``rate_per="step"`` reads them per control step instead (the harsher reading of an
    earlier version of this project; docs/modelling.md, "Coefficient process"). ``initial``:
    Delta_C_0 drawn uniform in the amplitude box (default) or ``"zero"`` (a diagnostic and
    curriculum option).
    """

    delta_min: tuple[float, ...] = (-0.0258, -0.0510, -0.0872, -0.0204, -0.0330, -0.0084)
    delta_max: tuple[float, ...] = (0.0258, 0.0510, 0.0872, 0.0204, 0.0330, 0.0084)
    rate_min: tuple[float, ...] = (-0.0180, -0.0289, -0.0598, -0.0128, -0.0299, -0.0044)
    rate_max: tuple[float, ...] = (0.0175, 0.0287, 0.0606, 0.0128, 0.0299, 0.0044)
    rate_per: str = "second"
    initial: str = "uniform"

    def __post_init__(self) -> None:
        if self.initial not in ("uniform", "zero"):
            raise ValueError(f"uncertainty.initial must be 'uniform' or 'zero', "
                             f"got {self.initial!r}")
        if self.rate_per not in ("second", "step"):
            raise ValueError(f"uncertainty.rate_per must be 'second' or 'step', "
                             f"got {self.rate_per!r}")
        for name in ("delta_min", "delta_max", "rate_min", "rate_max"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"uncertainty.{name} must have 6 entries (X, Y, Z, L, M, N)")
        for i in range(6):
            if not self.delta_min[i] <= 0.0 <= self.delta_max[i]:
                raise ValueError("uncertainty.delta_min <= 0 <= uncertainty.delta_max must hold")
            if not self.rate_min[i] <= 0.0 <= self.rate_max[i]:
                raise ValueError("uncertainty.rate_min <= 0 <= uncertainty.rate_max must hold")

    def scaled(self, k: float) -> UncertaintyBounds:
        """The same bounds with the amplitude box multiplied by ``k`` (> 0); rates unchanged."""
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"the amplitude scale must be positive and finite, got {k!r}")
        return dataclasses.replace(self, delta_min=tuple(k * v for v in self.delta_min),
                                   delta_max=tuple(k * v for v in self.delta_max))


@dataclass(frozen=True)
class AircraftParams:
    """Physical parameters of the CZ-150 (paper Table V) plus the settings of docs/modelling.md.

    Attributes:
        mass: vehicle mass [kg].
        cbar: mean aerodynamic chord [m].
        span: wingspan b [m].
        area: wing reference area S [m^2].
        d_prop: propeller diameter [m].
        jxx, jyy, jzz, jxz: inertia tensor entries [kg m^2]; J = [[Jxx, 0, -Jxz], [0, Jyy, 0],
            [-Jxz, 0, Jzz]] (Jxz = +0.066; docs/modelling.md, "Aircraft model").
        g: gravitational acceleration [m/s^2].
        j0: propeller advance-ratio centring J0 (0 gives the formula as printed; see
            docs/modelling.md, "Aircraft model").
        rho_sl: ISA sea-level density [kg/m^3].
        field_elevation: H0 [m] added to h = -z in the ISA density (docs/modelling.md).
        constant_density: if true, rho is held at its value at h = 0 (i.e. at H0).
        aero, actuators, uncertainty: see the nested dataclasses.
    """

    mass: float = 4.90
    cbar: float = 0.320
    span: float = 2.12
    area: float = 0.680
    d_prop: float = 0.406
    jxx: float = 0.546
    jyy: float = 0.430
    jzz: float = 0.801
    jxz: float = 0.066
    g: float = 9.81
    j0: float = 2.0
    rho_sl: float = 1.225
    field_elevation: float = 630.0
    constant_density: bool = False
    aero: AeroCoefficients = field(default_factory=AeroCoefficients)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)
    uncertainty: UncertaintyBounds = field(default_factory=UncertaintyBounds)

    def __post_init__(self) -> None:
        for name in ("mass", "cbar", "span", "area", "d_prop", "jxx", "jyy", "jzz", "g"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"aircraft.{name} must be positive and finite, got {value}")
        if self.jxx * self.jzz - self.jxz**2 <= 0:
            raise ValueError("aircraft inertia tensor is not positive definite (Jxx Jzz <= Jxz^2)")

    def replace(self, **changes: Any) -> AircraftParams:
        """Return a copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    """Build a (possibly nested) dataclass from a plain dict, rejecting unknown keys."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(fields)
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in {prefix or 'aircraft'} config")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        default = fields[name].default_factory if fields[name].default_factory is not dataclasses.MISSING else None  # noqa: E501
        if default is not None and dataclasses.is_dataclass(default):
            kwargs[name] = _build(default, dict(value), f"{prefix}.{name}")
        elif isinstance(value, (list, tuple)):
            kwargs[name] = tuple(float(v) for v in value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def aircraft_from_dict(data: dict[str, Any]) -> AircraftParams:
    """Build :class:`AircraftParams` from a plain (or OmegaConf-converted) dict."""
    return _build(AircraftParams, dict(data), "aircraft")


def load_aircraft(path: str | Path | None = None) -> AircraftParams:
    """Load aircraft parameters from a yaml file; without a path, the dataclass defaults.

    Keys the file leaves out keep their defaults. A Hydra defaults list that only extends the
    defaults (``defaults: [base, _self_]``, as ``conf/aircraft/cz150.yaml``) is accepted and
    ignored; anything else in it needs Hydra (compose the config instead).
    """
    import yaml

    if path is None:
        return AircraftParams()
    with open(path) as fh:
        data = yaml.safe_load(fh) or {}
    data.pop("name", None)
    defaults = data.pop("defaults", None) or []
    if not isinstance(defaults, list) or any(d not in ("base", "_self_") for d in defaults):
        raise ValueError(f"{path}: defaults list {defaults!r} is more than [base, _self_]; "
                         "compose it with Hydra instead")
    return aircraft_from_dict(data)
