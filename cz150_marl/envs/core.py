"""Batched core of the aircraft-vs-adversary game: pure reset / observe / step over a batch.

Both environment adapters (PettingZoo, TorchRL) are thin layers over :class:`GameCore`. The
game state is a plain ``dict[str, Tensor]`` with leading batch dimension B (no hidden state):

==============  ===========  ===================================================================
key             shape        meaning
==============  ===========  ===================================================================
x               (B, 16)      aircraft state (order of :mod:`cz150_marl.physics.state`)
turb            (B, 5)       Dryden forming-filter state
wind            (B, 3)       steady wind, NED [m/s]
delta_c         (B, 6)       current Delta_C (X, Y, Z, L, M, N)
cmd_prev        (B, 4)       previous aircraft command delta_cmd_{k-1} [rad, rad, rad, rev/s]
cmd_queue       (B, D+1, 4)  last D+1 commands, newest first (input delay)
delay           (B,)         input delay of this episode [steps]
pattern         (B,)         pattern index into the path bank
s               (B,)         virtual-vehicle arc length [m]
t               (B,)         step counter within the episode
key             (B,)         per-(seed, episode) random key (:mod:`cz150_marl.rng`)
seed, episode   (B,)         env seed and episode counter (for the next reset)
integ           (B, I)       only with ``env.integral_channels`` (I of them): the filtered
                             (``integral_mode=leaky``: leakily integrated) measured tracking
                             errors those channels observe
path_bias       (B, 2)       only with ``env.path_integrator``: the integrator's bias b on the
                             observed cross-track and down errors [m]
trim_bias       (B, 4)       only with ``env.auto_trim``: the integrating trim's bias b on the
                             command (0 on the channels it does not act on)
==============  ===========  ===================================================================

Step k (see :meth:`GameCore.step`): delta_cmd_k = clip(delta_cmd_ref(s_k) + a_k * half_range)
(a_k clipped to [-1, 1] first unless ``clip_action=False``, the UIC's command-limits-only case;
with ``env.turn_lead`` delta_cmd_ref is the trim at s_k + turn_lead, with ``env.turn_blend``
blended across the boundaries,
:meth:`GameCore.guidance_reference`) is queued, the delayed command is applied; Delta_C_k =
the action b_k mapped onto the feasible interval after Delta_C_{k-1}
(:mod:`cz150_marl.uncertainty`; Delta_C_0 is drawn at reset); the state is integrated by RK4
with wind + gust_k + Delta_C_k held; the Dryden filter advances; the virtual vehicle moves to
s_{k+1}; reward r_k uses the true errors at k+1 and delta_cmd_k.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from cz150_marl import disturbances as D
from cz150_marl import rng
from cz150_marl.aircraft import AircraftParams
from cz150_marl.disturbances import DrydenModel, sample_wind
from cz150_marl.envs import policy as _policy
from cz150_marl.envs.channels import (
    ADVERSARY_OBS_NAMES,
    AIR_DATA_NAMES,
    AIRCRAFT_OBS_NAMES,
    COMMAND_CHANNELS,
    GAMMA_SCALE,
    GROUND_VELOCITY_NAMES,
    GROUND_VELOCITY_SCALE,
    KAPPA_SCALE,
    OBSERVATIONS,
    ORACLE_NAMES,
    PREVIEW_NAMES,
    PRIVILEGED_NAMES,
    PRIVILEGED_SCALE,
    REWARD_TERMS,
    TRACKING_NAMES,
    TRACKING_SCALE,
    aircraft_obs_names,
)
from cz150_marl.envs.config import EnvConfig
from cz150_marl.paths import PathBank, PathLookup, default_patterns
from cz150_marl.physics import command_limits, loads, rk4_step
from cz150_marl.physics import state as S
from cz150_marl.physics.airdata import air_data as _air_data
from cz150_marl.physics.airdata import body_to_ned, euler_rates
from cz150_marl.physics.dynamics import relative_velocity
from cz150_marl.uncertainty import UncertaintyProcess

__all__ = [
    "GameCore",
    "TRACKING_NAMES",
    "TRACKING_SCALE",
    "AIRCRAFT_OBS_NAMES",
    "GROUND_VELOCITY_NAMES",
    "GROUND_VELOCITY_SCALE",
    "OBSERVATIONS",
    "aircraft_obs_names",
    "ADVERSARY_OBS_NAMES",
    "REWARD_TERMS",
    "INFO_KEYS",
    "END_CAUSES",
    "info_from_out",
]

def _wrap(angle: torch.Tensor) -> torch.Tensor:
    """Wrap to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


#: Telemetry of a step (the PettingZoo ``infos``, the TorchRL (group, "info") entries):
#: name -> per-env shape.
INFO_KEYS: dict[str, tuple[int, ...]] = {
    "path_error": (),
    **{f"reward_{n}": () for n in REWARD_TERMS},
    "delta_c": (6,),
    "cmd": (4,),
    "saturated": (4,),
}

#: Why an episode ended early (``out["end_cause"]`` of a step: 0 while it flies, else 1 + the
#: index of the first limit it broke, in this order; docs/modelling.md, "Reset and termination").
END_CAUSES = ("nonfinite", "path_error", "airspeed_low", "airspeed_high", "roll", "pitch")


#: The bound on the wind reference's turn scale f (a 1.7 times faster ground speed; the
#: tightest turns' 42 deg still-air bank becomes at most 70 deg).
WIND_REF_MAX_SCALE = 3.0
#: The floor on cos(crab) in the wind reference's turn scale (a crab beyond 60 deg counts as 60).
WIND_REF_MIN_COS = 0.5


def _path_frame(v: torch.Tensor, course: torch.Tensor) -> torch.Tensor:
    """NED vectors (B, 3) in the path frame of a reference course (along, cross right +, down)."""
    c, s = torch.cos(course), torch.sin(course)
    return torch.stack((c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]), dim=-1)


def info_from_out(out: Mapping[str, torch.Tensor], dtype: torch.dtype,
                  keys: Sequence[str] = tuple(INFO_KEYS)) -> dict[str, torch.Tensor]:
    """Collect the ``keys`` (default all ``INFO_KEYS``) of a core step output as float tensors."""
    return {k: out[k].to(dtype) for k in keys}


