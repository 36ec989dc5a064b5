"""Flight-ready export of a trained aircraft policy as ONNX, with a parity check.

One command turns a training run directory into what a companion computer needs to fly the
learned controller without TorchRL or the training stack::

    python -m cz150_marl.export outputs/rarl_seed0 --out policy.onnx --pwm

writes ``policy.onnx`` and ``policy.json`` (the sidecar). The model, for a batch of N:

=====================  ==========  ==========================================================
name                   shape       meaning
=====================  ==========  ==========================================================
observation (input)    (N, 27+)    *physical* aircraft observation, channels in the order of
                                   ``aircraft_obs_names(env.observation)``: tracking error
                                   y_meas - y_ref (13) [rad/s, m/s, rad, m (path frame),
                                   m/s^2], delta_cmd_ref (4), delta_cmd_{k-1} (4) [rad, rad,
                                   rad, rev/s], control margin (4) [-], kappa [1/m], gamma
                                   [rad]; with ``ground_velocity`` (the default) also the
                                   GPS ground-velocity error in the path frame (3) [m/s];
                                   then the filtered errors of ``env.integral_channels``;
                                   with ``env.air_data`` the measured angle of attack
                                   and sideslip (2) [rad]; with ``env.path_preview`` last
                                   the next segment's kappa [1/m], gamma [rad] and the
                                   arc length to its start [m]
action                 (N, 4)      the policy mean in normalised units (unclipped), float32
delta_cmd_offset       (N, 4)      float64: delta_cmd - delta_cmd_ref [rad, rad, rad,
                                   rev/s], exactly what the simulator applies:
                                   clip(ref + clip(a, -1, 1) * half_range, delta_min,
                                   delta_max) - ref
delta_cmd              (N, 4)      float64: delta_cmd_ref + delta_cmd_offset
pwm (``--pwm`` only)   (N, 4)      float64: the PWM of delta_cmd, centred us (E, A,
                                   R) and normalised [0, 1] (T)
=====================  ==========  ==========================================================

The observation normalisation of the environment (divide each channel by its documented scale
after removing its offset, NaN -> 0, clip to [-1, 1]; :func:`observation_normaliser`) is part of
the graph, so the flight computer feeds physical quantities; the heading error is wrapped to
[-pi, pi) inside the graph too. The trainer has no learned (running-mean) observation
normaliser, so there is nothing else to fold in. delta_cmd_ref is read from observation
channels 13-16 (it is part of the observation already), so the PWM variant needs no extra input.

Exporter: ``torch.onnx.export(..., dynamo=True)`` (the torch.export based exporter, the default
in torch >= 2.9 and the one maintained in torch 2.13; it needs ``onnxscript``), opset 18, with
a dynamic batch dimension. The legacy TorchScript exporter is deprecated in torch 2.13.

Flight computer: the sidecar describes the layers the flight computer runs around the graph
(envelope protection, integrating trim, path-error integrator, turn anticipation) as the run
was trained, or with ``--flight-computer NAME|KEY=VALUE ...`` as given (the settings a policy
was measured with at evaluation, e.g. ``recommended``; :func:`flight_computer_overrides`);
the graph is the same either way, and the parity rollouts fly the settings the sidecar
describes.

Parity check (run by the export itself): ``--n-parity`` observations from closed-loop rollouts
of the trained policy in the native batched simulator (:class:`~cz150_marl.envs.core.GameCore`,
the run's env config; the run's adversary acts in ``adversarial`` mode) are fed to ONNX Runtime
and to PyTorch; every output must agree to ``--tol`` (1e-5) absolute, PWM in normalised units
(us / half the PWM range: 400 E, A, 300 R; throttle as is) and the commands in action units
(divided by ``env.action_half_range``). The check also confirms that the
in-graph normalisation reproduces the environment's own observations and that the ONNX
``action`` equals the trained :class:`~cz150_marl.training.models.DeterministicPolicy` on those
observations. Any failure exits nonzero with a message saying which output and by how much.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import hashlib
import json
import math
import platform
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from cz150_marl.envs.channels import (
    ADVERSARY_OBS_NAMES,
    AIRCRAFT_OBS_NAMES,
    GAMMA_SCALE,
    KAPPA_SCALE,
    TRACKING_NAMES,
    TRACKING_UNITS,
)
from cz150_marl.envs.config import (
    FLIGHT_COMPUTER_FIELDS,
    FLIGHT_COMPUTERS,
    env_config_from_dict,
    flies_flight_computer,
    flight_computer_settings,
)
from cz150_marl.envs.core import WIND_REF_MAX_SCALE, WIND_REF_MIN_COS, GameCore
from cz150_marl.evaluation.trials import Controller
from cz150_marl.physics import state as S
from cz150_marl.physics.actuators import command_limits, command_to_pwm
from cz150_marl.runs import load_run_config, resolve_checkpoint
from cz150_marl.training.checkpoint import load_file
from cz150_marl.training.config import RunConfig, run_config_from_dict
from cz150_marl.training.models import (
    GaussianPolicyNet,
    MirrorPolicyNet,
    make_actor,
    policy_net,
    policy_net_from_blob,
)

_N_TRACK = len(TRACKING_NAMES)  # 13 tracking errors lead the aircraft observation
_N_PAPER = len(AIRCRAFT_OBS_NAMES)  # the paper's 27 channels; extensions follow
_ADV_OBS, _ADV_ACT = len(ADVERSARY_OBS_NAMES), S.DELTA_C_DIM

__all__ = [
    "DEPLOY_HINT",
    "SIDECAR_VERSION",
    "ExportError",
    "ParityError",
    "RunPolicy",
    "FlightPolicy",
    "require_deploy",
    "load_run",
    "load_run_config",
    "flight_computer_overrides",
    "with_flight_computer",
    "make_core",
    "onnx_controller",
    "observation_normaliser",
    "raw_observation",
    "collect_observations",
    "export_onnx",
    "parity_check",
    "build_sidecar",
    "export",
    "main",
]

DEPLOY_HINT = "pip install 'cz150-marl[deploy]'"
SIDECAR_VERSION = 1
OPSET = 18
NEWTON_STEPS = 8
_DEG = math.pi / 180.0
_CH = ("dE", "dA", "dR", "dT")
#: env.integral_mode: (what the channel is, its update) for the sidecar
_ERROR_FILTER = {
    "filter": ("filtered measured error", "m_(k+1) = m_k + dt / tau * (e_(k+1) - m_k)"),
    "leaky": ("leaky integral of the measured error", "m_(k+1) = m_k + dt * (e_(k+1) - m_k / tau)"),
}
_CMD_UNITS = ("rad", "rad", "rad", "rev/s")
_PWM_UNITS = ("us (centred)", "us (centred)", "us (centred)", "normalised [0, 1]")


class ExportError(RuntimeError):
    """The export could not be made (bad run directory, missing files)."""


class ParityError(RuntimeError):
    """ONNX Runtime and PyTorch disagree beyond the tolerance."""


def require_deploy() -> tuple[Any, Any]:
    """Import ``onnx`` and ``onnxruntime`` (and check ``onnxscript``) or say which extra to install.

    Returns:
        The ``onnx`` and ``onnxruntime`` modules.

    Raises:
        ImportError: naming the missing package and ``pip install 'cz150-marl[deploy]'``.

    """
    mods = []
    for name in ("onnx", "onnxruntime", "onnxscript"):
        try:
            mods.append(__import__(name))
        except ImportError as exc:
            raise ImportError(f"ONNX export needs the optional '{name}' package, which is not "
                              f"installed: {DEPLOY_HINT}") from exc
    return mods[0], mods[1]


# ---------------------------------------------------------------------------- loading a run
def _plain(obj: Any) -> Any:
    """JSON-able copy: tuples -> lists, numpy scalars -> floats (for hashing and comparing)."""
    return json.loads(json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist")
                                 else str(o)))


def config_hash(cfg: RunConfig) -> str:
    """sha256 of the run configuration as canonical JSON (sorted keys)."""
    text = json.dumps(_plain(cfg.to_dict()), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class RunPolicy:
    """A run's configuration and its trained aircraft (and adversary, if any) policy nets.

    Attributes:
        run_dir: the run directory. cfg: its :class:`RunConfig` (from ``config.yaml``).
        aircraft: the aircraft's policy net (eval mode, CPU, float32): a
            :class:`GaussianPolicyNet`, or an ensemble or mirror-averaged net of them.
        adversary: the adversary's net from the same file or ``policies/adversary.pt``, or None.
        checkpoint: the file the weights came from. iteration: its training iteration.
        config_hash: :func:`config_hash` of ``cfg``.

    """

    run_dir: Path
    cfg: RunConfig
    aircraft: GaussianPolicyNet
    adversary: GaussianPolicyNet | None
    checkpoint: Path
    iteration: int | None
    config_hash: str


def _check_config(path: Path, saved: dict[str, Any] | None, cfg: RunConfig) -> None:
    """The checkpoint's own config must match the run's where the policy's meaning depends.

    The saved config is read as ``config.yaml`` is (:func:`run_config_from_dict`), so a field
    added to the schema after the checkpoint was written takes its default on both sides.
    """
    if not saved:
        return
    mine = _plain(cfg.to_dict())
    try:
        theirs = _plain(run_config_from_dict(saved).to_dict())
    except (TypeError, ValueError):  # not a schema this version reads: compare as saved
        theirs = _plain(saved)
    for section in ("env", "aircraft"):
        if section in theirs and theirs[section] != mine[section]:
            keys = sorted(k for k in set(mine[section]) | set(theirs[section])
                          if mine[section].get(k) != theirs[section].get(k))
            raise ValueError(f"{path}: checkpoint does not match the run configuration "
                             f"(config.yaml): {section}.{', '.join(keys)} differ")
    hid = theirs.get("ppo", {}).get("hidden")
    if hid is not None and list(hid) != list(cfg.ppo.hidden):
        raise ValueError(f"{path}: checkpoint does not match the run configuration: "
                         f"ppo.hidden {hid} vs {list(cfg.ppo.hidden)}")


def _net_from_actor_state(path: Path, state: Any, group: str, obs_dim: int, act_dim: int,
                          hidden: tuple[int, ...]) -> GaussianPolicyNet:
    actor = make_actor(group, obs_dim, act_dim, hidden)
    try:
        actor.load_state_dict(state)
    except (RuntimeError, TypeError, KeyError, AttributeError) as exc:
        raise ValueError(f"{path}: {group} actor weights do not match this run's networks "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from exc
    return policy_net(actor)


def _net_from_policy_blob(path: Path, blob: dict[str, Any], obs_dim: int, act_dim: int
                          ) -> GaussianPolicyNet:
    try:
        if (blob["obs_dim"], blob["act_dim"]) != (obs_dim, act_dim):
            raise ValueError(f"{path}: policy has obs_dim, act_dim = {blob['obs_dim']}, "
                             f"{blob['act_dim']}; the aircraft needs {obs_dim}, {act_dim}")
        net = policy_net_from_blob(blob)  # Gaussian, ensemble or mirror-averaged
    except (KeyError, RuntimeError, TypeError) as exc:
        raise ValueError(f"{path}: not a valid cz150_marl policy file "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from exc
    return net


def _all_finite(path: Path, net: nn.Module) -> None:
    for name, p in net.named_parameters():
        if not torch.isfinite(p).all():
            raise ValueError(f"{path}: parameter {name} has non-finite values")


def load_run(run_dir: str | Path, checkpoint: str | Path | None = None) -> RunPolicy:
    """Load a run's config and its trained aircraft policy.

    Args:
        run_dir: a ``train.py`` run directory (``config.yaml``, ``checkpoints/``, ``policies/``).
        checkpoint: a training checkpoint (``checkpoints/last.pt``, ``iter_XXXX.pt``) or a saved
            policy (``policies/aircraft.pt``); relative paths are tried as given, then inside
            ``run_dir``, ``run_dir/checkpoints`` and ``run_dir/policies``. Default:
            ``policies/aircraft.pt``, else ``checkpoints/last.pt``.

    Raises:
        ExportError: the run directory is unusable. ValueError: naming the file, when the
            checkpoint is missing, corrupted, of the wrong kind or does not match the run.

    """
    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    if "aircraft" not in cfg.trained_groups:
        raise ExportError(f"{run_dir}: train.mode={cfg.train.mode} trains no aircraft policy")
    if cfg.env.oracle_delta_c:
        raise ExportError(f"{run_dir}: the policy observes the true Delta_C "
                          f"(env.oracle_delta_c, a diagnostic); no aircraft can measure it")
    path = resolve_checkpoint(run_dir, checkpoint, "aircraft")
    blob = load_file(path)  # ValueError naming the file if missing / corrupt
    od = len(cfg.env.aircraft_obs_names)
    ad = S.COMMAND_DIM
    hidden = tuple(cfg.ppo.hidden)
    adversary = None
    if "actor" in blob:  # training checkpoint (Trainer.state_dict)
        _check_config(path, blob.get("config"), cfg)
        actors = blob["actor"]
        if not isinstance(actors, dict) or "aircraft" not in actors:
            raise ValueError(f"{path}: training checkpoint holds no aircraft actor")
        net = _net_from_actor_state(path, actors["aircraft"], "aircraft", od, ad, hidden)
        if "adversary" in actors:
            adversary = _net_from_actor_state(path, actors["adversary"], "adversary",
                                              _ADV_OBS, _ADV_ACT, hidden)
        iteration = blob.get("iteration")
    elif "state_dict" in blob and "obs_dim" in blob:  # save_policy file
        meta = blob.get("metadata") or {}
        group = meta.get("group", "aircraft")
        if group != "aircraft":
            raise ValueError(f"{path}: is the {group!r} policy, not the aircraft's")
        _check_config(path, meta.get("config"), cfg)
        net = _net_from_policy_blob(path, blob, od, ad)
        iteration = meta.get("iteration")
        adv_path = path.parent / "adversary.pt"
        if adv_path.is_file():
            ablob = load_file(adv_path)
            adversary = _net_from_policy_blob(adv_path, ablob, _ADV_OBS, _ADV_ACT)
    else:
        raise ValueError(f"{path}: not a cz150_marl training checkpoint or policy file "
                         f"(keys: {sorted(blob)[:8]})")
    _all_finite(path, net)
    net = net.float().eval()
    if adversary is not None:
        adversary = adversary.float().eval()
    return RunPolicy(run_dir, cfg, net, adversary, path,
                     None if iteration is None else int(iteration), config_hash(cfg))


# ------------------------------------------------------------ flight-computer overrides
def flight_computer_overrides(items: Sequence[str]) -> dict[str, Any]:
    """Parse ``--flight-computer`` items into flight-computer settings.

    Each item is ``KEY=VALUE`` or the name of a flight computer of
    :data:`~cz150_marl.envs.config.FLIGHT_COMPUTERS` (``recommended``), which stands for all its
    settings (:func:`~cz150_marl.envs.config.flight_computer_settings`, as evaluate.py's
    ``flight_computer=NAME`` flies them); ``KEY=VALUE`` items override a named one's values.
    KEY is an :data:`~cz150_marl.envs.config.FLIGHT_COMPUTER_FIELDS` name, with or without
    ``env.``; VALUE is read as a Hydra / OmegaConf value (``true``, ``65``, ``[dA]``), so the
    items are spelled as evaluate.py's ``env.`` overrides.

    Raises:
        ValueError: naming the item, for a malformed item, an unknown name, more than one
            name, a repeated key, or a key that is not a flight-computer setting (one that
            changes what the network observes or how its action maps to a command cannot
            change without retraining).

    """
    from omegaconf import OmegaConf

    named = [item for item in items if "=" not in item]
    if len(named) > 1:
        raise ValueError(f"--flight-computer: one named flight computer at most, got {named}")
    out: dict[str, Any] = {}
    for name in named:
        if name not in FLIGHT_COMPUTERS:
            raise ValueError(f"--flight-computer {name!r}: expected KEY=VALUE (e.g. "
                             f"turn_lead=8) or a named flight computer, one of "
                             f"{sorted(FLIGHT_COMPUTERS)}")
        out.update(flight_computer_settings(name))
    given: set[str] = set()
    for item in items:
        if item in named:
            continue
        key, _, value = item.partition("=")
        key = key.strip().removeprefix("env.")
        if not key or not value.strip():
            raise ValueError(f"--flight-computer {item!r}: expected KEY=VALUE, e.g. "
                             f"turn_lead=8")
        if key not in FLIGHT_COMPUTER_FIELDS:
            raise ValueError(f"--flight-computer {item!r}: {key!r} is not a flight-computer "
                             f"setting; those are {', '.join(FLIGHT_COMPUTER_FIELDS)}")
        if key in given:
            raise ValueError(f"--flight-computer {item!r}: {key} given twice")
        given.add(key)
        out[key] = OmegaConf.to_container(OmegaConf.from_dotlist([f"v={value}"]))["v"]
    return out


def with_flight_computer(cfg: RunConfig, overrides: Mapping[str, Any]) -> RunConfig:
    """``cfg`` with its env's flight-computer settings replaced by ``overrides`` (validated
    as the env config validates them; ValueError naming the key).
    """
    bad = set(overrides) - set(FLIGHT_COMPUTER_FIELDS)
    if bad:
        raise ValueError(f"not flight-computer settings: {sorted(bad)}")
    if not overrides:
        return cfg
    env = {f.name: getattr(cfg.env, f.name) for f in dataclasses.fields(cfg.env)}
    env.update(overrides)
    return dataclasses.replace(cfg, env=env_config_from_dict(env))


def _flight_computer(trained: RunConfig, flown: RunConfig) -> dict[str, Any]:
    """The sidecar's account of where its flight-computer entries come from: each setting
    the exported config ``flown`` changes from the run's ``trained`` one, beside it.
    """
    changed = [f for f in FLIGHT_COMPUTER_FIELDS
               if getattr(flown.env, f) != getattr(trained.env, f)]
    return {
        "settings": ("the run's own (as trained)" if not changed else
                     "the run's own, with the export's --flight-computer overrides (the "
                     "entries envelope_protection, path_integrator, turn_lead and auto_trim "
                     "describe the flight computer as exported)"),
        "overrides": _plain({f: getattr(flown.env, f) for f in changed}),
        "trained": _plain({f: getattr(trained.env, f) for f in changed}),
    }


# ---------------------------------------------------------------------- the exported module
def observation_normaliser(core: GameCore) -> tuple[torch.Tensor, torch.Tensor]:
    """Offset and scale (obs_dim,) each: obs = clip(nan->0((raw - offset) / scale), -1, 1).

    Exactly :meth:`GameCore.observe`: tracking errors / ``env.tracking_scale``; commands
    (delta_cmd_ref and delta_cmd_{k-1}) centred on the middle of the limit box and divided by its
    half-width; the control margin as is; kappa / 0.02 [1/m]; gamma / 0.21 [rad].
    """
    f = torch.float32
    mid, half = core.cmd_mid.to(f), core.cmd_half.to(f)
    zeros = torch.zeros
    offset = torch.cat((zeros(_N_TRACK), mid, mid, zeros(4), zeros(2)))
    scale = torch.cat((core.track_scale.to(f), half, half, torch.ones(4),
                       torch.tensor([KAPPA_SCALE, GAMMA_SCALE], dtype=f)))
    if core.observe_ground_velocity:
        offset = torch.cat((offset, zeros(3)))
        scale = torch.cat((scale, core.ground_velocity_scale.to(f)))
    if core.integral_index:
        offset = torch.cat((offset, zeros(len(core.integral_index))))
        scale = torch.cat((scale, core.integral_scale.to(f)))
    if core.observe_air_data:
        offset = torch.cat((offset, zeros(core.air_data_dim)))
        scale = torch.cat((scale, core.air_data_scale.to(f)))
    if core.path_preview:
        offset = torch.cat((offset, zeros(core.preview_dim)))
        scale = torch.cat((scale, core.preview_scale.to(f)))
    return offset.to(f), scale.to(f)


def raw_observation(core: GameCore, state: dict[str, torch.Tensor],
                    obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """The physical observation (B, obs_dim) the exported model takes
    (:meth:`GameCore.raw_observation`).
    """
    return core.raw_observation(state, obs)


class FlightPolicy(nn.Module):
    """Physical observation (N, obs_dim) -> (action, delta_cmd_offset, delta_cmd[, pwm]).

    See the module docstring for the inputs and outputs. The observation and the network run
    in float32 (as trained); the mapping onto commands and PWM runs in float64 and those
    outputs are float64, so that rev/s commands near 150 keep a resolution below 1e-5 (a
    float32 ulp there is 1.5e-5).

    Args:
        net: the aircraft's policy net. core: the game (limits, scales, half-ranges).
        pwm: add the ``pwm`` output.

    """

    def __init__(self, net: GaussianPolicyNet, core: GameCore, pwm: bool = False) -> None:
        super().__init__()
        self.mean = net.mean
        self.params = core.params
        self.pwm = bool(pwm)
        offset, scale = observation_normaliser(core)
        d = torch.float64
        self.register_buffer("obs_offset", offset)
        self.register_buffer("obs_scale", scale)
        # error channels (tracking errors, ground velocity, filtered errors): env.obs_squash
        self.softsign = core.cfg.obs_squash == "softsign"
        mask = torch.zeros(scale.shape[0], dtype=torch.bool)
        mask[:_N_TRACK] = True
        mask[_N_PAPER:] = True
        self.register_buffer("squash_mask", mask)
        self.register_buffer("half_range", torch.tensor(core.cfg.action_half_range, dtype=d))
        cmd_min, cmd_max = command_limits(core.params, d)
        self.register_buffer("cmd_min", cmd_min)
        self.register_buffer("cmd_max", cmd_max)
        act = core.params.actuators
        coeffs = torch.tensor([act.pwm_coeffs[i] for i in range(3)], dtype=d)  # (3, 4)
        self.register_buffer("surf_coeffs", coeffs * _DEG)
        lims = torch.tensor(act.pwm_limits, dtype=d)  # (4, 2)
        self.register_buffer("pwm_lo", lims[:, 0].clone())
        self.register_buffer("pwm_hi", lims[:, 1].clone())
        self.throttle = tuple(float(v) for v in act.pwm_coeffs[3])
        self.throttle_limits = tuple(float(v) for v in act.pwm_limits[3])

    def _surface(self, pwm: torch.Tensor) -> torch.Tensor:
        c = self.surf_coeffs
        return ((c[:, 3] * pwm + c[:, 2]) * pwm + c[:, 1]) * pwm + c[:, 0]

    def command_to_pwm(self, cmd: torch.Tensor) -> torch.Tensor:
        """(N, 4) float64 commands -> PWM: Newton on the PWM cubics (surfaces), exact T.

        Starts from the secant through the PWM limits and takes ``NEWTON_STEPS`` steps, each
        clamped to the limits. The maps are monotone there (docs/modelling.md,
        "Aircraft model"), and four steps already reach the reference bisection
        :func:`command_to_pwm` to 1e-12 us; the export's
        parity check compares the two on every rollout observation.
        """
        lo, hi = self.pwm_lo[:3], self.pwm_hi[:3]
        target = cmd[:, :3]
        f_lo, f_hi = self._surface(lo), self._surface(hi)
        x = lo + (target - f_lo) / (f_hi - f_lo) * (hi - lo)
        x = torch.minimum(torch.maximum(x, lo), hi)
        c = self.surf_coeffs
        for _ in range(NEWTON_STEPS):
            slope = (3.0 * c[:, 3] * x + 2.0 * c[:, 2]) * x + c[:, 1]
            x = x - (self._surface(x) - target) / slope
            x = torch.minimum(torch.maximum(x, lo), hi)
        c0, c1 = self.throttle
        thr = ((60.0 * cmd[:, 3:4] - c0) / c1).clamp(*self.throttle_limits)
        return torch.cat((x, thr), dim=-1)

    def normalise(self, raw: torch.Tensor) -> torch.Tensor:
        """(N, obs_dim) physical -> (N, obs_dim) normalised observation, as the env builds it."""
        psi = torch.remainder(raw[:, 6:7] + math.pi, 2.0 * math.pi) - math.pi
        raw = torch.cat((raw[:, :6], psi, raw[:, 7:]), dim=-1)
        obs = (raw - self.obs_offset) / self.obs_scale
        if self.softsign:  # the error channels: z / (1 + |z|) (env.obs_squash)
            z = obs.clamp(-1e6, 1e6)
            obs = torch.where(self.squash_mask, z / (1.0 + z.abs()), obs)
        obs = torch.where(torch.isnan(obs), torch.zeros_like(obs), obs)
        return obs.clamp(-1.0, 1.0)

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, ...]:
        a = self.mean(self.normalise(observation))
        ref = observation[:, _N_TRACK:_N_TRACK + 4].double()
        cmd = ref + a.double().clamp(-1.0, 1.0) * self.half_range
        cmd = torch.minimum(torch.maximum(cmd, self.cmd_min), self.cmd_max)
        out = (a, cmd - ref, cmd)
        if self.pwm:
            out = out + (self.command_to_pwm(cmd),)
        return out

    @property
    def output_names(self) -> list[str]:
        return ["action", "delta_cmd_offset", "delta_cmd"] + (["pwm"] if self.pwm else [])


# ------------------------------------------------------------------------------ rollouts
def make_core(cfg: RunConfig, uncertainty: str | None = None) -> GameCore:
    """The run's game on the CPU, uncompiled (optionally under another uncertainty mode)."""
    from cz150_marl.evaluation.trials import make_core as condition_core

    return condition_core(cfg.env, uncertainty or cfg.env.uncertainty, cfg.aircraft)


