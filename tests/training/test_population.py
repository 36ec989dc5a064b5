"""``train.population``: members differ only in seed, the lowest validation score is delivered."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from cz150_marl.evaluation.policies import load_group_policy
from cz150_marl.export import export, load_run
from cz150_marl.training.checkpoint import load_file
from cz150_marl.training.config import run_config_from_dict
from cz150_marl.training.models import (
    EnsemblePolicyNet,
    GaussianPolicyNet,
    load_policy,
    save_policy,
)
from cz150_marl.training.population import MEMBER_SEED_STRIDE, member_configs, train_population
from cz150_marl.training.rarl import Trainer

# a stochastic run small enough for a test: 1 iteration of 4 envs x 32 steps, eager, a
# learning-curve point on 2 trials at the end
TINY = {
    "seed": 3,
    "train": {"mode": "stochastic", "n_iter": 1, "n_envs": 4, "compile_env": False,
              "compile_update": False, "compile_policy": False, "eval_every": 1,
              "eval_trials": 2, "select_best": True, "population": 2},
    "ppo": {"n_steps": 32, "minibatch_size": 32, "n_epochs": 1},
    "logging": {"csv": True, "tensorboard": False, "progress": False},
}


def test_member_configs_seeds_and_single_runs() -> None:
    members = member_configs(TINY)
    assert [tag for tag, _ in members] == ["m0_seed3", f"m1_seed{3 + MEMBER_SEED_STRIDE}"]
    for m, (_, data) in enumerate(members):
        cfg = run_config_from_dict(data)
        assert cfg.seed == 3 + MEMBER_SEED_STRIDE * m
        assert cfg.train.population == 1
        # everything else is the population's config
        assert cfg.ppo == run_config_from_dict(TINY).ppo
        assert cfg.train.n_iter == 1 and cfg.train.select_best
    assert TINY["train"]["population"] == 2  # the input is not modified


@pytest.mark.parametrize("train, match", [
    ({"population": 2, "select_best": False}, "select_best"),
    ({"population": 0}, "train.population must be a positive integer"),
    ({"population": 2.5}, "train.population must be a positive integer"),
    ({"population_workers": -1}, "train.population_workers must be a non-negative integer"),
    ({"population_policy": "vote"}, "train.population_policy must be one of"),
])
def test_bad_population_config_is_refused(train: dict, match: str) -> None:
    data = {**TINY, "train": {**TINY["train"], **train}}
    with pytest.raises(ValueError, match=match):
        run_config_from_dict(data)


@pytest.mark.slow
def test_population_delivers_the_best_member(tmp_path: Path) -> None:
    summary = train_population(TINY, tmp_path / "pop")
    pop = tmp_path / "pop"
    assert json.loads((pop / "population.json").read_text()) == summary
    scores = [m["best_score"] for m in summary["members"]]
    assert summary["winner"] == min(range(2), key=lambda i: (scores[i], i))
    winner = pop / summary["winner_dir"]
    # the delivered policy and best iterate are the winner's, byte for byte in weights
    for name in ("policies/aircraft.pt", "checkpoints/best.pt"):
        a, b = torch.load(pop / name, weights_only=False), torch.load(winner / name,
                                                                      weights_only=False)
        flat_a, flat_b = _tensors(a), _tensors(b)
        assert flat_a.keys() == flat_b.keys() and all(torch.equal(flat_a[k], flat_b[k])
                                                     for k in flat_a)
    # each member is a complete run directory with its own seed
    for m in summary["members"]:
        assert (pop / m["run_dir"] / "metrics.csv").is_file()
        assert run_config_from_dict(_yaml(pop / m["run_dir"] / "config.yaml")).seed == m["seed"]
    # member 0 is the run that population=1 trains with the same seed
    single = dict(TINY, train={**TINY["train"], "population": 1})
    Trainer(run_config_from_dict(single), tmp_path / "single").run()
    s0 = _tensors(load_file(tmp_path / "single" / "checkpoints" / "best.pt"))
    m0 = _tensors(load_file(pop / summary["members"][0]["run_dir"] / "checkpoints" / "best.pt"))
    weights = [k for k in s0 if "actor" in k or "critic" in k]
    assert weights and all(torch.equal(s0[k], m0[k]) for k in weights)
    # a rerun resumes (the finished members are not retrained: the same scores, their
    # checkpoints untouched) and here delivers the ensemble: one policy file, the mean action
    stamps = [(pop / m["run_dir"] / "checkpoints" / "last.pt").stat().st_mtime_ns
              for m in summary["members"]]
    ens = train_population({**TINY, "train": {**TINY["train"], "population_policy": "ensemble"}},
                           pop)
    assert ens["policy"] == "ensemble" and [m["best_score"] for m in ens["members"]] == scores
    assert [(pop / m["run_dir"] / "checkpoints" / "last.pt").stat().st_mtime_ns
            for m in summary["members"]] == stamps
    assert not (pop / "checkpoints" / "best.pt").exists()  # no single best iterate any more
    policy, iteration, _ = load_group_policy(pop, "final", "aircraft")
    assert isinstance(policy.net, EnsemblePolicyNet) and len(policy.net.members) == 2
    members = [load_policy(pop / m["run_dir"] / "policies" / "aircraft.pt")
               for m in summary["members"]]
    obs = torch.randn(16, policy.net.obs_dim)
    torch.testing.assert_close(policy(obs), (members[0](obs) + members[1](obs)) / 2)
    assert iteration == max(m["best_iteration"] for m in summary["members"])
    # the ONNX export takes it too, and the exported model flies it
    run = load_run(pop)
    torch.testing.assert_close(run.aircraft.mean(obs), policy(obs))
    res = export(pop, out=tmp_path / "ensemble.onnx", n_parity=256, verbose=False)
    assert res["parity"]["onnx_vs_torch/delta_cmd"] <= 1e-5


def test_ensemble_net_saves_and_loads(tmp_path: Path) -> None:
    torch.manual_seed(0)
    nets = [GaussianPolicyNet(5, 3, (8, 8)) for _ in range(3)]
    for n in nets:  # the initial output layer is nearly zero: make the members differ
        torch.nn.init.normal_(n.mean[-1].weight)
    ens = EnsemblePolicyNet(nets)
    obs = torch.randn(7, 5)
    torch.testing.assert_close(ens.mean(obs), sum(n.mean(obs) for n in nets) / 3)
    save_policy(tmp_path / "ens.pt", ens, {"group": "aircraft"})
    loaded = load_policy(tmp_path / "ens.pt")
    torch.testing.assert_close(loaded(obs), ens.mean(obs))
    with pytest.raises(ValueError, match="share obs_dim"):
        EnsemblePolicyNet([GaussianPolicyNet(5, 3, (8, 8)), GaussianPolicyNet(5, 3, (16, 8))])
    with pytest.raises(ValueError, match="at least one"):
        EnsemblePolicyNet([])


def _yaml(path: Path) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(path), resolve=True)  # type: ignore[return-value]


def _tensors(obj, prefix: str = "") -> dict[str, torch.Tensor]:
    """Every tensor in a nested checkpoint, keyed by its path."""
    out: dict[str, torch.Tensor] = {}
    if isinstance(obj, torch.Tensor):
        out[prefix] = obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out.update(_tensors(v, f"{prefix}/{k}"))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out.update(_tensors(v, f"{prefix}/{i}"))
    return out
