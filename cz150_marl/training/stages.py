"""What one ``train.py`` call trains: a run, a population, or a staged run.

A staged run (``stages`` in the config: ``python train.py``'s default, ``conf/recipe/rarl.yaml``,
and ``experiment=robust_staged``, the same) trains several runs in sequence, each starting from the
weights the one before delivered (``train.init_from``), so that a recipe of several stages is one
command that sweeps, resumes and evaluates like a plain run. Each stage is a list of Hydra overrides
(``experiment=NAME`` and any ``key=value``) and a share of the staged run's ``train.n_iter``; its
config is composed from ``conf/`` with

    the stage's overrides + the command line's (without ``experiment``, ``recipe``, ``train``
    (the group), ``train.n_iter`` and ``train.init_from``) + ``train.n_iter=<its share>``
    + ``train.init_from=<the stage before>``

so ``seed=3``, ``train.device=cuda`` or ``logging.progress=false`` on the command line reach
every stage, and a ``train.init_from`` on the command line starts the first one. The stage's
config is exactly what ``python train.py <those overrides>`` would train: one staged call and
the stages trained one by one give the same policies (docs/training.md, "Staged runs").

The staged run's directory holds::

    config.yaml      the staged run's own config (its ``stages``)
    stages.json      every stage's directory, iterations, overrides, start and times
    <stage name>/    each stage's run directory (config, metrics, checkpoints, policies)

and delivers the last stage: :mod:`cz150_marl.runs` reads the staged run as its last stage, so
evaluation, the export and the learning curves take the staged run's directory. A killed
staged run resumes: rerunning the same command skips the finished stages and continues the
unfinished one from its ``checkpoints/last.pt``.

Composing needs Hydra; the library does not import it: the caller hands :func:`train_run` a
``compose(overrides) -> dict`` (``train.py`` composes ``conf/``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cz150_marl.runs import finished_run, train_seconds
from cz150_marl.training.config import (
    STAGE_RESERVED_KEYS,
    RunConfig,
    override_key,
    run_config_from_dict,
)

__all__ = ["Stage", "stage_plan", "stage_passthrough", "train_run", "train_stages"]

log = logging.getLogger(__name__)
#: Command-line keys that a staged run does not hand to its stages (it sets them itself; each
#: stage's own experiment picks its train mode and its recipe, one run: ``train=rarl`` on the
#: command line must not make the stochastic stage 1 RARL). ``train.<key>`` values pass.
NOT_PASSED = ("experiment", "recipe", "train", *STAGE_RESERVED_KEYS)

Compose = Callable[[Sequence[str]], dict[str, Any]]


@dataclass(frozen=True)
class Stage:
    """One stage as it will be trained: its directory, iterations and composing overrides."""

    name: str
    run_dir: Path
    n_iter: int
    init_from: str
    overrides: tuple[str, ...]


def stage_passthrough(command_line: Sequence[str]) -> tuple[list[str], str]:
    """(the command line's overrides every stage gets, its ``train.init_from`` or "")."""
    keep, init_from = [], ""
    for o in command_line:
        key = override_key(o)
        if key == "train.init_from":
            init_from = o.split("=", 1)[1] if "=" in o else ""
        elif key not in NOT_PASSED and not key.startswith("stages."):
            keep.append(o)
    return keep, init_from


def stage_plan(cfg: RunConfig, command_line: Sequence[str], run_dir: str | Path) -> list[Stage]:
    """The stages of the staged run ``cfg`` (module docstring): each one's directory,
    iterations, start (the stage before's directory, or its ``checkpoints/last.pt`` for
    ``start: last``; the first: the command line's ``train.init_from``) and the overrides that
    compose its config.
    """
    if not cfg.stages:
        raise ValueError("stage_plan: the run has no stages")
    run_dir = Path(run_dir)
    passed, init_from = stage_passthrough(command_line)
    out: list[Stage] = []
    for stage, n in zip(cfg.stages, cfg.stage_iterations, strict=True):
        if not out:
            start = init_from
        elif stage.start == "last":
            start = str(out[-1].run_dir / "checkpoints" / "last.pt")
        else:
            start = str(out[-1].run_dir)
        overrides = [*stage.overrides, *passed, f"train.n_iter={n}"]
        if start:
            overrides.append(f"train.init_from={start}")
        out.append(Stage(stage.name, run_dir / stage.name, n, start, tuple(overrides)))
    return out


def _final_path_error(row: dict[str, Any]) -> float:
    """A run's last metrics row's mean path error in training (the adversary's phase for a
    run that trains only the adversary).
    """
    return float(row.get("rollout/aircraft/path_error_mean",
                         row.get("rollout/adversary/path_error_mean", float("nan"))))


def _save_config(data: dict[str, Any], run_dir: Path) -> None:
    from omegaconf import OmegaConf

    run_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(OmegaConf.create(data), run_dir / "config.yaml")


def train_run(data: dict[str, Any], run_dir: str | Path, command_line: Sequence[str] = (),
              compose: Compose | None = None) -> dict[str, Any]:
    """Train (or resume) what the config ``data`` asks for in ``run_dir``: one run, a
    population (``train.population > 1``) or a staged run (``stages``, which needs
    ``compose`` and the ``command_line`` overrides). ``run_dir/config.yaml`` is the caller's
    to write. Returns ``{"path_error": float, "message": str}``: the delivered run's final
    mean path error in training and a line saying what was delivered.
    """
    cfg = run_config_from_dict(data)
    run_dir = Path(run_dir)
    if cfg.stages:
        if compose is None:
            raise ValueError("a staged run (stages) composes each stage's config: pass "
                             "compose (train.py composes conf/)")
        return train_stages(cfg, command_line, run_dir, compose)
    if cfg.train.population > 1:  # members side by side, the best delivered
        from cz150_marl.training.population import train_population

        pop = train_population(data, run_dir)
        best = pop["members"][pop["winner"]]
        what = (f"the ensemble of {len(pop['members'])} members" if pop["policy"] == "ensemble"
                else f"member {pop['winner_dir']}")
        return {"path_error": float(best["final_path_error"]),
                "message": f"run directory: {run_dir}\ndelivered {what}; best member "
                           f"{pop['winner_dir']} (best score {best['best_score']:.3f} at "
                           f"iteration {best['best_iteration']})"}
    from cz150_marl.training.rarl import Trainer

    value = _final_path_error(Trainer(cfg, run_dir).run())
    return {"path_error": value,
            "message": f"run directory: {run_dir}\nfinal mean path error: {value:.3f} m"}


def train_stages(cfg: RunConfig, command_line: Sequence[str], run_dir: str | Path,
                 compose: Compose) -> dict[str, Any]:
    """Train the stages of ``cfg`` in order (module docstring), skipping finished ones;
    ``stages.json`` is rewritten after each. Returns :func:`train_run`'s summary of the last.
    """
    run_dir = Path(run_dir)
    plan = stage_plan(cfg, command_line, run_dir)
    record: list[dict[str, Any]] = []
    result: dict[str, Any] = {}
    for i, stage in enumerate(plan, 1):
        data = compose(stage.overrides)
        stage_cfg = run_config_from_dict(data)
        if stage_cfg.stages:
            raise ValueError(f"stage {stage.name}: its overrides {list(stage.overrides)} "
                             f"compose a staged run; stages do not nest")
        done = finished_run(stage.run_dir, stage.n_iter) if cfg.resume else None
        if done is not None:
            log.info("stage %d/%d %s: finished (%d iterations), skipped", i, len(plan),
                     stage.name, stage.n_iter)
            result = {"path_error": _final_path_error(done[1]), "message": ""}
        else:
            log.info("stage %d/%d %s: %d iterations of %s%s", i, len(plan), stage.name,
                     stage.n_iter, " ".join(cfg.stages[i - 1].overrides),
                     f", from {stage.init_from}" if stage.init_from else "")
            _save_config(data, stage.run_dir)
            result = train_run(data, stage.run_dir)
        record.append({"name": stage.name, "n_iter": stage.n_iter, "init_from": stage.init_from,
                       "overrides": list(stage.overrides),
                       "train_s": round(train_seconds(stage.run_dir), 1),
                       "final_path_error": result["path_error"]})
        tmp = run_dir / "stages.json.tmp"
        tmp.write_text(json.dumps({"stages": record, "delivered": stage.name}, indent=2))
        tmp.replace(run_dir / "stages.json")
    last = plan[-1]
    return {"path_error": result["path_error"],
            "message": f"run directory: {run_dir}\ndelivered its last stage, {last.run_dir} "
                       f"({len(plan)} stages, {cfg.train.n_iter} iterations: "
                       f"{'+'.join(str(s.n_iter) for s in plan)}); final mean path error: "
                       f"{result['path_error']:.3f} m"}