def _act(net: GaussianPolicyNet | None, obs: torch.Tensor) -> torch.Tensor | None:
    if net is None:
        return None
    with torch.no_grad():
        return net.mean(obs.float()).to(obs.dtype)


def collect_observations(run: RunPolicy, n: int = 4096, n_envs: int = 32, seed: int = 12345
                         ) -> tuple[torch.Tensor, torch.Tensor, str]:
    """Observations from closed-loop rollouts of the trained aircraft policy.

    The native batched simulator runs the run's env config with the deterministic aircraft
    policy (and, in ``adversarial`` mode, the run's deterministic adversary; without one it
    falls back to ``stochastic``); finished episodes restart with the next episode counter.

    Returns:
        raw (n, obs_dim) physical observations, the environment's normalised ones
        (n, obs_dim), and the uncertainty mode used.

    """
    mode = run.cfg.env.uncertainty
    if mode == "adversarial" and run.adversary is None:
        mode = "stochastic"
    core = make_core(run.cfg, mode)
    b = max(1, min(n_envs, n))
    seeds = torch.arange(b, dtype=torch.long) + int(seed)
    episodes = torch.zeros(b, dtype=torch.long)
    state = core.initial_state(seeds, episodes)
    raws, envs, total = [], [], 0
    while total < n:
        obs = core.observe(state)
        raws.append(raw_observation(core, state, obs))
        envs.append(obs["aircraft"])
        total += b
        a = _act(run.aircraft, obs["aircraft"])
        adv = _act(run.adversary, obs["adversary"]) if mode == "adversarial" else None
        state, out = core.step(state, a, adv)
        done = out["terminated"] | out["truncated"]
        if done.any():
            episodes = episodes + done.long()
            state = core.merge(state, core.initial_state(seeds, episodes), done)
    raw = torch.cat(raws)[:n].float()
    env_obs = torch.cat(envs)[:n].float()
    return raw, env_obs, mode


