"""A population of runs that differ only in their seed, delivered as its best member or as
the ensemble of all of them.

``train.population=N`` (with ``train.select_best``) trains N members side by side, each a
complete run directory under ``members/``, each delivering its best iterate on the validation
trials (the score of ``train.select_best``, :func:`cz150_marl.training.rarl.selection_score`).
Member m is seeded ``seed + MEMBER_SEED_STRIDE * m``: member 0 is exactly the run that
``population=1`` trains with the same seed. Then ``train.population_policy``:

* ``best``: the member whose best score is lowest (every member flies the same validation
  trials, so their scores compare);
* ``ensemble``: the mean action of every member's best iterate
  (:class:`~cz150_marl.training.models.EnsemblePolicyNet`), one policy file that evaluation and
  the ONNX export fly like any other.

Why (docs/learning.md, section 4, "a population of two, and its ensemble"): single runs of the
quick recipe differ by seed more than any option moved them, their failures fall on different
trials, and a run trains on one core, so on a machine with two cores a second member costs no
wall time.

The run directory then holds::

    config.yaml          the run's config (train.population = N)
    population.json      every member's seed, best score and iteration, the best member and
                         what was delivered
    policies/            the delivered policies (checkpoint name ``final``)
    checkpoints/best.pt  ``best`` only: the best member's best iterate (checkpoint ``best``)
    members/m<m>_seed<s>/  each member's own run directory (config, metrics, checkpoints)

A killed population resumes like a run: rerunning the same command continues every member
from its ``checkpoints/last.pt``; finished members are not retrained.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from cz150_marl.runs import finished_run, train_seconds
from cz150_marl.training.checkpoint import atomic_save, load_file
from cz150_marl.training.config import run_config_from_dict
from cz150_marl.training.models import ensemble_of, policy_net_from_blob, save_policy

__all__ = ["MEMBER_SEED_STRIDE", "member_configs", "train_population"]

#: Member m of a population with seed s is seeded s + MEMBER_SEED_STRIDE * m.
MEMBER_SEED_STRIDE = 1000
log = logging.getLogger(__name__)


def member_configs(data: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(directory name, config dict) of every member of the population that ``data`` asks for.

    Each member's config is ``data`` with its own seed and ``train.population = 1`` (the
    population settings reset to their defaults: a member is a plain run).
    """
    cfg = run_config_from_dict(data)  # validates (population > 1 needs select_best)
    out = []
    for m in range(cfg.train.population):
        member = copy.deepcopy(data)
        member["seed"] = cfg.seed + MEMBER_SEED_STRIDE * m
        member.setdefault("train", {})
        member["train"] = {**member["train"], "population": 1, "population_workers": 0,
                           "population_policy": "best"}
        out.append((f"m{m}_seed{member['seed']}", member))
    return out


def _train_member(data: dict[str, Any], run_dir: str, tag: str) -> dict[str, Any]:
    """One member, in its own process: train (or resume) it, return its best score."""
    from omegaconf import OmegaConf

    from cz150_marl.training.rarl import Trainer

    logging.basicConfig(level=logging.INFO, format=f"[{tag}] %(message)s", force=True)
    path = Path(run_dir)
    path.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(OmegaConf.create(data), path / "config.yaml")
    cfg = run_config_from_dict(data)
    t0 = time.perf_counter()
    done = finished_run(path, cfg.train.n_iter)
    if done is not None and cfg.resume:  # nothing left to train: no trainer to build
        best, row = done
    else:
        trainer = Trainer(cfg, path, plain_progress=True)
        row = trainer.run()
        best = trainer.best
    return {"member": tag, "seed": cfg.seed, "run_dir": str(path),
            "best_score": float(best["score"]), "best_iteration": int(best["iteration"]),
            "final_path_error": float(row.get("rollout/aircraft/path_error_mean", "nan")),
            "wall_s": round(time.perf_counter() - t0, 1), "train_s": round(train_seconds(path), 1)}


