"""Hydra ConfigStore nodes built from the dataclass defaults, the single source of every default.

The yaml files in ``conf/`` extend these nodes through their defaults lists and hold only what
differs; ``python train.py --cfg job`` (or ``python evaluate.py --cfg job``) prints the result.

====================  =================================================================
node                  built from
====================  =================================================================
``aircraft/base``     :class:`cz150_marl.aircraft.AircraftParams`
``env/base``          :class:`cz150_marl.envs.config.EnvConfig` (without ``uncertainty``,
                      which follows ``train.mode`` or the evaluation condition)
``ppo/base``          :class:`cz150_marl.training.config.PPOConfig`
``train/base``        :class:`cz150_marl.training.config.TrainConfig`
``logging/base``      :class:`cz150_marl.training.config.LoggingConfig`
``base_config``       the top-level fields of :class:`cz150_marl.training.config.RunConfig`
``base_evaluate``     :class:`cz150_marl.evaluation.config.EvalConfig` (without ``env`` and
                      ``aircraft``, which come from their groups)
``flight_computer/*`` :data:`cz150_marl.envs.config.FLIGHT_COMPUTERS` (evaluate.py's
                      ``flight_computer=NAME``: the named layers' choices ``env`` and their
                      ``env.`` values; package ``_global_``)
====================  =================================================================

The nodes are plain containers (tuples as lists); the entry scripts convert the composed config
once (:func:`~cz150_marl.training.config.run_config_from_dict`,
:func:`~cz150_marl.evaluation.config.eval_config_from_dict`) and the dataclasses validate it.
Hydra is imported only by :func:`register_configs`, never by ``import cz150_marl``; call it
before anything composes ``conf/`` (the entry scripts, ``hydra.compose`` in tests and
benchmarks). Calling it again stores the same nodes again (idempotent).
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["config_nodes", "flight_computer_nodes", "register_configs"]


def _plain(value: Any) -> Any:
    """Tuples (recursively) as lists, so that the node is what a yaml file would give."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _defaults(obj: Any, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    data = dataclasses.asdict(obj)
    return _plain({k: v for k, v in data.items() if k not in exclude})


def config_nodes() -> list[tuple[str | None, str, dict[str, Any]]]:
    """``(group, name, node)`` of every node :func:`register_configs` stores."""
    from cz150_marl.aircraft import AircraftParams
    from cz150_marl.envs.config import EnvConfig
    from cz150_marl.evaluation.config import EvalConfig
    from cz150_marl.training.config import LoggingConfig, PPOConfig, RunConfig, TrainConfig

    run = RunConfig()
    run_groups = tuple(f.name for f in dataclasses.fields(run)
                       if dataclasses.is_dataclass(getattr(run, f.name)))
    return [
        ("aircraft", "base", _defaults(AircraftParams())),
        ("env", "base", _defaults(EnvConfig(), exclude=("uncertainty",))),
        ("ppo", "base", _defaults(PPOConfig())),
        ("train", "base", _defaults(TrainConfig())),
        ("logging", "base", _defaults(LoggingConfig())),
        (None, "base_config", _defaults(run, exclude=run_groups)),
        (None, "base_evaluate", _defaults(EvalConfig(), exclude=("env", "aircraft"))),
    ]


def flight_computer_nodes() -> list[tuple[str, dict[str, Any]]]:
    """``(name, node)`` of each named flight computer, as evaluate.py composes it: every layer
    it names flown from the evaluation env (``<layer>: env``), with the env values of
    :func:`~cz150_marl.envs.config.flight_computer_settings`.
    """
    from cz150_marl.envs.config import FLIGHT_COMPUTERS, flight_computer_settings

    return [(name, {**{layer: "env" for layer in layers},
                    "env": _plain(flight_computer_settings(name))})
            for name, layers in FLIGHT_COMPUTERS.items()]


def register_configs() -> None:
    """Store the nodes of :func:`config_nodes` and :func:`flight_computer_nodes` in Hydra's
    ``ConfigStore`` (idempotent).
    """
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    for group, name, node in config_nodes():
        store.store(name=name, node=node, group=group, provider="cz150_marl")
    for name, node in flight_computer_nodes():
        store.store(name=name, node=node, group="flight_computer", package="_global_",
                    provider="cz150_marl")