def onnx_controller(path: str | Path, half_range: tuple[float, ...] | torch.Tensor
                    ) -> Controller:  # for evaluation.trials.fly_episodes
    """An exported model as a controller: physical observation -> ONNX Runtime -> action.

    The ONNX ``delta_cmd_offset`` (physical units) is divided by the action half-ranges so the
    simulator, which takes a normalised action, applies exactly that offset (its own limit
    clipping is then a no-op). Only ONNX Runtime evaluates the policy.
    """
    sess = ort_session(path)
    half = np.asarray(half_range, dtype=np.float64)

    def act(raw: torch.Tensor, env_obs: torch.Tensor) -> torch.Tensor:
        x = raw.detach().to(torch.float32).contiguous().numpy()
        (offset,) = sess.run(["delta_cmd_offset"], {"observation": x})
        return torch.from_numpy(offset / half).to(env_obs.dtype)

    return act


# ------------------------------------------------------------------------- ONNX + parity
def export_onnx(module: FlightPolicy, path: str | Path, example: torch.Tensor) -> Path:
    """``torch.onnx.export`` (dynamo exporter, opset 18, dynamic batch) to ``path``."""
    require_deploy()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = module.eval()
    batch = torch.export.Dim("batch", min=1, max=1 << 20)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        prog = torch.onnx.export(
            module, (example,), dynamo=True, opset_version=OPSET, input_names=["observation"],
            output_names=module.output_names, dynamic_shapes={"observation": {0: batch}},
            external_data=False, verbose=False, report=False,
        )
    prog.save(str(path), external_data=False)
    import onnx

    onnx.checker.check_model(str(path))
    return path