def _cpus() -> int:
    """The cores this process may run on (a SLURM job's allocation, not the whole node's)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def train_population(data: dict[str, Any], run_dir: str | Path) -> dict[str, Any]:
    """Train the population that ``data`` (a plain run-config dict) asks for in ``run_dir``.

    Returns the contents of ``population.json``: ``members`` (seed, run directory, best score,
    best iteration, ``wall_s``: this call's wall time, ``train_s``: collection, updates and
    learning-curve points over all parts of the member), ``winner`` (the index of the member
    with the lowest best score), ``winner_dir`` and ``policy`` (``train.population_policy``:
    what ``policies/`` holds).

    Raises:
        ValueError: the config is invalid (e.g. ``train.population > 1`` without
            ``train.select_best``).
        RuntimeError: a member's training failed (its error is chained).
    """
    from omegaconf import OmegaConf

    cfg = run_config_from_dict(data)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "config.yaml").is_file():  # train.py has written it; a direct call not
        OmegaConf.save(OmegaConf.create(data), run_dir / "config.yaml")
    members = member_configs(data)
    workers = cfg.train.population_workers or min(len(members), _cpus())
    log.info("population of %d (seeds %s), %d at a time", len(members),
             ", ".join(str(m["seed"]) for _, m in members), workers)
    # spawn: torch and the compiled graphs are not fork-safe (and torchrl selects spawn anyway)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(_train_member, m, str(run_dir / "members" / tag), tag)
                   for tag, m in members]
        results = []
        for (tag, _), fut in zip(members, futures, strict=True):
            try:
                results.append(fut.result())
            except Exception as exc:
                raise RuntimeError(f"population member {tag} failed: {exc}") from exc
    winner = min(range(len(results)), key=lambda i: (results[i]["best_score"], i))
    src = Path(results[winner]["run_dir"])
    mode = cfg.train.population_policy
    if mode == "ensemble":
        _save_ensemble([Path(r["run_dir"]) for r in results], run_dir / "policies")
        # no single best iterate: drop one a `best` delivery into this directory left behind
        (run_dir / "checkpoints" / "best.pt").unlink(missing_ok=True)
    else:
        shutil.copytree(src / "policies", run_dir / "policies", dirs_exist_ok=True)
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        atomic_save(load_file(src / "checkpoints" / "best.pt"),
                    run_dir / "checkpoints" / "best.pt")
    summary = {"policy": mode, "winner": winner, "winner_dir": str(src.relative_to(run_dir)),
               "members": [{**r, "run_dir": str(Path(r["run_dir"]).relative_to(run_dir))}
                           for r in results]}
    tmp = run_dir / "population.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(run_dir / "population.json")
    for i, r in enumerate(results):
        log.info("%s %s: best score %.3f at iteration %d (%.0f s)", "*" if i == winner else " ",
                 r["member"], r["best_score"], r["best_iteration"], r["wall_s"])
    log.info("delivered: %s", "the ensemble of all members" if mode == "ensemble"
             else f"member {results[winner]['member']}")
    return summary


def _save_ensemble(members: list[Path], out: Path) -> None:
    """``policies/<group>.pt`` of every group: the ensemble of the members' delivered policies
    (each member's ``policies/<group>.pt``, its best iterate under ``train.select_best``).
    """
    for path in sorted((members[0] / "policies").glob("*.pt")):
        blobs = [load_file(m / "policies" / path.name) for m in members]
        nets = [policy_net_from_blob(b) for b in blobs]
        meta = dict(blobs[0].get("metadata") or {})  # config: the members share env, aircraft
        its = [int((b.get("metadata") or {}).get("iteration", 0)) for b in blobs]
        meta.update(iteration=max(its), member_iterations=its,
                    members=[str(m.relative_to(out.parent)) for m in members])
        save_policy(out / path.name, ensemble_of(nets), meta)  # one mirror if mirror_policy
