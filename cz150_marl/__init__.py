"""cz150-marl: robust flight control of the CZ-150 sUAS by adversarial reinforcement learning.

Data flow, one module per step: :mod:`.aircraft` (parameters) -> :mod:`.physics` (batched 6DOF
core) -> :mod:`.trim` / :mod:`.linearize` -> :mod:`.paths` (reference paths, virtual vehicle)
-> :mod:`.disturbances` / :mod:`.uncertainty` -> :mod:`.envs` (game core, PettingZoo and TorchRL
adapters) -> :mod:`.training` -> :mod:`.evaluation`.
"""

from cz150_marl.aircraft import AircraftParams, load_aircraft
from cz150_marl.linearize import discretize_zoh, linearize
from cz150_marl.paths import PathBank, ReferencePath, reference_path
from cz150_marl.simulate import simulate
from cz150_marl.trim import Trim, TrimError, trim

__version__ = "0.1.0"

__all__ = [
    "AircraftParams",
    "PathBank",
    "ReferencePath",
    "Trim",
    "TrimError",
    "discretize_zoh",
    "linearize",
    "load_aircraft",
    "reference_path",
    "simulate",
    "trim",
]


def parallel_env(**options):
    """PettingZoo ParallelEnv ``cz150_rarl_v1`` (see :mod:`cz150_marl.envs.pettingzoo_env`)."""
    from cz150_marl.envs.pettingzoo_env import parallel_env as _make

    return _make(**options)


def make_torchrl_env(num_envs: int = 8, device: str = "cpu", **options):
    """Native batched TorchRL env (see :mod:`cz150_marl.envs.torchrl_env`)."""
    from cz150_marl.envs.torchrl_env import make_torchrl_env as _make

    return _make(num_envs=num_envs, device=device, **options)
