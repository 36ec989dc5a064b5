"""``python -m cz150_marl.training.ensemble``: several runs' aircraft as one policy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from _train_utils import tiny_config, train_run

from cz150_marl.evaluation.policies import controller_from_run, load_group_policy
from cz150_marl.training.ensemble import build_ensemble, main


def _run(path: Path, seed: int, **env) -> Path:
    return train_run(tiny_config(seed=seed, env=env or None), path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    base = tmp_path_factory.mktemp("members")
    return [_run(base / f"s{s}", s) for s in (1, 2)]


def test_the_ensemble_flies_the_mean_of_its_members(runs: list[Path], tmp_path) -> None:
    out = build_ensemble(tmp_path / "ens", [f"{runs[0]}@last", str(runs[1])])
    pol, _, _ = load_group_policy(out, "final", "aircraft")
    members = [load_group_policy(r, c, "aircraft")[0] for r, c in ((runs[0], "last"),
                                                                    (runs[1], "final"))]
    obs = torch.randn(5, pol.net.obs_dim)
    torch.testing.assert_close(pol(obs), (members[0](obs) + members[1](obs)) / 2)
    info = json.loads((out / "ensemble.json").read_text())
    assert [m["checkpoint"] for m in info["members"]] == ["last", "final"]
    # evaluation reads it as a run, labelled as an ensemble (not as its first member)
    c = controller_from_run(out)
    assert c.method == "Stochastic ensemble of 2"
    assert controller_from_run(runs[0]).method == "Stochastic"
    # an ensemble can be a member: its members are taken over (3 nets)
    again = build_ensemble(tmp_path / "ens2", [str(out), str(runs[0])])
    assert len(load_group_policy(again, "final", "aircraft")[0].net.members) == 3


def test_bad_members_are_refused(runs: list[Path], tmp_path) -> None:
    other = _run(tmp_path / "other", 3, action_half_range=[0.4, 0.55, 0.55, 60.0])
    with pytest.raises(ValueError, match="action_half_range"):
        build_ensemble(tmp_path / "a", [str(runs[0]), str(other)])
    with pytest.raises(ValueError, match="at least two"):
        build_ensemble(tmp_path / "b", [str(runs[0])])
    with pytest.raises(ValueError, match="already holds a run"):
        build_ensemble(runs[1], [str(runs[0]), str(runs[0])])
    with pytest.raises(SystemExit, match="error: .*at least two"):
        main([str(tmp_path / "c"), str(runs[0])])


def test_a_staged_member_brings_its_last_stages_config(runs: list[Path], tmp_path) -> None:
    import shutil

    import yaml

    staged = tmp_path / "staged"
    stages = [{"name": "first", "share": 0.5, "overrides": ["train=stochastic"]},
              {"name": "second", "share": 0.5, "overrides": [], "start": "last"}]
    staged.mkdir()
    (staged / "config.yaml").write_text(yaml.safe_dump({"train": {"n_iter": 2},
                                                        "stages": stages}))
    shutil.copytree(runs[0], staged / "first")
    shutil.copytree(runs[1], staged / "second")
    out = build_ensemble(tmp_path / "ens", [str(staged), str(runs[0])])
    assert (out / "config.yaml").read_text() == (runs[1] / "config.yaml").read_text()
    pol, _, _ = load_group_policy(out, "final", "aircraft")
    obs = torch.randn(3, pol.net.obs_dim)
    second = load_group_policy(runs[1], "final", "aircraft")[0]
    torch.testing.assert_close(pol.net.members[0](obs), second.net(obs))


def test_mirror_averaged_members_make_a_mirror_averaged_ensemble(runs: list[Path],
                                                                 tmp_path) -> None:
    """Members delivered mirror-averaged (train.mirror_policy) are ensembled as their trained
    nets inside one mirror (the same mean action: the average is linear); mixing them with
    plain members is refused."""
    import shutil

    from cz150_marl.evaluation.policies import load_run_config
    from cz150_marl.training.models import MirrorPolicyNet, save_policy

    mirrored = []
    for r in runs:
        m = tmp_path / f"mirror_{r.name}"
        shutil.copytree(r, m)
        pol = load_group_policy(r, "final", "aircraft")[0]
        cfg = load_run_config(r)
        save_policy(m / "policies" / "aircraft.pt",
                    MirrorPolicyNet.for_env(pol.net, cfg.env, cfg.aircraft), pol.metadata)
        mirrored.append(m)
    out = build_ensemble(tmp_path / "ens", [str(m) for m in mirrored])
    pol = load_group_policy(out, "final", "aircraft")[0]
    assert isinstance(pol.net, MirrorPolicyNet) and len(pol.net.members) == 2
    members = [load_group_policy(m, "final", "aircraft")[0] for m in mirrored]
    obs = 1.4 * torch.rand(5, pol.net.obs_dim) - 0.7
    torch.testing.assert_close(pol(obs), (members[0](obs) + members[1](obs)) / 2)
    with pytest.raises(ValueError, match="mirror-averaged"):
        build_ensemble(tmp_path / "mixed", [str(mirrored[0]), str(runs[1])])
