"""Controllers to evaluate: trained runs rebuilt from their run directory, and named baselines.

A *run directory* (written by ``train.py``) holds ``config.yaml`` (the resolved Hydra config),
``checkpoints/last.pt`` + ``checkpoints/iter_XXXX.pt`` and ``policies/<group>.pt``. A policy
is rebuilt from the run's own saved config and one of its files, never from re-declared
settings:

* ``final`` (default): ``policies/<group>.pt`` (written at the end of training), else
  ``checkpoints/last.pt``;
* ``last``: ``checkpoints/last.pt``; ``iter_0100`` or ``100``: ``checkpoints/iter_0100.pt``;
* any other value: a path to a checkpoint or policy file.

Named baselines: ``zero`` (action 0 = the reference inputs delta_cmd_ref only) and ``uic``
(the switched UIC controller of :mod:`cz150_marl.baselines.uic`, imported lazily;
``uic:<path>`` picks a controller set file).

Every controller is evaluated deterministically (the actor's mean).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs.config import EnvConfig
from cz150_marl.runs import iterations_before, load_run_config, resolve_checkpoint, stage_names
from cz150_marl.training.checkpoint import load_file
from cz150_marl.training.config import RunConfig
from cz150_marl.training.models import (
    DeterministicPolicy,
    MirrorPolicyNet,
    load_policy,
    make_actor,
    policy_net,
)

__all__ = ["Controller", "ZeroPolicy", "METHOD_LABELS", "is_run_dir", "discover_runs",
           "load_run_config", "resolve_checkpoint", "load_group_policy", "controller_from_run",
           "baseline_controller"]

#: Display name of each training mode / baseline.
METHOD_LABELS = {"rarl": "Adversarial", "stochastic": "Stochastic",
                 "aircraft_vs_adversaries": "Frozen adversaries",
                 "adversary_vs_uic": "Adversary vs UIC",
                 "adversary_vs_policy": "Adversary vs policy",
                 "uic": "UIC", "zero": "Zero"}


class ZeroPolicy:
    """Aircraft action 0 everywhere: delta_cmd = delta_cmd_ref (the trim inputs only)."""

    def __init__(self, act_dim: int = 4) -> None:
        self.act_dim = act_dim

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.zeros(obs.shape[0], self.act_dim, dtype=obs.dtype, device=obs.device)


@dataclass
class Controller:
    """One aircraft controller under evaluation.

    Attributes:
        name: unique label (tables, figures). method: display method ("Adversarial",
            "Stochastic", "UIC", "Zero"). kind: "rl", "uic" or "zero".
        n_iter: training iterations of the weights used (None for baselines). seed: run seed.
        run_dir, checkpoint: where the weights came from ("" for baselines).
        train_mode: the run's ``train.mode`` (or the baseline name).
        factory: ``factory(num_envs, config, aircraft, device)`` -> batched policy.
        info: extra metadata recorded in the outputs.

    """

    name: str
    method: str
    kind: str
    n_iter: int | None
    seed: int | None
    run_dir: str
    checkpoint: str
    train_mode: str
    factory: Callable[[int, EnvConfig, AircraftParams, torch.device], Any] = field(repr=False)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def group(self) -> str:
        """Method group for aggregation, e.g. "Adversarial, 500" or "UIC"."""
        return self.method if self.n_iter is None else f"{self.method}, {self.n_iter}"

    def row(self) -> dict[str, Any]:
        return {"controller": self.name, "method": self.method, "group": self.group,
                "kind": self.kind, "n_iter": "" if self.n_iter is None else self.n_iter,
                "seed": "" if self.seed is None else self.seed, "train_mode": self.train_mode,
                "run_dir": self.run_dir, "checkpoint": self.checkpoint}


# ------------------------------------------------------------------------- run directories
def is_run_dir(path: str | Path) -> bool:
    """A training run directory: ``config.yaml`` plus ``policies/`` or ``checkpoints/``, or a
    staged run's (``config.yaml`` with ``stages``, read as its last stage).
    """
    p = Path(path)
    return (p / "config.yaml").is_file() and ((p / "policies").is_dir()
                                              or (p / "checkpoints").is_dir()
                                              or bool(stage_names(p)))


def discover_runs(paths: Iterable[str | Path]) -> list[Path]:
    """Run directories among ``paths``: each is a run dir or a folder (e.g. a Hydra multirun
    directory) searched recursively for run dirs. Sorted, duplicates removed.

    Raises:
        ValueError: a path does not exist or holds no run directory.

    """
    found: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise ValueError(f"{p}: no such run or multirun directory")
        if is_run_dir(p):
            found.append(p.resolve())
            continue
        below = []
        for root, dirs, _files in os.walk(p):
            dirs[:] = sorted(d for d in dirs if not d.startswith("."))
            if is_run_dir(root):
                below.append(Path(root).resolve())
                dirs[:] = []  # a run dir's subfolders are its own outputs
        if not below:
            raise ValueError(f"{p}: not a run directory and no run directory below it "
                             f"(a run directory has config.yaml and policies/ or checkpoints/)")
        found.extend(sorted(below))
    out: list[Path] = []
    for p in found:
        if p not in out:
            out.append(p)
    return out


def load_group_policy(run_dir: str | Path, checkpoint: str | int = "final",
                      group: str = "aircraft", device: str | torch.device = "cpu",
                      cfg: RunConfig | None = None) -> tuple[DeterministicPolicy, int, Path]:
    """Rebuild the deterministic policy of ``group`` from a run.

    Returns:
        (policy, iteration of the weights, file used).

    Raises:
        ValueError: naming the file when it is missing, corrupt or lacks the group.

    """
    cfg = cfg or load_run_config(run_dir)
    path = resolve_checkpoint(run_dir, checkpoint, group)
    blob = load_file(path, device)
    if "state_dict" in blob and "obs_dim" in blob:  # a policies/<group>.pt file
        pol = load_policy(path, device)
        meta = getattr(pol, "metadata", {}) or {}
        if meta.get("group", group) != group:
            raise ValueError(f"{path}: policy of group {meta.get('group')!r}, not {group!r}")
        return pol, int(meta.get("iteration", cfg.train.n_iter)), path
    actors = blob.get("actor")
    if not isinstance(actors, dict) or group not in actors:
        raise ValueError(f"{path}: no {group!r} actor in this checkpoint "
                         f"(has {sorted(actors) if isinstance(actors, dict) else 'none'})")
    sd = actors[group]
    w = [v for k, v in sd.items() if k.endswith("weight") and ".mean." in k]
    if not w:
        raise ValueError(f"{path}: unrecognised actor weights for {group!r}")
    obs_dim, act_dim = int(w[0].shape[1]), int(w[-1].shape[0])
    actor = make_actor(group, obs_dim, act_dim, cfg.ppo.hidden, cfg.ppo.log_std_init)
    try:
        actor.load_state_dict(sd)
    except RuntimeError as exc:
        raise ValueError(f"{path}: actor weights do not match the run config ({exc})") from exc
    pol = DeterministicPolicy(policy_net(actor)).to(device).eval()
    return pol, int(blob.get("iteration", 0)), path


def controller_from_run(run_dir: str | Path, checkpoint: str | int = "final",
                        device: str | torch.device = "cpu") -> Controller:
    """The aircraft controller of a training run (rarl or stochastic)."""
    run_dir = Path(run_dir)
    cfg = load_run_config(run_dir)
    if "aircraft" not in cfg.trained_groups:
        raise ValueError(f"{run_dir}: train.mode={cfg.train.mode} trains no aircraft policy")
    pol, n_iter, path = load_group_policy(run_dir, checkpoint, "aircraft", device, cfg)
    before = iterations_before(run_dir)  # a staged run: its iteration, not its last stage's
    n_iter += before
    method = METHOD_LABELS.get(cfg.train.mode, cfg.train.mode)
    members = getattr(pol.net, "members", None)
    if (run_dir / "ensemble.json").is_file() and members is not None:
        # python -m cz150_marl.training.ensemble: its config is the first member's, so the
        # label says it is an ensemble (and per-method tables keep it apart from the members)
        method = f"{method} ensemble of {len(members)}"
    tag = " + mirror" if isinstance(pol.net, MirrorPolicyNet) else ""  # train.mirror_policy
    return Controller(
        name=f"{method}-{n_iter}-s{cfg.seed}{tag}", method=method + tag, kind="rl", n_iter=n_iter,
        seed=cfg.seed, run_dir=str(run_dir), checkpoint=str(path), train_mode=cfg.train.mode,
        factory=lambda num_envs, config, aircraft, dev, _p=pol: _p.to(dev),
        info={"nominal_n_iter": before + cfg.train.n_iter, "env": cfg.env,
              "flight_computer": cfg.train.flight_computer},
    )


def baseline_controller(spec: str) -> Controller:
    """A named baseline: ``zero``, ``uic`` or ``uic:<controller set path>``."""
    name, _, arg = str(spec).partition(":")
    name = name.strip().lower()
    if name == "zero":
        return Controller("Zero", "Zero", "zero", None, None, "", "", "zero",
                          factory=lambda num_envs, config, aircraft, dev: ZeroPolicy())
    if name == "uic":
        path = arg or None

        def factory(num_envs: int, config: EnvConfig, aircraft: AircraftParams,
                    dev: torch.device) -> Any:
            try:
                from cz150_marl.baselines.uic import load_uic_policy
            except ImportError as exc:
                raise ValueError("baseline 'uic' needs cz150_marl.baselines.uic."
                                 f"load_uic_policy, which is not importable ({exc})") from exc
            try:
                return load_uic_policy(path, num_envs=num_envs, config=config,
                                       aircraft=aircraft, device=dev)
            except FileNotFoundError as exc:
                raise ValueError(f"baseline 'uic': {exc}") from exc

        return Controller("UIC", "UIC", "uic", None, None, "", path or "", "uic",
                          factory=factory, info={"controller_set": path or "shipped"})
    raise ValueError(f"unknown baseline {spec!r} (known: zero, uic, uic:<path>)")


def unique_names(controllers: list[Controller]) -> None:
    """Make controller names unique by appending the run directory's name where needed."""
    seen: dict[str, int] = {}
    for c in controllers:
        seen[c.name] = seen.get(c.name, 0) + 1
    for c in controllers:
        if seen[c.name] > 1 and c.run_dir:
            c.name = f"{c.name} ({Path(c.run_dir).name})"
    counts: dict[str, int] = {}
    for c in controllers:
        if c.name in counts:
            counts[c.name] += 1
            c.name = f"{c.name} #{counts[c.name]}"
        else:
            counts[c.name] = 1
