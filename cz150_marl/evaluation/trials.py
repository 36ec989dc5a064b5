"""Batched evaluation trials through the native env core, with common random numbers.

Trial k of an evaluation is episode 0 of env seed ``base_seed + k``. Every random quantity of
the simulator (pattern, steady wind, input delay, initial offset, Dryden turbulence, sensor
noise, stochastic Delta_C) is a pure function of (seed, episode, step) (:mod:`cz150_marl.rng`),
so trial k sees the same pattern, wind, turbulence, noise and delay for every controller
(common random numbers): differences between controllers are the controllers'. Under
``adversarial`` uncertainty the adversary reacts to the aircraft, so only its policy is common.

The trials run through :class:`~cz150_marl.envs.core.GameCore` (the functions the native TorchRL
env wraps; ``compile=True`` uses its compiled step) in a fixed batch of ``batch_size`` slots. A
slot that finishes its trial takes the next one from a queue ordered longest pattern first, so
the batch stays full and there is no tail of idle slots waiting for the longest episode; slots
with nothing left replay a finished trial whose results are discarded. Because trials are keyed
by their seed, slot assignment and batch size do not change any trial's random numbers.

The aircraft policy acts deterministically: ``policy(obs)`` (N, obs_dim) -> (N, 4), or with
``uses_context = True`` ``policy(obs, context)`` with the same context the TorchRL env gives
fixed policies; ``reset(mask)`` (if present) is called whenever slots start a trial.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs.channels import TRACKING_NAMES
from cz150_marl.envs.config import TRAINING_FIELDS, EnvConfig
from cz150_marl.envs.core import END_CAUSES, GameCore
from cz150_marl.envs.policy import call_policy, reset_policy
from cz150_marl.evaluation.metrics import METRIC_COLUMNS, TrialAccumulator

__all__ = ["CONDITIONS", "make_core", "AdversaryView", "trial_seeds", "trial_patterns", "exogenous",
           "run_trials", "record_episode", "EpisodeRecord", "Controller", "torch_controller",
           "fly_episodes"]

#: Evaluation conditions = env uncertainty modes (docs/modelling.md, "Coefficient process").
CONDITIONS = ("stochastic", "adversarial", "none")
_OBS_KEYS = ("aircraft", "adversary", "tracking_error", "cmd_ref", "kappa", "gamma")
#: a trial's ``end``: "none" (it flew its whole episode) or the limit that ended it
_END_NAMES = np.array(("none", *END_CAUSES))


def make_core(env: EnvConfig, condition: str, aircraft: AircraftParams | None = None,
              device: str | torch.device = "cpu", compile: bool = False) -> GameCore:
    """The game core of one evaluation condition (env uncertainty = condition).

    Patterns are drawn uniformly whatever the run's ``env.kappa_weights`` and stochastic
    Delta_C is the uniform process whatever its ``env.stochastic_dwell`` (training-time
    distributions), so every controller is evaluated on the same trial distribution.
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r} (known: {CONDITIONS})")
    defaults = {f.name: f.default for f in dataclasses.fields(EnvConfig)
                if f.name in TRAINING_FIELDS}
    return GameCore(env.replace(uncertainty=condition, **defaults), aircraft, device=device,
                    compile=compile)


class AdversaryView:
    """An adversary policy that observes the tracking errors as under ``view``'s observation
    options (tracking scale, squash), whatever those of the core it plays in.

    The adversary's observation is the aircraft's scaled tracking error plus Delta_C, so it
    depends on the aircraft's observation options. An evaluation flies each trained policy in
    a core with its own options (:meth:`EnvConfig.with_interface_of`); wrapped in this view,
    the one evaluation adversary sees, and does, the same against every controller. In a core
    with ``view``'s options its actions equal the unwrapped policy's, bit for bit.
    """

    uses_context = True

    def __init__(self, policy: Callable[..., torch.Tensor], view: GameCore) -> None:
        self.policy, self.view = policy, view

    def __call__(self, obs: torch.Tensor, context: Mapping[str, torch.Tensor]) -> torch.Tensor:
        e = self.view.scaled_errors(context["tracking_error"])
        own = torch.cat((e, obs[:, len(TRACKING_NAMES):]), dim=-1)  # + normalised Delta_C
        return call_policy(self.policy, torch.nan_to_num(own, 0.0).clamp(-1.0, 1.0), context)

    def reset(self, mask: torch.Tensor) -> None:
        reset_policy(self.policy, mask)