def ort_session(path: str | Path) -> Any:
    """An ONNX Runtime CPU inference session for ``path`` (deploy extra required)."""
    _, ort = require_deploy()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])


def _pwm_norm(params: Any) -> np.ndarray:
    """Per-channel PWM normaliser: half the limit range for surfaces, 1 for throttle."""
    lims = np.array(params.actuators.pwm_limits, dtype=np.float64)
    scale = 0.5 * (lims[:, 1] - lims[:, 0])
    scale[3] = 1.0
    return scale


def parity_check(onnx_path: str | Path, module: FlightPolicy, net: GaussianPolicyNet,
                 raw: torch.Tensor, env_obs: torch.Tensor, tol: float = 1e-5
                 ) -> dict[str, float]:
    """Compare ONNX Runtime with PyTorch on ``raw`` (n, obs_dim); raise :class:`ParityError` if off.

    Checks (maximum absolute differences, each against ``tol``):

    * every ONNX output vs the same :class:`FlightPolicy` in PyTorch (``pwm`` in normalised
      units: us / half the PWM range, throttle as is; the commands in action units: divided
      by ``env.action_half_range``, since a float32 network's last-digit difference times a
      60 rev/s throttle half range alone is about 1e-5 rev/s);
    * ``action`` vs the trained policy's mean on the environment's own observations;
    * the in-graph normalisation vs the environment's observations;
    * ``pwm`` (Newton inverse in the graph) vs the reference bisection
      :func:`~cz150_marl.physics.actuators.command_to_pwm` of the ONNX ``delta_cmd``.

    Returns:
        ``{check name: max abs difference}`` plus ``n`` and ``tol``.

    """
    sess = ort_session(onnx_path)
    x = raw.detach().float().contiguous()
    got = sess.run(None, {"observation": x.numpy()})
    with torch.no_grad():
        want = [t.numpy() for t in module(x)]
        policy_action = net.mean(env_obs.float()).numpy()
        norm = module.normalise(x).numpy()
    names = module.output_names
    res: dict[str, float] = {}
    for name, g, w in zip(names, got, want, strict=True):
        if g.shape != w.shape:
            raise ParityError(f"ONNX output {name!r} has shape {g.shape}, PyTorch {w.shape}")
        d = np.abs(g.astype(np.float64) - w.astype(np.float64))
        if name == "pwm":
            d = d / _pwm_norm(module.params)
        elif name in ("delta_cmd_offset", "delta_cmd"):  # in action units, as the action
            d = d / module.half_range.numpy()
        res[f"onnx_vs_torch/{name}"] = float(np.nanmax(d)) if np.isfinite(d).all() else math.inf
    res["onnx_vs_policy/action"] = float(np.max(np.abs(got[0].astype(np.float64)
                                                       - policy_action)))
    res["normalise_vs_env/observation"] = float(np.max(np.abs(norm - env_obs.numpy())))
    if module.pwm:
        ref_pwm = command_to_pwm(torch.from_numpy(got[2]).double(), module.params).numpy()
        res["pwm_vs_bisection/pwm"] = float(np.max(np.abs(got[3] - ref_pwm)
                                                   / _pwm_norm(module.params)))
    bad = {k: v for k, v in res.items() if not v <= tol}
    res.update(n=int(x.shape[0]), tol=float(tol))
    if bad:
        lines = ", ".join(f"{k}: {v:.3g}" for k, v in bad.items())
        raise ParityError(f"parity check FAILED for {onnx_path} on {x.shape[0]} observations "
                          f"(tolerance {tol:g} abs): {lines}")
    return res


