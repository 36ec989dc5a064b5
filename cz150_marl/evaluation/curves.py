"""Learning curves of training runs: the ``eval/*`` columns of their ``metrics.csv``.

Every ``train.eval_every`` iterations the trainer flies the deterministic aircraft policy on a
fixed set of trials (:meth:`cz150_marl.training.rarl.Trainer.learning_curve_point`) and logs
the mean MPE, MaxPE, failure rate and full-episode MPE. This module reads those rows and draws
them against the aircraft's training samples, one colour per training mode (RARL,
stochastic), one thin line per run and the mean over runs bold::

    python -m cz150_marl.evaluation.curves outputs/rarl outputs/stochastic --out curves.png

Runs trained with ``train.validation_adversary`` also logged the same trials under that
adversary (``eval/adv_*``); those are drawn dashed in the MPE, MaxPE and failure panels.

Arguments are run directories or folders below which every run directory is used.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cz150_marl.evaluation.policies import METHOD_LABELS, discover_runs, load_run_config
from cz150_marl.runs import stage_names

__all__ = ["Curve", "load_curve", "load_curves", "mean_curve", "learning_curve_figure", "main"]

#: (column, axis label) of the panels.
PANELS = (("eval/mpe", "MPE (m)"), ("eval/maxpe", "MaxPE (m)"),
          ("eval/failure_rate", "failure rate"), ("eval/full_mpe", "full-episode MPE (m)"))
#: panel column -> its column under ``train.validation_adversary`` (drawn dashed).
ADV_COLUMNS = {"eval/mpe": "eval/adv_mpe", "eval/maxpe": "eval/adv_maxpe",
               "eval/failure_rate": "eval/adv_failure_rate"}


@dataclass
class Curve:
    """One run's learning curve: ``samples`` (aircraft env-steps trained on) and a column per
    panel, at the evaluated iterations.
    """

    label: str
    run_dir: Path
    samples: np.ndarray
    values: dict[str, np.ndarray]


def _staged_curve(run_dir: Path, names: list[str]) -> Curve:
    """A staged run's stages end to end: each stage's samples after the stages before it."""
    parts, offset = [], 0.0
    for name in names:
        cfg = load_run_config(run_dir / name)
        try:
            part = load_curve(run_dir / name)
        except ValueError:  # a stage without evaluated rows adds only its samples
            part = None
        if part is not None:
            parts.append((part, offset))
        offset += cfg.train.n_iter * cfg.train.n_envs * cfg.ppo.n_steps
    if not parts:
        raise ValueError(f"{run_dir}: no stage's metrics.csv has eval/* rows")
    keys = set.intersection(*(set(p.values) for p, _ in parts))
    last = parts[-1][0]
    return Curve(last.label + " (staged)", run_dir,
                 np.concatenate([p.samples + o for p, o in parts]),
                 {k: np.concatenate([p.values[k] for p, _ in parts]) for k in last.values
                  if k in keys})


def load_curve(run_dir: str | Path) -> Curve:
    """Read a run's evaluated rows (a population's: its delivered member's; a staged run's:
    every stage's, one after the other); ``ValueError`` if it logged none
    (``train.eval_every=0``).
    """
    run_dir = Path(run_dir)
    names = stage_names(run_dir)
    if names:
        return _staged_curve(run_dir, names)
    cfg = load_run_config(run_dir)
    path = run_dir / "metrics.csv"
    population = run_dir / "population.json"
    if not path.is_file() and population.is_file():  # train.population: the delivered member's
        path = run_dir / json.loads(population.read_text())["winner_dir"] / "metrics.csv"
    if not path.is_file():
        raise ValueError(f"{run_dir}: no metrics.csv")
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh)
                if r.get("eval/mpe") not in (None, "", "nan")]
    if not rows:
        raise ValueError(f"{run_dir}: metrics.csv has no eval/* rows (train.eval_every=0?)")
    per_iter = cfg.train.n_envs * cfg.ppo.n_steps
    samples = np.array([int(float(r["iteration"])) * per_iter for r in rows], dtype=float)
    values = {k: np.array([float(r[k]) for r in rows]) for k, _ in PANELS}
    for adv in ADV_COLUMNS.values():
        if all(r.get(adv) not in (None, "", "nan") for r in rows):
            values[adv] = np.array([float(r[adv]) for r in rows])
    label = METHOD_LABELS.get(cfg.train.mode, cfg.train.mode)
    if cfg.env.observation == "paper" and cfg.ppo.gamma == 0.99:
        label += " (paper setting)"
    return Curve(label, run_dir, samples, values)


def load_curves(paths: Iterable[str | Path]) -> list[Curve]:
    """Curves of every run below ``paths`` that has any (the others are skipped)."""
    curves = []
    for run in discover_runs(paths):
        try:
            curves.append(load_curve(run))
        except ValueError:
            continue
    return curves


def mean_curve(curves: Sequence[Curve], key: str) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``key`` over runs on a common sample grid: the evaluation points of the run with
    the fewest, up to where every run has data, each run linearly interpolated there (runs may
    log their learning curve at different intervals).
    """
    end = min(c.samples[-1] for c in curves)
    sparse = min(curves, key=lambda c: len(c.samples))
    grid = sparse.samples[sparse.samples <= end]
    vals = [np.interp(grid, c.samples, c.values[key]) for c in curves]
    return grid, np.mean(vals, axis=0)


def learning_curve_figure(curves: Sequence[Curve], path: str | Path,
                          title: str = "Learning curves (fixed evaluation trials, stochastic)"
                          ) -> Path:
    """One panel per :data:`PANELS` entry; runs of one label share a colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(c.label for c in curves))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.0 * len(PANELS), 3.6),
                             constrained_layout=True)
    for ax, (key, ylabel) in zip(axes, PANELS, strict=True):
        for i, label in enumerate(labels):
            mine = [c for c in curves if c.label == label]
            colour = colours[i % len(colours)]
            for c in mine:
                ax.plot(c.samples / 1e6, c.values[key], color=colour, alpha=0.3, lw=0.8)
            grid, mean = mean_curve(mine, key)
            ax.plot(grid / 1e6, mean, color=colour, lw=2,
                    label=f"{label} ({len(mine)} run{'s' if len(mine) > 1 else ''})")
            adv = [c for c in mine if ADV_COLUMNS.get(key) in c.values]
            if adv:
                grid, mean = mean_curve(adv, ADV_COLUMNS[key])
                ax.plot(grid / 1e6, mean, color=colour, lw=1.5, ls="--",
                        label=f"{label}, under the validation adversary")
        ax.set_xlabel("aircraft samples (M)")
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", help="run directories or folders of runs")
    ap.add_argument("--out", type=Path, default=Path("learning_curves.png"))
    args = ap.parse_args(argv)
    try:
        curves = load_curves(args.paths)
    except ValueError as exc:  # a path that does not exist or holds no run
        print(f"error: {exc}")
        return 2
    if not curves:
        print("no run with eval/* rows found below", " ".join(args.paths))
        return 1
    learning_curve_figure(curves, args.out)
    for c in curves:
        last = {k.split("/")[1]: c.values[k][-1] for k, _ in PANELS}
        print(f"{c.label:28s} {c.run_dir}  {c.samples[-1] / 1e6:5.2f} M samples  " + "  ".join(
            f"{k} {v:.3g}" for k, v in last.items() if math.isfinite(v)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
