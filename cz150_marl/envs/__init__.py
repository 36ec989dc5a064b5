"""The aircraft-vs-adversary game and its adapters.

:mod:`.config` (typed settings) -> :mod:`.core` (batched pure game: reset / observe / step)
-> :mod:`.pettingzoo_env` (PettingZoo ParallelEnv ``cz150_rarl_v1``, one env) and
:mod:`.torchrl_env` (native batched TorchRL env); :mod:`.gym_env` (single-agent Gymnasium
view, adversary fixed); :mod:`.vector` (batched Gymnasium and SB3 vector envs over the core);
:mod:`.aot` (the ahead-of-time compiled step behind the single and vector envs).
:mod:`.render` draws flights (matplotlib, imported only when rendering).

The public names below are loaded lazily, so ``import cz150_marl.envs.core`` does not import
PettingZoo, gymnasium or TorchRL.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "EnvConfig",
    "env_config_from_dict",
    "GameCore",
    "Cz150ParallelEnv",
    "parallel_env",
    "Cz150TorchRLEnv",
    "make_torchrl_env",
    "INFO_KEYS",
    "AircraftGymEnv",
    "AircraftVectorEnv",
    "make_sb3_vec_env",
]

_WHERE = {
    "EnvConfig": "config",
    "env_config_from_dict": "config",
    "GameCore": "core",
    "Cz150ParallelEnv": "pettingzoo_env",
    "parallel_env": "pettingzoo_env",
    "Cz150TorchRLEnv": "torchrl_env",
    "make_torchrl_env": "torchrl_env",
    "INFO_KEYS": "core",
    "AircraftGymEnv": "gym_env",
    "AircraftVectorEnv": "vector",
    "make_sb3_vec_env": "vector",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        module = importlib.import_module(f"{__name__}.{_WHERE[name]}")
        value = getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
