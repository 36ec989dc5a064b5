"""Disturbances (paper III-A): steady wind, Dryden turbulence, sensor noise, input delay.

The settings are listed in docs/modelling.md, "Disturbances".

All of it is batched over envs and seeded per env through :mod:`cz150_marl.rng`.

Dryden turbulence (MIL-F-8785C low-altitude model, linear gust velocities in body axes) with
forming filters

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2

(likewise w with sigma_w, L_w), evaluated at the configured nominal height and airspeed and
discretised exactly at dt: x+ = Ad x + chol(Qd) n, n ~ N(0, I5), gust = C x, with
Ad = expm(A dt) and Qd = integral_0^dt expm(A t) B Q B^T expm(A t)^T dt (Van Loan). The driving
white noise has unit one-sided power spectral density in rad/s (the MIL-spec convention), i.e.
two-sided intensity Q = pi, so that each gust component's variance is exactly sigma^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import torch

from cz150_marl import rng

__all__ = [
    "DisturbanceConfig",
    "DrydenModel",
    "dryden_parameters",
    "sample_wind",
    "SENSOR_NAMES",
    "SENSOR_DIM",
]

FT = 0.3048
KT = 0.514444

SENSOR_NAMES = ("p", "q", "r", "V_r", "phi", "theta", "psi", "x", "y", "z", "f_x", "f_y", "f_z")
#: Named entries of the 13-value measurement vector (SENSOR_NAMES order).
SENSOR_DIM = len(SENSOR_NAMES)
SENSOR_RATES = slice(0, 3)
SENSOR_AIRSPEED = 3
SENSOR_ROLL_PITCH = slice(4, 6)
SENSOR_PSI = 6
SENSOR_POS = slice(7, 10)
SENSOR_FB = slice(10, 13)


@dataclass(frozen=True)
class DisturbanceConfig:
    """Disturbance settings: the defaults of ``env.disturbances`` (``conf/env/default.yaml``).

    Attributes:
        wind: enable the steady wind. wind_speed: (min, max) magnitude [m/s].
        wind_heading: (min, max) direction the wind velocity points to, clockwise from north
            [deg, config boundary only].
        turbulence: enable Dryden gusts. w20: wind speed at 20 ft [kt] (30 = moderate).
        turbulence_height: nominal height [m]. turbulence_airspeed: nominal airspeed [m/s].
        sensor_noise: enable sensor noise. sensor_std: 13 standard deviations in SENSOR_NAMES
            order (rad/s, m/s, rad, m, m/s^2).
        gps_velocity_std: standard deviations of the GPS ground-velocity noise, north, east,
            down [m/s] (only observed with ``env.observation="ground_velocity"``).
        air_data_std: standard deviations of the air-data probe's angle of attack and sideslip
            [rad] (1 deg each; only observed with ``env.air_data``).
        max_delay: maximum input delay [steps]; each episode draws 0..max_delay uniformly.
    """

    wind: bool = True
    wind_speed: tuple[float, float] = (3.0, 7.0)
    wind_heading: tuple[float, float] = (0.0, 360.0)
    turbulence: bool = True
    w20: float = 30.0
    turbulence_height: float = 100.0
    turbulence_airspeed: float = 21.0
    sensor_noise: bool = True
    sensor_std: tuple[float, ...] = field(
        default=(0.01, 0.01, 0.01, 2.0, 0.01, 0.01, 0.1, 0.03, 0.03, 0.01, 0.03, 0.03, 0.03)
    )
    gps_velocity_std: tuple[float, float, float] = (0.1, 0.1, 0.2)
    air_data_std: tuple[float, float] = (0.0175, 0.0175)
    max_delay: int = 1

    def __post_init__(self) -> None:
        if len(self.gps_velocity_std) != 3 or any(s < 0 for s in self.gps_velocity_std):
            raise ValueError("disturbances.gps_velocity_std needs 3 non-negative values")
        if len(self.air_data_std) != 2 or not all(s >= 0 for s in self.air_data_std):
            raise ValueError("disturbances.air_data_std needs 2 non-negative values")
        lo, hi = self.wind_speed
        if not 0 <= lo <= hi:
            raise ValueError(f"disturbances.wind_speed must satisfy 0 <= min <= max, got {lo, hi}")
        if len(self.sensor_std) != 13 or any(s < 0 for s in self.sensor_std):
            raise ValueError("disturbances.sensor_std needs 13 non-negative values")
        if self.max_delay < 0:
            raise ValueError(f"disturbances.max_delay must be >= 0, got {self.max_delay}")
        if self.w20 < 0 or self.turbulence_height <= 0 or self.turbulence_airspeed <= 0:
            raise ValueError("disturbances.w20 >= 0, turbulence_height > 0, airspeed > 0 needed")

    @classmethod
    def quiet(cls) -> DisturbanceConfig:
        """No wind, turbulence, noise or delay."""
        return cls(wind=False, turbulence=False, sensor_noise=False, max_delay=0)


def dryden_parameters(w20_kt: float, height_m: float) -> dict[str, float]:
    """Low-altitude Dryden intensities [m/s] and scale lengths [m] (MIL-F-8785C)."""
    h_ft = height_m / FT
    sigma_w = 0.1 * w20_kt * KT
    denom = 0.177 + 0.000823 * h_ft
    sigma_uv = sigma_w / denom**0.4
    l_w = height_m
    l_uv = height_m / denom**1.2
    return {"sigma_u": sigma_uv, "sigma_v": sigma_uv, "sigma_w": sigma_w,
            "L_u": l_uv, "L_v": l_uv, "L_w": l_w}


class DrydenModel:
    """Exactly discretised Dryden forming filters for the three linear gust components.

    State (B, 5): [x_u, x_v1, x_v2, x_w1, x_w2]; gust (B, 3) = C x in body axes [m/s].

    Attributes:
        sigma: (3,) gust standard deviations [m/s]. length: (3,) scale lengths [m].
        A, B, C: continuous state space (5x5, 5x3, 3x5) with noise intensity pi.
        Ad, Ld: (5, 5) discrete transition and Cholesky factor of Qd.
    """

    def __init__(self, w20_kt: float = 30.0, height_m: float = 100.0, airspeed: float = 21.0,
                 dt: float = 0.04) -> None:
        p = dryden_parameters(w20_kt, height_m)
        self.sigma = np.array([p["sigma_u"], p["sigma_v"], p["sigma_w"]])
        self.length = np.array([p["L_u"], p["L_v"], p["L_w"]])
        self.airspeed, self.dt = airspeed, dt
        a = np.zeros((5, 5))
        b = np.zeros((5, 3))
        c = np.zeros((3, 5))
        v = airspeed
        # u: first order, tau = L/V; state x_u with x_u' = (-x_u + n)/tau, y = K x_u
        tau = self.length[0] / v
        a[0, 0], b[0, 0] = -1.0 / tau, 1.0 / tau
        c[0, 0] = self.sigma[0] * math.sqrt(2.0 * self.length[0] / (math.pi * v))
        # v, w: K (1 + sqrt(3) tau s) / (1 + tau s)^2 in controllable canonical form
        for comp, i in ((1, 1), (2, 3)):
            tau = self.length[comp] / v
            k = self.sigma[comp] * math.sqrt(self.length[comp] / (math.pi * v))
            # denominator tau^2 s^2 + 2 tau s + 1 -> s^2 + (2/tau) s + 1/tau^2
            a[i, i + 1] = 1.0
            a[i + 1, i] = -1.0 / tau**2
            a[i + 1, i + 1] = -2.0 / tau
            b[i + 1, comp] = 1.0
            # numerator k (sqrt(3) tau s + 1) / tau^2
            c[comp, i] = k / tau**2
            c[comp, i + 1] = k * math.sqrt(3.0) * tau / tau**2
        self.A, self.B, self.C = a, b, c
        q = math.pi * np.eye(3)
        # Van Loan: expm([[-A, B Q B^T], [0, A^T]] dt)
        m = np.zeros((10, 10))
        m[:5, :5] = -a
        m[:5, 5:] = b @ q @ b.T
        m[5:, 5:] = a.T
        e = scipy.linalg.expm(m * dt)
        self.Ad = e[5:, 5:].T
        qd = self.Ad @ e[:5, 5:]
        qd = 0.5 * (qd + qd.T)
        self.Ld = np.linalg.cholesky(qd + 1e-18 * np.eye(5))
        self.Pinf = scipy.linalg.solve_continuous_lyapunov(a, -b @ q @ b.T)

    def stationary_std(self) -> np.ndarray:
        """(3,) stationary gust standard deviations from the state covariance [m/s]."""
        return np.sqrt(np.diag(self.C @ self.Pinf @ self.C.T))

    def autocorrelation(self, lag_s: np.ndarray) -> np.ndarray:
        """(len(lag), 3) analytic autocorrelation of u, v, w gusts at lags [s] (m^2/s^2)."""
        lag = np.abs(np.asarray(lag_s))[:, None]
        x = lag * self.airspeed / self.length[None, :]
        r = self.sigma**2 * np.exp(-x)
        r[:, 1:] = self.sigma[1:] ** 2 * (1.0 - 0.5 * x[:, 1:]) * np.exp(-x[:, 1:])
        return r

    def tensors(self, dtype: torch.dtype, device: torch.device | str) -> dict[str, torch.Tensor]:
        """Ad^T, Ld^T, C^T as tensors for the batched update (row-vector convention)."""
        t = {"AdT": self.Ad.T, "LdT": self.Ld.T, "CT": self.C.T}
        return {k: torch.as_tensor(v, dtype=dtype, device=device) for k, v in t.items()}

    def initial_state(self, n: torch.Tensor) -> torch.Tensor:
        """Stationary initial filter state from standard normals n (B, 5)."""
        lp = np.linalg.cholesky(self.Pinf + 1e-15 * np.eye(5))
        return n @ torch.as_tensor(lp.T, dtype=n.dtype, device=n.device)


def sample_wind(key: torch.Tensor, cfg: DisturbanceConfig, dtype: torch.dtype,
                u: torch.Tensor | None = None) -> torch.Tensor:
    """Steady horizontal wind (B, 3) NED [m/s], per episode.

    Magnitude U[wind_speed] and direction U[wind_heading] degrees; the wind *velocity* points
    along the heading (0 deg = towards north). Zero when ``cfg.wind`` is false. ``u`` (B, 2):
    the episode's uniforms of channels ``CH_RESET`` + 0, 1 if already drawn (else drawn here).
    """
    if u is None:
        u = rng.uniform(key, torch.full_like(key, -1), rng.CH_RESET, 2, dtype)
    speed = cfg.wind_speed[0] + (cfg.wind_speed[1] - cfg.wind_speed[0]) * u[:, 0]
    heading = torch.deg2rad(cfg.wind_heading[0] + (cfg.wind_heading[1] - cfg.wind_heading[0])
                            * u[:, 1])
    wind = torch.stack((speed * torch.cos(heading), speed * torch.sin(heading),
                        torch.zeros_like(speed)), dim=-1)
    return wind if cfg.wind else torch.zeros_like(wind)
