"""``train.mirror_policy``: the run delivers its aircraft policy mirror-averaged; the
checkpoints, the adversary and the warm starts keep the trained nets."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs.config import EnvConfig
from cz150_marl.export import export, load_run
from cz150_marl.training.checkpoint import load_file
from cz150_marl.training.config import run_config_from_dict
from cz150_marl.training.models import (
    EnsemblePolicyNet,
    GaussianPolicyNet,
    MirrorPolicyNet,
    load_policy,
    policy_net_from_blob,
    save_policy,
)
from cz150_marl.training.population import _save_ensemble
from cz150_marl.training.rarl import Trainer

# one RARL iteration of 4 envs x 32 steps, eager: both groups' policy files
TINY = {
    "seed": 2,
    "train": {"mode": "rarl", "n_iter": 1, "n_envs": 4, "compile_env": False,
              "compile_update": False, "compile_policy": False, "eval_every": 0,
              "mirror_policy": True},
    "ppo": {"n_steps": 32, "minibatch_size": 32, "n_epochs": 1},
    "logging": {"csv": True, "tensorboard": False, "progress": False},
}


@pytest.mark.slow
def test_a_run_delivers_the_mirror_averaged_policy(tmp_path: Path) -> None:
    run = tmp_path / "run"
    import yaml

    cfg = run_config_from_dict(TINY)
    Trainer(cfg, run).run()
    (run / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict()))  # what train.py writes
    air = load_policy(run / "policies" / "aircraft.pt")
    assert isinstance(air.net, MirrorPolicyNet)
    assert isinstance(load_policy(run / "policies" / "adversary.pt").net, GaussianPolicyNet)
    # the delivered net is the mirror average of the trained actor in the last checkpoint
    trained = load_run(run, run / "checkpoints" / "last.pt").aircraft
    assert isinstance(trained, GaussianPolicyNet)
    want = MirrorPolicyNet.for_env(trained, cfg.env, cfg.aircraft)
    obs = 1.4 * torch.rand(16, trained.obs_dim) - 0.7
    torch.testing.assert_close(air(obs), want.mean(obs).detach())
    # the export flies it, and its sidecar says so
    res = export(run, out=tmp_path / "p.onnx", n_parity=256, verbose=False)
    assert res["parity"]["onnx_vs_torch/delta_cmd"] <= 1e-5
    import json

    sidecar = json.loads(Path(res["sidecar"]).read_text())
    assert sidecar["mirror_average"]["act_sign"] == [1.0, -1.0, -1.0, 1.0]


def test_a_population_ensemble_of_mirrored_members_is_mirror_averaged_once(tmp_path) -> None:
    env = EnvConfig()
    d = len(env.aircraft_obs_names)
    members = []
    for i in range(2):
        torch.manual_seed(i)
        net = GaussianPolicyNet(d, 4)
        for p in net.mean.parameters():
            p.data.normal_(0.0, 0.5)
        m = tmp_path / f"m{i}"
        save_policy(m / "policies" / "aircraft.pt",
                    MirrorPolicyNet.for_env(net, env, AircraftParams()), {"iteration": i})
        members.append((m, net))
    _save_ensemble([m for m, _ in members], tmp_path / "policies")
    blob = load_file(tmp_path / "policies" / "aircraft.pt")
    net = policy_net_from_blob(blob)
    assert isinstance(net, MirrorPolicyNet) and isinstance(net.base, EnsemblePolicyNet)
    want = MirrorPolicyNet.for_env(EnsemblePolicyNet([n for _, n in members]), env,
                                   AircraftParams())
    obs = 1.4 * torch.rand(8, d) - 0.7
    torch.testing.assert_close(net.mean(obs), want.mean(obs))


@pytest.mark.parametrize("train, match", [
    ({"mirror_policy": "yes"}, "mirror_policy must be true or false"),
    ({"mode": "adversary_vs_uic", "mirror_policy": True}, "trains none"),
])
def test_bad_mirror_config_is_refused(train: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        run_config_from_dict({"train": train})