# ------------------------------------------------------------------------------- sidecar
def _trim_table(core: GameCore) -> list[dict[str, Any]]:
    """Unique segment trims of the run's patterns: kappa, gamma, state, delta_cmd_ref, f_b."""
    rows, seen = [], set()
    for path in core.bank.paths:
        for seg in path.segments:
            key = (round(seg.kappa, 12), round(seg.gamma, 12))
            if key in seen:
                continue
            seen.add(key)
            t = seg.trim
            rows.append({
                "kappa": float(seg.kappa), "gamma": float(seg.gamma),
                "airspeed": float(t.airspeed), "alpha": float(t.alpha),
                "psi_dot": float(t.psi_dot),
                "state": [float(v) for v in t.state],
                "delta_cmd_ref": [float(v) for v in t.delta_cmd],
                "specific_force": [float(v) for v in t.specific_force],
            })
    return sorted(rows, key=lambda r: (r["kappa"], r["gamma"]))


def _versions() -> dict[str, str]:
    import cz150_marl

    out = {"cz150_marl": getattr(cz150_marl, "__version__", "unknown"),
           "torch": torch.__version__, "numpy": np.__version__,
           "python": platform.python_version()}
    for name in ("onnx", "onnxruntime", "onnxscript"):
        try:
            out[name] = __import__(name).__version__
        except ImportError:  # pragma: no cover - require_deploy ran before
            out[name] = "missing"
    return out


