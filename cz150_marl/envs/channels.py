"""Channel tables of the game: names, units and default scales of every observation entry.

One home for the names the env adapters, the ONNX export and the docs use. The scales here are
the defaults of ``EnvConfig.tracking_scale`` / ``EnvConfig.ground_velocity_scale``.
"""

from __future__ import annotations

import math

from cz150_marl.physics.state import DELTA_C_NAMES

__all__ = ["TRACKING_NAMES", "TRACKING_SCALE", "WIDE_TRACKING_SCALE", "TRACKING_UNITS",
           "AIRCRAFT_OBS_NAMES", "PRIVILEGED_NAMES", "PRIVILEGED_SCALE",
           "GROUND_VELOCITY_NAMES", "GROUND_VELOCITY_SCALE", "AIR_DATA_NAMES", "AIR_DATA_SCALE",
           "PREVIEW_NAMES", "PREVIEW_SCALE", "ORACLE_NAMES", "OBSERVATIONS",
           "aircraft_obs_names", "ADVERSARY_OBS_NAMES", "REWARD_TERMS", "KAPPA_SCALE",
           "GAMMA_SCALE", "COMMAND_CHANNELS", "MIRRORED_CHANNELS", "ACTION_MIRROR",
           "mirror_map"]

#: Tracking error y_meas - y_ref (13): rates, airspeed, attitude, path-frame position, f_b.
TRACKING_NAMES = (
    "p", "q", "r", "V_r", "phi", "theta", "psi", "along", "cross", "down", "f_x", "f_y", "f_z",
)
#: Scale each tracking-error component is divided by before clipping to [-1, 1] (the default of
#: ``EnvConfig.tracking_scale``; position 10 m, see docs/learning.md).
TRACKING_SCALE = (1.0, 1.0, 1.0, 10.0, 0.5, 0.5, math.pi, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0)
#: The project's earlier scales (position 50 m), used by ``experiment=paper`` (the paper prints
#: no scales).
WIDE_TRACKING_SCALE = (1.0, 1.0, 1.0, 10.0, 0.5, 0.5, math.pi, 50.0, 50.0, 50.0, 10.0, 10.0,
                       10.0)
TRACKING_UNITS = ("rad/s",) * 3 + ("m/s",) + ("rad",) * 3 + ("m",) * 3 + ("m/s^2",) * 3
#: The aircraft command channels, in delta_cmd order.
COMMAND_CHANNELS = ("dE", "dA", "dR", "dT")
_CH = COMMAND_CHANNELS
AIRCRAFT_OBS_NAMES = (
    tuple(f"err_{n}" for n in TRACKING_NAMES)
    + tuple(f"{c}_cmd_ref" for c in _CH)
    + tuple(f"{c}_cmd_prev" for c in _CH)
    + tuple(f"margin_{c}" for c in _CH)
    + ("kappa", "gamma")
)
#: Ground-velocity error in the path frame (``env.observation="ground_velocity"``): the GPS
#: ground velocity minus V_r times the reference tangent, along-track, cross-track (right +),
#: down; the cross-track entry is the cross-track drift rate.
GROUND_VELOCITY_NAMES = ("vel_along", "vel_cross", "vel_down")
GROUND_VELOCITY_SCALE = (5.0, 5.0, 5.0)
#: Air data (``env.air_data``): angle of attack and sideslip from an air-data probe (vanes or a
#: five-hole probe), measured, not errors: the aircraft's own alpha and beta [rad]. The CZ-150's
#: pitching moment has a cubic alpha term (cm_alpha3), so past about 15 deg the airframe is
#: statically unstable in pitch; Delta_C_Z and Delta_C_M move the trim alpha toward that
#: region, and no other channel says how close it is (docs/learning.md, section 5).
AIR_DATA_NAMES = ("alpha", "beta")
#: Scales of the air-data channels [rad] (squashed as the errors are).
AIR_DATA_SCALE = (0.35, 0.35)
#: The hidden variables of the game a centralised critic may see (``ppo.critic_observation=
#: privileged``, docs/training.md): Delta_C over its amplitude box, the steady wind in the path
#: frame (along-track, cross-track right +, down), the body-axis Dryden gust and the input
#: delay. No aircraft measures these; only training uses them (the actor never sees them).
PRIVILEGED_NAMES = (tuple(f"true_{n}" for n in DELTA_C_NAMES)
                    + ("wind_along", "wind_cross", "wind_down", "gust_u", "gust_v", "gust_w",
                       "delay"))
