"""Typed configuration of the aircraft-vs-adversary game: the defaults of the Hydra group ``env``.

docs/modelling.md describes the settings: "Disturbances", "Coefficient process", "Reset and
termination".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs.channels import (
    AIR_DATA_SCALE,
    COMMAND_CHANNELS,
    GROUND_VELOCITY_SCALE,
    PREVIEW_SCALE,
    TRACKING_NAMES,
    TRACKING_SCALE,
    aircraft_obs_names,
)
from cz150_marl.paths import GAMMA_REF, K_REF
from cz150_marl.uncertainty import MODES

__all__ = ["RewardConfig", "TerminationConfig", "InitialOffsetConfig", "EnvConfig",
           "OBSERVATION_FIELDS", "INTEGRATOR_FIELDS", "ANTICIPATION_FIELDS",
           "FLIGHT_COMPUTER_FIELDS", "FLIGHT_COMPUTER_LAYERS", "FLIGHT_COMPUTERS",
           "flight_computer_settings", "flies_flight_computer", "WIND_REFERENCES",
           "env_config_from_dict"]

#: Settings of ``env.wind_reference``: where the wind-corrected attitude reference applies.
WIND_REFERENCES = ("off", "reward", "bank", "full")


def _check_positive(name: str, value, what: str = "") -> None:
    """Raise ValueError unless ``value`` is a finite number > 0 (``env.<name>`` in the message)."""
    if not (isinstance(value, (int, float)) and value > 0 and math.isfinite(value)):
        raise ValueError(f"env.{name} must be positive{what}, got {value!r}")


def _check_bool(name: str, value) -> None:
    """Raise ValueError unless ``value`` is a bool (a YAML true / false)."""
    if not isinstance(value, bool):
        raise ValueError(f"env.{name} must be true or false, got {value!r}")


def _check_non_negative(name: str, value) -> None:
    """Raise ValueError unless ``value`` is a finite number >= 0."""
    if not (isinstance(value, (int, float)) and value >= 0 and math.isfinite(value)):
        raise ValueError(f"env.{name} must be non-negative, got {value!r}")


@dataclass(frozen=True)
class RewardConfig:
    """Reward coefficients of paper III-D (defaults exactly as printed).

    Attributes:
        k1_rates, k2_rates: weight and decay of the p, q, r error terms (1/(rad/s)).
        k1_attitude, k2_attitude: phi, theta, psi terms (1/rad).
        k1_position, k2_position: along-, cross-track and vertical terms (1/m).
        k1_airspeed, k2_airspeed: an airspeed term k1 exp(-k2 abs(V_r - V_r,nom)) (1/(m/s));
            not in the paper (k1 = 0 there), an option of this project (docs/learning.md).
        k_path: weight of a linear path-error penalty -k_path * |p - p_ref| (1/m), added to
            the ``tracking_position`` term; not in the paper (0 there), an option of this
            project (docs/learning.md, section 5): the paper's exp(-0.37 e) terms are nearly
            flat beyond ~8 m, so they barely tell a 10 m excursion from a 15 m one.
        k_excess, excess_from: weight (1/m^2) and start (m) of a quadratic penalty on the path
            error beyond a dead zone, -k_excess * max(|p - p_ref| - excess_from, 0)^2, also
            booked in ``tracking_position``; not in the paper (0 there), an option of this
            project aimed at the largest errors, which MaxPE counts (docs/learning.md,
            section 5, "A penalty on the largest path errors").
        blend_length: arc length [m] over which the reward's rate and attitude references
            (p, q, r, phi, theta) pass from one segment's trim to the next, linearly and centred
            on the boundary (:meth:`cz150_marl.paths.PathBank.blended_state`); 0, as the
            paper, steps them at the boundary. A reward-only option of this project: the
            observation keeps the paper's stepped reference, so the aircraft interface does not
            change (docs/learning.md, section 5, "A blended reference in the reward").
        k3: weight of the log control-margin barrier. k4: weight of the command-rate penalty
            (on commands normalised per channel by the half-width of the limit box).
        margin_eps: the 1e-6 inside log(m + eps).
        termination_penalty: subtracted from the reward of the step that ends an episode early
            (a failure); 0 in the paper, an option of this project (docs/learning.md): with
            the margin and rate penalties a step's reward can be negative, and then an early
            end is not a loss to the aircraft.
    """

    k1_rates: float = 0.1
    k2_rates: float = 1.0
    k1_attitude: float = 0.2
    k2_attitude: float = 5.0
    k1_position: float = 0.5
    k2_position: float = 0.37
    k1_airspeed: float = 0.0
    k2_airspeed: float = 0.5
    k_path: float = 0.0
    k_excess: float = 0.0
    excess_from: float = 4.0
    blend_length: float = 0.0
    k3: float = 0.05
    k4: float = 0.2
    margin_eps: float = 1e-6
    termination_penalty: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k_path", "k_excess", "excess_from", "blend_length"):
            _check_non_negative(f"reward.{name}", getattr(self, name))


@dataclass(frozen=True)
class TerminationConfig:
    """Termination limits (terminated, not truncated; docs/modelling.md, Reset and termination)."""

    max_path_error: float = 50.0  # m
    min_airspeed: float = 8.0  # m/s
    max_airspeed: float = 40.0  # m/s
    max_roll_deg: float = 85.0  # deg (config boundary)
    max_pitch_deg: float = 60.0  # deg


@dataclass(frozen=True)
class InitialOffsetConfig:
    """Standard deviations of the random offset added to the first-segment trim at reset.

    Position offsets are drawn in NED, velocity offsets on u, v, w, attitude on phi, theta, psi,
    rates on p, q, r. All zero gives the exact trim.
    """

    position: float = 1.0  # m
    velocity: float = 0.5  # m/s
    attitude: float = 0.02  # rad
    rates: float = 0.02  # rad/s

    @classmethod
    def zero(cls) -> InitialOffsetConfig:
        return cls(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the game (everything except the aircraft parameters).

    Attributes:
        uncertainty: "adversarial" (agents aircraft + adversary), "stochastic" or "none"
            (aircraft only).
        dt: integration and control step [s]. airspeed: trim airspeed V_r,nom [m/s].
        kappas, gammas: the turn grid K_ref x Gamma_ref of the patterns.
        action_half_range: aircraft action a in [-1, 1]^4 maps to delta_cmd - delta_cmd_ref =
            a * half_range per channel [rad, rad, rad, rev/s].
        path_ds, window_back, window_ahead: path table spacing and virtual-vehicle search
            window [m] (docs/modelling.md, "Virtual vehicle and path error").
        tracking_scale: the 13 scales the tracking errors are divided by before clipping to
            [-1, 1] (rates rad/s, airspeed m/s, attitude rad, path-frame position m, specific
            force m/s^2; the paper does not print its scales).
        ground_velocity_scale: the 3 scales of the ground-velocity channels [m/s].
        observation: the aircraft's observation layout: "ground_velocity" (default; the
            paper's 27 channels plus the GPS ground-velocity error in the path frame, see
            docs/learning.md for why) or "paper" (the paper's 27 channels).
        air_data: the aircraft also observes its measured angle of attack and sideslip
            (an air-data probe; noise ``disturbances.air_data_std``), channels ``alpha`` and
            ``beta`` after all others, divided by ``air_data_scale`` [rad] and squashed as the
            errors are (default off, as the paper; docs/learning.md, section 5).
        alpha_limiter: an angle-of-attack limiter between the policy and the elevator (an
            envelope protection of the flight computer, off by default as the paper): the
            elevator command is held at or above the floor delta_e,ref - half_range_e +
            alpha_limit_gain * (alpha_m - radians(alpha_limit_deg)) (alpha_m the air-data
            probe's measured alpha [rad], positive elevator nose down; the gain in rad of
            elevator per rad of alpha), so beyond alpha_limit_deg the nose-up authority
            shrinks, and half_range_e / alpha_limit_gain beyond it the floor reaches the trim
            elevator (docs/modelling.md, "Actions and rewards", envelope protection).
        speed_protection: a low-speed protection of the same kind on the throttle: the
            throttle command is held at or above delta_T,ref - half_range_T +
            protect_airspeed_gain * (protect_airspeed - V_m) (V_m the measured airspeed
            [m/s], the gain in rev/s per m/s), so below protect_airspeed the throttle cannot
            be pulled back as far, and further below the protection adds thrust on its own
            (off by default, as the paper).
        bank_limiter: a bank-angle protection of the same kind on the aileron (off by
            default, as the paper): beyond bank_limit_deg of measured roll phi_m the aileron
            command is held at or above delta_A,ref - half_range_A + bank_limit_gain * (phi_m
            - radians(bank_limit_deg)) (right bank; positive aileron rolls left), and for left
            bank at or below the mirror image, so past the limit the authority to roll further
            shrinks and half_range_A / bank_limit_gain beyond it the protection rolls back on
            its own (docs/modelling.md, "Actions and rewards"). bank_limit_trimmed: with
            ``auto_trim`` on the aileron, the bounds are about delta_A,ref + b (the trimmed
            reference, so they move with the integrating trim's bias) instead of about
            delta_A,ref (off by default; docs/learning.md, section 5, "Stage-3 variants
            against the MaxPE").
        pitch_limiter: a pitch-attitude protection of the same kind on the elevator (off by
            default, as the paper): beyond pitch_limit_deg of measured pitch theta_m nose up the
            elevator command is held at or above delta_E,ref - half_range_E + pitch_limit_gain
            * (theta_m - radians(pitch_limit_deg)) (positive elevator pitches nose down), and
            nose down at or below the mirror image (docs/learning.md, section 5, "A pitch
            limiter").
        attitude_lead: the bank and pitch limiters' lead time T [s] (0, the default: none):
            they act on the attitude predicted T seconds ahead from the gyros, phi_m + T
            phi_dot_m and theta_m + T theta_dot_m (the Euler angle rates of the measured body
            rates and attitude), so a fast roll or pitch towards a limit meets the protection
            before the angle does, while a steady bank or pitch is bounded as without it;
            needs ``bank_limiter`` or ``pitch_limiter`` (docs/learning.md, section 5, "A lead
            on the attitude limiters").
        path_integrator: integral action on the path error in the flight computer (off by
            default, as the paper): the cross-track and down error channels the aircraft
            observes are the measured errors plus a bias b, b_k+1 = clip(b_k + dt *
            path_integral_gain * e_k+1, -path_integral_limit, path_integral_limit) (e the
            measured cross-track / down error [m], b_0 = 0), so the policy steers onto the path
            shifted by -b and a steady offset of the policy integrates away
            (docs/modelling.md, "Observations"; docs/learning.md, section 5). The adversary and
            the reward see the unbiased errors. path_integral_gain: [1/s].
            path_integral_limit: the bound on |b| [m] (anti-windup).
        auto_trim: an integrating trim in the flight computer (off by default, as the paper):
            the command sent is delta_cmd_k = clip(c_k + b_k) on the channels of
            ``auto_trim_channels``, c_k the policy's command (its action map, after the
            command limits) and b_k a bias that integrates the part of the command that is
            neither trim nor bias, b_k+1 = clip(b_k + dt / auto_trim_tau * (delta_cmd_k -
            delta_cmd_ref,k - b_k), delta_min - delta_cmd_ref,k, delta_max - delta_cmd_ref,k),
            b_0 = 0, not growing towards a command limit the command sits at (conditional
            integration). A steady command offset (a held Delta_C corner) moves into b, and the
            policy's action returns towards 0, where it was trained to act; the envelope
            protection's floors apply after it. The policy does not observe b (its previous
            command ``cmd_prev`` is the command sent, b included). docs/modelling.md,
            "Actions and rewards"; docs/learning.md, section 5, "An integrating trim".
            auto_trim_tau: the bias's time constant [s]. auto_trim_channels: which of
            dE, dA, dR, dT it acts on. auto_trim_limit: a further bound on |b| per channel,
            as a fraction of that channel's ``action_half_range`` (anti-windup: a bias the
            policy never met in training cannot grow past what it can counter).
        wind_reference: a wind-corrected attitude reference for the aircraft ("off" by
            default, as the paper). The path's reference is the still-air trim, while in a
            steady wind the turn over ground needs the bank tan phi_w = tan phi_ref + (f - 1)
            V_h psi_dot_ref / g with f = V_g^2 / (V_h^2 cos c) (V_g the GPS ground speed, V_h
            the trim's, c the crab angle), the yaw rate f psi_dot_ref, and a heading whose
            ground course follows the path. "reward": the reward's rate, roll and heading
            terms are paid about it (the heading term on the ground course error), the
            observation is the trim's; "bank": the observation's rate and roll errors as well
            (measured: GPS velocity, heading), its heading error stays the trim's; "full": the
            observation's heading entry becomes the ground course error too. The adversary
            and fixed controllers keep the trim reference (docs/modelling.md,
            "Observations"; docs/learning.md, section 5).
        turn_lead: turn anticipation in the flight computer [m] (0, off, by default, as the
            paper): the segment trims the aircraft flies by (its observation's rate, roll,
            pitch and specific-force references, delta_cmd_ref in its observation and in the
            action map, the envelope protection's and the integrating trim's centre, kappa
            and gamma) are the trims ``turn_lead`` metres of arc length ahead of the virtual
            vehicle, so each segment's trim is switched in that far before its start, like a
            flight management system's fly-by turn; the geometric references (position,
            heading, course) stay at the virtual vehicle. The adversary's observation, the
            reported ``tracking_error``, the reward and the termination keep the reference
            at s. At most the shortest segment (docs/modelling.md, "Observations";
            docs/learning.md, section 5, "Turn anticipation").
        turn_blend: a smoothed switch in the flight computer [m] (0, off, by default): the
            segment trims the aircraft flies by (the same ones ``turn_lead`` moves) are the
            linear blend of the two adjacent segments' trims over this arc length, centred on
            each boundary (moved ``turn_lead`` ahead), instead of a step; geometric
            references, the adversary, the reward and the termination are unchanged. At most
            the shortest segment (docs/modelling.md, "Observations"; docs/learning.md,
            section 5, "A blended switch in the flight computer").
        path_preview: the aircraft also observes the flight plan's next segment (off by
            default, as the paper): its kappa / 0.02 and gamma / 0.21 and the arc length to
            its start divided by ``preview_scale`` [m], channels ``next_kappa``,
            ``next_gamma``, ``to_next`` after all others, squashed as the errors are
            (docs/modelling.md, "Observations"; docs/learning.md, section 5).
        oracle_delta_c: a diagnostic, not a sensor: the aircraft also observes the true
            Delta_C over its amplitude box (channels ``oracle_<name>``, last), which no aircraft
            can measure; a policy trained with it bounds what knowing Delta_C is worth under
            the adversary (docs/learning.md, section 5). The ONNX export refuses such a run.
        integral_channels: tracking-error channels (names of ``TRACKING_NAMES``, e.g.
            ``("V_r", "cross", "down")``) whose on-board low-pass filtered value the aircraft
            also observes (channels ``int_<name>`` after the layout's; default none, as the
            paper). integral_tau: time constant of that filter [s] (an exponential moving
            average of the measured error, m_k+1 = m_k + dt / tau (e_k+1 - m_k)).
            integral_mode: ``filter`` (that moving average, default) or ``leaky``: a leaky
            integral of the error, m_k+1 = m_k + dt (e_k+1 - m_k / tau), whose steady value
            is tau times a constant error (integral action; docs/modelling.md).
            integral_scale: the scale each filtered channel is divided by before clipping to
            [-1, 1]; empty = the channel's ``tracking_scale`` (docs/modelling.md,
            "Observations").
        obs_squash: how the scaled error channels (tracking errors, ground velocity, filtered
            errors) are bounded: "clip" to [-1, 1] (default) or "softsign", z / (1 + |z|),
            which keeps the size of a large error visible (docs/modelling.md, "Observations").
        kappa_weights: relative frequency of each ``kappas`` entry when a reset draws its
            pattern (gammas stay uniform); empty = uniform, as the paper. A training-time
            reset distribution: evaluation always draws patterns uniformly
            (:func:`cz150_marl.evaluation.trials.make_core`).
        stochastic_dwell: probability that an episode's stochastic Delta_C follows the
            *dwell* process instead of the uniform one (default 0, as the paper): each channel
            heads for a bound at its full rate and holds it, re-drawing which bound every
            ``dwell_time`` seconds (channels independent, random phases), so the aircraft
            meets sustained worst-case combinations like those a trained adversary holds
            (docs/learning.md, "Why the evaluation adversary wins"). Applies wherever
            Delta_C is stochastic (the stochastic mode, and the envs without the adversary
            under ``train.adversary_share`` < 1). A training-time option: evaluation always
            flies the uniform process (:func:`cz150_marl.evaluation.trials.make_core`).
            dwell_time: seconds between re-draws of a channel's bound.
        dwell_roll_yaw_same: in the dwell episodes, the probability that Delta_C_N holds
            the bound of Delta_C_L's sign (it then follows Delta_C_L's phase); ``None``
            (default) draws the six channels independently (the same as 0.5 in
            distribution, not number for number). Holding a roll-moment corner takes
            about 0.27 rad of aileron, whose own yaw moment adds to a yaw-moment corner of
            the same sign, so the same-sign pairs leave the least roll and yaw authority
            (docs/learning.md, "What a tail trial looks like"); values above 0.5 train on
            them more often. A training-time option.
        attitude_margin_deg, airspeed_margin: a safety margin of the training envs: an
            episode ends (terminated, with ``reward.termination_penalty``) this many degrees
            inside ``termination.max_roll_deg`` and ``max_pitch_deg``, and this many m/s above
            ``termination.min_airspeed`` (default 0, as the paper), so the policy learns to
            keep away from the states where evaluation ends an episode. A training-time
            option: evaluation and the learning curve's validation trials fly the limits of
            ``termination`` (:func:`cz150_marl.evaluation.trials.make_core`;
            docs/learning.md, section 4, "A training-time safety margin").
        disturbances, reward, termination, initial_offset: nested configs.
        dtype: "float32" or "float64" for the simulation tensors.
    """

    uncertainty: str = "adversarial"
    dt: float = 0.04
    airspeed: float = 21.0
    kappas: tuple[float, ...] = K_REF
    gammas: tuple[float, ...] = GAMMA_REF
    action_half_range: tuple[float, float, float, float] = (0.4, 0.4, 0.4, 60.0)
    path_ds: float = 0.5
    window_back: float = 3.0
    window_ahead: float = 15.0
    observation: str = "ground_velocity"
    tracking_scale: tuple[float, ...] = TRACKING_SCALE
    ground_velocity_scale: tuple[float, float, float] = GROUND_VELOCITY_SCALE
    air_data: bool = False
    air_data_scale: tuple[float, float] = AIR_DATA_SCALE
    alpha_limiter: bool = False
    alpha_limit_deg: float = 12.0
    alpha_limit_gain: float = 8.0
    speed_protection: bool = False
    protect_airspeed: float = 12.0
    protect_airspeed_gain: float = 30.0
    bank_limiter: bool = False
    bank_limit_deg: float = 60.0
    bank_limit_gain: float = 2.0
    bank_limit_trimmed: bool = False
    pitch_limiter: bool = False
    pitch_limit_deg: float = 40.0
    pitch_limit_gain: float = 4.0
    attitude_lead: float = 0.0
    wind_reference: str = "off"
    turn_lead: float = 0.0
    turn_blend: float = 0.0
    path_preview: bool = False
    preview_scale: float = PREVIEW_SCALE
    oracle_delta_c: bool = False
    path_integrator: bool = False
    path_integral_gain: float = 0.05
    auto_trim: bool = False
    auto_trim_tau: float = 5.0
    auto_trim_channels: tuple[str, ...] = ("dE", "dA", "dR", "dT")
    auto_trim_limit: float = 1.0
    path_integral_limit: float = 10.0
    integral_channels: tuple[str, ...] = ()
    integral_tau: float = 5.0
    integral_mode: str = "filter"
    integral_scale: tuple[float, ...] = ()
    obs_squash: str = "clip"
    kappa_weights: tuple[float, ...] = ()
    stochastic_dwell: float = 0.0
    dwell_time: float = 10.0
    dwell_roll_yaw_same: float | None = None
    attitude_margin_deg: float = 0.0
    airspeed_margin: float = 0.0
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    initial_offset: InitialOffsetConfig = field(default_factory=InitialOffsetConfig)
    dtype: str = "float32"

    def __post_init__(self) -> None:
        if self.uncertainty not in MODES:
            raise ValueError(f"env.uncertainty must be one of {MODES}, got {self.uncertainty!r}")
        _check_positive("dt", self.dt)
        if self.airspeed <= 0:
            raise ValueError(f"env.airspeed must be positive, got {self.airspeed}")
        if not self.kappas or not self.gammas or any(k == 0 for k in self.kappas):
            raise ValueError("env.kappas must be non-empty and non-zero, env.gammas non-empty")
        if len(self.action_half_range) != 4 or any(h <= 0 for h in self.action_half_range):
            raise ValueError("env.action_half_range needs 4 positive values")
        if self.observation not in ("paper", "ground_velocity"):
            raise ValueError(f"env.observation must be 'paper' or 'ground_velocity', "
                             f"got {self.observation!r}")
        if len(self.tracking_scale) != 13 or not all(s > 0 for s in self.tracking_scale):
            raise ValueError("env.tracking_scale needs 13 positive values")
        if len(self.ground_velocity_scale) != 3 or not all(s > 0
                                                           for s in self.ground_velocity_scale):
            raise ValueError("env.ground_velocity_scale needs 3 positive values")
        _check_bool("air_data", self.air_data)
        if len(self.air_data_scale) != 2 or not all(s > 0 and math.isfinite(s)
                                                    for s in self.air_data_scale):
            raise ValueError("env.air_data_scale needs 2 positive values")
        _check_bool("alpha_limiter", self.alpha_limiter)
        if not (0.0 < self.alpha_limit_deg < 90.0):
            raise ValueError(f"env.alpha_limit_deg must be in (0, 90), "
                             f"got {self.alpha_limit_deg!r}")
        _check_positive("alpha_limit_gain", self.alpha_limit_gain)
        _check_bool("speed_protection", self.speed_protection)
        _check_positive("protect_airspeed", self.protect_airspeed)
        _check_positive("protect_airspeed_gain", self.protect_airspeed_gain)
        for name in ("turn_lead", "turn_blend"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"env.{name} must be a finite arc length >= 0 [m], "
                                 f"got {value!r}")
        _check_bool("path_preview", self.path_preview)
        _check_positive("preview_scale", self.preview_scale)
        _check_bool("oracle_delta_c", self.oracle_delta_c)
        _check_bool("path_integrator", self.path_integrator)
        _check_positive("path_integral_gain", self.path_integral_gain)
        _check_positive("path_integral_limit", self.path_integral_limit)
        _check_bool("bank_limiter", self.bank_limiter)
        if not (0.0 < self.bank_limit_deg < 85.0):
            raise ValueError(f"env.bank_limit_deg must be in (0, 85) degrees, "
                             f"got {self.bank_limit_deg!r}")
        if self.wind_reference not in WIND_REFERENCES:
            raise ValueError(f"env.wind_reference must be one of {WIND_REFERENCES}, got "
                             f"{self.wind_reference!r}")
        _check_bool("pitch_limiter", self.pitch_limiter)
        if not (0.0 < self.pitch_limit_deg < 60.0):
            raise ValueError(f"env.pitch_limit_deg must be in (0, 60) degrees (the pitch "
                             f"termination limit), got {self.pitch_limit_deg!r}")
        _check_positive("pitch_limit_gain", self.pitch_limit_gain)
        _check_non_negative("attitude_lead", self.attitude_lead)
        if self.attitude_lead > 2.0:
            raise ValueError(f"env.attitude_lead must be at most 2 seconds, "
                             f"got {self.attitude_lead!r}")
        if self.attitude_lead and not (self.bank_limiter or self.pitch_limiter):
            raise ValueError("env.attitude_lead is the bank and pitch limiters' lead: it needs "
                             "env.bank_limiter or env.pitch_limiter on")
        _check_bool("bank_limit_trimmed", self.bank_limit_trimmed)
        _check_positive("bank_limit_gain", self.bank_limit_gain)
        _check_bool("auto_trim", self.auto_trim)
        _check_positive("auto_trim_tau", self.auto_trim_tau, " (seconds)")
        _check_positive("auto_trim_limit", self.auto_trim_limit,
                        " (a fraction of the action half range)")
        bad = [c for c in self.auto_trim_channels if c not in COMMAND_CHANNELS]
        if (bad or not self.auto_trim_channels
                or len(set(self.auto_trim_channels)) != len(self.auto_trim_channels)):
            raise ValueError(f"env.auto_trim_channels must be distinct names of "
                             f"{COMMAND_CHANNELS} (at least one), "
                             f"got {list(self.auto_trim_channels)}")
        unknown = [c for c in self.integral_channels if c not in TRACKING_NAMES]
        if unknown or len(set(self.integral_channels)) != len(self.integral_channels):
            raise ValueError(f"env.integral_channels must be distinct names of {TRACKING_NAMES}, "
                             f"got {self.integral_channels!r}")
        _check_positive("integral_tau", self.integral_tau)
        if self.integral_mode not in ("filter", "leaky"):
            raise ValueError(f"env.integral_mode must be 'filter' or 'leaky', "
                             f"got {self.integral_mode!r}")
        if self.integral_scale and (len(self.integral_scale) != len(self.integral_channels)
                                    or not all(s > 0 for s in self.integral_scale)):
            raise ValueError("env.integral_scale needs one positive value per integral channel "
                             "(or none: the channels' tracking_scale)")
        if self.obs_squash not in ("clip", "softsign"):
            raise ValueError(f"env.obs_squash must be 'clip' or 'softsign', "
                             f"got {self.obs_squash!r}")
        if self.kappa_weights and (
                len(self.kappa_weights) != len(self.kappas)
                or not all(w >= 0 and math.isfinite(w) for w in self.kappa_weights)
                or sum(self.kappa_weights) <= 0):
            raise ValueError("env.kappa_weights needs one non-negative weight per env.kappas "
                             f"entry, not all zero (or none: uniform), got {self.kappa_weights!r}")
        if not 0.0 <= self.stochastic_dwell <= 1.0:
            raise ValueError(f"env.stochastic_dwell must be a probability in [0, 1], "
                             f"got {self.stochastic_dwell!r}")
        if self.dwell_roll_yaw_same is not None and not 0.0 <= self.dwell_roll_yaw_same <= 1.0:
            raise ValueError(f"env.dwell_roll_yaw_same must be null or a probability in [0, 1], "
                             f"got {self.dwell_roll_yaw_same!r}")
        if not (self.dwell_time >= self.dt and math.isfinite(self.dwell_time)):
            raise ValueError(f"env.dwell_time must be at least one step (env.dt), "
                             f"got {self.dwell_time!r}")
        tc = self.termination
        if not (0.0 <= self.attitude_margin_deg < min(tc.max_roll_deg, tc.max_pitch_deg)):
            raise ValueError(f"env.attitude_margin_deg must be in [0, min(max_roll_deg, "
                             f"max_pitch_deg)), got {self.attitude_margin_deg!r}")
        if not (0.0 <= self.airspeed_margin < tc.max_airspeed - tc.min_airspeed):
            raise ValueError(f"env.airspeed_margin must be in [0, max_airspeed - min_airspeed),"
                             f" got {self.airspeed_margin!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"env.dtype must be 'float32' or 'float64', got {self.dtype!r}")

    @property
    def agents(self) -> tuple[str, ...]:
        return ("aircraft", "adversary") if self.uncertainty == "adversarial" else ("aircraft",)

    @property
    def integral_scales(self) -> tuple[float, ...]:
        """Scale of each ``integral_channels`` entry (``integral_scale`` or its tracking scale)."""
        if self.integral_scale:
            return tuple(self.integral_scale)
        return tuple(self.tracking_scale[TRACKING_NAMES.index(c)] for c in self.integral_channels)

    @property
    def protected(self) -> bool:
        """Whether any envelope protection is on (``alpha_limiter``, ``speed_protection``,
        ``bank_limiter`` or ``pitch_limiter``).
        """
        return (self.alpha_limiter or self.speed_protection or self.bank_limiter
                or self.pitch_limiter)

    @property
    def aircraft_obs_names(self) -> tuple[str, ...]:
        """The aircraft observation's channel names under this config (its layout, filtered
        errors and air data: :func:`cz150_marl.envs.channels.aircraft_obs_names`).
        """
        return aircraft_obs_names(self.observation, self.integral_channels, self.air_data,
                                  self.path_preview, self.oracle_delta_c)

    def replace(self, **changes: Any) -> EnvConfig:
        return dataclasses.replace(self, **changes)

    def with_interface_of(self, other: EnvConfig) -> EnvConfig:
        """The world of this config (dynamics, disturbances, uncertainty, paths, reward)
        with the aircraft interface of ``other``: its :data:`INTERFACE_FIELDS` (how the
        aircraft observes, how its action maps to commands). The evaluation flies each trained
        policy through the interface it was trained with.
        """
        return self.replace(**{f: other._interface_value(f) for f in INTERFACE_FIELDS})

    def interface_key(self) -> tuple[Any, ...]:
        """The values of :data:`INTERFACE_FIELDS` (equal keys: the same aircraft interface;
        ``wind_reference="reward"`` shapes only the training reward, so it counts as "off").
        """
        return tuple(self._interface_value(f) for f in INTERFACE_FIELDS)

    def interface_differences(self, other: EnvConfig) -> list[str]:
        """The :data:`INTERFACE_FIELDS` in which ``other``'s aircraft interface differs."""
        return [f for f in INTERFACE_FIELDS
                if self._interface_value(f) != other._interface_value(f)]

    def _interface_value(self, name: str) -> Any:
        """Field ``name`` as part of the aircraft interface (``wind_reference="reward"``, a
        training reward only, is "off": the policy observes and acts as without it).
        """
        value = getattr(self, name)
        if name == "wind_reference" and value == "reward":
            return "off"
        return value

    @classmethod
    def quiet(cls, **changes: Any) -> EnvConfig:
        """No disturbances, no uncertainty, no initial offset (for checks and tests)."""
        base = dict(uncertainty="none", disturbances=DisturbanceConfig.quiet(),
                    initial_offset=InitialOffsetConfig.zero())
        base.update(changes)
        return cls(**base)


#: EnvConfig fields that shape only the aircraft's observation (the on-board processing of the
#: sensors), not the world: the same trial under two settings of these flies the same physics
#: with the same random numbers (``wind_reference`` shapes the training reward as well; its
#: "reward" setting counts as "off" in the interface, :meth:`EnvConfig.interface_key`).
OBSERVATION_FIELDS = ("observation", "tracking_scale", "ground_velocity_scale",
                      "air_data", "air_data_scale", "integral_channels", "integral_tau",
                      "integral_mode", "integral_scale", "obs_squash", "path_integrator",
                      "path_integral_gain", "path_integral_limit", "path_preview",
                      "preview_scale", "oracle_delta_c", "wind_reference", "turn_lead",
                      "turn_blend")
#: The path-error integrator's settings (a part of the observation's on-board processing).
INTEGRATOR_FIELDS = ("path_integrator", "path_integral_gain", "path_integral_limit")
#: The turn anticipation's setting (which segment trims the aircraft's observation and action
#: map read).
ANTICIPATION_FIELDS = ("turn_lead", "turn_blend")
#: The aircraft policy's whole interface: its observation and the action-to-command map
#: (``action_half_range``). Like the observation, the map changes no random number: a trial
#: flies the same world under any setting of these.
#: The envelope protection's settings (the floors on the elevator and throttle commands, the
#: bank limiter's bounds on the aileron).
PROTECTION_FIELDS = ("alpha_limiter", "alpha_limit_deg", "alpha_limit_gain", "speed_protection",
                     "protect_airspeed", "protect_airspeed_gain", "bank_limiter",
                     "bank_limit_deg", "bank_limit_gain", "bank_limit_trimmed", "pitch_limiter",
                     "pitch_limit_deg", "pitch_limit_gain", "attitude_lead")
#: The integrating trim's settings (a layer on the command, between the policy and the floors).
AUTO_TRIM_FIELDS = ("auto_trim", "auto_trim_tau", "auto_trim_channels", "auto_trim_limit")
INTERFACE_FIELDS = (*OBSERVATION_FIELDS, "action_half_range", *PROTECTION_FIELDS,
                    *AUTO_TRIM_FIELDS)
#: The flight computer's layers around a trained policy, by evaluate.py's choice that flies
#: each of them from the evaluation env (``protection=env`` and so on) instead of as trained.
FLIGHT_COMPUTER_LAYERS = {"protection": PROTECTION_FIELDS, "integrator": INTEGRATOR_FIELDS,
                          "auto_trim": AUTO_TRIM_FIELDS, "anticipation": ANTICIPATION_FIELDS}
#: Every flight-computer setting (the envelope protection, the integrating trim, the path-error
#: integrator, the turn anticipation): what evaluate.py's flight-computer choices and the
#: export's ``--flight-computer`` overrides may change without retraining (the network's inputs
#: and outputs keep their meaning).
FLIGHT_COMPUTER_FIELDS = tuple(f for fields in FLIGHT_COMPUTER_LAYERS.values() for f in fields)
#: Named flight computers: the evaluation-time settings a shipped policy was measured with.
#: Each gives the layers it flies from the evaluation env and the values of their settings
#: that differ from the defaults; ``evaluate.py flight_computer=NAME`` and the export's
#: ``--flight-computer NAME`` apply the same settings (:func:`flight_computer_settings`).
#: ``recommended``: how ``results/runs/ensemble_greedy6`` is flown (docs/learning.md, section 5,
#: "Turn anticipation" and "A blended switch in the flight computer"): the alpha limiter and
#: the low-speed protection, the bank limiter at 65 deg with gain 1.5, the pitch limiter, both
#: limiters with a 0.5 s lead ("The flight computer in stage 3, and the lead chosen on ten
#: seeds"; 0.3 s in the twenty-sixth session, ``env.attitude_lead=0`` flies it without a
#: lead, as before that session), the path-error integrator,
#: an 8 m turn lead and the trims' switch ramped over 16 m; the integrating trim stays as
#: trained.
FLIGHT_COMPUTERS: dict[str, dict[str, dict[str, Any]]] = {
    "recommended": {
        "protection": {"alpha_limiter": True, "speed_protection": True, "bank_limiter": True,
                       "bank_limit_deg": 65.0, "bank_limit_gain": 1.5, "pitch_limiter": True,
                       "attitude_lead": 0.5},
        "integrator": {"path_integrator": True},
        "anticipation": {"turn_lead": 8.0, "turn_blend": 16.0},
    },
}
#: EnvConfig fields that only shape training (the reset pattern distribution, the dwell
#: process, the safety margin of the termination limits): evaluation resets them to their
#: defaults, so every controller meets the same trial distribution and the same limits.
TRAINING_FIELDS = ("kappa_weights", "stochastic_dwell", "dwell_time", "dwell_roll_yaw_same",
                   "attitude_margin_deg", "airspeed_margin")


_NESTED = {
    "disturbances": DisturbanceConfig,
    "reward": RewardConfig,
    "termination": TerminationConfig,
    "initial_offset": InitialOffsetConfig,
}


def _tuples(d: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in d.items()}


def flight_computer_settings(name: str) -> dict[str, Any]:
    """Every setting of the layers the named flight computer flies (:data:`FLIGHT_COMPUTERS`):
    the defaults of those layers with the preset's values, as ``evaluate.py`` flies them with
    ``<layer>=env`` from a default evaluation env. ValueError naming the known presets.
    """
    if name not in FLIGHT_COMPUTERS:
        raise ValueError(f"unknown flight computer {name!r}; known: {sorted(FLIGHT_COMPUTERS)}")
    default = EnvConfig()
    out: dict[str, Any] = {}
    for layer, values in FLIGHT_COMPUTERS[name].items():
        out.update({f: getattr(default, f) for f in FLIGHT_COMPUTER_LAYERS[layer]})
        out.update(values)
    return out


def flies_flight_computer(env: EnvConfig, name: str) -> bool:
    """Whether ``env`` holds every setting of the named flight computer
    (:func:`flight_computer_settings`): what evaluate.py and the export check against a run's
    ``train.flight_computer``.
    """
    return all(getattr(env, k) == v for k, v in flight_computer_settings(name).items())


def env_config_from_dict(data: dict[str, Any]) -> EnvConfig:
    """Build an :class:`EnvConfig` from a plain dict, rejecting unknown keys by name."""
    data = dict(data)
    known = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"unknown env config key(s): {sorted(unknown)}")
    for name, cls in _NESTED.items():
        if name in data and not dataclasses.is_dataclass(data[name]):
            sub = dict(data[name])
            sub_known = {f.name for f in dataclasses.fields(cls)}
            bad = set(sub) - sub_known
            if bad:
                raise ValueError(f"unknown env.{name} config key(s): {sorted(bad)}")
            data[name] = cls(**_tuples(sub))
    return EnvConfig(**_tuples(data))


def config_from_options(options: dict[str, Any]) -> tuple[EnvConfig, Any]:
    """``(EnvConfig, aircraft)`` from env-constructor keywords: ``config=`` or EnvConfig fields
    (not both), plus ``aircraft=`` (None = the default aircraft). Other keys are the caller's
    to pop first.
    """
    options = dict(options)
    aircraft = options.pop("aircraft", None)
    config = options.pop("config", None)
    if config is None:
        config = env_config_from_dict(options)
    elif options:
        raise ValueError(f"pass either config= or EnvConfig fields, not both (got "
                         f"{sorted(options)})")
    return config, aircraft