def build_sidecar(run: RunPolicy, module: FlightPolicy, core: GameCore, onnx_path: Path,
                  parity: dict[str, Any] | None, trained: RunConfig | None = None
                  ) -> dict[str, Any]:
    """Everything a flight computer needs next to the ONNX file (README: "Flight-ready export").

    ``run.cfg`` is the config as exported (with any ``--flight-computer`` overrides); ``trained``
    the run's own config, when it differs.
    """
    offset, scale = observation_normaliser(core)
    cfg = run.cfg
    units = (list(TRACKING_UNITS) + list(_CMD_UNITS) * 2 + ["-"] * 4 + ["1/m", "rad"])
    shifted = " plus the path integrator's bias b_k (path_integrator)" if (
        core.path_integrator) else ""
    about = " (the wind-corrected reference: wind_reference)" if core.wind_observed else ""
    att = ([f"measured minus reference {n}{about}" for n in TRACKING_NAMES[:3]]
           + [f"measured minus reference {TRACKING_NAMES[3]}",
              f"measured minus reference {TRACKING_NAMES[4]}{about}",
              f"measured minus reference {TRACKING_NAMES[5]}"]
           + (["ground course error chi_g - chi_ref (GPS course minus the path's; "
               "wind_reference)"] if core.cfg.wind_reference == "full"
              else [f"measured minus reference {TRACKING_NAMES[6]}"]))
    desc = (att
            + ["position error along-track (path frame at s_k)",
               "position error cross-track, positive right of the course" + shifted,
               "position error down (z - z_ref)" + shifted]
            + [f"measured minus reference specific force {n}" for n in TRACKING_NAMES[10:]]
            + [f"delta_cmd_ref {c} (trim command of the current segment)" for c in _CH]
            + [f"previous command delta_cmd_(k-1) {c} (as sent, after limits)" for c in _CH]
            + [f"control margin {c}: min((max - cmd_prev)/(max - ref), (cmd_prev - min)/(ref - "
               f"min)) clipped to [0, 1]" for c in _CH]
            + ["path curvature kappa_k of the current segment", "flight-path angle gamma_k"])
    if core.observe_ground_velocity:
        units += ["m/s"] * 3
        desc += ["GPS ground velocity minus V_r * path tangent, along the reference course",
                 "the same, cross-track (positive right): the cross-track drift rate",
                 "the same, down"]
    mode = core.cfg.integral_mode
    what, update = _ERROR_FILTER[mode]
    for i in core.integral_index:
        units.append(TRACKING_UNITS[i] if mode == "filter" else f"({TRACKING_UNITS[i]}) s")
        desc.append(f"{what} {TRACKING_NAMES[i]}: {update}, m_0 = 0 at the episode start; the "
                    f"observation at step k is m_k (it lags the error by one step)")
    if core.observe_air_data:
        units += ["rad", "rad"]
        desc += ["angle of attack alpha of the air-data probe (measured, not an error)",
                 "sideslip beta of the air-data probe (measured, not an error)"]
    if core.path_preview:
        units += ["1/m", "rad", "m"]
        desc += ["path curvature kappa of the flight plan's next segment",
                 "flight-path angle gamma of the next segment",
                 "arc length from the virtual vehicle's s to the next segment's start"]
    channels = [
        {"index": i, "name": n, "unit": u, "offset": float(o), "scale": float(s),
         "description": d}
        for i, (n, u, o, s, d) in enumerate(zip(core.aircraft_obs_names, units, offset.tolist(),
                                                scale.tolist(), desc, strict=True))
    ]
    p = cfg.aircraft.actuators
    outputs = [
        {"name": "action", "shape": ["N", 4], "unit": "normalised",
         "description": "policy mean, unclipped (the simulator clips to [-1, 1])"},
        {"name": "delta_cmd_offset", "shape": ["N", 4], "unit": list(_CMD_UNITS),
         "description": "delta_cmd - delta_cmd_ref = clip(ref + clip(action, -1, 1) * "
                        "half_range, delta_min, delta_max) - ref"},
        {"name": "delta_cmd", "shape": ["N", 4], "unit": list(_CMD_UNITS),
         "description": "command to the actuators (rad for dE, dA, dR; rev/s for dT)"},
    ]
    if module.pwm:
        outputs.append({"name": "pwm", "shape": ["N", 4], "unit": list(_PWM_UNITS),
                        "description": "PWM of delta_cmd (inverse of the cubic / linear "
                                       f"maps: {NEWTON_STEPS} clamped Newton steps in float64)"})
    return {
        "format": "cz150_marl.export", "version": SIDECAR_VERSION,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "model": {"file": onnx_path.name, "sha256": _file_sha256(onnx_path), "opset": OPSET,
                  "exporter": "torch.onnx.export(dynamo=True)",
                  "dtype": "input and action float32; delta_cmd_offset, delta_cmd, pwm float64",
                  "runtime": "onnxruntime InferenceSession(path).run(None, {'observation': "
                             "x})  # x: float32 (N, obs_dim)",
                  "batch": "dynamic (first dimension)"},
        "source": {"run_dir": str(run.run_dir.resolve()), "checkpoint": str(run.checkpoint),
                   "checkpoint_sha256": _file_sha256(run.checkpoint),
                   "iteration": run.iteration, "train_mode": cfg.train.mode, "seed": cfg.seed,
                   "config_hash": run.config_hash, "config_hash_method":
                       "sha256 of RunConfig.to_dict() as JSON, sorted keys, no spaces"},
        "versions": _versions(),
        "dt": cfg.env.dt,
        "control_rate_hz": 1.0 / cfg.env.dt,
        "airspeed_nominal": cfg.env.airspeed,
        "channel_order": list(_CH),
        "input": {
            "name": "observation", "shape": ["N", len(channels)], "dtype": "float32",
            "normalisation": "obs = clip(nan_to_0((raw - offset) / scale), -1, 1) inside the "
                             "graph; channel 6 (heading error) is wrapped to [-pi, pi) first"
                             + ("; with obs_squash=softsign the error channels (0-12 and 27 "
                                "on) are z / (1 + |z|) of z = (raw - offset) / scale instead "
                                "of clipped" if cfg.env.obs_squash == "softsign" else ""),
            "obs_squash": cfg.env.obs_squash,
            "frames": "errors are y_meas - y_ref at the virtual vehicle s_k; position "
                      "error in the path frame at s_k; rates body axes; f_b = F/m body axes",
            "channels": channels,
        },
        "outputs": outputs,
        "action_half_range": list(cfg.env.action_half_range),
        "limits": {
            "delta_min": module.cmd_min.tolist(),
            "delta_max": module.cmd_max.tolist(),
            "unit": list(_CMD_UNITS),
            "pwm_limits": [list(v) for v in p.pwm_limits],
            "pwm_unit": list(_PWM_UNITS),
            "pwm_coeffs": [list(v) for v in p.pwm_coeffs],
            "pwm_maps": "surfaces: delta [rad] = deg2rad(c0 + c1 pwm + c2 pwm^2 + c3 pwm^3), "
                        "throttle: dT [rev/s] = (c0 + c1 pwm) / 60",
        },
        "sensor_noise_std_training": list(cfg.env.disturbances.sensor_std)
        if cfg.env.disturbances.sensor_noise else None,
        "max_input_delay_steps_training": cfg.env.disturbances.max_delay,
        "error_filter": {"channels": list(cfg.env.integral_channels),
                         "tau_s": cfg.env.integral_tau,
                         "mode": cfg.env.integral_mode,
                         "update": _ERROR_FILTER[cfg.env.integral_mode][1].replace("tau", "tau_s")
                         + ", m_0 = 0; e = the measured tracking error channel (the same "
                           "values as the observation's err_<name> before scaling)"}
        if cfg.env.integral_channels else None,
        "flight_computer": _flight_computer(trained or cfg, cfg),
        "mirror_average": _mirror_average(run.aircraft),
        "envelope_protection": _envelope_protection(cfg.env),
        "path_integrator": _path_integrator(cfg.env),
        "turn_lead": _turn_lead(cfg.env),
        "wind_reference": _wind_reference(cfg.env, core.params.g),
        "auto_trim": _auto_trim(cfg.env),
        "trim_table": {
            "source": "cz150_marl.trim.trim(kappa, gamma, airspeed, aircraft) with the run's "
                      "aircraft config; delta_cmd_ref and the reference attitude/rates/f_b are "
                      "those of the segment's trim; positions/heading from "
                      "cz150_marl.paths.reference_path",
            "patterns": [list(pt) for pt in core.bank.patterns],
            "trims": _trim_table(core),
        },
        "parity": parity,
    }


