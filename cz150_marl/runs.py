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
"""

from __future__ import annotations

from pathlib import Path

from cz150_marl.training.config import RunConfig, run_config_from_dict

__all__ = ["RunError", "load_run_config", "resolve_checkpoint", "train_seconds"]


class RunError(ValueError):
    """A run directory, its config or a checkpoint name is unusable (the message names it)."""


def load_run_config(run_dir: str | Path) -> RunConfig:
    """The run's own resolved config (``config.yaml``) as a :class:`RunConfig`.

    Raises:
        RunError: the directory or its ``config.yaml`` is missing, unreadable or invalid.
    """
    from omegaconf import OmegaConf

    run_dir = Path(run_dir)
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
    looked for (loading it then fails naming it).
    """
    run = Path(run_dir)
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
    compilation are not included). NaN when the run has no metrics.
    """
    import csv

    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        return float("nan")
    with open(path, newline="") as fh:
        return sum(float(v) for r in csv.DictReader(fh) for k, v in r.items()
                   if k.startswith("time/") and k.endswith(("collect_s", "update_s", "eval_s"))
                   and v not in ("", "nan"))
