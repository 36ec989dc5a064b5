"""Native batched TorchRL environment over :class:`~cz150_marl.envs.core.GameCore`.

Laid out exactly as TorchRL's ``PettingZooWrapper`` lays out ``cz150_rarl_v1`` (one group per
agent, agent dimension 1), so policies and losses are written once for both:

=================================  ==================  =====================================
key                                shape               meaning
=================================  ==================  =====================================
(group, "observation")             (N, 1, obs_dim)     normalised observation in [-1, 1]
(group, "action")                  (N, 1, act_dim)     action in [-1, 1] (clipped)
(group, "reward")                  (N, 1, 1)           aircraft reward; adversary: negative
(group, "done" / "terminated" /    (N, 1, 1)           per-group flags (equal for all groups)
 "truncated")
(group, "info", key)               (N, 1, ...)         ``INFO_KEYS`` telemetry
(group, "critic_observation")      (N, 1, obs_dim+13)  only with ``critic_observation=True``:
                                                       the observation followed by the
                                                       game's hidden variables
                                                       (``PRIVILEGED_NAMES``)
"done" / "terminated" /            (N, 1)              root flags
"truncated"
=================================  ==================  =====================================

Groups are ``aircraft`` and (``uncertainty="adversarial"``) ``adversary``; a group given a
fixed policy in ``opponents`` disappears from the specs and is driven internally. Finished
sub-environments are reset by TorchRL's ``step_and_maybe_reset`` (collectors do it); every
sub-environment has its own seed (``seed + i``) and episode counter.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs._torchrl_fast import new_tensordict, step_and_maybe_reset
from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.core import INFO_KEYS, GameCore, info_from_out
from cz150_marl.envs.policy import FixedPolicy, reset_policy

__all__ = ["Cz150TorchRLEnv", "make_torchrl_env", "INFO_KEYS", "FixedPolicy"]


class Cz150TorchRLEnv(EnvBase):
    """Batched aircraft-vs-adversary env (see the module docstring).

    Args:
        num_envs: batch size N.
        config: game settings (default :class:`EnvConfig`).
        aircraft: aircraft parameters.
        device: torch device of the simulation and of all outputs.
        opponents: fixed policies by group name, e.g. ``{"adversary": frozen_policy}``; each maps
            its (N, obs_dim) observation to an (N, act_dim) action (with ``uses_context = True``
            it also receives a dict with the raw ``tracking_error``, ``cmd_ref``, ``kappa``,
            ``gamma`` and ``t``; an optional ``reset(mask)`` method is called at resets; a
            fixed aircraft policy with ``clip_action = False``, such as the UIC, is limited by
            the command limits only (docs/modelling.md, "Aircraft model"), not clipped to
            [-1, 1]).
        info_keys: the ``INFO_KEYS`` to return under (group, "info") (default all); fewer
            keys make every TensorDict operation of a step cheaper (the trainer keeps only
            ``path_error``).
        compile_core: compile the core step with ``torch.compile`` (named so because
            TorchRL's EnvBase takes ``compile=`` itself, to compile ``step_and_maybe_reset``
            with all its TensorDict plumbing -- slow to trace and full of graph breaks).
        seed: base seed; sub-env i uses ``seed + i``.
        reset_options: fixed ``pattern`` (index or (kappa, gamma)), ``wind`` (3,) NED, ``delay``
            for every reset (evaluation uses per-env tensors instead).
        critic_observation: also return each group's ``critic_observation``, its observation
            followed by :meth:`GameCore.privileged` (Delta_C, wind, gust, delay): the input of
            a centralised critic (``ppo.critic_observation=privileged``; the PettingZoo env's
            ``state()`` gives the aircraft's).
    """

    batch_locked = True

    def __init__(
        self,
        num_envs: int = 8,
        config: EnvConfig | None = None,
        aircraft: AircraftParams | None = None,
        device: torch.device | str = "cpu",
        opponents: Mapping[str, FixedPolicy] | None = None,
        compile_core: bool = False,
        seed: int = 0,
        reset_options: Mapping[str, Any] | None = None,
        info_keys: Sequence[str] | None = None,
        critic_observation: bool = False,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.core = GameCore(config, aircraft, device=self.device, compile=compile_core)
        self.cfg = self.core.cfg
        self.opponents = dict(opponents or {})
        # a fixed aircraft controller (the UIC: clip_action=False) may see the command limits only
        self._clip_aircraft = GameCore.clips_action(self.opponents.get("aircraft"))
        for name in self.opponents:
            if name not in self.core.agents:
                raise ValueError(f"opponent {name!r} is not an agent of this env "
                                 f"({self.core.agents})")
        self.groups = tuple(g for g in self.core.agents if g not in self.opponents)
        if not self.groups:
            raise ValueError("every agent has a fixed policy: nothing left to act")
        self.reset_options = dict(reset_options or {})
        self.info_keys = tuple(INFO_KEYS) if info_keys is None else tuple(info_keys)
        self.critic_observation = bool(critic_observation)
        unknown = set(self.info_keys) - set(INFO_KEYS)
        if unknown:
            raise ValueError(f"unknown info key(s) {sorted(unknown)}; known: {list(INFO_KEYS)}")
        n = self.batch_size[0]
        self._seeds = torch.arange(n, device=self.device) + int(seed)
        self._episodes = torch.full((n,), -1, dtype=torch.long, device=self.device)
        self._state: dict[str, torch.Tensor] | None = None
        self._adversary_mask: torch.Tensor | None = None
        self._make_specs()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        n, dev, dt = self.batch_size[0], self.device, torch.float32
        obs, act, rew, done = {}, {}, {}, {}
        for g in self.groups:
            od, ad = self.core.obs_dim[g], self.core.act_dim[g]
            info = Composite(
                {k: Unbounded(shape=(n, 1, *INFO_KEYS[k]), dtype=dt, device=dev)
                 for k in self.info_keys},
                shape=(n, 1),
            )
            entries = {"observation": Bounded(-1.0, 1.0, shape=(n, 1, od), dtype=dt, device=dev),
                       "info": info}
            if self.critic_observation:
                entries["critic_observation"] = Bounded(
                    -1.0, 1.0, shape=(n, 1, od + self.core.privileged_dim), dtype=dt, device=dev)
            obs[g] = Composite(entries, shape=(n, 1))
            act[g] = Composite(
                action=Bounded(-1.0, 1.0, shape=(n, 1, ad), dtype=dt, device=dev), shape=(n, 1)
            )
            rew[g] = Composite(reward=Unbounded(shape=(n, 1, 1), dtype=dt, device=dev),
                               shape=(n, 1))
            done[g] = Composite(
                {k: Categorical(2, shape=(n, 1, 1), dtype=torch.bool, device=dev)
                 for k in ("done", "terminated", "truncated")},
                shape=(n, 1),
            )
        for k in ("done", "terminated", "truncated"):
            done[k] = Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev)
        self.observation_spec = Composite(obs, shape=(n,))
        self.action_spec = Composite(act, shape=(n,))
        self.reward_spec = Composite(rew, shape=(n,))
        self.done_spec = Composite(done, shape=(n,))

    # ---------------------------------------------------------------- helpers
    def _set_seed(self, seed: int | None) -> None:
        seed = 0 if seed is None else int(seed)
        self._seeds = torch.arange(self.batch_size[0], device=self.device) + seed
        self._episodes.fill_(-1)
        self._state = None

    def _override(self, name: str) -> torch.Tensor | None:
        n = self.batch_size[0]
        value = self.reset_options.get(name)
        if value is None:
            return None
        if name == "pattern":
            if isinstance(value, (tuple, list)):
                value = self.core.bank.pattern_index(*value)
            return torch.full((n,), int(value), dtype=torch.long, device=self.device)
        if name == "wind":
            return torch.as_tensor(value, dtype=self.core.dtype, device=self.device).expand(n, 3)
        return torch.full((n,), int(value), dtype=torch.long, device=self.device)

    def _pack(self, obs: Mapping[str, torch.Tensor], info: Mapping[str, torch.Tensor],
              reward: torch.Tensor | None, terminated: torch.Tensor, truncated: torch.Tensor
              ) -> TensorDict:
        n = self.batch_size[0]
        done = terminated | truncated
        # Every entry is built here with the right shape, dtype and device, so the
        # TensorDicts skip per-entry validation (the packing is on the per-step hot path).
        new = new_tensordict
        data: dict[str, Any] = {
            "done": done.view(n, 1), "terminated": terminated.view(n, 1),
            "truncated": truncated.view(n, 1),
        }
        sign = {"aircraft": 1.0, "adversary": -1.0}
        bs1, bs = torch.Size((n, 1)), torch.Size((n,))
        info_src = {k: v.unsqueeze(1) for k, v in info.items()}
        # from the current state, which every env's observation belongs to (after a partial
        # reset too: the envs not reset kept theirs since the step)
        hidden = self.core.privileged(self._state) if self.critic_observation else None
        for g in self.groups:
            entry = {
                "observation": obs[g].to(torch.float32).unsqueeze(1),
                "info": new(dict(info_src), batch_size=bs1, device=self.device),
                "done": done.view(n, 1, 1), "terminated": terminated.view(n, 1, 1),
                "truncated": truncated.view(n, 1, 1),
            }
            if hidden is not None:
                entry["critic_observation"] = torch.cat(
                    (obs[g], hidden.to(obs[g].dtype)), -1).to(torch.float32).unsqueeze(1)
            if reward is not None:
                entry["reward"] = (sign[g] * reward).to(torch.float32).view(n, 1, 1)
            data[g] = new(entry, batch_size=bs1, device=self.device)
        return new(data, batch_size=bs, device=self.device)

    # ------------------------------------------------------------ reset / step
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        n = self.batch_size[0]
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n, -1).any(-1)
        if self._state is None or mask is None:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        return self._reset_envs(mask)

    def _reset_envs(self, mask: torch.Tensor) -> TensorDict:
        """Start new episodes where ``mask`` (N,) is set; outputs for all N envs.

        The envs not being reset keep their last observation, info and flags, so the result can
        replace the root of a step's output wholesale.
        """
        n = self.batch_size[0]
        self._episodes = torch.where(mask, self._episodes + 1, self._episodes)
        over = {k: self._override(k) for k in ("pattern", "wind", "delay")}
        full = self._state is None or bool(mask.all())
        if full:
            self._state, new_obs = self.core.fresh(self._seeds, self._episodes, **over)
            idx = None
        else:  # fresh states only for the envs being reset (draws are per env: same result)
            idx = mask.nonzero().squeeze(-1)
            fresh, new_obs = self.core.fresh(
                self._seeds[idx], self._episodes[idx],
                **{k: None if v is None else v[idx] for k, v in over.items()},
            )
            self._state = GameCore.scatter(self._state, fresh, idx)
        for pol in self.opponents.values():
            reset_policy(pol, mask)
        k = n if idx is None else int(idx.shape[0])
        new_info = info_from_out({**self.core.zero_info(k), "path_error": new_obs["path_error"]},
                                 torch.float32, self.info_keys)
        if idx is None:
            obs, info = new_obs, new_info
            term = trunc = torch.zeros(n, dtype=torch.bool, device=self.device)
        else:  # the other envs keep their last observation, info and flags
            obs = {key: v.index_copy(0, idx, new_obs[key].to(v.dtype))
                   for key, v in self._last_obs.items() if key in new_obs}
            info = {key: v.index_copy(0, idx, new_info[key]) for key, v in self._last_info.items()}
            term = self._last_flags[0].index_fill(0, idx, False)
            trunc = self._last_flags[1].index_fill(0, idx, False)
        self._remember(obs, info, term, trunc)
        return self._pack(obs, info, None, term, trunc)

    def _step_and_maybe_reset(self, tensordict: TensorDictBase
                              ) -> tuple[TensorDictBase, TensorDictBase]:
        """Step, then restart the finished sub-envs in one pass (what collectors call).

        Gives what :meth:`EnvBase.step_and_maybe_reset` gives -- ``tensordict`` with the step's
        result under ``"next"``, and the root for the next step with fresh episodes where one
        ended -- without TorchRL's generic partial-reset path (a ``_reset`` mask, a reset call
        and a masked ``where`` over the whole TensorDict), which cost more than the physics at
        1024 envs (:mod:`cz150_marl.envs._torchrl_fast`, the private TorchRL API in one place).
        Inputs carrying ``"_step"`` or a preset ``"next"`` take the generic path.
        """
        return step_and_maybe_reset(self, tensordict, self._reset_envs)

    def _remember(self, obs: dict[str, torch.Tensor], info: dict[str, torch.Tensor],
                  terminated: torch.Tensor, truncated: torch.Tensor) -> None:
        """Keep the last outputs: fixed opponents act on them, partial resets reuse them."""
        self._last_obs, self._last_info = obs, info
        self._last_flags = (terminated, truncated)

    def _actions(self, tensordict: TensorDictBase) -> dict[str, torch.Tensor]:
        n = self.batch_size[0]
        actions = {}
        for g in self.groups:
            a = tensordict.get((g, "action"), None)
            want = (n, 1, self.core.act_dim[g])
            if a is None:
                raise ValueError(f"missing action for agent {g!r} (key ({g!r}, 'action'))")
            if tuple(a.shape) != want:
                raise ValueError(f"action of agent {g!r} must have shape {want}, "
                                 f"got {tuple(a.shape)}")
            if not torch.isfinite(a).all():
                raise ValueError(f"action of agent {g!r} contains non-finite values")
            actions[g] = a.reshape(n, -1).to(self.core.dtype)
        ctx = GameCore.policy_context(self._last_obs, self._state) if self.opponents else {}
        for g, pol in self.opponents.items():
            a = GameCore.call_policy(pol, self._last_obs[g], ctx)
            a = torch.as_tensor(a, device=self.device).reshape(n, self.core.act_dim[g])
            if not torch.isfinite(a).all():
                raise ValueError(f"fixed policy for agent {g!r} returned non-finite actions")
            actions[g] = a.to(self.core.dtype)
        return actions

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = self._actions(tensordict)
        self._state, out = self.core.step(self._state, actions["aircraft"],
                                          actions.get("adversary"), self._clip_aircraft,
                                          self._adversary_mask)
        info = info_from_out(out, torch.float32, self.info_keys)
        self._remember(out, info, out["terminated"], out["truncated"])
        return self._pack(out, info, out["reward"], out["terminated"], out["truncated"])

    def set_adversary_mask(self, mask: torch.Tensor | None) -> None:
        """Let the adversary act only in the envs where ``mask`` (N,) bool is True; the others
        draw Delta_C as the ``stochastic`` mode does (same seeded draws). None (the default):
        the adversary acts everywhere. The adversary's actions are still taken (and its
        observations returned) in every env; only their effect is masked.
        """
        if mask is None:
            self._adversary_mask = None
            return
        if self.cfg.uncertainty != "adversarial":
            raise ValueError("an adversary mask needs uncertainty='adversarial'")
        mask = torch.as_tensor(mask, device=self.device)
        if mask.dtype != torch.bool or tuple(mask.shape) != (self.batch_size[0],):
            raise ValueError(f"adversary mask must be a bool tensor of shape "
                             f"({self.batch_size[0]},), got {mask.dtype} {tuple(mask.shape)}")
        self._adversary_mask = mask

    @property
    def state(self) -> dict[str, torch.Tensor] | None:
        """The batched game state (read-only use; see :mod:`cz150_marl.envs.core`)."""
        return self._state


def make_torchrl_env(num_envs: int = 8, device: str | torch.device = "cpu", *,
                     aircraft: AircraftParams | None = None,
                     opponents: Mapping[str, FixedPolicy] | None = None,
                     compile_core: bool = False, seed: int = 0,
                     reset_options: Mapping[str, Any] | None = None,
                     info_keys: Sequence[str] | None = None,
                     critic_observation: bool = False,
                     **options: Any) -> Cz150TorchRLEnv:
    """Build the native batched env; ``options`` are :class:`EnvConfig` fields.

    ``compile_core=True`` compiles the simulator step (:class:`Cz150TorchRLEnv`).

    Example:
        >>> env = make_torchrl_env(num_envs=8, uncertainty="adversarial")
        >>> td = env.rollout(10, break_when_any_done=False)
    """
    from cz150_marl.envs.config import env_config_from_dict

    config = options.pop("config", None)
    if config is None:
        config = env_config_from_dict(options)
    elif options:
        raise ValueError("pass either config= or EnvConfig fields, not both")
    return Cz150TorchRLEnv(num_envs, config, aircraft, device, opponents,
                           compile_core=compile_core, seed=seed, reset_options=reset_options,
                           info_keys=info_keys, critic_observation=critic_observation)