def _mirror_average(net: nn.Module) -> dict[str, Any] | None:
    """What a mirror-averaged policy computes (``train.mirror_policy``), or None: the graph
    holds it already, so a flight computer only needs to know it is there.
    """
    if not isinstance(net, MirrorPolicyNet):
        return None
    m = net.mean
    return {"formula": "action = (mu(obs) + act_sign * mu(clip(obs_sign * obs + obs_offset, "
                       "-1, 1))) / 2 on the normalised observation, inside the graph",
            "obs_sign": m.obs_sign.tolist(), "obs_offset": m.obs_offset.tolist(),
            "act_sign": m.act_sign.tolist()}


def _envelope_protection(env: Any) -> dict[str, Any] | None:
    """The floors the flight computer applies after ``delta_cmd`` (``env.alpha_limiter``,
    ``env.speed_protection``, ``env.bank_limiter``, ``env.pitch_limiter``; docs/modelling.md,
    "Actions and rewards"), or None without any: the graph outputs the command before them, as
    the policy computed it.
    """
    if not env.protected:
        return None
    out: dict[str, Any] = {
        "applied": "after delta_cmd, by the flight computer (not in the graph), each floor "
                   "then capped at delta_max; alpha_m, V_m the measured angle of attack "
                   "[rad] and airspeed [m/s] of the current step (the bank limiter: below)",
    }
    if env.alpha_limiter:
        out["alpha_limiter"] = {
            "law": "delta_E = max(delta_E, delta_E_ref - half_range_E + gain * (alpha_m - "
                   "radians(alpha_limit_deg)))",
            "alpha_limit_deg": env.alpha_limit_deg, "gain_rad_per_rad": env.alpha_limit_gain}
    if env.speed_protection:
        out["speed_protection"] = {
            "law": "delta_T = max(delta_T, delta_T_ref - half_range_T + gain * "
                   "(protect_airspeed - V_m))",
            "protect_airspeed_m_s": env.protect_airspeed,
            "gain_rev_s_per_m_s": env.protect_airspeed_gain}
    if env.bank_limiter:
        out["bank_limiter"] = {
            "law": "phi_m > 0: delta_A = max(delta_A, delta_A_ref - half_range_A + gain * "
                   "(phi_m - radians(bank_limit_deg))), capped at delta_max; phi_m < 0: "
                   "delta_A = min(delta_A, delta_A_ref + half_range_A - gain * (-phi_m - "
                   "radians(bank_limit_deg))), floored at delta_min; phi_m the measured roll "
                   "[rad]",
            "bank_limit_deg": env.bank_limit_deg, "gain_rad_per_rad": env.bank_limit_gain}
        if env.bank_limit_trimmed and env.auto_trim:
            out["bank_limiter"]["centre"] = ("delta_A_ref + b: the reference plus the "
                                             "integrating trim's aileron bias (auto_trim)")
    if env.pitch_limiter:
        out["pitch_limiter"] = {
            "law": "theta_m > 0: delta_E = max(delta_E, delta_E_ref - half_range_E + gain * "
                   "(theta_m - radians(pitch_limit_deg))), capped at delta_max; theta_m < 0: "
                   "delta_E = min(delta_E, delta_E_ref + half_range_E - gain * (-theta_m - "
                   "radians(pitch_limit_deg))), floored at delta_min; theta_m the measured "
                   "pitch [rad]; after the alpha limiter",
            "pitch_limit_deg": env.pitch_limit_deg, "gain_rad_per_rad": env.pitch_limit_gain}
    if env.attitude_lead:
        out["attitude_lead"] = {
            "applied": "phi_m and theta_m in the bank and pitch limiters' laws are the "
                       "attitude predicted lead_s ahead: (phi_m, theta_m) + lead_s * (phi_dot, "
                       "theta_dot), the Euler angle rates of the measured body rates (p, q, r) "
                       "and attitude: phi_dot = p + tan(theta_m) (q sin(phi_m) + r "
                       "cos(phi_m)), theta_dot = q cos(phi_m) - r sin(phi_m)",
            "lead_s": env.attitude_lead}
    return out


def _wind_reference(env: Any, g: float) -> dict[str, Any] | None:
    """How the flight computer forms the rate, roll and heading errors about the
    wind-corrected reference (``env.wind_reference``; docs/modelling.md, "Observations"), or
    None without it (the errors are about the trim's references).
    """
    if env.wind_reference not in ("bank", "full"):
        return None  # "reward" shapes training only: the policy reads the trim's errors
    heading = ("err_psi = wrap(chi_g - chi_ref), the ground course error" if
               env.wind_reference == "full" else "err_psi stays psi_m - psi_ref")
    return {
        "applied": "before the graph, by the flight computer: err_p, err_q, err_r and err_phi "
                   "are taken about the references below; " + heading,
        "law": "v_g the GPS ground velocity (NED), V_g^2 = v_N^2 + v_E^2, chi_g = atan2(v_E, "
               "v_N); V_h^2 = V_r^2 (t_N^2 + t_E^2) with t the path's unit tangent; c = "
               "wrap(psi_m - chi_g + chi_ref - psi_ref); f = min(V_g^2 / (V_h^2 max(cos c, "
               f"{WIND_REF_MIN_COS:g})), {WIND_REF_MAX_SCALE:g}); "
               "psi_dot_ref = (q_ref sin phi_ref + r_ref cos phi_ref) / cos "
               "theta_ref; phi_w = atan(tan phi_ref + (f - 1) V_h psi_dot_ref / g); "
               "psi_dot_w = f psi_dot_ref; (p, q, r)_w = psi_dot_w (-sin theta_ref, sin phi_w "
               "cos theta_ref, cos phi_w cos theta_ref)",
        "mode": env.wind_reference,
        "g_m_s2": float(g),
    }


def _path_integrator(env: Any) -> dict[str, Any] | None:
    """The bias the flight computer adds to the cross-track and down error inputs
    (``env.path_integrator``; docs/modelling.md, "Observations"), or None without it.
    """
    if not env.path_integrator:
        return None
    return {
        "applied": "before the graph, by the flight computer: the observation's err_cross and "
                   "err_down inputs (and the filtered channels of them) are the measured "
                   "errors plus b_k; the bias state b_k is kept between steps",
        "law": "b_0 = 0 at the start of a flight; b_(k+1) = clip(b_k + dt * gain * e_(k+1), "
               "-limit, limit), e the measured (unbiased) cross-track and down errors [m]",
        "dt_s": env.dt, "gain_per_s": env.path_integral_gain,
        "limit_m": env.path_integral_limit,
    }


