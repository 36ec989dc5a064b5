"""The 25 linearised plants of the switched UIC baseline (paper appendix; docs/uic.md).

For every trim (kappa, gamma) in K_con x Gamma_con (docs/modelling.md, "Trims and paths") the
6DOF model is linearised in the path frame (:func:`cz150_marl.linearize.linearize`,
``frame="path"``) so that the error dynamics along the trim trajectory are time invariant, and
discretised by zero-order hold at dt = 0.04 s.

Conventions (docs/uic.md, "Plants, synthesis, shipped set, policy"; the authors' design script):

- **State order** (16, the order Lambda's indices refer to)::

      [p q r, u v w, phi theta psi, x y h, dE dA dR dT]

  with (x, y) the along- / cross-track position error in the path frame and h = -z the height
  error. The path frame of the environment is aligned with the horizontal *course* of the
  reference (``PathBank.path_frame_error``), which in a banked trim differs from the heading by
  a constant ``course_offset`` = atan2(v_E, v_N) at psi = 0; the position error is rotated by it
  so that the plant's (x, y) are exactly the env's (along, cross).
- **Input** u = delta_cmd - delta_cmd_trim (4) [rad, rad, rad, rev/s].
- **Measurement** y = [p q r, V_r, phi theta psi, x y h] (10; no accelerometers).
  V_r = |v - R_Ib^T w| is linearised with the wind, so wind enters y (and z) directly.
- **Disturbance** d = [wind (3, NED steady wind); sensor noise (10)], weights folded in:
  wind 10 I3, noise 3 diag(sigma) with the sensor-noise sigmas of docs/modelling.md,
  "Disturbances" (``DisturbanceConfig.sensor_std``).
  Optionally (``delta_c_weight > 0``, the shipped set uses 5) d also holds the 6 aerodynamic
  coefficient perturbations Delta_C (docs/modelling.md, "Coefficient process") weighted by
  ``delta_c_weight`` x their bounds: a departure from the paper, without which stochastic
  Delta_C destabilises most trials.
- **Performance** z = diag(w) [p q r, V_r, phi theta psi, h x y, dE dA dR dT] with
  w = [1/(2 pi) x3, 0.1, 4/pi, 4/pi, 1/pi, 0.2 x3, 5 x4] (paper appendix; ``build_plant(
  z_weights={...})`` replaces single entries; the shipped set's design raises p q r to 1 and
  phi to 2.5 and lowers dA / dR to 1 / 2, see ``baselines.uic.design.DESIGN_Z_WEIGHTS``);
  D12 = 0.
- **Lambda** (16 x 5): (3,1) = 0.1 (r), (7,2) = 0.5 (phi), (8,3) = 0.5 (theta),
  (13,4) = 0.2 (dE), (16,5) = 0.2 (dT), 1-based, in the state order above.

- **Throttle state unit**: the simulator's dT is in rev/s (trims 60-128 rev/s, docs/modelling.md,
  "Aircraft model"), but the printed weight 5 and Lambda entry 0.2 only make sense for a
  normalised throttle (the authors' PWM in [0, 1]: a 0.2 change is about the throttle change
  between two Gamma_con trims). The plant state dT is therefore the motor-speed error divided by
  ``throttle_scale`` = the width of the throttle command range (dT_max - dT_min = 109.3 rev/s,
  i.e. PWM units to first order). The input u stays in rev/s, so the controller's output needs
  no conversion.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from cz150_marl.aircraft import AircraftParams
from cz150_marl.baselines.uic.systems import Plant
from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.linearize import discretize_zoh, linearize
from cz150_marl.paths import GAMMA_CON, K_CON
from cz150_marl.physics.state import DELTA_C_NAMES  # noqa: F401  (re-export)
from cz150_marl.trim import trim

__all__ = [
    "UIC_STATE_NAMES",
    "MEAS_NAMES",
    "Z_NAMES",
    "Z_WEIGHTS",
    "DIST_NAMES",
    "WIND_WEIGHT",
    "NOISE_SCALE",
    "lambda_matrix",
    "noise_factor_vector",
    "z_weight_vector",
    "ModelInfo",
    "build_plant",
    "throttle_scale",
    "build_plants",
    "model_grid",
]

UIC_STATE_NAMES = (
    "p", "q", "r", "u", "v", "w", "phi", "theta", "psi", "x", "y", "h", "dE", "dA", "dR", "dT",
)
MEAS_NAMES = ("p", "q", "r", "V_r", "phi", "theta", "psi", "x", "y", "h")
Z_NAMES = ("p", "q", "r", "V_r", "phi", "theta", "psi", "h", "x", "y", "dE", "dA", "dR", "dT")
Z_WEIGHTS = (
    (1 / (2 * math.pi),) * 3 + (0.1, 4 / math.pi, 4 / math.pi, 1 / math.pi) + (0.2,) * 3
    + (5.0,) * 4
)
DIST_NAMES = ("wind_N", "wind_E", "wind_D") + tuple(f"noise_{n}" for n in MEAS_NAMES)
#: extra disturbance channels when ``build_plant(delta_c_weight > 0)``: the simulator's
#: DELTA_C_NAMES (one spelling project-wide), re-exported here
WIND_WEIGHT = 10.0
NOISE_SCALE = 3.0

# simulator state-order indices (x y z u v w phi theta psi p q r dE dA dR dT)
_SPEC = {n: i for i, n in enumerate(
    ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "dE", "dA", "dR", "dT"))}
# sensor_std (13, SENSOR order p q r V phi theta psi x y z fx fy fz) -> the 10 measurements
_SENSOR_IDX = tuple(range(10))


def lambda_matrix() -> np.ndarray:
    """Lambda (16, 5) of x_0 = Lambda x~ in :data:`UIC_STATE_NAMES` order."""
    lam = np.zeros((16, 5))
    for col, (row1, val) in enumerate(((3, 0.1), (7, 0.5), (8, 0.5), (13, 0.2), (16, 0.2))):
        lam[row1 - 1, col] = val
    return lam


@dataclass(frozen=True)
class ModelInfo:
    """Metadata of one linearised model.

    Attributes:
        kappa, gamma: the grid point [1/m], [rad].
        index: (i, j) indices into (K_CON, GAMMA_CON).
        trim_state: (16,) trim state in the simulator's state order (x = y = z = psi = 0).
        delta_cmd_trim: (4,) trim commands [rad, rad, rad, rev/s].
        course_offset: course minus heading at the trim [rad].
        transform: (16, 16) T with x_uic = T dx_spec (signed rotation, dT row scaled).
        throttle_scale: unit of the plant's dT state [rev/s].
        open_loop_rho: spectral radius of the discrete A.
    """

    kappa: float
    gamma: float
    index: tuple[int, int]
    trim_state: np.ndarray
    delta_cmd_trim: np.ndarray
    course_offset: float
    transform: np.ndarray = field(repr=False)
    open_loop_rho: float = float("nan")
    throttle_scale: float = 1.0

    def to_json(self) -> dict:
        return {
            "kappa": self.kappa,
            "gamma": self.gamma,
            "index": list(self.index),
            "trim_state": [float(v) for v in self.trim_state],
            "delta_cmd_trim": [float(v) for v in self.delta_cmd_trim],
            "course_offset": self.course_offset,
            "open_loop_rho": self.open_loop_rho,
            "throttle_scale": self.throttle_scale,
        }


def _rot_b2n(phi: float, theta: float, psi: float) -> np.ndarray:
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


def throttle_scale(params: AircraftParams | None = None) -> float:
    """Width of the throttle command range [rev/s] (unit of the plant's dT state)."""
    from cz150_marl.physics import command_limits

    lo, hi = command_limits(params or AircraftParams())
    return float(hi[3] - lo[3])


def surface_scales(delta_cmd_trim: Sequence[float], params: AircraftParams | None = None
                   ) -> np.ndarray:
    """Slopes |d delta / d PWM| [rad per ms of PWM] of the three surfaces' maps at a trim: the
    unit of the plant's dE, dA, dR states when ``build_plant(surface_units="pwm")`` (the
    authors' design works in PWM commands, so their weights 5 and Lambda's 0.2 are per ms).
    """
    import torch

    from cz150_marl.physics.actuators import command_to_pwm, pwm_to_command

    params = params or AircraftParams()
    cmd = torch.tensor(np.asarray(delta_cmd_trim, dtype=np.float64))
    pwm = command_to_pwm(cmd, params)
    h = 1.0  # us
    up = pwm_to_command(pwm + h, params)
    dn = pwm_to_command(pwm - h, params)
    return np.abs(((up - dn) / (2 * h) * 1000.0).numpy()[:3])


def _transform(course_offset: float, dt_scale: float = 1.0,
               surface_scale: Sequence[float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """T with x_uic = T dx_spec (rows in UIC order)."""
    T = np.zeros((16, 16))
    for row, name in enumerate(UIC_STATE_NAMES):
        if name in ("x", "y", "h"):
            continue
        T[row, _SPEC[name]] = 1.0
    c, s = math.cos(course_offset), math.sin(course_offset)
    ix, iy, ih = (UIC_STATE_NAMES.index(n) for n in ("x", "y", "h"))
    T[ix, _SPEC["x"]], T[ix, _SPEC["y"]] = c, s
    T[iy, _SPEC["x"]], T[iy, _SPEC["y"]] = -s, c
    T[ih, _SPEC["z"]] = -1.0
    T[UIC_STATE_NAMES.index("dT"), _SPEC["dT"]] = 1.0 / dt_scale
    for name, sc in zip(("dE", "dA", "dR"), surface_scale, strict=True):
        T[UIC_STATE_NAMES.index(name), _SPEC[name]] = 1.0 / abs(float(sc))
    return T


def _named_positive(values: Mapping[str, float] | None, names: Sequence[str],
                    default: Sequence[float], what: str, noun: str) -> np.ndarray:
    """``default`` (len(names),) with the entries of a name -> value map replaced; raises
    ValueError for an unknown name or a value that is not a finite number > 0.
    """
    out = np.array(default, dtype=np.float64)
    for name, f in (values or {}).items():
        if name not in names:
            raise ValueError(f"{what}: unknown {noun} {name!r} (known: {tuple(names)})")
        try:
            val = float(f)
        except (TypeError, ValueError):
            val = float("nan")
        if not (math.isfinite(val) and val > 0):
            raise ValueError(f"{what}[{name!r}] must be a positive number, got {f!r}")
        out[list(names).index(name)] = val
    return out


def noise_factor_vector(noise_factors: Mapping[str, float] | None) -> np.ndarray:
    """(10,) factors on the design noise weights in ``MEAS_NAMES`` order from a name -> factor
    map (default 1); raises ValueError for an unknown name or a factor that is not > 0.
    """
    return _named_positive(noise_factors, MEAS_NAMES, np.ones(len(MEAS_NAMES)), "noise_factors",
                           "measurement")


def z_weight_vector(z_weights: Mapping[str, float] | None) -> np.ndarray:
    """(14,) performance weights in ``Z_NAMES`` order: :data:`Z_WEIGHTS` (the paper's) with the
    entries of a name -> weight map replaced; raises ValueError for an unknown name or a weight
    that is not > 0.
    """
    return _named_positive(z_weights, Z_NAMES, Z_WEIGHTS, "z_weights", "output")


def build_plant(
    kappa: float,
    gamma: float,
    params: AircraftParams | None = None,
    *,
    dt: float = 0.04,
    airspeed: float = 21.0,
    sensor_std: Sequence[float] | None = None,
    wind_weight: float = WIND_WEIGHT,
    noise_scale: float = NOISE_SCALE,
    index: tuple[int, int] = (-1, -1),
    scale_throttle: bool = True,
    delta_c_weight: float = 0.0,
    noise_factors: Mapping[str, float] | None = None,
    surface_units: str = "rad",
    z_weights: Mapping[str, float] | None = None,
) -> tuple[Plant, ModelInfo]:
    """Discrete UIC plant (see the module docstring) for one trim.

    Args:
        kappa, gamma: trim curvature [1/m] and flight-path angle [rad].
        params: aircraft parameters (default CZ-150).
        dt: ZOH sampling period [s].
        airspeed: trim airspeed [m/s].
        sensor_std: 13 sensor standard deviations (default ``DisturbanceConfig().sensor_std``);
            the first 10 are used.
        wind_weight, noise_scale: disturbance weights (10 and 3 in the paper's design).
        index: grid indices stored in the metadata.
        scale_throttle: express the dT state in units of :func:`throttle_scale` (default).
        delta_c_weight: if > 0, append the 6 aerodynamic coefficient perturbations Delta_C
            (docs/modelling.md, "Coefficient process") to the disturbance d, weighted by
            ``delta_c_weight * delta_max`` (the uncertainty bounds of ``params``); 0 (the
            paper's design) leaves them out.
        noise_factors: extra factors on the design noise weight of single measurements, by
            ``MEAS_NAMES`` name (e.g. ``{"psi": 3.0}``: the heading noise enters the design at
            3 x 3 sigma); default none (the paper's 3 sigma everywhere).
        surface_units: unit of the dE, dA, dR states (and so of their weight 5 in z and of
            Lambda's 0.2 on dE): "rad" (default) or "pwm" (ms of PWM, linearised at the trim,
            :func:`surface_scales`: the authors' design, which works in PWM commands).
        z_weights: performance weights to replace, by ``Z_NAMES`` name (e.g. ``{"p": 1.0}``);
            default none (the paper's :data:`Z_WEIGHTS`).

    Returns:
        (Plant, ModelInfo).
    """
    params = params or AircraftParams()
    tr = trim(float(kappa), float(gamma), airspeed, params)
    lin = discretize_zoh(linearize(tr, params, frame="path"), dt)
    vn = np.asarray(tr.velocity_ned, dtype=np.float64)
    chi0 = float(math.atan2(vn[1], vn[0]))
    s_t = throttle_scale(params) if scale_throttle else 1.0
    if surface_units not in ("rad", "pwm"):
        raise ValueError(f"surface_units must be 'rad' or 'pwm', got {surface_units!r}")
    s_s = surface_scales(tr.delta_cmd, params) if surface_units == "pwm" else np.ones(3)
    T = _transform(chi0, s_t, s_s)
    A = T @ lin.A @ np.linalg.inv(T)
    B2 = T @ lin.B
    Bw = T @ lin.B_wind  # (16, 3) NED wind

    # airspeed V_r = |v - R^T w| linearised: dV = v0^T (dv - R0^T dw) / V
    x0 = np.asarray(tr.state, dtype=np.float64)
    v0 = x0[3:6]
    V = float(np.linalg.norm(v0))
    R0 = _rot_b2n(x0[6], x0[7], 0.0)
    dV_dx = np.zeros(16)
    dV_dx[3:6] = v0 / V  # u v w in UIC order are at 3:6 as well
    dV_dw = -(v0 @ R0.T) / V  # (3,) w.r.t. NED wind

    sig = np.asarray(sensor_std if sensor_std is not None else DisturbanceConfig().sensor_std,
                     dtype=np.float64)[list(_SENSOR_IDX)]
    n_dc = 6 if delta_c_weight > 0 else 0
    nd = 3 + 10 + n_dc
    Wd_wind = wind_weight * np.eye(3)
    Wd_noise = noise_scale * np.diag(sig * noise_factor_vector(noise_factors))

    B1 = np.zeros((16, nd))
    B1[:, :3] = Bw @ Wd_wind
    if n_dc:
        bound = np.maximum(np.abs(params.uncertainty.delta_min),
                           np.abs(params.uncertainty.delta_max))
        B1[:, 13:] = (T @ lin.B_dc) @ np.diag(delta_c_weight * bound)

    def rows(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        C = np.zeros((len(names), 16))
        Dw = np.zeros((len(names), 3))
        for i, name in enumerate(names):
            if name == "V_r":
                C[i] = dV_dx
                Dw[i] = dV_dw
            else:
                C[i, UIC_STATE_NAMES.index(name)] = 1.0
        return C, Dw

    C2, D2w = rows(MEAS_NAMES)
    D21 = np.hstack([D2w @ Wd_wind, Wd_noise, np.zeros((len(MEAS_NAMES), n_dc))])
    C1, D1w = rows(Z_NAMES)
    wz = z_weight_vector(z_weights)
    C1 = wz[:, None] * C1
    D11 = np.hstack([wz[:, None] * D1w @ Wd_wind, np.zeros((len(Z_NAMES), 10 + n_dc))])
    D12 = np.zeros((len(Z_NAMES), 4))
    plant = Plant(A=A, B1=B1, B2=B2, C1=C1, D11=D11, D12=D12, C2=C2, D21=D21,
                  Lam=lambda_matrix())
    info = ModelInfo(
        kappa=float(kappa), gamma=float(gamma), index=tuple(index),
        trim_state=x0.copy(), delta_cmd_trim=np.asarray(tr.delta_cmd, dtype=np.float64).copy(),
        course_offset=chi0, transform=T,
        open_loop_rho=float(np.max(np.abs(np.linalg.eigvals(A)))),
        throttle_scale=s_t,
    )
    return plant, info


def model_grid(kappas: Sequence[float] = K_CON, gammas: Sequence[float] = GAMMA_CON
               ) -> list[tuple[int, int, float, float]]:
    """(i, j, kappa, gamma) for the grid, kappa-major (the authors' ordering)."""
    return [(i, j, float(k), float(g)) for i, k in enumerate(kappas) for j, g in enumerate(gammas)]


def build_plants(
    kappas: Sequence[float] = K_CON,
    gammas: Sequence[float] = GAMMA_CON,
    params: AircraftParams | None = None,
    **kwargs,
) -> list[tuple[Plant, ModelInfo]]:
    """All plants of the grid (kappa-major), see :func:`build_plant`."""
    return [build_plant(k, g, params, index=(i, j), **kwargs)
            for i, j, k, g in model_grid(kappas, gammas)]
