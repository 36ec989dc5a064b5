"""Training run directories: one home for reading their config and naming their checkpoints.

A run directory (what ``train.py`` writes) holds ``config.yaml`` (the resolved
:class:`~cz150_marl.training.config.RunConfig`), ``checkpoints/`` (``last.pt``, rewritten after
every phase, and ``iter_XXXX.pt`` every ``train.save_every`` iterations) and ``policies/``
(``<group>.pt``, the latest weights of each trained group). Evaluation, export and the
benchmarks all load runs through this module, so a checkpoint that one accepts the others accept.

Checkpoint grammar (:func:`resolve_checkpoint`):

==================  ==========================================================================
``final`` / ``""``  ``policies/<group>.pt``, else ``checkpoints/last.pt``
``last``            ``checkpoints/last.pt``
``best``            ``checkpoints/best.pt`` (``train.select_best``: the best learning-curve score)
``iter_N`` / ``N``  ``checkpoints/iter_000N.pt`` (``iter_0042`` and ``42`` name the same file)
a path              as given if it exists (or is absolute), else inside the run directory,
                    its ``checkpoints/`` or its ``policies/``
==================  ==========================================================================

A staged run (``stages``, :mod:`cz150_marl.training.stages`) holds one run directory per stage
and delivers its last stage's policies: every function here reads a staged run as its last
stage (:func:`delivering_dir`), so ``evaluate.py runs=[<staged run>]`` and the export fly what
it delivered, with that stage's config; :func:`train_seconds` adds up every stage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cz150_marl.training.config import RunConfig, run_config_from_dict

__all__ = ["RunError", "delivering_dir", "finished_run", "iterations_before",
           "load_run_config", "resolve_checkpoint", "stage_names", "train_seconds"]


class RunError(ValueError):
    """A run directory, its config or a checkpoint name is unusable (the message names it)."""


def stage_names(run_dir: str | Path) -> list[str]:
    """The stages' directory names of a staged run, in training order; empty for a plain run
    (or a directory without a readable ``config.yaml``, which :func:`load_run_config` reports).
    """
    from omegaconf import OmegaConf

    path = Path(run_dir) / "config.yaml"
    try:
        stages = OmegaConf.to_container(OmegaConf.load(path)).get("stages") or []
    except Exception:  # noqa: BLE001 - reported by load_run_config, which reads it again
        return []
    return [str(s["name"]) for s in stages if isinstance(s, dict) and s.get("name")]


def delivering_dir(run_dir: str | Path) -> Path:
    """The run directory whose policies and config a run delivers: the run's own, or for a
    staged run its last stage's (recursively).
    """
    run_dir = Path(run_dir)
    names = stage_names(run_dir)
    return delivering_dir(run_dir / names[-1]) if names else run_dir


def iterations_before(run_dir: str | Path) -> int:
    """Training iterations a staged run spent before its delivering stage (the earlier stages'
    shares of its ``train.n_iter``, recursively); 0 for a plain run. A checkpoint's iteration
    plus this is its iteration in the staged run (evaluate.py's N_iter column).
    """
    run_dir = Path(run_dir)
    names = stage_names(run_dir)
    if not names:
        return 0
    from omegaconf import OmegaConf

    data = OmegaConf.to_container(OmegaConf.load(run_dir / "config.yaml"), resolve=True)
    return (sum(run_config_from_dict(data).stage_iterations[:-1])
            + iterations_before(run_dir / names[-1]))


def load_run_config(run_dir: str | Path) -> RunConfig:
    """The run's own resolved config (``config.yaml``) as a :class:`RunConfig`; a staged run's
    is its last stage's (:func:`delivering_dir`).

    Raises:
        RunError: the directory or its ``config.yaml`` is missing, unreadable or invalid.
    """
    from omegaconf import OmegaConf

    staged = stage_names(run_dir)
    if staged and not (Path(run_dir) / staged[-1] / "config.yaml").is_file():
        raise RunError(f"{run_dir}: a staged run whose last stage ({staged[-1]}) has not "
                       f"started; train it to the end (rerun its train.py command)")
    run_dir = delivering_dir(run_dir)
    if not run_dir.is_dir():
        raise RunError(f"{run_dir}: no such run directory")
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise RunError(f"{path}: missing; is {run_dir} a train.py run directory?")
    try:
        data = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        return run_config_from_dict(data)  # type: ignore[arg-type]
    except Exception as exc:  # noqa: BLE001 - any yaml / schema error: an unusable config
        raise RunError(f"{path}: not a valid run configuration ({type(exc).__name__}: "
                       f"{exc})") from exc


def resolve_checkpoint(run_dir: str | Path, checkpoint: str | int | Path | None = "final",
                       group: str = "aircraft") -> Path:
    """The file that ``checkpoint`` names for ``group`` in a run (module docstring grammar).

    The file is not opened here; a name that resolves to no file gives the path that was
    looked for (loading it then fails naming it). A staged run's names resolve in its last
    stage (:func:`delivering_dir`).
    """
    run = delivering_dir(run_dir)
    c = "" if checkpoint is None else str(checkpoint).strip()
    if c in ("", "final"):
        pol = run / "policies" / f"{group}.pt"
        return pol if pol.is_file() else run / "checkpoints" / "last.pt"
    if c == "best":  # train.select_best
        return run / "checkpoints" / "best.pt"
    if c == "last":
        return run / "checkpoints" / "last.pt"
    if c.isdigit():
        return run / "checkpoints" / f"iter_{int(c):04d}.pt"
    if c.startswith("iter_") and "/" not in c:
        stem = c[:-3] if c.endswith(".pt") else c
        num = stem[len("iter_"):]
        if not num.isdigit():
            raise RunError(f"checkpoint {checkpoint!r}: expected iter_N with N an integer")
        return run / "checkpoints" / f"iter_{int(num):04d}.pt"
    p = Path(c)
    if p.is_absolute() or p.is_file():
        return p
    for base in (run, run / "checkpoints", run / "policies"):
        if (base / p).is_file():
            return base / p
    return run / p


def train_seconds(run_dir: str | Path) -> float:
    """A run's training time from its ``metrics.csv``: collection, update and learning-curve
    seconds summed over every part of the run (a resumed run counts all of them; start-up and
    compilation are not included); a staged run's, every stage's. NaN when the run has no
    metrics.
    """
    import csv

    names = stage_names(run_dir)
    if names:
        return sum(train_seconds(Path(run_dir) / n) for n in names)
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        return float("nan")
    with open(path, newline="") as fh:
        return sum(float(v) for r in csv.DictReader(fh) for k, v in r.items()
                   if k.startswith("time/") and k.endswith(("collect_s", "update_s", "eval_s"))
                   and v not in ("", "nan"))


def finished_run(run_dir: str | Path, n_iter: int) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(best, last metrics row) of a run whose ``checkpoints/last.pt`` is at ``n_iter``, at a
    phase boundary, with its policies saved; None when it has training left (or none done).
    ``best`` is ``train.select_best``'s record (score and iteration).
    """
    import csv

    from cz150_marl.training.checkpoint import load_file

    run_dir = Path(run_dir)
    last = run_dir / "checkpoints" / "last.pt"
    if not (last.is_file() and (run_dir / "policies").is_dir()):
        return None
    blob = load_file(last)
    if int(blob.get("iteration", 0)) < n_iter or int(blob.get("phase", 0)) != 0:
        return None
    row: dict[str, Any] = {}
    if (run_dir / "metrics.csv").is_file():
        with open(run_dir / "metrics.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        row = {k: float(v) for k, v in rows[-1].items() if v not in ("", None)} if rows else {}
    return dict(blob.get("best", {"score": float("inf"), "iteration": 0})), row
