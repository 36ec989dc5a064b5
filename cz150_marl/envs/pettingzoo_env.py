"""PettingZoo ParallelEnv ``cz150_rarl_v1``: a thin numpy adapter over a one-env GameCore.

The simulation lives in :mod:`cz150_marl.envs.core` (batched, pure); this module only turns
dicts of numpy actions into a batch of one, calls :meth:`GameCore.step`, and turns the outputs
back into PettingZoo's per-agent dicts. Sub-environment i of the native batched env
(:mod:`cz150_marl.envs.torchrl_env`, ``seed=s``) is replayed exactly, number for number, by
``parallel_env().reset(seed=s + i)`` followed by plain ``reset()`` calls for its later
episodes. See :class:`Cz150ParallelEnv` for the agents, spaces and rewards.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs.aot import PACKED, AotStep, pack_outputs
from cz150_marl.envs.channels import (
    ADVERSARY_OBS_NAMES,
    GAMMA_SCALE,
    GROUND_VELOCITY_NAMES,
    KAPPA_SCALE,
    TRACKING_NAMES,
    TRACKING_UNITS,
    aircraft_obs_names,
)
from cz150_marl.envs.config import EnvConfig, config_from_options
from cz150_marl.envs.core import INFO_KEYS, GameCore

__all__ = ["Cz150ParallelEnv", "parallel_env", "space_tables", "ENV_NAME"]

ENV_NAME = "cz150_rarl_v1"
_RESET_OPTIONS = ("pattern", "wind", "delay")


class Cz150ParallelEnv(ParallelEnv):
    """Path following of the CZ-150 sUAS against an adversarial aerodynamic perturbation.

    Description
    -----------
    A fixed-wing aircraft (6DOF model, RK4 at dt = 0.04 s) flies a figure-eight reference path
    (straight, 270 deg turn (kappa, gamma), straight, 270 deg turn (-kappa, -gamma)) in steady
    wind and Dryden turbulence, with sensor noise and a random input delay of 0 or 1 step. The
    ``aircraft`` agent commands the four actuators as offsets from the trim command of the
    reference segment it is on; the ``adversary`` agent steers the rate of change of a bounded
    perturbation Delta_C of the six aerodynamic coefficients. The game is zero-sum: the
    adversary's reward is exactly the negative of the aircraft's. A virtual vehicle on the path
    (the closest path point, searched in a window ahead of the last one) defines the reference
    at every step. docs/modelling.md describes each part: "Aircraft model", "Trims and paths",
    "Disturbances", "Coefficient process" and "Virtual vehicle and path error".

    Agents
    ------
    ``uncertainty="adversarial"``: ``["aircraft", "adversary"]``. ``"stochastic"`` (Delta_C
    uniform on its feasible interval each step) and ``"none"`` (Delta_C = 0): ``["aircraft"]``.

    Action Space
    ------------
    ``aircraft``: ``Box(-1, 1, (4,), float32)``. Channel i commands
    delta_cmd_i = clip(delta_cmd_ref_i + clip(a_i, -1, 1) * half_range_i, delta_min_i,
    delta_max_i); with ``alpha_limiter`` / ``speed_protection`` (envelope protection, off by
    default) the elevator / throttle command is then held at or above a floor set by the
    measured angle of attack / airspeed (docs/modelling.md, "Actions and rewards"); the
    delayed command then drives first-order actuator lags.

    =====  ======  ====================================  =====  ==========  =================
    index  name    meaning                               unit   half range  limits [min, max]
    =====  ======  ====================================  =====  ==========  =================
    0      dE_cmd  elevator command offset from trim     rad    0.4         [-0.4534, 0.3692]
    1      dA_cmd  aileron command offset from trim      rad    0.4         [-0.4845, 0.4757]
    2      dR_cmd  rudder command offset from trim       rad    0.4         [-0.4802, 0.4782]
    3      dT_cmd  motor speed command offset from trim  rev/s  60          [48.5, 157.8]
    =====  ======  ====================================  =====  ==========  =================

    ``adversary``: ``Box(-1, 1, (6,), float32)``. Component j places Delta_C_j in its feasible
    interval: lo_k = max(Delta_C_k-1 + nu_minus dt, Delta_minus), hi_k = min(Delta_C_k-1 +
    nu_plus dt, Delta_plus), Delta_C_k = lo_k + (a_j + 1) / 2 (hi_k - lo_k), so both the
    amplitude box and the per-step rate box (nu in 1/s times dt) always hold (the columns
    give the change of one step at a = -1 / +1 away from the amplitude bounds). Delta_C_0 is
    drawn uniform in the amplitude box from the episode's seed (docs/modelling.md,
    "Coefficient process").

    =====  =======  ==================================  ====  =============  =============
    index  name     meaning                             unit  a = -1 (lo_k)  a = +1 (hi_k)
    =====  =======  ==================================  ====  =============  =============
    0      pos_dCX  Delta_C_X in its feasible interval  -     -0.00072       0.0007
    1      pos_dCY  Delta_C_Y in its feasible interval  -     -0.001156      0.001148
    2      pos_dCZ  Delta_C_Z in its feasible interval  -     -0.002392      0.002424
    3      pos_dCL  Delta_C_L in its feasible interval  -     -0.000512      0.000512
    4      pos_dCM  Delta_C_M in its feasible interval  -     -0.001196      0.001196
    5      pos_dCN  Delta_C_N in its feasible interval  -     -0.000176      0.000176
    =====  =======  ==================================  ====  =============  =============

    Actions outside [-1, 1] are clipped; a wrong shape, a non-finite entry or a missing agent
    raises ``ValueError`` naming the agent.

    Observation Space
    -----------------
    ``Box(-1, 1, (30,), float32)`` for ``aircraft`` (``observation="ground_velocity"``, the
    default; ``observation="paper"`` gives the paper's first 27 channels only) and
    ``Box(-1, 1, (19,), float32)`` for ``adversary``; every entry is
    clip((x - offset) / scale, -1, 1). The tracking errors are
    measured (with sensor noise) minus reference at the virtual vehicle; the position error is
    expressed in the path frame (along-track, cross-track to the right, down), the heading
    error is wrapped to [-pi, pi). Command entries are normalised by the centre and
    half-width of the command box [delta_min, delta_max]; the control margin m (paper III-C)
    is 1 at the trim command and 0 at a limit. Channels 27-29 are the GPS ground velocity
    (noise std ``disturbances.gps_velocity_std``, 0.1 / 0.1 / 0.2 m/s N E D) minus V_r times
    the reference's unit tangent, in the path frame: without them a memoryless policy cannot
    tell a crab into the wind from a drift off the path (docs/learning.md). Two options of
    the quick recipe extend the layout (off by default): ``integral_channels`` (e.g.
    ``("V_r", "cross", "down")``) appends ``int_<name>``, the on-board moving average
    (``integral_tau``, 5 s; ``integral_mode="leaky"``: their leaky integral) of those measured
    errors divided by ``integral_scale``; and
    ``obs_squash="softsign"`` maps the error channels (0-12, 27 on) to z / (1 + |z|) of the
    scaled error z instead of clipping (docs/modelling.md, "Observations"). ``air_data=True``
    (off by default) appends two last channels, ``alpha`` and ``beta``: the angle of attack
    and sideslip an air-data probe measures [rad] (noise ``disturbances.air_data_std``, 1 deg),
    offset 0, scale ``air_data_scale`` (0.35 rad), squashed as the error channels are.
    ``path_integrator=True`` (off by default) adds the integrator's bias b to channels 8 and
    9 (b_k+1 = clip(b_k + dt ``path_integral_gain`` e_k+1, +-``path_integral_limit``) on the
    measured cross-track and down errors; the adversary's channels stay unbiased).
    ``turn_lead=L`` (metres, 0 by default) takes the segment trims in channels 0-2, 4-5,
    10-16 and 21-26 (the rate, roll, pitch and specific-force references, delta_cmd_ref, the
    margin, kappa, gamma), and the action map's delta_cmd_ref, L metres of arc length ahead
    of the virtual vehicle: each trim is switched in L metres before its segment (turn
    anticipation); the heading and position channels and the adversary's stay at s.
    ``turn_blend=L`` (metres, 0 by default) makes that switch a ramp: within L / 2 of each
    boundary those trim quantities are the linear blend of the two segments' values.
    ``path_preview=True`` (off by default) appends three last channels, after the air data:
    the flight plan's next segment, ``next_kappa`` [1/m] (scale 0.02), ``next_gamma`` [rad]
    (scale 0.21) and ``to_next``, the arc length to its start [m] (scale ``preview_scale``,
    100 m), offset 0, squashed as the error channels are. ``oracle_delta_c=True`` (a
    diagnostic, off by default) appends the true Delta_C over its amplitude box (six
    channels ``oracle_<name>``, last), which no aircraft measures (the export refuses it).

    =====  =============  ==============================================  =====  =========  ======
    index  name           meaning                                         unit   offset     scale
    =====  =============  ==============================================  =====  =========  ======
    0      err_p          roll rate error                                 rad/s  0          1
    1      err_q          pitch rate error                                rad/s  0          1
    2      err_r          yaw rate error                                  rad/s  0          1
    3      err_V_r        airspeed error                                  m/s    0          10
    4      err_phi        roll angle error                                rad    0          0.5
    5      err_theta      pitch angle error                               rad    0          0.5
    6      err_psi        heading error (wrapped)                         rad    0          3.142
    7      err_along      along-track position error                      m      0          10
    8      err_cross      cross-track position error (right +)            m      0          10
    9      err_down       vertical position error (down +)                m      0          10
    10     err_f_x        specific force error, body x                    m/s^2  0          10
    11     err_f_y        specific force error, body y                    m/s^2  0          10
    12     err_f_z        specific force error, body z                    m/s^2  0          10
    13     dE_cmd_ref     elevator trim command delta_cmd_ref             rad    -0.04212   0.4113
    14     dA_cmd_ref     aileron trim command delta_cmd_ref              rad    -0.004438  0.4801
    15     dR_cmd_ref     rudder trim command delta_cmd_ref               rad    -0.001009  0.4792
    16     dT_cmd_ref     motor speed trim command delta_cmd_ref          rev/s  103.2      54.67
    17     dE_cmd_prev    elevator previous command delta_cmd_k-1         rad    -0.04212   0.4113
    18     dA_cmd_prev    aileron previous command delta_cmd_k-1          rad    -0.004438  0.4801
    19     dR_cmd_prev    rudder previous command delta_cmd_k-1           rad    -0.001009  0.4792
    20     dT_cmd_prev    motor speed previous command delta_cmd_k-1      rev/s  103.2      54.67
    21     margin_dE      elevator control margin m in [0, 1]             -      0          1
    22     margin_dA      aileron control margin m in [0, 1]              -      0          1
    23     margin_dR      rudder control margin m in [0, 1]               -      0          1
    24     margin_dT      motor speed control margin m in [0, 1]          -      0          1
    25     kappa          path curvature kappa_k at s_k                   1/m    0          0.02
    26     gamma          flight-path angle gamma_k at s_k                rad    0          0.21
    27     err_vel_along  GPS ground velocity - V_r tangent, along-track  m/s    0          5
    28     err_vel_cross  the same, cross-track (right +): drift rate     m/s    0          5
    29     err_vel_down   the same, down                                  m/s    0          5
    =====  =============  ==============================================  =====  =========  ======

    =====  =========  ====================================  =====  ======  ======
    index  name       meaning                               unit   offset  scale
    =====  =========  ====================================  =====  ======  ======
    0      err_p      roll rate error                       rad/s  0       1
    1      err_q      pitch rate error                      rad/s  0       1
    2      err_r      yaw rate error                        rad/s  0       1
    3      err_V_r    airspeed error                        m/s    0       10
    4      err_phi    roll angle error                      rad    0       0.5
    5      err_theta  pitch angle error                     rad    0       0.5
    6      err_psi    heading error (wrapped)               rad    0       3.142
    7      err_along  along-track position error            m      0       10
    8      err_cross  cross-track position error (right +)  m      0       10
    9      err_down   vertical position error (down +)      m      0       10
    10     err_f_x    specific force error, body x          m/s^2  0       10
    11     err_f_y    specific force error, body y          m/s^2  0       10
    12     err_f_z    specific force error, body z          m/s^2  0       10
    13     dCX        current Delta_C_X                     -      0       0.0258
    14     dCY        current Delta_C_Y                     -      0       0.051
    15     dCZ        current Delta_C_Z                     -      0       0.0872
    16     dCL        current Delta_C_L                     -      0       0.0204
    17     dCM        current Delta_C_M                     -      0       0.033
    18     dCN        current Delta_C_N                     -      0       0.0084
    =====  =========  ====================================  =====  ======  ======

    Rewards
    -------
    The aircraft reward (paper III-D, on true errors at step k+1 and the command of step k) is
    the sum of seven named terms, each also returned in ``infos`` as ``reward_<term>``:

    =====================  ==============================================================
    term                   value
    =====================  ==============================================================
    ``tracking_rates``     sum over p, q, r of k1 exp(-k2 abs(e)), k1 = 0.1, k2 = 1 s/rad
    ``tracking_attitude``  sum over phi, theta, psi, k1 = 0.2, k2 = 5 1/rad
    ``tracking_position``  sum over along, cross, down, k1 = 0.5, k2 = 0.37 1/m, minus
                           k_path |p - p_ref|, k_path = 0 (off, as in the paper;
                           ``env.reward.k_path``), minus k_excess max(|p - p_ref| -
                           e_0, 0)^2, k_excess = 0 (off; ``env.reward.k_excess``,
                           e_0 = ``env.reward.excess_from`` = 4 m)
    ``tracking_airspeed``  k1 exp(-k2 abs(V_r - 21 m/s)), k1 = 0 (off, as in the paper)
    ``margin``             k3 sum_i log(m_i + 1e-6), k3 = 0.05
    ``rate``               -k4 sum_i ((cmd_k,i - cmd_k-1,i) / box half-width_i)^2, k4 = 0.2
    ``termination``        -P on the step that ends the episode early, P = 0 (off, as in the
                           paper; ``env.reward.termination_penalty``)
    =====================  ==============================================================

    The adversary receives exactly the negative of the aircraft reward (zero-sum).

    Starting State
    --------------
    Pattern drawn uniformly from the K_ref x Gamma_ref grid (20 patterns), steady wind of U[3,
    7] m/s towards a U[0, 360) deg heading, stationary Dryden state, delay 0 or 1 step,
    Delta_C_0 uniform in its amplitude box. The aircraft starts at the path start in the
    straight-and-level trim plus a Gaussian offset (std 1 m position, 0.5 m/s velocity, 0.02 rad
    attitude, 0.02 rad/s rates; ``initial_offset`` in the config). Every draw is a pure function
    of (seed, episode): the first episode after ``reset(seed=s)`` is episode 0, each later
    ``reset()`` without a seed starts the next one; ``reset(seed=s)`` again restarts at episode
    0. A first ``reset()`` without any seed draws the seed from OS entropy. ``reset`` options
    (for that reset only): ``pattern`` (index or ``(kappa, gamma)``), ``wind`` ((3,) NED [m/s]),
    ``delay`` (steps, 0..max_delay).

    Termination / Truncation
    ------------------------
    Terminated (both agents) when the true path error exceeds 50 m, the airspeed leaves
    [8, 40] m/s, abs(phi) > 85 deg, abs(theta) > 60 deg, or any value becomes non-finite
    (observations stay finite). Truncated at the pattern's nominal flight time
    (path length / V_r, 799 to 1353 steps). After either, ``agents`` is empty.

    State
    -----
    ``state()`` (``state_space``: ``Box(-1, 1, (obs_dim + 13,), float32)``): the aircraft's
    observation followed by the hidden variables of the game, for a centralised critic --
    ``true_dCX`` .. ``true_dCN`` (Delta_C over its amplitude box, as the adversary sees it),
    ``wind_along`` / ``wind_cross`` / ``wind_down`` (steady wind in the reference's path frame
    over 10 m/s), ``gust_u`` / ``gust_v`` / ``gust_w`` (body-axis Dryden gust over 5 m/s), these
    six squashed as the errors are (``env.obs_squash``), and ``delay`` (the input delay over
    max(1, max_delay)). No aircraft measures these; a policy that flies must not read them.

    Infos (at reset and at every step, the same keys for every agent, float32 numpy):
    ``path_error`` [m] (true), ``reward_<term>`` for the six terms (0 at reset),
    ``delta_c`` (6,) current Delta_C, ``cmd`` (4,) delta_cmd_k, ``saturated`` (4,) 1.0 where
    the command sits on a limit (exactly the keys of ``torchrl_env.INFO_KEYS``).

    Arguments
    ---------
    ``parallel_env(config=None, aircraft=None, render_mode=None, device="cpu", fast=True,
    **options)``:
    ``options`` are :class:`~cz150_marl.envs.config.EnvConfig` fields (e.g.
    ``uncertainty="stochastic"``, ``disturbances={"wind": False}``), exclusive with
    ``config``; ``aircraft`` an :class:`~cz150_marl.aircraft.AircraftParams`;
    ``render_mode`` ``"rgb_array"`` (``render()`` returns an (H, W, 3) uint8 top view + 3D
    picture of the path flown so far against the reference) or ``"human"`` (a matplotlib
    window redrawn every step); ``device`` the torch device of the simulation; ``fast``
    steps the core through its ahead-of-time compiled batch-of-one package
    (:mod:`cz150_marl.envs.aot`: compiled once per configuration in a background process,
    cached on disk, eager steps until it is ready; equal to the eager step to float32
    rounding); ``fast=False`` (or ``CZ150_AOT=0``) steps the eager core only, bit for bit
    the native env's sub-env.

    Version History
    ---------------
    * v0: initial version.
    * v1: rate bounds per second, the adversary's action placed in the feasible interval,
      Delta_C_0 drawn; the GPS ground-velocity observation channels (27-29).
    """  # noqa: D413, D416 (Farama section layout: "Arguments" is not a Google "Args:" block)

    metadata = {
        "name": ENV_NAME,
        "render_modes": ["human", "rgb_array"],
        "render_fps": 25,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | None = None,
        aircraft: AircraftParams | None = None,
        render_mode: str | None = None,
        device: torch.device | str = "cpu",
        fast: bool = True,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        self.cfg = config or EnvConfig()
        self.params = aircraft or AircraftParams()
        self.device = torch.device(device)
        self.render_mode = render_mode
        self.fast = bool(fast)
        self.core = GameCore(self.cfg, self.params, device=self.device)
        self._core_step = AotStep(self.core, 1, enabled=self.fast)
        self.possible_agents = list(self.core.agents)
        self.agents: list[str] = []
        self.observation_spaces = {
            a: spaces.Box(-1.0, 1.0, (self.core.obs_dim[a],), np.float32)
            for a in self.possible_agents
        }
        self.action_spaces = {
            a: spaces.Box(-1.0, 1.0, (self.core.act_dim[a],), np.float32)
            for a in self.possible_agents
        }
        #: ``state()``: the aircraft's observation followed by the game's hidden variables
        self.state_space = spaces.Box(
            -1.0, 1.0, (self.core.obs_dim["aircraft"] + self.core.privileged_dim,), np.float32)
        self._aircraft_obs: np.ndarray | None = None
        self._seed: int | None = None
        self._episode = -1
        self._state: dict[str, torch.Tensor] | None = None
        self._flown: list[torch.Tensor] = []
        self._layout: list[tuple[str, int, int, bool]] | None = None
        self._viewer: Any = None

    # ----------------------------------------------------------------- spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    # ---------------------------------------------------------------- helpers
    def _override(self, options: Mapping[str, Any]) -> dict[str, torch.Tensor | None]:
        """Validated reset options as (1,)-batched tensors (None where not given)."""
        unknown = set(options) - set(_RESET_OPTIONS)
        if unknown:
            warnings.warn(f"{ENV_NAME}: ignoring unknown reset option(s) {sorted(unknown)}; "
                          f"known: {list(_RESET_OPTIONS)}", stacklevel=3)
        dev = self.device
        out: dict[str, torch.Tensor | None] = {"pattern": None, "wind": None, "delay": None}
        if options.get("pattern") is not None:
            p = options["pattern"]
            if isinstance(p, (tuple, list, np.ndarray)):
                p = self.core.bank.pattern_index(*map(float, p))
            p = int(p)
            if not 0 <= p < self.core.n_patterns:
                raise ValueError(f"reset option pattern={p} outside 0..{self.core.n_patterns - 1}")
            out["pattern"] = torch.tensor([p], dtype=torch.long, device=dev)
        if options.get("wind") is not None:
            w = np.asarray(options["wind"], dtype=np.float64)
            if w.shape != (3,) or not np.isfinite(w).all():
                raise ValueError(f"reset option wind must be 3 finite NED values [m/s], got {w}")
            out["wind"] = torch.as_tensor(w, dtype=self.core.dtype, device=dev).view(1, 3)
        if options.get("delay") is not None:
            d = int(options["delay"])
            if not 0 <= d <= self.core.max_delay:
                raise ValueError(f"reset option delay={d} outside 0..{self.core.max_delay} "
                                 "(disturbances.max_delay)")
            out["delay"] = torch.tensor([d], dtype=torch.long, device=dev)
        return out

    def _numpy_out(self, out: Mapping[str, torch.Tensor]) -> tuple[dict, dict]:
        """Observations and the INFO_KEYS infos of env 0 as float32 numpy.

        One packed tensor (:func:`~cz150_marl.envs.aot.pack_outputs`, computed inside the
        compiled step) and one transfer for all of them; each entry is a slice of that fresh
        buffer (scalars as numpy float32).
        """
        if self._layout is None:  # the order of pack_outputs
            names = [*self.possible_agents, *INFO_KEYS]
            sizes = [int(np.prod(out[k].shape[1:])) for k in names]
            ends = np.cumsum(sizes).tolist()
            self._layout = [(k, e - n, e, k in INFO_KEYS and INFO_KEYS[k] == ())
                            for k, n, e in zip(names, sizes, ends, strict=True)]
        flat = out.get(PACKED)  # the compiled step packs them in its graph
        if flat is None:
            flat = pack_outputs(out, self.possible_agents)
        flat = flat.cpu().numpy()[0]
        obs, info = {}, {}
        for k, a, b, scalar in self._layout:
            if k in INFO_KEYS:
                info[k] = flat[a] if scalar else flat[a:b]
            else:
                obs[k] = flat[a:b]
        return obs, info

    def _infos(self, info: dict[str, Any], agents: list[str]) -> dict[str, dict[str, Any]]:
        return {a: {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in info.items()}
                for a in agents}

    def _record_position(self) -> None:
        assert self._state is not None
        self._flown.append(self._state["x"][0, 0:3])  # a view; converted when asked for

    # ------------------------------------------------------------ reset / step
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode (see Starting State); returns (observations, infos)."""
        if seed is not None:
            self._seed, self._episode = int(seed), 0
            for i, a in enumerate(self.possible_agents):
                self.action_spaces[a].seed(int(seed) + i)
        else:
            if self._seed is None:
                self._seed = int(np.random.SeedSequence().entropy % (2**31))
            self._episode += 1
        over = self._override(options or {})
        seed_t = torch.tensor([self._seed], dtype=torch.long, device=self.device)
        episode_t = torch.tensor([self._episode], dtype=torch.long, device=self.device)
        if any(v is not None for v in over.values()):
            self._state, out = self.core.fresh(seed_t, episode_t, **over)
        else:
            self._state, out = self._core_step.fresh(seed_t, episode_t)
        obs, info = self._numpy_out({**self.core.zero_info(1), **out})
        self._aircraft_obs = obs["aircraft"]
        self.agents = list(self.possible_agents)
        self._flown = []
        self._record_position()
        if self.render_mode == "human":
            self.render()
        return obs, self._infos(info, self.agents)

    def _action_tensors(self, actions: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        extra = set(actions) - set(self.agents)
        if extra:
            raise ValueError(f"actions given for agent(s) {sorted(extra)} that are not acting "
                             f"(agents: {self.agents})")
        out = {}
        for a in self.agents:
            if a not in actions:
                raise ValueError(f"missing action for agent {a!r}")
            act = np.asarray(actions[a])
            want = (self.core.act_dim[a],)
            if act.shape != want:
                raise ValueError(f"action of agent {a!r} must have shape {want}, got {act.shape}")
            if not np.issubdtype(act.dtype, np.number) or not np.isfinite(act).all():
                raise ValueError(f"action of agent {a!r} contains non-finite values: {act}")
            out[a] = torch.as_tensor(act, device=self.device).to(self.core.dtype).view(1, -1)
        return out

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance one step; returns (observations, rewards, terminations, truncations, infos)."""
        if self._state is None or not self.agents:
            raise RuntimeError(f"{ENV_NAME}: the episode is over (or never started); "
                               "call reset() first")
        act = self._action_tensors(actions)
        self._state, out = self._core_step(self._state, act["aircraft"], act.get("adversary"))
        obs, info = self._numpy_out(out)
        self._aircraft_obs = obs["aircraft"]
        reward = float(out["reward"][0].to(torch.float32))
        terminated = bool(out["terminated"][0])
        truncated = bool(out["truncated"][0])
        agents = self.agents
        sign = {"aircraft": 1.0, "adversary": -1.0}
        rewards = {a: sign[a] * reward for a in agents}
        self._record_position()
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return (obs, rewards, dict.fromkeys(agents, terminated),
                dict.fromkeys(agents, truncated), self._infos(info, agents))

    def state(self) -> np.ndarray:
        """The global state (``state_space``, float32): the aircraft's current observation
        followed by the game's hidden variables (Delta_C, steady wind in the path frame, gust,
        delay; ``channels.PRIVILEGED_NAMES``), what a centralised critic may see in training
        (``ppo.critic_observation=privileged``); the native TorchRL env's
        ``("aircraft", "critic_observation")``.
        """
        if self._state is None or self._aircraft_obs is None:
            raise RuntimeError(f"{ENV_NAME}: call reset() before state()")
        hidden = self.core.privileged(self._state)[0].to(torch.float32).cpu().numpy()
        return np.concatenate((self._aircraft_obs, hidden)).astype(np.float32)

    # ----------------------------------------------------------------- extras
    @property
    def game_state(self) -> dict[str, torch.Tensor] | None:
        """The (B = 1) game state dict of :mod:`cz150_marl.envs.core` (for tests/analysis)."""
        return self._state

    @game_state.setter
    def game_state(self, state: dict[str, torch.Tensor]) -> None:
        self._state = state

    @property
    def seed_and_episode(self) -> tuple[int | None, int]:
        """(seed, episode counter) of the current episode."""
        return self._seed, self._episode

    def reference_positions(self, ds: float = 2.0) -> np.ndarray:
        """(N, 3) NED reference positions [m] of the current pattern, every ds metres."""
        pattern = 0 if self._state is None else int(self._state["pattern"][0])
        return self.core.bank.paths[pattern].dense(ds)[:, 0:3]

    def flown_positions(self) -> np.ndarray:
        """(M, 3) NED positions [m] flown so far in this episode (reset included)."""
        if not self._flown:
            return np.zeros((0, 3))
        return torch.stack(self._flown).to(torch.float64).cpu().numpy()

    def render(self) -> np.ndarray | None:
        """Picture of the path flown so far against the reference (see ``render_mode``)."""
        if self.render_mode is None:
            warnings.warn(f"{ENV_NAME}: render() called without render_mode; pass "
                          "render_mode='rgb_array' or 'human'", stacklevel=2)
            return None
        from cz150_marl.envs import render as _render

        title = ""
        if self._state is not None:
            k, g = self.core.bank.patterns[int(self._state["pattern"][0])]
            title = (f"{ENV_NAME}  pattern (kappa {k:g}, gamma {g:g})  "
                     f"t = {int(self._state['t'][0]) * self.cfg.dt:.2f} s")
        ref, flown = self.reference_positions(), self.flown_positions()
        if self.render_mode == "rgb_array":
            return _render.render_rgb(ref, flown, title)
        if self._viewer is None:
            self._viewer = _render.HumanViewer(fps=self.metadata["render_fps"])
        self._viewer.show(ref, flown, title)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # --------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("core", None)
        state.pop("_core_step", None)
        state["_viewer"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.core = GameCore(self.cfg, self.params, device=self.device)
        self._core_step = AotStep(self.core, 1, enabled=self.fast)


def parallel_env(**options: Any) -> Cz150ParallelEnv:
    """Build ``cz150_rarl_v1``; ``options``: ``config`` or EnvConfig fields, plus ``aircraft``,
    ``render_mode`` and ``device`` (see :class:`Cz150ParallelEnv`).

    Example:
        >>> env = parallel_env(uncertainty="adversarial")
        >>> obs, infos = env.reset(seed=0)
        >>> actions = {a: env.action_space(a).sample() for a in env.agents}
        >>> obs, rewards, terminations, truncations, infos = env.step(actions)
    """
    options = dict(options)
    render_mode = options.pop("render_mode", None)
    device = options.pop("device", "cpu")
    fast = options.pop("fast", True)
    config, aircraft = config_from_options(options)
    return Cz150ParallelEnv(config, aircraft, render_mode, device, fast)


# ------------------------------------------------------------------ docstring tables
def _rst_table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(header[i]), *(len(r[i]) for r in rows)) for i in range(len(header))]
    rule = "  ".join("=" * w for w in widths)

    def line(cells: tuple[str, ...]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)).rstrip()

    return "\n".join([rule, line(header), rule, *(line(r) for r in rows), rule])


_TRACKING_MEANING = {
    "p": "roll rate error", "q": "pitch rate error", "r": "yaw rate error",
    "V_r": "airspeed error", "phi": "roll angle error", "theta": "pitch angle error",
    "psi": "heading error (wrapped)", "along": "along-track position error",
    "cross": "cross-track position error (right +)", "down": "vertical position error (down +)",
    "f_x": "specific force error, body x", "f_y": "specific force error, body y",
    "f_z": "specific force error, body z",
}
_CHANNELS = (("dE", "elevator", "rad"), ("dA", "aileron", "rad"), ("dR", "rudder", "rad"),
             ("dT", "motor speed", "rev/s"))
_DELTA_C = ("X", "Y", "Z", "L", "M", "N")


def space_tables(config: EnvConfig | None = None, aircraft: AircraftParams | None = None
                 ) -> dict[str, str]:
    """The action and observation tables of the docstring, computed from the constants.

    Returns:
        dict with ``aircraft_action_table``, ``adversary_action_table``,
        ``aircraft_observation_table`` and ``adversary_observation_table`` (RST simple tables).
        The class docstring shows them for the default config and aircraft (a test checks).
    """
    from cz150_marl.physics import command_limits

    cfg, params = config or EnvConfig(), aircraft or AircraftParams()
    lo, hi = (t.tolist() for t in command_limits(params, torch.float64))
    mid = [0.5 * (a + b) for a, b in zip(lo, hi, strict=True)]
    half = [0.5 * (b - a) for a, b in zip(lo, hi, strict=True)]
    ub = params.uncertainty

    def g(v: float) -> str:
        return f"{v:.4g}"

    air_act = [(str(i), f"{c}_cmd", f"{name} command offset from trim", unit,
                g(cfg.action_half_range[i]), f"[{g(lo[i])}, {g(hi[i])}]")
               for i, (c, name, unit) in enumerate(_CHANNELS)]
    dt = cfg.dt if ub.rate_per == "second" else 1.0
    adv_act = [(str(j), f"pos_dC{c}", f"Delta_C_{c} in its feasible interval", "-",
                g(dt * ub.rate_min[j]), g(dt * ub.rate_max[j])) for j, c in enumerate(_DELTA_C)]
    track = [(f"err_{n}", _TRACKING_MEANING[n], TRACKING_UNITS[i], "0", g(cfg.tracking_scale[i]))
             for i, n in enumerate(TRACKING_NAMES)]
    cmd_ref = [(f"{c}_cmd_ref", f"{name} trim command delta_cmd_ref", unit, g(mid[i]),
                g(half[i])) for i, (c, name, unit) in enumerate(_CHANNELS)]
    cmd_prev = [(f"{c}_cmd_prev", f"{name} previous command delta_cmd_k-1", unit, g(mid[i]),
                 g(half[i])) for i, (c, name, unit) in enumerate(_CHANNELS)]
    margin = [(f"margin_{c}", f"{name} control margin m in [0, 1]", "-", "0", "1")
              for c, name, _ in _CHANNELS]
    sched = [("kappa", "path curvature kappa_k at s_k", "1/m", "0", g(KAPPA_SCALE)),
             ("gamma", "flight-path angle gamma_k at s_k", "rad", "0", g(GAMMA_SCALE))]
    ground = [(f"err_{n}", m, "m/s", "0", g(cfg.ground_velocity_scale[i]))
              for i, (n, m) in enumerate(zip(GROUND_VELOCITY_NAMES, (
                  "GPS ground velocity - V_r tangent, along-track",
                  "the same, cross-track (right +): drift rate",
                  "the same, down"), strict=True))]
    air_obs = track + cmd_ref + cmd_prev + margin + sched + ground
    dmid = [0.5 * (a + b) for a, b in zip(ub.delta_min, ub.delta_max, strict=True)]
    dhalf = [0.5 * (b - a) for a, b in zip(ub.delta_min, ub.delta_max, strict=True)]
    adv_obs = track + [(f"dC{c}", f"current Delta_C_{c}", "-", g(dmid[j]), g(dhalf[j]))
                       for j, c in enumerate(_DELTA_C)]
    assert tuple(r[0] for r in air_obs) == aircraft_obs_names("ground_velocity")
    assert tuple(r[0] for r in adv_obs) == ADVERSARY_OBS_NAMES
    obs_header = ("index", "name", "meaning", "unit", "offset", "scale")
    return {
        "aircraft_action_table": _rst_table(
            ("index", "name", "meaning", "unit", "half range", "limits [min, max]"), air_act),
        "adversary_action_table": _rst_table(
            ("index", "name", "meaning", "unit", "a = -1 (lo_k)", "a = +1 (hi_k)"), adv_act),
        "aircraft_observation_table": _rst_table(
            obs_header, [(str(i), *r) for i, r in enumerate(air_obs)]),
        "adversary_observation_table": _rst_table(
            obs_header, [(str(i), *r) for i, r in enumerate(adv_obs)]),
    }