class GameCore:
    """Constants of the game plus its pure batched functions.

    Args:
        config: game settings. aircraft: aircraft parameters (default CZ-150).
        device: torch device of every tensor.
        compile: wrap :meth:`step` in ``torch.compile`` (static shapes) and :meth:`fresh` in
            a dynamic-batch ``torch.compile`` (compiles on first use, then the inductor cache
            serves it; compile times and speed-ups: docs/benchmarks.md).
    """

    def __init__(self, config: EnvConfig | None = None, aircraft: AircraftParams | None = None,
                 device: torch.device | str = "cpu", compile: bool = False) -> None:
        self.cfg = cfg = config or EnvConfig()
        self.params = aircraft or AircraftParams()
        self.device = torch.device(device)
        self.dtype = dt = getattr(torch, cfg.dtype)
        self.bank = PathBank(
            default_patterns(cfg.kappas, cfg.gammas), cfg.airspeed, self.params, cfg.path_ds,
            cfg.window_back, cfg.window_ahead, dt, self.device,
        )
        self.n_patterns = len(self.bank)
        # cumulative pattern distribution of a reset (patterns are kappa-major)
        w = cfg.kappa_weights or (1.0,) * len(cfg.kappas)
        pw = torch.tensor([wk for wk in w for _ in cfg.gammas], dtype=torch.float64)
        cdf = torch.cumsum(pw / pw.sum(), 0)[:-1]
        self._pattern_cdf = None if not cfg.kappa_weights else cdf.to(dt).to(self.device)
        self.n_steps = self.bank.n_steps(cfg.dt)
        dcfg = cfg.disturbances
        self.dryden = DrydenModel(dcfg.w20, dcfg.turbulence_height, dcfg.turbulence_airspeed,
                                  cfg.dt)
        self._dry = self.dryden.tensors(dt, self.device)
        self.process = UncertaintyProcess(self.params.uncertainty, cfg.uncertainty, dt,
                                          self.device, dt=cfg.dt)
        self.cmd_min, self.cmd_max = command_limits(self.params, dt, self.device)
        self.cmd_mid = 0.5 * (self.cmd_min + self.cmd_max)
        self.cmd_half = 0.5 * (self.cmd_max - self.cmd_min)
        self.action_half = torch.tensor(cfg.action_half_range, dtype=dt, device=self.device)
        self._alpha_limit = math.radians(cfg.alpha_limit_deg)
        self._alpha_gain = cfg.alpha_limit_gain
        self._bank_limit = math.radians(cfg.bank_limit_deg)
        self._pitch_limit = math.radians(cfg.pitch_limit_deg)
        std = dcfg.sensor_std if dcfg.sensor_noise else (0.0,) * 13
        self.sensor_std = torch.tensor(std, dtype=dt, device=self.device)
        gstd = dcfg.gps_velocity_std if dcfg.sensor_noise else (0.0,) * 3
        self.gps_velocity_std = torch.tensor(gstd, dtype=dt, device=self.device)
        self.ground_velocity_scale = torch.tensor(cfg.ground_velocity_scale, dtype=dt,
                                                  device=self.device)
        self.observe_ground_velocity = cfg.observation == "ground_velocity"
        astd = dcfg.air_data_std if dcfg.sensor_noise else (0.0, 0.0)
        self.air_data_std = torch.tensor(astd, dtype=dt, device=self.device)
        self.air_data_scale = torch.tensor(cfg.air_data_scale, dtype=dt, device=self.device)
        self.observe_air_data = bool(cfg.air_data)
        self.air_data_dim = len(AIR_DATA_NAMES) if cfg.air_data else 0  # the trailing channels
        self.path_preview = bool(cfg.path_preview)
        self.preview_dim = len(PREVIEW_NAMES) if cfg.path_preview else 0  # the last channels
        self.preview_scale = torch.tensor((KAPPA_SCALE, GAMMA_SCALE, cfg.preview_scale),
                                          dtype=dt, device=self.device)
        self.oracle_dim = len(ORACLE_NAMES) if cfg.oracle_delta_c else 0  # diagnostic, last
        self.track_scale = torch.tensor(cfg.tracking_scale, dtype=dt, device=self.device)
        rc = cfg.reward
        self.k1 = torch.tensor([rc.k1_rates] * 3 + [rc.k1_attitude] * 3 + [rc.k1_position] * 3,
                               dtype=dt, device=self.device)
        self.k2 = torch.tensor([rc.k2_rates] * 3 + [rc.k2_attitude] * 3 + [rc.k2_position] * 3,
                               dtype=dt, device=self.device)
        tc = cfg.termination
        # env.attitude_margin_deg / airspeed_margin: the training envs' safety margin
        self._max_roll = math.radians(tc.max_roll_deg - cfg.attitude_margin_deg)
        self._max_pitch = math.radians(tc.max_pitch_deg - cfg.attitude_margin_deg)
        self._min_airspeed = tc.min_airspeed + cfg.airspeed_margin
        self.max_delay = dcfg.max_delay
        self.agents = cfg.agents
        self.integral_index = [TRACKING_NAMES.index(c) for c in cfg.integral_channels]
        self.integral_scale = torch.tensor(cfg.integral_scales, dtype=dt, device=self.device)
        self._integral_gain = cfg.dt / cfg.integral_tau
        # leaky integral: m + dt (e - m / tau) = m + (dt / tau) (tau e - m), the filter of tau e
        self._integral_input = cfg.integral_tau if cfg.integral_mode == "leaky" else 1.0
        # the path-error integrator: b += dt * gain * e on the measured cross / down errors
        self.path_integrator = bool(cfg.path_integrator)
        self._bias_index = [TRACKING_NAMES.index("cross"), TRACKING_NAMES.index("down")]
        self._bias_gain = cfg.dt * cfg.path_integral_gain
        # the wind-corrected attitude reference (env.wind_reference): in the aircraft's reward
        # unless "off", in its observation for "bank" (rates, roll) and "full" (and heading)
        self.wind_reward = cfg.wind_reference != "off"
        self.wind_observed = cfg.wind_reference in ("bank", "full")
        self._wind_course_observed = cfg.wind_reference == "full"
        # the blended reference of the reward (env.reward.blend_length; 0: the paper's step)
        self.reward_blend = float(cfg.reward.blend_length)
        if self.reward_blend > 0.0:
            shortest = self.bank.shortest_segment
            if self.reward_blend > shortest:
                raise ValueError(f"env.reward.blend_length must be at most the shortest "
                                 f"segment ({shortest:.1f} m), got {self.reward_blend!r}")
        # turn anticipation (env.turn_lead): the aircraft flies by the segment trims this far
        # ahead of the virtual vehicle
        self.turn_lead = float(cfg.turn_lead)
        if self.turn_lead > self.bank.shortest_segment:
            raise ValueError(f"env.turn_lead must be at most the shortest segment "
                             f"({self.bank.shortest_segment:.1f} m), got {self.turn_lead!r}")
        # a smoothed switch (env.turn_blend): those trims blended over this arc length at
        # each boundary instead of stepped
        self.turn_blend = float(cfg.turn_blend)
        if self.turn_blend > self.bank.shortest_segment:
            raise ValueError(f"env.turn_blend must be at most the shortest segment "
                             f"({self.bank.shortest_segment:.1f} m), got {self.turn_blend!r}")
        #: whether the aircraft flies by trims other than those at s (lead or blend)
        self.anticipating = bool(self.turn_lead or self.turn_blend)
        # the integrating trim: b += dt / tau (delta_cmd - delta_cmd_ref - b) on its channels
        self.auto_trim = bool(cfg.auto_trim)
        self._trim_gain = torch.tensor(
            [cfg.dt / cfg.auto_trim_tau if c in cfg.auto_trim_channels else 0.0
             for c in COMMAND_CHANNELS], dtype=dt, device=self.device)
        self._trim_limit = cfg.auto_trim_limit * self.action_half
        self.aircraft_obs_names = cfg.aircraft_obs_names
        self.obs_dim = {"aircraft": len(self.aircraft_obs_names),
                        "adversary": len(ADVERSARY_OBS_NAMES)}
        self.privileged_dim = len(PRIVILEGED_NAMES)
        self.act_dim = {"aircraft": S.COMMAND_DIM, "adversary": S.DELTA_C_DIM}
        self.step = torch.compile(self.step_eager, dynamic=False) if compile else self.step_eager
        self._compiled = bool(compile)
        # one kernel for every batch size >= 2 (a single env is padded to two, see fresh());
        # only the batch dimension of the inputs is dynamic (marked per call), constants static
        self._fresh = torch.compile(self.fresh_eager) if compile else self.fresh_eager

    # ------------------------------------------------------------------ reset
    def initial_state(
        self,
        seed: torch.Tensor,
        episode: torch.Tensor,
        pattern: torch.Tensor | None = None,
        wind: torch.Tensor | None = None,
        delay: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Fresh episode states for a batch (docs/modelling.md, "Reset and termination").

        Args:
            seed: (B,) long env seeds. episode: (B,) long episode counters (draws differ per
                episode). pattern, wind, delay: optional overrides, (B,) long, (B, 3) NED
                [m/s] and (B,) long; drawn from the seeded streams when None.

        Returns:
            The state dict (module docstring) at t = 0 with the virtual vehicle projected.
        """
        dev, dt = self.device, self.dtype
        seed = seed.to(dev, torch.long)
        episode = episode.to(dev, torch.long)
        b = seed.shape[0]
        key = rng.episode_key(seed, episode)
        # every reset draw in one hash pass (channel blocks of rng.CH_RESET)
        ur = rng.uniform(key, torch.full_like(key, -1), rng.CH_RESET, rng.N_RESET, dt)
        u = ur[:, 2:4]
        if pattern is None and self._pattern_cdf is None:
            pattern = (u[:, 0] * self.n_patterns).long().clamp(max=self.n_patterns - 1)
        elif pattern is None:  # env.kappa_weights
            pattern = torch.searchsorted(self._pattern_cdf, u[:, 0].contiguous(), right=True)
        pattern = pattern.to(dev, torch.long)
        if delay is None:
            delay = (u[:, 1] * (self.max_delay + 1)).long().clamp(max=self.max_delay)
        delay = delay.to(dev, torch.long)
        if wind is None:
            wind = sample_wind(key, self.cfg.disturbances, dt, ur[:, 0:2])
        wind = wind.to(dev, dt)
        ref = self.bank.lookup(pattern, torch.zeros(b, dtype=dt, device=dev))
        x = ref.state.clone()
        x[:, S.POS] = ref.position
        x[:, S.PSI] = ref.psi
        n = rng.box_muller(ur[:, 8:32])
        oc = self.cfg.initial_offset
        x[:, S.POS] += oc.position * n[:, 0:3]
        x[:, S.VEL] += oc.velocity * n[:, 3:6]
        x[:, S.EULER] += oc.attitude * n[:, 6:9]
        x[:, S.RATES] += oc.rates * n[:, 9:12]
        if self.cfg.disturbances.turbulence:
            turb = self.dryden.initial_state(rng.box_muller(ur[:, 40:50]))
        else:
            turb = torch.zeros(b, 5, dtype=dt, device=dev)
        cmd = ref.delta_cmd.clone()
        s0 = self.bank.project(pattern, torch.zeros(b, dtype=dt, device=dev), x[:, S.POS])
        extra = {}
        if self.integral_index:
            extra["integ"] = torch.zeros(b, len(self.integral_index), dtype=dt, device=dev)
        if self.path_integrator:
            extra["path_bias"] = torch.zeros(b, 2, dtype=dt, device=dev)
        if self.auto_trim:
            extra["trim_bias"] = torch.zeros(b, 4, dtype=dt, device=dev)
        return {
            "x": x,
            "turb": turb,
            "wind": wind,
            "delta_c": self.process.initial(ur[:, 32:38]),
            "cmd_prev": cmd,
            "cmd_queue": cmd.unsqueeze(1).repeat(1, self.max_delay + 1, 1),
            "delay": delay,
            "pattern": pattern,
            "s": s0,
            "t": torch.zeros(b, dtype=torch.long, device=dev),
            "key": key,
            "seed": seed,
            "episode": episode,
            **extra,
        }

    def fresh(self, seed: torch.Tensor, episode: torch.Tensor,
              pattern: torch.Tensor | None = None, wind: torch.Tensor | None = None,
              delay: torch.Tensor | None = None
              ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """:meth:`initial_state` and its :meth:`observe` in one call (what a reset needs).

        Same arguments as :meth:`initial_state`. With ``compile=True`` this runs one
        dynamic-batch compiled kernel for any number of envs (resets touch a varying subset
        of a batch, so a static-shape compile would recompile per size); a batch of one is
        padded to two so that size 1 needs no second compile.
        """
        if not self._compiled:
            return self._fresh(seed, episode, pattern, wind, delay)
        b = seed.shape[0]
        args = [None if v is None else (torch.cat((v, v)) if b == 1 else v)
                for v in (seed, episode, pattern, wind, delay)]
        for v in args:
            if v is not None:
                torch._dynamo.mark_dynamic(v, 0)
        st, obs = self._fresh(*args)
        if b == 1:
            return {k: v[:1] for k, v in st.items()}, {k: v[:1] for k, v in obs.items()}
        return st, obs

    def fresh_eager(self, seed, episode, pattern, wind, delay):
        """:meth:`fresh` without compilation (positional arguments, all but seed, episode may
        be None).
        """
        state = self.initial_state(seed, episode, pattern=pattern, wind=wind, delay=delay)
        return state, self.observe(state)

    @staticmethod
    def merge(old: dict[str, torch.Tensor], new: dict[str, torch.Tensor], mask: torch.Tensor
              ) -> dict[str, torch.Tensor]:
        """Per-env select: ``new`` where mask (B,) is true, else ``old``."""
        out = {}
        for k, v in old.items():
            m = mask.reshape(-1, *([1] * (v.dim() - 1)))
            out[k] = torch.where(m, new[k], v)
        return out

    @staticmethod
    def policy_context(obs: dict[str, torch.Tensor], state: dict[str, torch.Tensor]
                       ) -> dict[str, torch.Tensor]:
        """What a fixed policy with ``uses_context = True`` receives besides its observation.

        ``tracking_error`` (B, 13) raw y_meas - y_ref (``TRACKING_NAMES``), ``cmd_ref`` (B, 4)
        delta_cmd_ref, ``kappa`` / ``gamma`` (B,) of the current segment, ``t`` (B,) step in the
        episode, ``segment_start`` (B,) bool, true at the episode's first step.
        """
        return {"tracking_error": obs["tracking_error"], "cmd_ref": obs["cmd_ref"],
                "kappa": obs["kappa"], "gamma": obs["gamma"], "t": state["t"],
                "segment_start": state["t"] == 0}

    @staticmethod
    def call_policy(policy, obs: torch.Tensor, context: dict[str, torch.Tensor]) -> torch.Tensor:
        """``policy(obs)``, or ``policy(obs, context)`` if it sets ``uses_context``
        (:func:`cz150_marl.envs.policy.call_policy`).
        """
        return _policy.call_policy(policy, obs, context)

    @staticmethod
    def scatter(old: dict[str, torch.Tensor], new: dict[str, torch.Tensor], index: torch.Tensor
                ) -> dict[str, torch.Tensor]:
        """``old`` with rows ``index`` (K,) replaced by the K rows of ``new`` (a new dict)."""
        return {k: v.index_copy(0, index, new[k]) for k, v in old.items()}

    # ------------------------------------------------------------ observation
    def gust(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """Body-axis gust velocity (B, 3) [m/s] of the Dryden state."""
        return state["turb"] @ self._dry["CT"]

    def _errors(self, state: dict[str, torch.Tensor], noisy: bool
                ) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """Tracking error y - y_ref (B, 13) (measured if noisy, else true) and the reference."""
        x = state["x"]
        ref = self.bank.lookup(state["pattern"], state["s"])
        gust = self.gust(state)
        force, _, airspeed = loads(x, self.params, state["wind"], gust, state["delta_c"])
        y = torch.cat(
            (x[:, S.RATES], airspeed.unsqueeze(-1), x[:, S.EULER], x[:, S.POS],
             force / self.params.mass),
            dim=-1,
        )
        if noisy:
            y = y + self._sensor_noise(state)
        e_pos = self.bank.path_frame_error(y[:, D.SENSOR_POS], ref)
        err = torch.cat(
            (
                y[:, D.SENSOR_RATES] - ref.state[:, S.RATES],
                (y[:, D.SENSOR_AIRSPEED] - self.cfg.airspeed).unsqueeze(-1),
                y[:, D.SENSOR_ROLL_PITCH] - ref.state[:, S.ROLL_PITCH],
                _wrap(y[:, D.SENSOR_PSI] - ref.psi).unsqueeze(-1),
                e_pos,
                y[:, D.SENSOR_FB] - ref.f_b,
            ),
            dim=-1,
        )
        return err, airspeed, ref

    def ground_velocity_error(self, state: dict[str, torch.Tensor], ref, noisy: bool
                              ) -> torch.Tensor:
        """GPS ground velocity minus V_r * tangent, in the path frame (B, 3) [m/s].

        The inertial velocity (body axes in the state) is rotated into NED; the reference
        moves along the path's unit tangent at the trim airspeed V_r. Components: along the
        reference course, cross-track to its right, down (``GROUND_VELOCITY_NAMES``). With
        ``noisy`` the GPS velocity noise (``disturbances.gps_velocity_std``, NED) is added.
        """
        v = self.ground_velocity(state, noisy=False) - self.cfg.airspeed * ref.tangent
        if noisy:  # (added after the reference velocity: the shipped runs' rounding)
            v = v + self._gps_noise(state)
        return _path_frame(v, ref.course)

    def ground_velocity(self, state: dict[str, torch.Tensor], noisy: bool) -> torch.Tensor:
        """The GPS ground velocity (B, 3) in NED [m/s]: the inertial velocity (body axes in
        the state) rotated into NED, with ``noisy`` plus the GPS velocity noise (the same draw
        as :meth:`ground_velocity_error`'s: one measurement per step).
        """
        x = state["x"]
        v = body_to_ned(x[:, S.EULER], x[:, S.VEL])
        return v + self._gps_noise(state) if noisy else v

    def _gps_noise(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """The step's GPS velocity noise (B, 3), NED [m/s]."""
        return self.gps_velocity_std * rng.normal(state["key"], state["t"], rng.CH_GPS, 3,
                                                  self.dtype)

    def wind_referenced(self, err: torch.Tensor, state: dict[str, torch.Tensor], ref: Any,
                        noisy: bool, course: bool = True) -> torch.Tensor:
        """The tracking error (B, 13) with its rate, roll and heading entries taken about the
        wind-corrected reference (``env.wind_reference``; docs/modelling.md, "Observations").

        The path's reference is the still-air trim; in a steady wind the turn over ground
        needs a different bank and heading. With V_g the horizontal GPS ground speed, chi_g
        its course, V_h the trim's horizontal speed and c the crab angle (heading minus
        ground course, less the trim's own), f = V_g^2 / (V_h^2 cos c) scales the turn's
        centripetal acceleration V_h psi_dot_ref (the coordinated turn that holds the path's
        curvature over ground): tan phi_w = tan phi_ref + (f - 1) V_h psi_dot_ref / g and
        psi_dot_w = f psi_dot_ref (a straight segment keeps its trim); the rate references
        are the steady-turn kinematics of (phi_w, theta_ref, psi_dot_w); the heading entry
        becomes the ground course error chi_g - chi_ref (with ``course``; else it stays the
        trim's heading error). In still air on the trim, f = 1 and the error is the trim's.
        ``err`` is :meth:`_errors`'s (measured with ``noisy``, else true), ``ref`` its
        reference; the pitch, airspeed, position and specific force entries are unchanged.
        """
        v = self.ground_velocity(state, noisy)
        vg2 = v[:, 0] ** 2 + v[:, 1] ** 2
        chi_g = torch.atan2(v[:, 1], v[:, 0])
        psi_m = ref.psi + err[:, 6]
        crab = _wrap(psi_m - chi_g + ref.course - ref.psi)
        vh2 = self.cfg.airspeed ** 2 * (ref.tangent[:, 0] ** 2 + ref.tangent[:, 1] ** 2)
        f = (vg2 / (vh2 * torch.cos(crab).clamp(min=WIND_REF_MIN_COS))
             ).clamp(max=WIND_REF_MAX_SCALE)
        phi_t, theta_t = ref.state[:, S.ROLL_PITCH].unbind(-1)
        rates_t = ref.state[:, S.RATES]
        psi_dot_t = (rates_t[:, 1] * torch.sin(phi_t) + rates_t[:, 2] * torch.cos(phi_t)
                     ) / torch.cos(theta_t)
        # the turn's extra centripetal acceleration (f - 1) V_h psi_dot_ref, banked for; a
        # straight trim's own bank (the propeller's torque and slipstream) is kept as it is
        phi_w = torch.atan(torch.tan(phi_t) + (f - 1.0) * vh2.sqrt() * psi_dot_t / self.params.g)
        psi_dot_w = f * psi_dot_t
        rates_w = psi_dot_w.unsqueeze(-1) * torch.stack(
            (-torch.sin(theta_t), torch.sin(phi_w) * torch.cos(theta_t),
             torch.cos(phi_w) * torch.cos(theta_t)), dim=-1)
        return torch.cat((
            err[:, 0:3] + rates_t - rates_w,
            err[:, 3:4],
            (err[:, 4] + phi_t - phi_w).unsqueeze(-1),
            err[:, 5:6],
            _wrap(chi_g - ref.course).unsqueeze(-1) if course else err[:, 6:7],
            err[:, 7:],
        ), dim=-1)

    def blended_reference(self, err: torch.Tensor, state: dict[str, torch.Tensor], ref: Any
                          ) -> tuple[torch.Tensor, Any]:
        """The tracking error (B, 13) and reference with the rate and roll / pitch references
        blended across segment boundaries over ``env.reward.blend_length``
        (:meth:`~cz150_marl.paths.PathBank.blended_state`); ``err`` and ``ref`` are
        :meth:`_errors`'s at ``state``. The other entries (airspeed, heading, position,
        specific force) are unchanged.
        """
        blended = self.bank.blended_state(state["pattern"], state["s"], self.reward_blend)
        x_ref = ref.state.clone()
        x_ref[:, S.RATES] = blended[:, S.RATES]
        x_ref[:, S.ROLL_PITCH] = blended[:, S.ROLL_PITCH]
        err = torch.cat((err[:, 0:3] + ref.state[:, S.RATES] - x_ref[:, S.RATES],
                         err[:, 3:4],
                         err[:, 4:6] + ref.state[:, S.ROLL_PITCH] - x_ref[:, S.ROLL_PITCH],
                         err[:, 6:]), dim=-1)
        return err, dataclasses.replace(ref, state=x_ref)

    def air_data(self, state: dict[str, torch.Tensor], noisy: bool) -> torch.Tensor:
        """Angle of attack and sideslip (B, 2) [rad] of the air-relative velocity (steady wind
        and gust included), as an air-data probe measures them: with ``noisy`` plus the probe
        noise (``disturbances.air_data_std``, its own random channel, so switching the option
        changes no other draw).
        """
        x = state["x"]
        _, alpha, beta = _air_data(relative_velocity(x, state["wind"], self.gust(state)))
        ab = torch.stack((alpha, beta), dim=-1)
        if noisy:
            ab = ab + self._probe_noise(state)
        return ab

    def _sensor_noise(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """The step's sensor noise (B, ``SENSOR_DIM``), in ``SENSOR_NAMES`` order."""
        return self.sensor_std * rng.normal(state["key"], state["t"], rng.CH_SENSOR,
                                            D.SENSOR_DIM, self.dtype)

    def _probe_noise(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """The step's air-data probe noise (B, 2) on alpha and beta [rad]."""
        return self.air_data_std * rng.normal(state["key"], state["t"], rng.CH_AIRDATA, 2,
                                              self.dtype)

    def privileged(self, state: dict[str, torch.Tensor], ref: Any = None) -> torch.Tensor:
        """The game's hidden variables for a centralised critic (B, 13), in [-1, 1]
        (``PRIVILEGED_NAMES``): Delta_C over its amplitude box, the steady wind in the path
        frame of the reference (along-track, cross-track right +, down) and the body-axis gust
        over ``PRIVILEGED_SCALE`` (squashed as the errors are), the input delay over
        ``max(1, max_delay)``. Noise-free; ``ref`` is the reference at ``state["s"]`` (looked
        up when None).
        """
        if ref is None:
            ref = self.bank.lookup(state["pattern"], state["s"])
        wind = _path_frame(state["wind"], ref.course)
        delay = state["delay"].to(self.dtype).unsqueeze(-1) / max(1, self.max_delay)
        out = torch.cat((
            self.process.normalise(state["delta_c"]),
            self.squash(wind / PRIVILEGED_SCALE["wind"]),
            self.squash(self.gust(state) / PRIVILEGED_SCALE["gust"]),
            delay,
        ), dim=-1)
        return torch.nan_to_num(out, 0.0).clamp(-1.0, 1.0)

    def squash(self, z: torch.Tensor) -> torch.Tensor:
        """Bound scaled error channels: clip to [-1, 1], or softsign z / (1 + |z|)
        (``env.obs_squash``); NaN stays NaN (the observation maps it to 0).
        """
        if self.cfg.obs_squash == "softsign":
            z = z.clamp(-1e6, 1e6)
            return z / (1.0 + z.abs())
        return z.clamp(-1.0, 1.0)

    def guidance_reference(self, pattern: torch.Tensor, s: torch.Tensor, ref: Any = None
                           ) -> PathLookup:
        """The reference the aircraft flies by: with ``env.turn_lead`` the reference at s
        (``ref``, looked up when None) with the segment trims (``segment``, ``state``,
        ``delta_cmd``, ``f_b``, ``kappa``, ``gamma``) of arc length s + turn_lead, so each
        segment's trim is switched in turn_lead metres before its start; with
        ``env.turn_blend`` those trims are blended across each boundary
        (:meth:`~cz150_marl.paths.PathBank.blended_trims`; ``segment`` stays the one at
        s + turn_lead). Its geometric entries (position, heading, course, tangent) stay at
        s. Without either, ``ref`` itself.
        """
        if ref is None:
            ref = self.bank.lookup(pattern, s)
        if not self.anticipating:
            return ref
        if self.turn_blend:
            ahead = self.bank.blended_trims(pattern, s + self.turn_lead, self.turn_blend)
            return PathLookup(position=ref.position, psi=ref.psi, course=ref.course,
                              tangent=ref.tangent, **ahead)
        ahead = self.bank.lookup(pattern, s + self.turn_lead)
        return PathLookup(position=ref.position, psi=ref.psi, course=ref.course,
                          tangent=ref.tangent, segment=ahead.segment, state=ahead.state,
                          delta_cmd=ahead.delta_cmd, f_b=ahead.f_b, kappa=ahead.kappa,
                          gamma=ahead.gamma)

    def delta_cmd_ref(self, pattern: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """delta_cmd_ref (B, 4), the trim command the action map is centred on: the segment's
        at s, with ``env.turn_lead`` at s + turn_lead, with ``env.turn_blend`` blended
        (:meth:`guidance_reference`'s, without looking up the geometric reference the
        command does not need).
        """
        if self.turn_blend:
            return self.bank.blended_command(pattern, s + self.turn_lead, self.turn_blend)
        return self.bank.lookup(pattern, s + self.turn_lead).delta_cmd

    def _anticipated(self, err: torch.Tensor, ref: Any, guide: Any) -> torch.Tensor:
        """The tracking error ``err`` (B, 13), taken about ``ref``, re-taken about the trims of
        ``guide`` (:meth:`guidance_reference`): its rate, roll, pitch and specific-force
        entries; airspeed, heading and position entries are unchanged (exactly ``err``
        where both references share a segment).
        """
        z = err.new_zeros(err.shape[0], 1)
        return err + torch.cat((ref.state[:, S.RATES] - guide.state[:, S.RATES], z,
                                ref.state[:, S.ROLL_PITCH] - guide.state[:, S.ROLL_PITCH],
                                z, z, z, z, ref.f_b - guide.f_b), dim=-1)

    def guidance_error(self, err: torch.Tensor, source: dict[str, torch.Tensor]
                       ) -> torch.Tensor:
        """The tracking error (B, 13) as the aircraft's policy reads it: with
        ``env.path_integrator`` the cross-track and down entries plus the integrator's bias
        ``source["path_bias"]`` (``source`` a state or its observation, which both carry it;
        the path shifted by -b), else ``err`` itself.
        """
        if not self.path_integrator:
            return err
        i, j = self._bias_index
        return torch.cat((err[:, :i], err[:, i:j + 1] + source["path_bias"], err[:, j + 1:]),
                         dim=-1)

    def scaled_errors(self, err: torch.Tensor) -> torch.Tensor:
        """The tracking-error block of both agents' observations: ``squash(err / scale)``."""
        return self.squash(err / self.track_scale)

    def margin(self, cmd: torch.Tensor, cmd_ref: torch.Tensor) -> torch.Tensor:
        """Control margin m (B, 4) in [0, 1]: 1 at cmd = cmd_ref, 0 at a limit (paper III-C)."""
        up = ((self.cmd_max - cmd) / (self.cmd_max - cmd_ref)).clamp(min=0.0)
        down = ((cmd - self.cmd_min) / (cmd_ref - self.cmd_min)).clamp(min=0.0)
        return torch.minimum(up, down).clamp(max=1.0)

    def observe(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Normalised observations of both agents and the true path error.

        Returns:
            dict with ``aircraft`` (B, 27, or 30 with ``env.observation="ground_velocity"``)
            and ``adversary`` (B, 19) observations in [-1, 1] (layouts
            ``self.aircraft_obs_names`` / ``ADVERSARY_OBS_NAMES``), ``path_error`` (B,) [m]
            (true), the raw ``tracking_error`` (B, 13), ``cmd_ref`` (B, 4), ``kappa`` and
            ``gamma`` (B,), and with the ground velocity its raw ``ground_velocity_error``
            (B, 3) [m/s]; with ``env.integral_channels`` the filtered errors ``integral_error``
            (B, I) (the state's ``integ``: filtered up to the previous step, so a step's own
            error enters the next observation); with ``env.air_data`` the measured
            ``air_data`` (B, 2) [rad] (:meth:`air_data`); with ``env.path_integrator`` the
            integrator's ``path_bias`` (B, 2) [m], which the aircraft's error block (not
            ``tracking_error``, not the adversary's) includes (:meth:`guidance_error`); with
            ``env.path_preview`` the next segment's ``preview`` (B, 3) (kappa [1/m], gamma
            [rad], arc length to its start [m]; :meth:`PathBank.preview`).
        """
        err, _, ref = self._errors(state, noisy=True)
        e = self.scaled_errors(err)
        guide = self.guidance_reference(state["pattern"], state["s"], ref)
        own = self._anticipated(err, ref, guide) if self.anticipating else err
        if self.wind_observed:
            own = self.wind_referenced(own, state, guide, noisy=True,
                                       course=self._wind_course_observed)
        g = self.guidance_error(own, state)
        e_air = (self.scaled_errors(g) if (self.path_integrator or self.wind_observed
                                           or self.anticipating) else e)
        cmd_prev = state["cmd_prev"]
        margin = self.margin(cmd_prev, guide.delta_cmd)
        parts = [
            e_air,
            (guide.delta_cmd - self.cmd_mid) / self.cmd_half,
            (cmd_prev - self.cmd_mid) / self.cmd_half,
            margin,
            (guide.kappa / KAPPA_SCALE).unsqueeze(-1),
            (guide.gamma / GAMMA_SCALE).unsqueeze(-1),
        ]
        extra = {}
        if self.wind_observed or self.anticipating:
            extra["aircraft_error"] = own
        if self.path_integrator:
            extra["path_bias"] = state["path_bias"]
        if self.observe_ground_velocity:
            gv = self.ground_velocity_error(state, ref, noisy=True)
            parts.append(self.squash(gv / self.ground_velocity_scale))
            extra["ground_velocity_error"] = gv
        if self.integral_index:
            parts.append(self.squash(state["integ"] / self.integral_scale))
            extra["integral_error"] = state["integ"]
        if self.observe_air_data:
            ab = self.air_data(state, noisy=True)
            parts.append(self.squash(ab / self.air_data_scale))
            extra["air_data"] = ab
        if self.path_preview:
            pv = self.bank.preview(state["pattern"], state["s"])
            parts.append(self.squash(pv / self.preview_scale))
            extra["preview"] = pv
        if self.oracle_dim:
            parts.append(self.process.normalise(state["delta_c"]))
        obs_air = torch.cat(parts, dim=-1)
        obs_adv = torch.cat((e, self.process.normalise(state["delta_c"])), dim=-1)
        true_pos_err = state["x"][:, S.POS] - ref.position
        return {
            "aircraft": torch.nan_to_num(obs_air, 0.0).clamp(-1.0, 1.0),
            "adversary": torch.nan_to_num(obs_adv, 0.0).clamp(-1.0, 1.0),
            "path_error": true_pos_err.norm(dim=-1),
            "tracking_error": err,
            "cmd_ref": guide.delta_cmd,
            "kappa": guide.kappa,
            "gamma": guide.gamma,
            **extra,
        }

    def raw_observation(self, state: dict[str, torch.Tensor],
                        obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The aircraft observation in physical units (B, obs_dim), before scaling: tracking
        error, delta_cmd_ref, delta_cmd_{k-1}, margin, kappa, gamma[, ground-velocity error]
        [, filtered errors][, alpha, beta][, next kappa, next gamma, to next] (what an
        exported policy takes; ``obs`` = ``observe(state)``; the tracking error as the policy
        reads it, :meth:`guidance_error`).
        """
        cmd_ref, cmd_prev = obs["cmd_ref"], state["cmd_prev"]
        parts = [self.guidance_error(self.aircraft_error(obs), obs), cmd_ref, cmd_prev,
                 self.margin(cmd_prev, cmd_ref),
                 obs["kappa"].unsqueeze(-1), obs["gamma"].unsqueeze(-1)]
        if self.observe_ground_velocity:
            parts.append(obs["ground_velocity_error"])
        if self.integral_index:
            parts.append(obs["integral_error"])
        if self.observe_air_data:
            parts.append(obs["air_data"])
        if self.path_preview:
            parts.append(obs["preview"])
        if self.oracle_dim:  # already in its normalised units (no physical form to export)
            parts.append(obs["aircraft"][:, -self.oracle_dim:])
        return torch.cat(parts, dim=-1)

    def aircraft_error(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The raw tracking error (B, 13) the aircraft's observation is made of: with
        ``env.wind_reference`` "bank" or "full" about the wind-corrected reference
        (``obs["aircraft_error"]``, :meth:`wind_referenced`), with ``env.turn_lead`` about the
        trims ahead (:meth:`guidance_reference`), else ``obs["tracking_error"]`` (the trim
        reference at s, which the adversary and fixed controllers always read).
        """
        return (obs["aircraft_error"] if (self.wind_observed or self.anticipating)
                else obs["tracking_error"])

    def zero_info(self, b: int) -> dict[str, torch.Tensor]:
        """The step-info entries with neutral values (what reset reports)."""
        z = torch.zeros(b, dtype=self.dtype, device=self.device)
        info = {f"reward_{n}": z for n in REWARD_TERMS}
        info["delta_c"] = torch.zeros(b, 6, dtype=self.dtype, device=self.device)
        info["cmd"] = torch.zeros(b, 4, dtype=self.dtype, device=self.device)
        info["saturated"] = torch.zeros(b, 4, dtype=torch.bool, device=self.device)
        return info

    # ------------------------------------------------------------------- step
    def command(self, state: dict[str, torch.Tensor], action: torch.Tensor,
                clip_action: bool = True, protect: bool = True) -> torch.Tensor:
        """delta_cmd_k (B, 4) = clip(delta_cmd_ref(s_k) + clip(a, -1, 1) * half_range), then
        the envelope protection's floors (``env.alpha_limiter``, ``env.speed_protection``;
        ``protect=False`` leaves them out: the command as the policy's action map gives it,
        what the ONNX export outputs).

        With ``clip_action=False`` the action is not clipped to [-1, 1] first, so only the
        command limits (docs/modelling.md, "Aircraft model") bound the command. This is for
        a fixed controller such as the UIC, whose command delta_cmd_ref + u is limited by the
        command limits only, as in the authors' simulation (docs/uic.md,
        "Plants, synthesis, shipped set, policy").
        """
        ref_cmd = self.delta_cmd_ref(state["pattern"], state["s"])
        cmd = self._limited_command(ref_cmd, action, clip_action)
        return self._protected(state, self._trimmed(state, cmd), ref_cmd) if protect else cmd

    def _trimmed(self, state: dict[str, torch.Tensor], cmd: torch.Tensor) -> torch.Tensor:
        """The command with the integrating trim's bias added (``env.auto_trim``), within the
        command limits; unchanged without it.
        """
        if not self.auto_trim:
            return cmd
        return torch.minimum(torch.maximum(cmd + state["trim_bias"], self.cmd_min),
                             self.cmd_max)

    def _next_trim_bias(self, bias: torch.Tensor, cmd: torch.Tensor, ref_cmd: torch.Tensor
                        ) -> torch.Tensor:
        """b_k+1 = clip(b_k + dt / tau (delta_cmd_k - delta_cmd_ref,k - b_k), delta_min -
        delta_cmd_ref,k, delta_max - delta_cmd_ref,k), and |b| <= auto_trim_limit *
        half_range, on the trim's channels, frozen in the direction of a command limit the
        command sits at (conditional integration; ``cmd`` the
        command with the bias, before the envelope protection's floors).
        """
        step = self._trim_gain * (cmd - ref_cmd - bias)
        # conditional integration (anti-windup): no growth towards a command limit the
        # command already sits at, where the deviation is the limit's, not the policy's
        step = torch.where(((cmd >= self.cmd_max) & (step > 0))
                           | ((cmd <= self.cmd_min) & (step < 0)), 0.0, step)
        b = bias + step
        b = torch.minimum(torch.maximum(b, -self._trim_limit), self._trim_limit)
        return torch.minimum(torch.maximum(b, self.cmd_min - ref_cmd), self.cmd_max - ref_cmd)

    def _limited_command(self, ref_cmd: torch.Tensor, action: torch.Tensor,
                         clip_action: bool) -> torch.Tensor:
        """:meth:`command` from a known delta_cmd_ref (B, 4) (the step has it already)."""
        a = action.clamp(-1.0, 1.0) if clip_action else action
        cmd = ref_cmd + a * self.action_half
        return torch.minimum(torch.maximum(cmd, self.cmd_min), self.cmd_max)

    def _protected(self, state: dict[str, torch.Tensor], cmd: torch.Tensor,
                   ref_cmd: torch.Tensor) -> torch.Tensor:
        """The flight computer's envelope protection on the command (B, 4), from the measured
        air data (the probe's alpha with the air-data channel's draw, the airspeed with the
        sensor channel's): ``env.alpha_limiter`` holds the elevator at or above
        delta_e,ref - half_range_e + alpha_limit_gain (alpha_m - radians(alpha_limit_deg));
        ``env.speed_protection`` holds the throttle at or above
        delta_T,ref - half_range_T + protect_airspeed_gain (protect_airspeed - V_m). Both
        floors stop at the command limits; ``env.bank_limiter`` bounds the aileron the same
        way from the measured roll (a floor in right bank, a ceiling in left bank; the
        attitude sensor's draw), about delta_A,ref + b with ``env.bank_limit_trimmed`` and the
        integrating trim; ``env.pitch_limiter`` bounds the elevator the same way from the
        measured pitch (after the alpha limiter's floor); with ``env.attitude_lead`` both act on
        the attitude predicted that far ahead (:meth:`_limited_attitude`); unchanged with all
        off.
        """
        if not self.cfg.protected:
            return cmd
        parts = list(cmd.unbind(-1))
        if self.cfg.alpha_limiter or self.cfg.speed_protection:
            va, alpha, _ = _air_data(relative_velocity(state["x"], state["wind"],
                                                       self.gust(state)))
        if self.cfg.speed_protection or self.cfg.bank_limiter or self.cfg.pitch_limiter:
            sensor = self._sensor_noise(state)  # one draw for all (the same as observe's)
        if self.cfg.alpha_limiter:
            alpha = alpha + self._probe_noise(state)[:, 0]
            floor = (ref_cmd[:, 0] - self.action_half[0]
                     + self._alpha_gain * (alpha - self._alpha_limit))
            parts[0] = torch.minimum(torch.maximum(parts[0], floor), self.cmd_max[0])
        if self.cfg.speed_protection:
            va = va + sensor[:, D.SENSOR_AIRSPEED]
            floor = (ref_cmd[:, 3] - self.action_half[3]
                     + self.cfg.protect_airspeed_gain * (self.cfg.protect_airspeed - va))
            parts[3] = torch.minimum(torch.maximum(parts[3], floor), self.cmd_max[3])
        if self.cfg.bank_limiter or self.cfg.pitch_limiter:
            attitude = self._limited_attitude(state, sensor)
        if self.cfg.bank_limiter:
            phi = attitude[:, 0]
            centre = ref_cmd[:, 1]
            if self.cfg.bank_limit_trimmed and self.auto_trim:
                centre = centre + state["trim_bias"][:, 1]  # zero off the trim's channels
            parts[1] = self._attitude_bound(parts[1], 1, phi, centre, self._bank_limit,
                                            self.cfg.bank_limit_gain)
        if self.cfg.pitch_limiter:
            parts[0] = self._attitude_bound(parts[0], 0, attitude[:, 1], ref_cmd[:, 0],
                                            self._pitch_limit, self.cfg.pitch_limit_gain)
        return torch.stack(parts, dim=-1)

    def _limited_attitude(self, state: dict[str, torch.Tensor], sensor: torch.Tensor
                          ) -> torch.Tensor:
        """The (roll, pitch) (B, 2) [rad] the bank and pitch limiters act on: the measured
        attitude, and with ``env.attitude_lead`` T > 0 the attitude predicted T seconds ahead,
        (phi_m, theta_m) + T (phi_dot, theta_dot) from the measured body rates
        (:func:`~cz150_marl.physics.airdata.euler_rates`; ``sensor`` the step's draw).
        """
        euler = state["x"][:, S.EULER]
        measured = euler[:, :2] + sensor[:, D.SENSOR_ROLL_PITCH]
        lead = self.cfg.attitude_lead
        if not lead:
            return measured
        angles = torch.cat((measured, euler[:, 2:]), dim=-1)
        rates = euler_rates(angles, state["x"][:, S.RATES] + sensor[:, D.SENSOR_RATES])
        return measured + lead * rates[:, :2]

    def _attitude_bound(self, cmd: torch.Tensor, k: int, angle: torch.Tensor,
                        centre: torch.Tensor, limit: float, gain: float) -> torch.Tensor:
        """The bank / pitch limiter's law on channel k's command (B,): for angle > 0 a floor
        centre - half_range + gain (|angle| - limit) (positive aileron / elevator rolls left /
        pitches nose down), for angle < 0 the mirror ceiling, both within the command limits.
        """
        push = gain * (angle.abs() - limit)
        floor = centre - self.action_half[k] + push
        ceiling = centre + self.action_half[k] - push
        return torch.where(angle > 0, torch.minimum(torch.maximum(cmd, floor), self.cmd_max[k]),
                           torch.maximum(torch.minimum(cmd, ceiling), self.cmd_min[k]))

    def applied_action(self, action: torch.Tensor, cmd: torch.Tensor, cmd_ref: torch.Tensor,
                       clip_action: bool = True) -> torch.Tensor:
        """The aircraft action of a step as the env applied it (B, 4): clip(a, -1, 1), or for a
        controller with ``clip_action=False`` its command in action units,
        (delta_cmd - delta_cmd_ref(s_k)) / half_range (``cmd`` = the step's ``out["cmd"]``,
        ``cmd_ref`` = the observation's ``cmd_ref`` at step k).
        """
        if clip_action:
            return action.clamp(-1.0, 1.0)
        return (cmd - cmd_ref) / self.action_half

    @staticmethod
    def clips_action(policy: Any) -> bool:
        """Whether the env clips this aircraft policy's action to [-1, 1] (True unless the
        policy sets ``clip_action = False``, as the UIC does: it is limited by the command
        limits only).
        """
        return _policy.clips_action(policy)

    def _stochastic_action(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """The stochastic Delta_C action (B, 6), seeded: i.i.d. uniform on [-1, 1]; in the
        episodes that ``env.stochastic_dwell`` picks, +-1 per channel, re-drawn every
        ``env.dwell_time`` (a random phase per episode and channel); with
        ``env.dwell_roll_yaw_same`` Delta_C_N's bound follows Delta_C_L's.
        """
        key, t = state["key"], state["t"]
        a = 2.0 * rng.uniform(key, t, rng.CH_STOCHASTIC, 6, self.dtype) - 1.0
        p = self.cfg.stochastic_dwell
        if p <= 0.0:
            return a
        period = max(1, round(self.cfg.dwell_time / self.cfg.dt))
        episode = torch.full_like(t, -1)  # step -1: the episode's own draws
        u = rng.uniform(key, episode, rng.CH_DWELL, 7, self.dtype)
        block = (t.unsqueeze(-1) + (u[:, :6] * period).long()) // period  # (B, 6)
        sign = torch.cat([rng.uniform(key, block[:, i], rng.CH_DWELL + i, 1, self.dtype)
                          for i in range(6)], dim=-1)
        dwell = torch.where(sign < 0.5, -1.0, 1.0).to(a.dtype)
        same = self.cfg.dwell_roll_yaw_same
        if same is not None:  # dCN takes dCL's block and, with probability `same`, its sign
            coin = rng.uniform(key, block[:, 3], rng.CH_DWELL + 7, 1, self.dtype)
            roll = dwell[:, 3:4]
            dwell = torch.cat([dwell[:, :5], torch.where(coin < same, roll, -roll)], dim=-1)
        return torch.where(u[:, 6:] < p, dwell, a)

    def step_eager(self, state: dict[str, torch.Tensor], aircraft_action: torch.Tensor,
              adversary_action: torch.Tensor | None = None, clip_action: bool = True,
              adversary_mask: torch.Tensor | None = None
              ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """Advance every env one step, eagerly (``self.step`` is this or its compiled form).

        Args:
            state: the state dict at step k.
            aircraft_action: (B, 4) in [-1, 1] (clipped).
            adversary_action: (B, 6) in [-1, 1] (clipped); used in ``adversarial`` mode only.
            clip_action: clip the aircraft action to [-1, 1] (default); False leaves only the
                command limits (see :meth:`command`). Compiled, each value is one graph.
            adversary_mask: ``adversarial`` mode only, (B,) bool: envs where it is False draw
                Delta_C's action as the ``stochastic`` mode does instead of taking the
                adversary's (``train.adversary_share``); None: the adversary acts everywhere.

        Returns:
            (state at k+1, out) with ``out``: ``aircraft`` / ``adversary`` observations,
            ``reward`` (B,) aircraft reward (adversary: its negative), ``terminated``,
            ``truncated`` (B,) bool, ``end_cause`` (B,) long (0, or 1 + the index in
            :data:`END_CAUSES` of the first limit broken), ``path_error`` (B,) [m],
            ``reward_<term>`` (B,) for each of ``REWARD_TERMS``, ``delta_c`` (B, 6), ``cmd``
            (B, 4), ``saturated`` (B, 4).
        """
        dt = self.cfg.dt
        x = state["x"]
        ref_cmd = self.delta_cmd_ref(state["pattern"], state["s"])
        trimmed = self._trimmed(state, self._limited_command(ref_cmd, aircraft_action,
                                                              clip_action))
        cmd = self._protected(state, trimmed, ref_cmd)
        queue = torch.cat((cmd.unsqueeze(1), state["cmd_queue"][:, :-1]), dim=1)
        applied = queue.gather(1, state["delay"].view(-1, 1, 1).expand(-1, 1, 4)).squeeze(1)
        mode = self.cfg.uncertainty
        if mode == "adversarial":
            if adversary_action is None:
                raise ValueError("uncertainty='adversarial' needs an adversary action (B, 6)")
            b_act = adversary_action
            if adversary_mask is not None:
                b_act = torch.where(adversary_mask.unsqueeze(-1), b_act,
                                    self._stochastic_action(state))
        elif mode == "stochastic":
            b_act = self._stochastic_action(state)
        else:
            b_act = torch.zeros_like(state["delta_c"])
        delta_c = self.process.step(state["delta_c"], b_act)
        gust = self.gust(state)
        x_next = rk4_step(x, applied, self.params, dt, state["wind"], gust, delta_c,
                          (self.cmd_min, self.cmd_max))
        noise = rng.normal(state["key"], state["t"], rng.CH_DRYDEN, 5, self.dtype)
        turb = state["turb"] @ self._dry["AdT"] + noise @ self._dry["LdT"]
        if not self.cfg.disturbances.turbulence:
            turb = torch.zeros_like(turb)
        t_next = state["t"] + 1
        s_next = self.bank.project(state["pattern"], state["s"], x_next[:, S.POS])
        new = dict(state)
        new.update(x=x_next, turb=turb, delta_c=delta_c, cmd_prev=cmd, cmd_queue=queue,
                   s=s_next, t=t_next)
        if self.auto_trim:
            new["trim_bias"] = self._next_trim_bias(state["trim_bias"], trimmed, ref_cmd)
        # ---- reward on the true errors at k+1 and the command of step k
        err, airspeed, ref_next = self._errors(new, noisy=False)
        if self.reward_blend:  # paid about the trims blended across segment boundaries
            err, ref_next = self.blended_reference(err, new, ref_next)
        if self.wind_reward:  # the aircraft is paid for the attitude the wind needs
            err = self.wind_referenced(err, new, ref_next, noisy=False)
        track = self.k1 * torch.exp(-self.k2 * err[:, :10][:, [0, 1, 2, 4, 5, 6, 7, 8, 9]].abs())
        rc = self.cfg.reward
        m = self.margin(cmd, ref_cmd)
        terms = {
            "tracking_rates": track[:, 0:3].sum(-1),
            "tracking_attitude": track[:, 3:6].sum(-1),
            "tracking_position": track[:, 6:9].sum(-1),
            "tracking_airspeed": rc.k1_airspeed * torch.exp(-rc.k2_airspeed * err[:, 3].abs()),
            "margin": rc.k3 * torch.log(m + rc.margin_eps).sum(-1),
            "rate": -rc.k4 * (((cmd - state["cmd_prev"]) / self.cmd_half) ** 2).sum(-1),
        }
        if rc.k_path:  # env.reward.k_path: the linear path-error penalty (off: nothing computed)
            terms["tracking_position"] = (terms["tracking_position"]
                                          - rc.k_path * err[:, 7:10].norm(dim=-1))
        if rc.k_excess:  # env.reward.k_excess: the quadratic penalty beyond the dead zone
            excess = (err[:, 7:10].norm(dim=-1) - rc.excess_from).clamp(min=0.0)
            terms["tracking_position"] = terms["tracking_position"] - rc.k_excess * excess ** 2
        terms = {k: torch.nan_to_num(v, 0.0, 0.0, 0.0) for k, v in terms.items()}
        # ---- termination and truncation (docs/modelling.md, "Reset and termination")
        obs = self.observe(new)
        if self.integral_index:
            # the on-board filter of the measured errors (docs/modelling.md, "Observations")
            meas = self.guidance_error(self.aircraft_error(obs), obs)[:, self.integral_index]
            new["integ"] = state["integ"] + self._integral_gain * (
                self._integral_input * meas - state["integ"])
        if self.path_integrator:
            # the integrator of the measured (unbiased) cross-track and down errors, clipped
            lim = self.cfg.path_integral_limit
            meas = obs["tracking_error"][:, self._bias_index]
            new["path_bias"] = (state["path_bias"] + self._bias_gain * meas).clamp(-lim, lim)
        tc = self.cfg.termination
        euler = x_next[:, S.EULER]
        finite = torch.isfinite(x_next).all(-1) & torch.isfinite(obs["path_error"])
        broken = torch.stack((  # END_CAUSES order
            ~finite,
            obs["path_error"] > tc.max_path_error,
            airspeed < self._min_airspeed,
            airspeed > tc.max_airspeed,
            euler[:, 0].abs() > self._max_roll,
            euler[:, 1].abs() > self._max_pitch,
        ), dim=-1)
        terminated = broken.any(-1)
        # 1 + the first broken limit, 0 for none (argmax of a bool row: its first True)
        end_cause = torch.where(terminated, broken.to(torch.uint8).argmax(-1) + 1, 0)
        truncated = (t_next >= self.n_steps[state["pattern"]]) & ~terminated
        terms["termination"] = -rc.termination_penalty * terminated.to(x_next.dtype)
        reward = sum(terms.values())
        out = dict(obs)
        out.update({
            "path_error": torch.nan_to_num(obs["path_error"], 1e6, 1e6, 1e6),
            "reward": reward,
            "terminated": terminated,
            "end_cause": end_cause,
            "truncated": truncated,
            "delta_c": delta_c,
            "cmd": cmd,
            "saturated": (cmd <= self.cmd_min) | (cmd >= self.cmd_max),
        })
        out.update({f"reward_{k}": v for k, v in terms.items()})
        return new, out