def trial_seeds(n_trials: int, base_seed: int) -> torch.Tensor:
    """Env seeds of trials 0..n-1: ``base_seed + k``."""
    return torch.arange(int(n_trials), dtype=torch.long) + int(base_seed)


def trial_patterns(core: GameCore, n_trials: int, mode: str) -> torch.Tensor | None:
    """Pattern override per trial: None ("random": drawn from each trial's seed, as at a
    training reset) or k mod P ("cycle": every pattern equally often).
    """
    if mode == "random":
        return None
    if mode == "cycle":
        return torch.arange(int(n_trials), dtype=torch.long, device=core.device) % core.n_patterns
    raise ValueError(f"evaluation.patterns must be 'random' or 'cycle', got {mode!r}")


def _reset(policy: Any, mask: torch.Tensor) -> None:
    reset_policy(policy, mask)


def exogenous(core: GameCore, init: Mapping[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """Per-trial exogenous draws (identical for every controller): pattern, kappa, gamma of the
    first turn, steady wind (N, E, D, speed, heading it blows towards) and input delay.
    """
    pat = init["pattern"].cpu().numpy()
    kg = np.array(core.bank.patterns, dtype=np.float64)[pat]
    wind = init["wind"].to(torch.float64).cpu().numpy()
    return {
        "pattern": pat, "kappa": kg[:, 0], "gamma": kg[:, 1],
        "wind_n": wind[:, 0], "wind_e": wind[:, 1], "wind_d": wind[:, 2],
        "wind_speed": np.hypot(wind[:, 0], wind[:, 1]),
        "wind_heading_deg": np.degrees(np.arctan2(wind[:, 1], wind[:, 0])) % 360.0,
        "delay": init["delay"].cpu().numpy(),
        "nominal_steps": core.n_steps[init["pattern"]].cpu().numpy(),
    }


def run_trials(core: GameCore, policy: Callable[..., torch.Tensor], seeds: torch.Tensor, *,
               adversary: Callable[..., torch.Tensor] | None = None,
               patterns: torch.Tensor | None = None, batch_size: int = 500,
               on_done: Callable[[int], None] | None = None,
               on_step: Callable[[dict[str, torch.Tensor], dict[str, torch.Tensor],
                                  torch.Tensor, torch.Tensor], None] | None = None,
               ) -> dict[str, np.ndarray]:
    """Run one trial per seed with a fixed aircraft policy; per-trial metrics.

    Args:
        core: game core of the condition (:func:`make_core`).
        policy: aircraft policy, batched over ``min(batch_size, len(seeds))`` slots.
        seeds: (n,) long env seeds (:func:`trial_seeds`).
        adversary: adversary policy (19 -> 6), required under ``adversarial`` uncertainty.
        patterns: optional (n,) pattern overrides.
        batch_size: number of simulation slots.
        on_done: called with the number of trials finished at each step (progress bars).
        on_step: called after every step with the new state, the step's outputs (both
            batched over the slots, before finished slots restart), the trial each slot
            flies (B,) and which slots fly a trial still to be counted (B,) bool (a
            per-step recorder: ``benchmarks/maxpe_anatomy.py``).

    Returns:
        dict of (n,) numpy arrays: ``trial``, ``seed``, the :func:`exogenous` columns, the
        :data:`~cz150_marl.evaluation.metrics.METRIC_COLUMNS` and ``end`` (why the trial
        ended: ``none`` for a whole episode, else the first limit it broke, one of
        :data:`~cz150_marl.envs.core.END_CAUSES`), in trial order.

    """
    dev, dtype = core.device, core.dtype
    adversarial = core.cfg.uncertainty == "adversarial"
    if adversarial and adversary is None:
        raise ValueError("the adversarial condition needs an adversary policy")
    seeds = torch.as_tensor(seeds, dtype=torch.long, device=dev).reshape(-1)
    n = int(seeds.shape[0])
    if n < 1:
        raise ValueError("need at least one trial")
    init = core.initial_state(seeds, torch.zeros_like(seeds),
                              pattern=None if patterns is None else patterns.to(dev))
    init_obs = {k: v for k, v in core.observe(init).items() if k in _OBS_KEYS}
    horizon = core.n_steps[init["pattern"]]
    order = torch.argsort(-horizon, stable=True)
    b = min(int(batch_size), n)
    slot_trial = order[:b].clone()
    next_pos = b
    live = torch.ones(b, dtype=torch.bool, device=dev)
    state = {k: v[slot_trial] for k, v in init.items()}
    obs = {k: v[slot_trial] for k, v in init_obs.items()}
    acc = TrialAccumulator(b, dev)
    clip = GameCore.clips_action(policy)
    _reset(policy, live)
    _reset(adversary, live)
    cols: dict[str, np.ndarray] = {}
    with torch.no_grad():
        while bool(live.any()):
            ctx = GameCore.policy_context(obs, state)
            a = torch.as_tensor(GameCore.call_policy(policy, obs["aircraft"], ctx), device=dev)
            a = a.reshape(b, 4).to(dtype)
            adv = None
            if adversarial:
                adv = GameCore.call_policy(adversary, obs["adversary"], ctx)
                adv = torch.as_tensor(adv, device=dev)
                adv = adv.reshape(b, 6).to(dtype)
            new, out = core.step(state, a, adv, clip)
            finite = torch.isfinite(new["x"]).all(-1)
            applied = core.applied_action(a, out["cmd"], obs["cmd_ref"], clip)
            acc.update(live, out["path_error"], finite, applied, out["saturated"], out["reward"],
                       clip, out["delta_c"])
            if on_step is not None:
                on_step(new, out, slot_trial.clone(), live.clone())
            done = out["terminated"] | out["truncated"]
            if bool(done.any()):
                fin = (done & live).nonzero().squeeze(-1)
                if fin.numel():
                    res = acc.result(fin, out["terminated"][fin])
                    res["end"] = _END_NAMES[out["end_cause"][fin].long().cpu().numpy()]
                    rows = slot_trial[fin].cpu().numpy()
                    for k, v in res.items():
                        if k not in cols:
                            cols[k] = np.zeros(n, dtype=v.dtype)
                        cols[k][rows] = v
                    take = min(int(fin.numel()), n - next_pos)
                    if take:
                        slot_trial[fin[:take]] = order[next_pos:next_pos + take]
                        next_pos += take
                    live[fin[take:]] = False
                    if on_done is not None:
                        on_done(int(fin.numel()))
                # every finished slot (live or replaying) restarts from its trial's initial state
                idx = done.nonzero().squeeze(-1)
                src = slot_trial[idx]
                new = {k: v.index_copy(0, idx, init[k][src]) for k, v in new.items()}
                out = {k: out[k].index_copy(0, idx, init_obs[k][src]) for k in _OBS_KEYS}
                mask = done.clone()
                acc.reset(mask)
                _reset(policy, mask)
                _reset(adversary, mask)
            state, obs = new, {k: out[k] for k in _OBS_KEYS}
    result = {"trial": np.arange(n), "seed": seeds.cpu().numpy(), **exogenous(core, init)}
    result.update({k: cols[k] for k in (*METRIC_COLUMNS, "end")})
    return result


@dataclass
class EpisodeRecord:
    """Histories of one recorded episode (numpy; T steps, k = 0..T for states).

    Attributes:
        t: (T+1,) time [s]. x: (T+1, 16) true aircraft state. ref: (T+1, 3) reference point
        p_ref(s_k). path_error: (T+1,) [m]. delta_c: (T+1, 6).
        action: (T, 4) aircraft action as applied (clipped to [-1, 1]; for a policy with
        ``clip_action = False`` its command deviation in action units).
        cmd, cmd_ref: (T, 4) delta_cmd and its reference. saturated: (T, 4).
        path: (M, 3) the whole reference path of the pattern (dense). cmd_min, cmd_max: (4,).
        dc_min, dc_max: (6,) Delta_C bounds. pattern: (kappa, gamma). seed: env seed.
        terminated: ended by termination.

    """

    t: np.ndarray
    x: np.ndarray
    ref: np.ndarray
    path_error: np.ndarray
    delta_c: np.ndarray
    action: np.ndarray
    cmd: np.ndarray
    cmd_ref: np.ndarray
    saturated: np.ndarray
    path: np.ndarray
    cmd_min: np.ndarray
    cmd_max: np.ndarray
    dc_min: np.ndarray
    dc_max: np.ndarray
    pattern: tuple[float, float]
    seed: int
    terminated: bool


def record_episode(core: GameCore, policy: Callable[..., torch.Tensor], seed: int,
                   pattern: tuple[float, float] | int, *,
                   adversary: Callable[..., torch.Tensor] | None = None) -> EpisodeRecord:
    """Fly one episode (batch 1, eager) and keep every history (the example figures).

    ``policy`` (and ``adversary``) must accept a batch of one.
    """
    dev, dtype = core.device, core.dtype
    if isinstance(pattern, (tuple, list)):
        p_idx = core.bank.pattern_index(float(pattern[0]), float(pattern[1]))
    else:
        p_idx = int(pattern)
    adversarial = core.cfg.uncertainty == "adversarial"
    if adversarial and adversary is None:
        raise ValueError("the adversarial condition needs an adversary policy")
    pat = torch.tensor([p_idx], dtype=torch.long, device=dev)
    state = core.initial_state(torch.tensor([int(seed)], device=dev),
                               torch.zeros(1, dtype=torch.long, device=dev), pattern=pat)
    obs = core.observe(state)
    one = torch.ones(1, dtype=torch.bool, device=dev)
    _reset(policy, one)
    _reset(adversary, one)
    xs, refs, errs, dcs = [state["x"][0]], [core.bank.lookup(pat, state["s"]).position[0]], \
        [obs["path_error"][0]], [state["delta_c"][0]]
    acts, cmds, crefs, sats = [], [], [], []
    terminated = False
    step = core.step_eager  # eager: a batch of one is not worth compiling
    clip = GameCore.clips_action(policy)
    with torch.no_grad():
        for _ in range(int(core.n_steps[p_idx])):
            ctx = GameCore.policy_context(obs, state)
            a = torch.as_tensor(GameCore.call_policy(policy, obs["aircraft"], ctx), device=dev)
            a = a.reshape(1, 4).to(dtype)
            adv = None
            if adversarial:
                adv = GameCore.call_policy(adversary, obs["adversary"], ctx)
                adv = torch.as_tensor(adv, device=dev)
                adv = adv.reshape(1, 6).to(dtype)
            cmd_ref = obs["cmd_ref"]
            crefs.append(cmd_ref[0])
            state, obs = step(state, a, adv, clip)
            acts.append(core.applied_action(a, obs["cmd"], cmd_ref, clip)[0])
            cmds.append(obs["cmd"][0])
            sats.append(obs["saturated"][0])
            xs.append(state["x"][0])
            refs.append(core.bank.lookup(pat, state["s"]).position[0])
            errs.append(obs["path_error"][0])
            dcs.append(state["delta_c"][0])
            if bool(obs["terminated"][0]) or bool(obs["truncated"][0]):
                terminated = bool(obs["terminated"][0])
                break

    def np_(seq: list[torch.Tensor]) -> np.ndarray:
        return torch.stack(seq).to(torch.float64).cpu().numpy()

    dense = core.bank.paths[p_idx].dense(core.bank.ds)
    bounds = core.params.uncertainty
    n_t = len(xs)
    return EpisodeRecord(
        t=np.arange(n_t) * core.cfg.dt, x=np_(xs), ref=np_(refs), path_error=np_(errs),
        delta_c=np_(dcs), action=np_(acts), cmd=np_(cmds), cmd_ref=np_(crefs),
        saturated=np_(sats).astype(bool), path=np.asarray(dense)[:, 0:3],
        cmd_min=core.cmd_min.to(torch.float64).cpu().numpy(),
        cmd_max=core.cmd_max.to(torch.float64).cpu().numpy(),
        dc_min=np.asarray(bounds.delta_min, dtype=np.float64),
        dc_max=np.asarray(bounds.delta_max, dtype=np.float64),
        pattern=tuple(core.bank.patterns[p_idx]), seed=int(seed), terminated=terminated,
    )


# ------------------------------------------------- single trials side by side (ONNX examples)
#: ``act(raw_obs (B, obs_dim), env_obs (B, obs_dim)) -> action (B, 4)``: a controller that may
#: read the physical observation (an exported model) or the env's normalised one.
Controller = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def torch_controller(net: Any) -> Controller:
    """A trained policy net as the simulator sees it: env observation -> mean action."""

    def act(raw: torch.Tensor, env_obs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return net.mean(env_obs.float())

    return act


def fly_episodes(core: GameCore, controllers: dict[str, Controller], seed: int = 0,
                 pattern: int | None = None, max_steps: int | None = None,
                 adversary: Any = None) -> dict[str, dict[str, Any]]:
    """Fly one trial per controller, all with the same trial seed, in one batch.

    Trial ``seed`` is the environment seed with episode counter 0: the first episode of
    sub-env 0 of ``make_torchrl_env(seed=seed)`` (same pattern, wind, turbulence, noise,
    delay). The episode runs until it terminates, truncates, or ``max_steps``.

    Args:
        core: the game (its uncertainty mode decides what Delta_C does).
        controllers: name -> ``act(raw_obs (B, obs_dim), env_obs (B, obs_dim)) -> action (B, 4)``.
        seed: trial seed.
        pattern: optional pattern index (default: drawn from the seed).
        max_steps: optional cap on the number of steps.
        adversary: the adversary net, needed in ``adversarial`` mode.

    Returns:
        name -> ``{"mpe", "maxpe", "steps", "failed", "path_error", "pattern", "horizon"}``
        (MPE / MaxPE [m] over the true path errors after each step; ``failed``: terminated
        early; ``horizon``: the step budget).

    """
    names = list(controllers)
    b = len(names)
    seeds = torch.full((b,), int(seed), dtype=torch.long)
    pat = None if pattern is None else torch.full((b,), int(pattern), dtype=torch.long)
    state = core.initial_state(seeds, torch.zeros(b, dtype=torch.long), pattern=pat)
    if core.cfg.uncertainty == "adversarial" and adversary is None:
        raise ValueError("adversarial mode needs the run's adversary policy")
    pattern_used = [int(v) for v in state["pattern"]]
    horizon = int(core.n_steps[state["pattern"][0]])
    if max_steps is not None:
        horizon = min(horizon, int(max_steps))
    alive = torch.ones(b, dtype=torch.bool)
    failed = torch.zeros(b, dtype=torch.bool)
    steps = torch.zeros(b, dtype=torch.long)
    errors: list[torch.Tensor] = []
    for _ in range(horizon):
        obs = core.observe(state)
        raw = core.raw_observation(state, obs)
        env_obs = obs["aircraft"]
        action = torch.cat([controllers[n](raw[i:i + 1], env_obs[i:i + 1])
                            for i, n in enumerate(names)])
        adv = None
        if core.cfg.uncertainty == "adversarial":
            with torch.no_grad():
                adv = adversary.mean(obs["adversary"].float()).to(obs["adversary"].dtype)
        state, out = core.step(state, action.to(core.dtype), adv)
        errors.append(torch.where(alive, out["path_error"], torch.nan))
        steps += alive.long()
        failed |= alive & out["terminated"]
        alive &= ~(out["terminated"] | out["truncated"])
        if not alive.any():
            break
    err = torch.stack(errors, dim=1).double()  # (b, T), NaN after the end
    res = {}
    for i, n in enumerate(names):
        e = err[i, : int(steps[i])]
        res[n] = {"mpe": float(e.mean()), "maxpe": float(e.max()), "steps": int(steps[i]),
                  "failed": bool(failed[i]), "path_error": e.numpy(),
                  "pattern": pattern_used[i], "horizon": horizon}
    return res
