"""Typed configuration of an evaluation; the defaults of ``conf/evaluate.yaml``.

These dataclass defaults are the only copy: :mod:`cz150_marl.config_store` stores them as the
Hydra node ``base_evaluate`` that ``conf/evaluate.yaml`` extends (``python evaluate.py --cfg
job`` prints the result). Hydra's DictConfig is converted once, in ``evaluate.py``, by
:func:`eval_config_from_dict`; every invalid value fails at start-up with a ``ValueError``
naming its key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from cz150_marl.aircraft import AircraftParams, aircraft_from_dict
from cz150_marl.envs.config import FLIGHT_COMPUTER_LAYERS, EnvConfig, env_config_from_dict

__all__ = ["AdversaryConfig", "ExampleConfig", "EvalConfig", "eval_config_from_dict"]

_CONDITIONS = ("stochastic", "adversarial", "none")


@dataclass(frozen=True)
class AdversaryConfig:
    """The evaluation adversary of the ``adversarial`` condition (paper IV-A).

    Attributes:
        run: run directory of an adversary trained against UIC (``train=adversary_vs_uic``);
            empty: an ``adversary_vs_uic`` run among the inputs, else the newest one found
            under ``search``, else (``make``) one trained now.
        checkpoint: ``final`` / ``last`` / ``iter_XXXX`` / a file (as for controllers).
        search: folders searched (recursively) for ``adversary_vs_uic`` runs.
        make: train one when none is found: ``python train.py train=adversary_vs_uic``
            + ``make_overrides`` into ``make_dir``.
        make_overrides: extra Hydra overrides for that training run.
        make_dir: its run directory.

    An adversary given explicitly in ``run`` is used whatever its training mode (e.g. a RARL
    run's adversary for quick checks), with a warning; the outputs record its mode.

    """

    run: str = ""
    checkpoint: str = "final"
    search: tuple[str, ...] = ("outputs/adversary_vs_uic", "multirun/adversary_vs_uic")
    make: bool = False
    make_overrides: tuple[str, ...] = ()
    make_dir: str = "outputs/adversary_vs_uic/train=adversary_vs_uic"


@dataclass(frozen=True)
class ExampleConfig:
    """The example episode of Figs. 3-4.

    Attributes:
        enabled: record and plot it. pattern: (kappa, gamma) of the path.
        condition: uncertainty during the example (paper: adversarial).
        trial: trial index whose seed (``base_seed + trial``) drives wind, noise, delay.
        controllers: names or groups to show; empty = the best RL controller (lowest mean MPE
            under the first condition) and every baseline but ``zero``.

    """

    enabled: bool = True
    pattern: tuple[float, float] = (0.02, 0.21)
    condition: str = "adversarial"
    trial: int = 0
    controllers: tuple[str, ...] = ()


@dataclass(frozen=True)
class EvalConfig:
    """Everything an evaluation needs.

    Attributes:
        runs: run directories or folders holding run directories (multirun dirs).
        baselines: named baselines (``uic``, ``uic:<path>``, ``zero``).
        checkpoint: which weights of each run (``final``, ``last``, ``iter_XXXX``, a file).
        conditions: subset of stochastic, adversarial, none.
        n_trials: trials per controller and condition. base_seed: env seed of trial 0.
        patterns: ``random`` (drawn per trial from its seed) or ``cycle`` (k mod 20).
        batch_size: simulation slots. device: torch device. compile: compile the env step.
        threads: torch CPU threads (0 = torch's default).
        progress: tqdm bar. figures: write the PNG figures.
        protection: the envelope protection each trained policy flies with: ``trained``
            (default: the settings it was trained with, like the rest of its interface) or
            ``env``: the evaluation env's (``env.alpha_limiter``, ``env.speed_protection`` and
            their parameters) for every policy, e.g. to fly policies trained without it with
            it; such controllers are labelled ``+ protection`` in the tables.
        integrator: the same choice for the path-error integrator (``env.path_integrator``,
            ``env.path_integral_gain``, ``env.path_integral_limit``): ``trained`` (default) or
            ``env``; such controllers are labelled ``+ integrator`` in the tables.
        auto_trim: the same choice for the integrating trim (``env.auto_trim``,
            ``env.auto_trim_tau``, ``env.auto_trim_channels``): ``trained`` (default) or
            ``env``; such controllers are labelled ``+ trim`` in the tables.
        anticipation: the same choice for the turn anticipation (``env.turn_lead``,
            ``env.turn_blend``): ``trained`` (default) or ``env``; such controllers are
            labelled ``+ turn anticipation`` in the tables (shipped evaluations made before
            the blend existed say ``+ turn lead``).
        mirror: fly every trained aircraft policy mirror-averaged
            (:class:`~cz150_marl.training.models.MirrorPolicyNet`), as ``train.mirror_policy``
            delivers it; for runs trained without it (a run that has it flies it anyway). Such
            controllers are labelled ``+ mirror`` in the tables.
        adversary, example: nested configs. env, aircraft: evaluation environment.

    """

    runs: tuple[str, ...] = ()
    baselines: tuple[str, ...] = ("uic",)
    checkpoint: str = "final"
    conditions: tuple[str, ...] = ("stochastic", "adversarial")
    n_trials: int = 1000
    base_seed: int = 1_000_000
    patterns: str = "random"
    batch_size: int = 500
    device: str = "cpu"
    compile: bool = True
    threads: int = 1
    progress: bool = True
    figures: bool = True
    protection: str = "trained"
    integrator: str = "trained"
    auto_trim: str = "trained"
    anticipation: str = "trained"
    mirror: bool = False
    adversary: AdversaryConfig = field(default_factory=AdversaryConfig)
    example: ExampleConfig = field(default_factory=ExampleConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    aircraft: AircraftParams = field(default_factory=AircraftParams)

    def __post_init__(self) -> None:
        for key, value in (("n_trials", self.n_trials), ("batch_size", self.batch_size)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{key} must be a positive integer, got {value!r}")
        if not self.conditions:
            raise ValueError("conditions must not be empty")
        for c in (*self.conditions, self.example.condition):
            if c not in _CONDITIONS:
                raise ValueError(f"unknown condition {c!r} in conditions / example.condition "
                                 f"(known: {list(_CONDITIONS)})")
        if len(set(self.conditions)) != len(self.conditions):
            raise ValueError(f"conditions has duplicates: {list(self.conditions)}")
        if self.patterns not in ("random", "cycle"):
            raise ValueError(f"patterns must be 'random' or 'cycle', got {self.patterns!r}")
        if not self.runs and not self.baselines:
            raise ValueError("nothing to evaluate: give runs=[...] and/or baselines=[...]")
        if len(self.example.pattern) != 2:
            raise ValueError("example.pattern must be [kappa, gamma]")
        for key in FLIGHT_COMPUTER_LAYERS:
            if getattr(self, key) not in ("trained", "env"):
                raise ValueError(f"{key} must be 'trained' or 'env', "
                                 f"got {getattr(self, key)!r}")
        if not isinstance(self.mirror, bool):
            raise ValueError(f"mirror must be true or false, got {self.mirror!r}")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0, got {self.threads}")

    @property
    def needs_adversary(self) -> bool:
        return "adversarial" in self.conditions or (
            self.example.enabled and self.example.condition == "adversarial")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _seq(value: Any) -> tuple:
    if value is None:
        return ()
    if isinstance(value, str):
        return (value,) if value else ()
    return tuple(value)


def _build(cls: type, data: dict[str, Any] | None, key: str) -> Any:
    data = dict(data or {})
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(names)
    if unknown:
        raise ValueError(f"unknown key(s) in {key}: {sorted(unknown)}")
    for k, v in list(data.items()):
        if isinstance(names[k].default, tuple) or isinstance(v, list):
            data[k] = _seq(v)
    try:
        return cls(**data)
    except TypeError as exc:
        raise ValueError(f"invalid {key} config: {exc}") from exc


def eval_config_from_dict(data: dict[str, Any]) -> EvalConfig:
    """Build an :class:`EvalConfig` from a plain dict (``OmegaConf.to_container(cfg)``).

    ``hydra`` and ``name`` keys are ignored; ``env.uncertainty`` is set per condition.
    """
    data = {k: v for k, v in dict(data).items() if k not in ("hydra", "name")}
    env = dict(data.pop("env", None) or {})
    env.pop("uncertainty", None)
    aircraft = {k: v for k, v in (data.pop("aircraft", None) or {}).items() if k != "name"}
    adversary = _build(AdversaryConfig, data.pop("adversary", None), "adversary")
    example = _build(ExampleConfig, data.pop("example", None), "example")
    names = {f.name for f in dataclasses.fields(EvalConfig)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown evaluation config key(s): {sorted(unknown)}")
    for k in ("runs", "baselines", "conditions"):
        if k in data:
            data[k] = _seq(data[k])
    return EvalConfig(adversary=adversary, example=example, env=env_config_from_dict(env),
                      aircraft=aircraft_from_dict(aircraft), **data)
