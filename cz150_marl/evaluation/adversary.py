"""The evaluation adversary: trained against the switched UIC controller (paper IV-A).

The ``adversarial`` condition never uses an adversary trained against the policy under test.
:func:`resolve_adversary` picks, in order:

1. ``adversary.run`` when given (any training mode; a non-UIC adversary gives a warning);
2. an ``adversary_vs_uic`` run among the evaluation inputs;
3. the newest ``adversary_vs_uic`` run (by its final policy file) below ``adversary.search``;
4. with ``adversary.make=true``: a new one, ``python train.py train=adversary_vs_uic
   hydra.run.dir=<make_dir> <make_overrides>``;

and otherwise fails with the command to run. Which adversary was used is recorded
(:meth:`AdversaryInfo.record`).
"""

from __future__ import annotations

import logging
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from cz150_marl.evaluation.config import AdversaryConfig
from cz150_marl.evaluation.policies import (
    discover_runs,
    is_run_dir,
    load_group_policy,
    load_run_config,
)
from cz150_marl.runs import delivering_dir

__all__ = ["AdversaryInfo", "resolve_adversary", "find_adversary_runs", "train_adversary"]
log = logging.getLogger(__name__)

TRAIN_COMMAND = "python train.py train=adversary_vs_uic"


@dataclass
class AdversaryInfo:
    """The adversary used and where it came from."""

    policy: Any
    run_dir: str
    file: str
    iteration: int
    train_mode: str
    source: str  # "config", "inputs", "found" or "made"

    @property
    def against_uic(self) -> bool:
        return self.train_mode == "adversary_vs_uic"

    @property
    def label(self) -> str:
        return f"{Path(self.run_dir).name}@{self.iteration} ({self.train_mode})"

    def record(self) -> dict[str, Any]:
        return {"run_dir": self.run_dir, "file": self.file, "iteration": self.iteration,
                "train_mode": self.train_mode, "trained_against_uic": self.against_uic,
                "source": self.source, "label": self.label}


def _mode(run: Path) -> str:
    try:
        return load_run_config(run).train.mode
    except ValueError:
        return ""


def find_adversary_runs(folders: list[str | Path]) -> list[Path]:
    """``adversary_vs_uic`` run directories below the folders, newest first."""
    runs: list[Path] = []
    for f in folders:
        p = Path(f)
        if not p.exists():
            continue
        try:
            runs += [r for r in discover_runs([p]) if _mode(r) == "adversary_vs_uic"]
        except ValueError:
            continue

    def stamp(r: Path) -> float:
        r = delivering_dir(r)
        files = [r / "policies" / "adversary.pt", r / "checkpoints" / "last.pt"]
        return max((x.stat().st_mtime for x in files if x.exists()), default=0.0)

    return sorted(set(runs), key=stamp, reverse=True)


def train_adversary(cfg: AdversaryConfig, repo: Path | None = None) -> Path:
    """Train the evaluation adversary now (``train.py train=adversary_vs_uic``)."""
    repo = repo or Path(__file__).resolve().parents[2]
    script = repo / "train.py"
    if not script.is_file():
        raise ValueError(f"cannot train the evaluation adversary: {script} not found")
    cmd = [sys.executable, str(script), "train=adversary_vs_uic",
           f"hydra.run.dir={cfg.make_dir}", *cfg.make_overrides]
    log.info("training the evaluation adversary: %s", " ".join(cmd))
    proc = subprocess.run(cmd, cwd=Path.cwd())
    if proc.returncode != 0:
        raise ValueError(f"training the evaluation adversary failed ({proc.returncode}): "
                         f"{' '.join(cmd)}")
    return Path(cfg.make_dir).resolve()


def resolve_adversary(cfg: AdversaryConfig, inputs: list[Path],
                      device: str | torch.device = "cpu") -> AdversaryInfo:
    """The evaluation adversary (see the module docstring).

    Args:
        cfg: adversary settings.
        inputs: the evaluation's run directories.
        device: torch device of the policy.

    Raises:
        ValueError: none found (naming the command that trains one) or unreadable.

    """
    source, run = "", None
    if cfg.run:
        run, source = Path(cfg.run), "config"
        if not is_run_dir(run):
            raise ValueError(f"adversary.run={cfg.run}: not a run directory")
    if run is None:
        vs_uic = [r for r in inputs if _mode(r) == "adversary_vs_uic"]
        if len(vs_uic) > 1:
            warnings.warn(f"several adversary_vs_uic runs among the inputs; using {vs_uic[0]}",
                          stacklevel=2)
        if vs_uic:
            run, source = vs_uic[0], "inputs"
    if run is None:
        found = find_adversary_runs(list(cfg.search))
        if found:
            run, source = found[0], "found"
    if run is None and cfg.make:
        run, source = train_adversary(cfg), "made"
    if run is None:
        raise ValueError(
            "the adversarial condition needs an evaluation adversary trained against UIC and "
            f"none was found (searched {list(cfg.search)}). Train one with `{TRAIN_COMMAND}`, "
            "pass adversary.run=<run dir>, or set adversary.make=true.")
    mode = _mode(run)
    if mode != "adversary_vs_uic":
        warnings.warn(f"evaluation adversary {run} was trained with train.mode={mode}, not "
                      "against UIC (paper IV-A uses an adversary trained against UIC)",
                      stacklevel=2)
    pol, it, path = load_group_policy(run, cfg.checkpoint, "adversary", device)
    return AdversaryInfo(pol, str(Path(run).resolve()), str(path), it, mode, source)
