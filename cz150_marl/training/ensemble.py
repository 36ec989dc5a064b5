"""One policy from several trained runs: the mean action of their aircraft policies.

A population (``train.population_policy=ensemble``, :mod:`cz150_marl.training.population`)
ensembles members it trains itself; this module does the same afterwards, for any runs that
share the aircraft interface (the same observation layout and action map, ``ppo.hidden``):
e.g. the warm-started RARL runs of several seeds (docs/learning.md, section 5). The result is
a run directory that evaluate.py and the ONNX export read like any other::

    config.yaml               the first member's config (a staged member's last stage's)
    policies/aircraft.pt      the ensemble (EnsemblePolicyNet: mean of the members' means)
    ensemble.json             the members (run directory, checkpoint, file, iteration)

Command line::

    python -m cz150_marl.training.ensemble OUT RUN[@CHECKPOINT] RUN[@CHECKPOINT] ...

CHECKPOINT is any name evaluate.py's ``checkpoint=`` takes (``final`` by default,
``iter_0200``, ``best``, a file).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import torch

from cz150_marl.training.models import MirrorPolicyNet, ensemble_of, save_policy

__all__ = ["build_ensemble", "parse_member"]


def parse_member(spec: str) -> tuple[Path, str]:
    """``RUN[@CHECKPOINT]`` -> (run directory, checkpoint name; ``final`` when none)."""
    run, _, ckpt = spec.partition("@")
    if not run:
        raise ValueError(f"ensemble member {spec!r}: expected RUN[@CHECKPOINT]")
    return Path(run), ckpt or "final"


def build_ensemble(out: str | Path, members: list[str]) -> Path:
    """Write the run directory ``out`` holding the ensemble of the members' aircraft policies.

    Args:
        out: the new run directory (must not hold a run already).
        members: ``RUN[@CHECKPOINT]`` specs, at least two.

    Raises:
        ValueError: fewer than two members, a member without an aircraft policy, members
            whose aircraft interfaces (:data:`~cz150_marl.envs.config.INTERFACE_FIELDS`,
            ``ppo.hidden``) differ, or members of which some are mirror-averaged
            (``train.mirror_policy``) and some not.

    Mirror-averaged members make a mirror-averaged ensemble: the mirror average is linear in
    the policy's action, so the mean of the members' averages is the average of their mean.
    """
    from cz150_marl.evaluation.policies import load_group_policy, load_run_config
    from cz150_marl.runs import delivering_dir

    out = Path(out)
    if len(members) < 2:
        raise ValueError(f"an ensemble needs at least two members, got {len(members)}")
    if (out / "config.yaml").exists():
        raise ValueError(f"{out} already holds a run (config.yaml); choose a new directory")
    nets: list[torch.nn.Module] = []
    record, first = [], None
    for spec in members:
        run, ckpt = parse_member(spec)
        cfg = load_run_config(run)
        if "aircraft" not in cfg.trained_groups:
            raise ValueError(f"{run}: train.mode={cfg.train.mode} trains no aircraft policy")
        if first is None:
            first = (run, cfg)
        else:
            diff = cfg.env.interface_differences(first[1].env)
            if cfg.ppo.hidden != first[1].ppo.hidden:
                diff.append("ppo.hidden")
            if diff:
                raise ValueError(f"{run} and {first[0]} differ in their aircraft interface "
                                 f"({', '.join(diff)}): they cannot be ensembled")
        pol, it, path = load_group_policy(run, ckpt, "aircraft", cfg=cfg)
        nets.append(pol.net)
        record.append({"run_dir": str(run), "checkpoint": ckpt, "file": str(path),
                       "iteration": it})
    assert first is not None
    try:
        ensemble = ensemble_of(nets)
    except ValueError as exc:
        mirrored = [r["run_dir"] for r, n in zip(record, nets, strict=True)
                    if isinstance(n, MirrorPolicyNet)]
        raise ValueError(f"{', '.join(mirrored)}: {exc}") from exc
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(delivering_dir(first[0]) / "config.yaml", out / "config.yaml")
    meta = {"config": first[1].to_dict(), "group": "aircraft",
            "iteration": max(r["iteration"] for r in record),
            "member_iterations": [r["iteration"] for r in record],
            "members": [r["run_dir"] for r in record]}
    save_policy(out / "policies" / "aircraft.pt", ensemble, meta)
    (out / "ensemble.json").write_text(json.dumps({"members": record}, indent=2) + "\n")
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", help="the new run directory")
    ap.add_argument("members", nargs="+", help="RUN[@CHECKPOINT] of each member")
    args = ap.parse_args(argv)
    try:
        path = build_ensemble(args.out, args.members)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from exc
    print(f"wrote {path}: the ensemble of {len(args.members)} runs' aircraft policies")


if __name__ == "__main__":
    main()
