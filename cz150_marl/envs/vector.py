"""Batched single-agent vector envs over the native core: Gymnasium and stable-baselines3.

The aircraft flies ``num_envs`` envs in one batched :class:`~cz150_marl.envs.core.GameCore`
step (through the AOT-compiled package of :mod:`cz150_marl.envs.aot` once it is built), the
adversary slot is filled by a fixed batched policy (default: zero action) or, with
``uncertainty="stochastic"``, by the stochastic Delta_C process. Sub-env ``i`` of a vector env
reset with seed ``s`` is the single env :class:`~cz150_marl.envs.gym_env.AircraftGymEnv` reset
with seed ``s + i``, episode after episode, the same numbers (tests/envs/test_vector.py).

- :class:`AircraftVectorEnv`: a ``gymnasium.vector.VectorEnv`` (``AutoresetMode.NEXT_STEP``,
  as ``SyncVectorEnv``: the step after an episode ends returns the next episode's first
  observation, reward 0 and ignores the action), for CleanRL-style loops.
- :func:`make_sb3_vec_env`: an SB3 ``VecEnv`` (SB3's autoreset: a finished env is reset in the
  same step, its last observation in ``infos[i]["terminal_observation"]`` and
  ``infos[i]["TimeLimit.truncated"]`` set on truncation).

Example:
    >>> from cz150_marl.envs import AircraftVectorEnv
    >>> envs = AircraftVectorEnv(8, uncertainty="stochastic")
    >>> obs, infos = envs.reset(seed=0)
    >>> obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cz150_marl.envs.aot import PACKED, AotStep, pack_outputs
from cz150_marl.envs.config import config_from_options
from cz150_marl.envs.core import INFO_KEYS, GameCore

__all__ = ["AircraftVectorEnv", "BatchedAircraft", "make_sb3_vec_env"]

#: ``adversary(obs (N, 19) float32) -> (N, 6)`` actions in [-1, 1]
BatchedAdversary = Callable[[np.ndarray], Any]


class BatchedAircraft:
    """The shared engine of the vector envs: N aircraft envs, seeds, episodes, a fixed adversary.

    Args:
        num_envs: N. adversary: fixed batched adversary (adversarial mode only; None = zero
            action). fast: step through the AOT package (:mod:`cz150_marl.envs.aot`).
        **options: EnvConfig fields or ``config=``, and ``aircraft=``.
    """

    def __init__(self, num_envs: int, adversary: BatchedAdversary | None = None,
                 fast: bool = True, **options: Any) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        cfg, aircraft = config_from_options(options)
        self.core = GameCore(cfg, aircraft)
        self.n = num_envs
        self.adversarial = cfg.uncertainty == "adversarial"
        if adversary is not None and not self.adversarial:
            raise ValueError("adversary given but the env has no adversary (uncertainty mode "
                             f"{cfg.uncertainty!r})")
        self.adversary = adversary
        self._step = AotStep(self.core, num_envs, enabled=fast)
        self.obs_dim = self.core.obs_dim["aircraft"]
        self._info_start = sum(self.core.obs_dim[g] for g in self.core.agents)
        self.act_dim = self.core.act_dim["aircraft"]
        self._zero_adv = torch.zeros(num_envs, self.core.act_dim["adversary"],
                                     dtype=self.core.dtype)
        self.state: dict[str, torch.Tensor] | None = None
        self.adv_obs: torch.Tensor | None = None
        self.seeds = torch.zeros(num_envs, dtype=torch.long)
        self.episodes = torch.zeros(num_envs, dtype=torch.long)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reset every env: env i gets seed ``seed + i`` and episode 0 (seed None: episode + 1,
        or fresh random seeds the first time).
        """
        if seed is not None:
            self.seeds = int(seed) + torch.arange(self.n, dtype=torch.long)
            self.episodes = torch.zeros(self.n, dtype=torch.long)
        elif self.state is None:
            base = int(np.random.SeedSequence().entropy % (2**31))
            self.seeds = base + torch.arange(self.n, dtype=torch.long)
        else:
            self.episodes = self.episodes + 1
        self.state, obs = self._step.fresh(self.seeds, self.episodes)
        self.adv_obs = obs["adversary"]
        info = {**self.core.zero_info(self.n), "path_error": obs["path_error"]}
        return self._np(obs["aircraft"]), self._np_info(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                dict[str, np.ndarray]]:
        """One step of every env, no resets: (obs, reward, terminated, truncated, info)."""
        if self.state is None:
            raise RuntimeError("call reset() first")
        act = np.asarray(action)
        if act.shape != (self.n, self.act_dim):
            raise ValueError(f"actions must have shape {(self.n, self.act_dim)}, got "
                             f"{act.shape}")
        if not np.issubdtype(act.dtype, np.number) or not np.isfinite(act).all():
            raise ValueError("actions contain non-finite values")
        a = torch.as_tensor(act).to(self.core.dtype)
        b = None
        if self.adversarial:
            b = self._zero_adv
            if self.adversary is not None:
                adv = np.asarray(self.adversary(self._np(self.adv_obs)), dtype=np.float32)
                if adv.shape != tuple(self._zero_adv.shape) or not np.isfinite(adv).all():
                    raise ValueError(f"the adversary must return finite {tuple(b.shape)} "
                                     f"actions, got {adv.shape}")
                b = torch.as_tensor(adv).to(self.core.dtype)
        self.state, out = self._step(self.state, a, b)
        self.adv_obs = out["adversary"]
        flat = out.get(PACKED)  # observations + infos, packed inside the compiled step
        if flat is None:
            flat = pack_outputs(out, self.core.agents)
        flat = flat.numpy()
        info, col = {}, self._info_start
        for k, shape in INFO_KEYS.items():
            end = col + int(np.prod(shape))
            info[k] = flat[:, col] if shape == () else flat[:, col:end]
            col = end
        return (flat[:, :self.obs_dim], self._np(out["reward"]),
                out["terminated"].numpy().copy(), out["truncated"].numpy().copy(), info)

    def reset_done(self, done: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Start the next episode of the envs where ``done`` (N,) is true; returns the new
        first observations and reset infos of those envs (rows in env order).
        """
        assert self.state is not None
        mask = torch.as_tensor(done, dtype=torch.bool)
        idx = mask.nonzero().squeeze(-1)
        self.episodes = torch.where(mask, self.episodes + 1, self.episodes)
        if self._step.ready:  # one compiled reset of the whole batch, kept where done
            new, obs = self._step.fresh(self.seeds, self.episodes)
            self.state = GameCore.merge(self.state, new, mask)
            obs = {k: obs[k][idx] for k in ("aircraft", "adversary", "path_error")}
        else:
            new, obs = self.core.fresh(self.seeds[idx], self.episodes[idx])
            for k, v in self.state.items():
                v = v.clone()
                v[idx] = new[k]
                self.state[k] = v
        if self.adv_obs is not None:
            adv = self.adv_obs.clone()
            adv[idx] = obs["adversary"]
            self.adv_obs = adv
        info = {**self.core.zero_info(len(idx)), "path_error": obs["path_error"]}
        return self._np(obs["aircraft"]), self._np_info(info)

    @staticmethod
    def _np(t: torch.Tensor) -> np.ndarray:
        return t.to(torch.float32).numpy().copy()

    def _np_info(self, out: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
        """The INFO_KEYS entries as float32 (N, ...) arrays: one concatenation, one transfer."""
        n = out["path_error"].shape[0]
        flat = torch.cat([out[k].reshape(n, -1) for k in INFO_KEYS], 1)
        flat = flat.to(torch.float32).numpy()
        info, a = {}, 0
        for k, shape in INFO_KEYS.items():
            b = a + int(np.prod(shape))
            info[k] = flat[:, a] if shape == () else flat[:, a:b]
            a = b
        return info


class AircraftVectorEnv(VectorEnv):
    """The aircraft's side of the game as a batched ``gymnasium.vector.VectorEnv``.

    Args:
        num_envs: number of sub-envs. adversary: fixed batched adversary
            ``adversary(obs (N, 19) float32) -> (N, 6)`` (adversarial mode; None = zero action).
        fast: step through the AOT-compiled package (default; eager until it is built).
        **options: EnvConfig fields (e.g. ``uncertainty="stochastic"``) or ``config=``, and
            ``aircraft=``, as :func:`cz150_marl.parallel_env`.

    Spaces, rewards, terminations and infos are those of
    :class:`~cz150_marl.envs.gym_env.AircraftGymEnv`, batched; ``infos`` holds every
    ``INFO_KEYS`` entry as an (N, ...) array with its ``_<key>`` mask, as ``SyncVectorEnv``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int, adversary: BatchedAdversary | None = None,
                 fast: bool = True, **options: Any) -> None:
        self.engine = BatchedAircraft(num_envs, adversary, fast, **options)
        self.num_envs = num_envs
        self.single_observation_space = gym.spaces.Box(-1.0, 1.0, (self.engine.obs_dim,),
                                                       np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.engine.act_dim,),
                                                  np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._autoreset = np.zeros(num_envs, dtype=bool)

    def _infos(self, info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        mask = np.ones(self.num_envs, dtype=bool)
        out: dict[str, np.ndarray] = {}
        for k, v in info.items():
            out[k] = v
            out[f"_{k}"] = mask
        return out

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (sub-env i: seed ``seed + i``)."""
        if isinstance(seed, (list, tuple)):  # SyncVectorEnv also accepts one seed per env
            if list(seed) != [seed[0] + i for i in range(self.num_envs)]:
                raise ValueError("per-env seeds must be consecutive: [s, s + 1, ...]")
            seed = seed[0]
        if options:
            raise ValueError(f"AircraftVectorEnv.reset takes no options, got {sorted(options)}")
        self._np_random_seed = seed
        obs, info = self.engine.reset(seed)
        self._autoreset[:] = False
        return obs, self._infos(info)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, Any]]:
        obs, reward, term, trunc, info = self.engine.step(actions)
        if self._autoreset.any():
            idx = np.flatnonzero(self._autoreset)
            obs0, info0 = self.engine.reset_done(self._autoreset)
            obs[idx], reward[idx], term[idx], trunc[idx] = obs0, 0.0, False, False
            for k in info:
                info[k][idx] = info0[k]
        self._autoreset = term | trunc
        return obs, reward, term, trunc, self._infos(info)

    def close_extras(self, **kwargs: Any) -> None:
        pass


def make_sb3_vec_env(num_envs: int, adversary: BatchedAdversary | None = None,
                     fast: bool = True, **options: Any):
    """An SB3 ``VecEnv`` of ``num_envs`` aircraft envs over one batched core.

    Arguments as :class:`AircraftVectorEnv`. Needs stable-baselines3 (``pip install
    stable-baselines3`` or the ``bench`` extra). ``seed(s)`` then ``reset()`` gives sub-env i
    seed ``s + i``.
    """
    from cz150_marl.envs._sb3_vec import Sb3AircraftVecEnv

    return Sb3AircraftVecEnv(BatchedAircraft(num_envs, adversary, fast, **options))
