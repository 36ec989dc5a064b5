"""Single-agent Gymnasium view of ``cz150_rarl_v1``: the aircraft flies, the adversary is fixed.

For single-agent libraries (e.g. stable-baselines3, used by ``benchmarks/bench_train.py``): the
adversary slot of the PettingZoo env is filled by a fixed policy mapping its (19,) observation to
a (6,) action in [-1, 1] (default: zero action, i.e. Delta_C held at its initial value). In the
``stochastic`` and ``none`` modes there is no adversary and ``adversary`` must be None.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from cz150_marl.envs.pettingzoo_env import Cz150ParallelEnv, parallel_env

__all__ = ["AircraftGymEnv"]


class AircraftGymEnv(gym.Env):
    """The aircraft's side of the game as a ``gymnasium.Env``.

    Args:
        adversary: fixed adversary, ``adversary(obs (19,) float32) -> (6,)`` action in [-1, 1];
            None = zero action (adversarial mode) or no adversary (other modes).
        **options: passed to :func:`cz150_marl.parallel_env` (EnvConfig fields, ``aircraft``,
            ``render_mode``, ``fast`` (the AOT-compiled step, default on), ...).

    For many envs at once use :class:`cz150_marl.envs.vector.AircraftVectorEnv` (Gymnasium) or
    :func:`cz150_marl.envs.vector.make_sb3_vec_env` (SB3): one batched step for all of them.

    The observation ((30,), or (27,) with ``observation="paper"``), action (4,), reward and
    termination are the aircraft's of :class:`~cz150_marl.envs.pettingzoo_env.Cz150ParallelEnv`;
    ``info`` is the aircraft's info.
    """

    metadata = Cz150ParallelEnv.metadata

    def __init__(self, adversary: Callable[[np.ndarray], np.ndarray] | None = None,
                 **options: Any) -> None:
        self.env = parallel_env(**options)
        if "adversary" not in self.env.possible_agents and adversary is not None:
            raise ValueError("adversary given but the env has no adversary (uncertainty mode "
                             f"{self.env.cfg.uncertainty!r})")
        self.adversary = adversary
        self.observation_space = self.env.observation_space("aircraft")
        self.action_space = self.env.action_space("aircraft")
        self.render_mode = self.env.render_mode
        self._adv_obs: np.ndarray | None = None

    def _adversary_action(self) -> dict[str, np.ndarray]:
        if "adversary" not in self.env.agents:
            return {}
        if self.adversary is None:
            return {"adversary": np.zeros(6, dtype=np.float32)}
        return {"adversary": np.asarray(self.adversary(self._adv_obs), dtype=np.float32)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        self._adv_obs = obs.get("adversary")
        return obs["aircraft"], infos["aircraft"]

    def step(self, action: np.ndarray):
        actions = {"aircraft": np.asarray(action, dtype=np.float32), **self._adversary_action()}
        obs, rew, term, trunc, infos = self.env.step(actions)
        self._adv_obs = obs.get("adversary")
        return (obs["aircraft"], rew["aircraft"], term["aircraft"], trunc["aircraft"],
                infos["aircraft"])

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()