#: Scales of the wind and gust entries [m/s] (squashed as the errors are).
PRIVILEGED_SCALE = {"wind": 10.0, "gust": 5.0}
#: Path preview (``env.path_preview``): the flight plan's next segment, which the flight
#: computer knows exactly (it is the plan, not a measurement): its curvature kappa [1/m] and
#: flight-path angle gamma [rad], and the arc length left to its start [m] (from the virtual
#: vehicle's s). A memoryless policy that sees only the current segment meets every turn
#: entry and exit as a step in its reference; with the preview it can roll in or out ahead
#: of it (docs/learning.md, section 5).
PREVIEW_NAMES = ("next_kappa", "next_gamma", "to_next")
#: Default scale of ``to_next`` [m] (``env.preview_scale``, about 4.8 s at 21 m/s); kappa and
#: gamma use KAPPA_SCALE and GAMMA_SCALE.
PREVIEW_SCALE = 100.0
#: The oracle channels (``env.oracle_delta_c``, a diagnostic): the true Delta_C over its
#: amplitude box, what the adversary controls. No aircraft measures it: a policy that reads it
#: bounds what knowing Delta_C is worth, and the ONNX export refuses it.
ORACLE_NAMES = tuple(f"oracle_{n}" for n in DELTA_C_NAMES)
#: Aircraft observation layouts: the paper's 27 channels, or those plus the ground velocity.
OBSERVATIONS = ("paper", "ground_velocity")


def aircraft_obs_names(observation: str = "paper",
                       integral_channels: tuple[str, ...] = (),
                       air_data: bool = False, path_preview: bool = False,
                      oracle_delta_c: bool = False) -> tuple[str, ...]:
    """Channel names of the aircraft observation for an ``env.observation`` layout, followed
    by ``int_<name>`` for each of ``env.integral_channels`` (the filtered tracking errors),
    with ``env.air_data`` the measured ``alpha`` and ``beta``, with ``env.path_preview``
    the next segment's :data:`PREVIEW_NAMES` and with ``env.oracle_delta_c`` the
    :data:`ORACLE_NAMES` (these three blocks last, in that order, so a policy trained without
    them widens with zero weights: docs/training.md, "Warm starts").
    """
    if observation == "paper":
        names = AIRCRAFT_OBS_NAMES
    elif observation == "ground_velocity":
        names = AIRCRAFT_OBS_NAMES + tuple(f"err_{n}" for n in GROUND_VELOCITY_NAMES)
    else:
        raise ValueError(f"env.observation must be one of {OBSERVATIONS}, got {observation!r}")
    names = names + tuple(f"int_{n}" for n in integral_channels)
    return (names + (AIR_DATA_NAMES if air_data else ())
            + (PREVIEW_NAMES if path_preview else ()) + (ORACLE_NAMES if oracle_delta_c else ()))


ADVERSARY_OBS_NAMES = tuple(f"err_{n}" for n in TRACKING_NAMES) + DELTA_C_NAMES
#: Named reward terms (summed into the aircraft reward; the adversary gets the negative).
REWARD_TERMS = ("tracking_rates", "tracking_attitude", "tracking_position", "tracking_airspeed",
                "margin", "rate", "termination")
KAPPA_SCALE = 0.02
GAMMA_SCALE = 0.21


#: Aircraft observation channels that change sign under the left-right mirror of the game
#: (reflection in the aircraft's plane of symmetry: y, phi, psi, p, r, beta, the side force, a
#: turn's curvature and the aileron and rudder commands flip; the longitudinal channels do
#: not). A channel not named here keeps its sign (the margins, which the nearly symmetric
#: command limits leave almost unchanged). docs/modelling.md, "The mirror-averaged policy".
MIRRORED_CHANNELS = frozenset(
    {f"err_{n}" for n in ("p", "r", "phi", "psi", "cross", "f_y", "vel_cross")}
    | {f"int_{n}" for n in ("p", "r", "phi", "psi", "cross", "f_y")}
    | {f"{c}_cmd_{k}" for c in ("dA", "dR") for k in ("ref", "prev")}
    | {"kappa", "next_kappa", "beta"}
    | {f"oracle_{n}" for n in ("dCY", "dCL", "dCN")})
#: The mirror of the aircraft's action (dE, dA, dR, dT): aileron and rudder flip.
ACTION_MIRROR = (1.0, -1.0, -1.0, 1.0)


def mirror_map(names: tuple[str, ...], cmd_mid: tuple[float, ...],
               cmd_half: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The left-right mirror of a scaled aircraft observation, ``o' = sign * o + offset``.

    Args:
        names: the observation's channel names (:func:`aircraft_obs_names`).
        cmd_mid, cmd_half: the command limits' mid-points and half-ranges (4 each, in
            :data:`COMMAND_CHANNELS` order), with which the command channels are scaled,
            ``(cmd - mid) / half``: the mirror of a command c is -c, so a flipped command
            channel also moves by ``-2 mid / half``.

    Returns:
        (sign, offset), one entry per channel. Applied twice the map is the identity.
    """
    if len(cmd_mid) != 4 or len(cmd_half) != 4:
        raise ValueError("cmd_mid and cmd_half need one entry per command channel (4)")
    sign, offset = [], []
    for name in names:
        flip = name in MIRRORED_CHANNELS
        sign.append(-1.0 if flip else 1.0)
        channel, _, kind = name.partition("_cmd_")
        if flip and kind:
            i = COMMAND_CHANNELS.index(channel)
            offset.append(-2.0 * float(cmd_mid[i]) / float(cmd_half[i]))
        else:
            offset.append(0.0)
    return tuple(sign), tuple(offset)
