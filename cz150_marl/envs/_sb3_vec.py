"""The SB3 ``VecEnv`` of :func:`cz150_marl.envs.vector.make_sb3_vec_env` (imports SB3)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from cz150_marl.envs.vector import BatchedAircraft


class Sb3AircraftVecEnv(VecEnv):
    """N aircraft envs over one batched core, with SB3's same-step autoreset."""

    def __init__(self, engine: BatchedAircraft) -> None:
        self.engine = engine
        obs_space = gym.spaces.Box(-1.0, 1.0, (engine.obs_dim,), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (engine.act_dim,), np.float32)
        self._actions: np.ndarray | None = None
        super().__init__(engine.n, obs_space, act_space)

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        seed = None
        if seeds[0] is not None:
            if list(seeds) != [seeds[0] + i for i in range(self.num_envs)]:
                raise ValueError("per-env seeds must be consecutive: seed(s) gives s + i")
            seed = seeds[0]
        obs, _ = self.engine.reset(seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, self.engine.act_dim)

    def step_wait(self):
        assert self._actions is not None, "step_async first"
        obs, reward, term, trunc, info = self.engine.step(self._actions)
        done = term | trunc
        rows = zip(*info.values(), strict=True)  # per env: its row of every INFO_KEYS array
        keys = list(info)
        infos: list[dict[str, Any]] = [dict(zip(keys, r, strict=True)) for r in rows]
        if done.any():
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            obs0, _ = self.engine.reset_done(done)
            obs[idx] = obs0
        return obs, reward, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        n = len(list(self._get_indices(indices)))
        if attr_name == "render_mode":
            return [None] * n
        return [getattr(self.engine, attr_name)] * n

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.engine, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        raise NotImplementedError("the sub-envs share one batched core; call its methods on "
                                  "vec_env.engine")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))