def _turn_lead(env: Any) -> dict[str, Any] | None:
    """Which segment's trim the flight computer feeds the graph (``env.turn_lead``, and
    ``env.turn_blend``'s smoothed switch; docs/modelling.md, "Observations"), or None without
    the turn anticipation.
    """
    if not (env.turn_lead or env.turn_blend):
        return None
    applied = ("before the graph, by the flight computer: the inputs taken from the "
               "segment's trim (the reference rates, roll, pitch and f_b inside the error "
               "channels, delta_cmd_ref, margin, kappa, gamma) are those of the segment at "
               "arc length s_k + lead_m, so each trim is switched in lead_m metres before "
               "its segment starts; the position and heading errors stay at s_k")
    if env.turn_blend:
        applied += ("; within blend_m / 2 of a segment boundary (at s_k + lead_m) each of "
                    "those trim quantities is the linear blend of the two segments' values, "
                    "half of each at the boundary, so the switch is a ramp over blend_m "
                    "metres instead of a step")
    return {"applied": applied, "lead_m": env.turn_lead, "blend_m": env.turn_blend}


def _auto_trim(env: Any) -> dict[str, Any] | None:
    """The integrating trim the flight computer adds to the graph's command (``env.auto_trim``;
    docs/modelling.md, "Actions and rewards"), or None without it.
    """
    if not env.auto_trim:
        return None
    half = dict(zip(_CH, env.action_half_range, strict=True))
    return {
        "applied": "after the graph's delta_cmd and before the envelope protection, by the "
                   "flight computer (not in the graph): delta_cmd_sent = clip(delta_cmd + b_k, "
                   "delta_min, delta_max) on the listed channels; the bias state b_k is kept "
                   "between steps, and the observation's previous command is delta_cmd_sent",
        "law": "b_0 = 0 at the start of a flight; b_(k+1) = clip(b_k + dt / tau_s * "
               "(delta_cmd_sent_k - delta_cmd_ref_k - b_k), -limit, limit), then clipped to "
               "[delta_min - delta_cmd_ref_k, delta_max - delta_cmd_ref_k]",
        "channels": list(env.auto_trim_channels), "dt_s": env.dt, "tau_s": env.auto_trim_tau,
        "limit": {c: env.auto_trim_limit * half[c] for c in env.auto_trim_channels},
    }


# ---------------------------------------------------------------------------- the command
def export(run_dir: str | Path, checkpoint: str | Path | None = None,
           out: str | Path | None = None, pwm: bool = False, n_parity: int = 4096,
           tol: float = 1e-5, seed: int = 12345, verbose: bool = True,
           flight_computer: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Export a run's aircraft policy to ONNX + JSON sidecar and run the parity check.

    Args:
        run_dir: ``train.py`` run directory.
        checkpoint: see :func:`load_run`.
        out: ONNX path (default ``<run_dir>/export/policy.onnx``); the sidecar is the same path
            with ``.json``.
        pwm: add the ``pwm`` output.
        n_parity: rollout observations for the parity check (0 skips it).
        tol: absolute tolerance of the parity check.
        seed: seed of the parity rollouts.
        verbose: print what was written and the parity numbers.
        flight_computer: flight-computer settings the policy is to fly with instead of the
            run's own (:func:`flight_computer_overrides`; e.g. the evaluation-time settings a
            policy was measured with): the parity rollouts fly them and the sidecar describes
            them. The graph is the same either way.

    Returns:
        ``{"onnx": path, "sidecar": path, "parity": {...}}``.

    Raises:
        ImportError (deploy extra missing), ValueError (bad checkpoint, naming the file),
        ExportError, ParityError.

    """
    require_deploy()
    run = load_run(run_dir, checkpoint)
    trained = run.cfg
    run = dataclasses.replace(run, cfg=with_flight_computer(trained, flight_computer or {}))
    meant = trained.train.flight_computer
    if meant and not flies_flight_computer(run.cfg.env, meant):
        warnings.warn(f"{run.run_dir}: trained to be flown with flight computer {meant!r} "
                      f"(train.flight_computer), but the sidecar describes the run's own "
                      f"settings; add --flight-computer {meant} to export it as measured",
                      stacklevel=2)
    core = make_core(run.cfg)
    module = FlightPolicy(run.aircraft, core, pwm=pwm).eval()
    out = Path(out) if out is not None else run.run_dir / "export" / "policy.onnx"
    n_obs = max(int(n_parity), 1)
    raw, env_obs, mode = collect_observations(run, n_obs, seed=seed)
    export_onnx(module, out, raw[: min(8, raw.shape[0])])
    parity = None
    if n_parity > 0:
        parity = parity_check(out, module, run.aircraft, raw, env_obs, tol)
        parity["rollout_uncertainty"] = mode
        parity["rollout_seed"] = int(seed)
    sidecar = out.with_suffix(".json")
    with open(sidecar, "w") as fh:
        json.dump(build_sidecar(run, module, core, out, parity, trained), fh, indent=1)
        fh.write("\n")
    if verbose:
        print(f"exported {run.checkpoint} -> {out} (+ {sidecar.name})")
        if parity is not None:
            print(f"parity OK on {parity['n']} rollout observations ({mode}), tolerance "
                  f"{tol:g} abs:")
            for k, v in parity.items():
                if "/" in k:
                    print(f"  {k:32s} max |diff| = {v:.3g}")
    return {"onnx": out, "sidecar": sidecar, "parity": parity}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cz150_marl.export",
                                 description="Export a trained aircraft policy to ONNX.")
    ap.add_argument("run_dir", help="train.py run directory")
    ap.add_argument("--checkpoint", default=None,
                    help="checkpoint or policy file (default policies/aircraft.pt, else "
                         "checkpoints/last.pt)")
    ap.add_argument("--out", default=None, help="ONNX file (default <run_dir>/export/"
                                                "policy.onnx); sidecar: same name, .json")
    ap.add_argument("--pwm", action="store_true", help="add the PWM output (servo / ESC maps)")
    ap.add_argument("--n-parity", type=int, default=4096,
                    help="rollout observations for the parity check (0 = skip)")
    ap.add_argument("--tol", type=float, default=1e-5, help="parity tolerance (abs)")
    ap.add_argument("--seed", type=int, default=12345, help="seed of the parity rollouts")
    ap.add_argument("--flight-computer", nargs="+", default=[], metavar="NAME|KEY=VALUE",
                    help="fly and describe these flight-computer settings instead of the "
                         "run's own (protection, trim, integrator, turn lead): a named one "
                         f"({', '.join(sorted(FLIGHT_COMPUTERS))}) and / or KEY=VALUE "
                         "items, e.g. turn_lead=8 bank_limit_deg=65")
    args = ap.parse_args(argv)
    try:
        export(args.run_dir, args.checkpoint, args.out, args.pwm, args.n_parity, args.tol,
               args.seed, flight_computer=flight_computer_overrides(args.flight_computer))
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except ParityError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, ExportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
