"""Training against frozen opponents: ``adversary_vs_policy`` and ``aircraft_vs_adversaries``."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch
from _train_utils import same_tensors, tiny_config, train_run

from cz150_marl.envs.policy import BlockPolicy
from cz150_marl.training.models import policy_net
from cz150_marl.training.rarl import Trainer


def _config(env=None, **train):
    return tiny_config(seed=3, env=env, **{"mode": "rarl", **train})


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


@pytest.fixture(scope="module")
def rarl_run(tmp_path_factory) -> Path:
    return train_run(_config(), tmp_path_factory.mktemp("rarl"))


@pytest.fixture(scope="module")
def adversary_run(rarl_run: Path, tmp_path_factory) -> Path:
    return train_run(_config(mode="adversary_vs_policy", opponents=[str(rarl_run)]),
                  tmp_path_factory.mktemp("adv"))


def test_adversary_trains_against_the_frozen_aircraft_of_a_run(rarl_run: Path,
                                                               adversary_run: Path) -> None:
    t = Trainer(_config(mode="adversary_vs_policy", opponents=[str(rarl_run)]),
                adversary_run / "probe")
    assert (adversary_run / "policies" / "adversary.pt").is_file()
    assert not (adversary_run / "policies" / "aircraft.pt").exists()
    assert t.env.groups == ("adversary",) and set(t.actor) == {"adversary"}
    frozen = t.env.opponents["aircraft"]
    src = Trainer(_config(), rarl_run / "probe")
    src.load_checkpoint(rarl_run / "checkpoints" / "last.pt")
    obs = torch.randn(6, src.env.core.obs_dim["aircraft"])
    with torch.no_grad():
        want = policy_net(src.actor["aircraft"]).mean(obs)
    assert torch.equal(frozen(obs), want)  # the run's aircraft, deterministic
    before = _params(frozen)
    t.run()
    assert same_tensors(_params(frozen), before)  # frozen: only the adversary learns


def test_aircraft_trains_against_several_frozen_adversaries(rarl_run: Path,
                                                            adversary_run: Path,
                                                            tmp_path) -> None:
    ckpt = rarl_run / "checkpoints" / "last.pt"  # a checkpoint file works as well as a run
    cfg = _config(mode="aircraft_vs_adversaries", opponents=[str(ckpt), str(adversary_run)],
                  adversary_share=0.5, init_from=str(rarl_run))
    t = Trainer(cfg, tmp_path / "run")
    assert t.env.groups == ("aircraft",)
    block = t.env.opponents["adversary"]
    assert isinstance(block, BlockPolicy)
    # the adversary acts in the first 2 of 4 envs, one each; envs 2-3 are masked out
    assert block.index.tolist() == [0, 1, 1, 1]
    t._set_adversary_mask("aircraft")
    assert t.env._adversary_mask.tolist() == [True, True, False, False]
    frozen = [_params(p) for p in block.policies]
    t.run()
    assert t.iteration == 1
    assert all(same_tensors(_params(p), f) for p, f in zip(block.policies, frozen, strict=True))
    assert (tmp_path / "run" / "policies" / "aircraft.pt").is_file()


def test_block_policy_drives_each_block_with_its_policy() -> None:
    def const(v):
        return lambda obs: torch.full((obs.shape[0], 2), float(v))

    block = BlockPolicy([const(1), const(2)], num_envs=5, active=4)
    out = block(torch.zeros(5, 3))
    assert out[:, 0].tolist() == [1.0, 1.0, 2.0, 2.0, 2.0]
    with pytest.raises(ValueError, match="built for 5 envs"):
        block(torch.zeros(4, 3))
    with pytest.raises(ValueError, match="active"):
        BlockPolicy([const(1)], num_envs=3, active=4)
    with pytest.raises(ValueError, match="at least one"):
        BlockPolicy([], num_envs=3)


def test_opponent_with_another_observation_layout_is_refused(rarl_run: Path, tmp_path) -> None:
    cfg = _config(mode="adversary_vs_policy", opponents=[str(rarl_run)],
                  env={"integral_channels": ["cross"], "integral_scale": [2.0]})
    with pytest.raises(ValueError, match="observes .* channels"):
        Trainer(cfg, tmp_path / "t")
    missing = _config(mode="adversary_vs_policy", opponents=[str(tmp_path / "nope")])
    with pytest.raises(FileNotFoundError, match="neither a run directory"):
        Trainer(missing, tmp_path / "u")


@pytest.mark.parametrize(("train", "match"), [
    ({"mode": "adversary_vs_policy"}, "needs train.opponents"),
    ({"mode": "aircraft_vs_adversaries"}, "needs train.opponents"),
    ({"mode": "adversary_vs_policy", "opponents": ["a", "b"]}, "one aircraft"),
    ({"mode": "stochastic", "opponents": ["a"]}, "read by the adversary_vs_policy"),
    ({"mode": "adversary_vs_policy", "opponents": ["a"], "select_best": True,
      "eval_every": 10}, "trained aircraft"),
])
def test_invalid_opponent_settings_fail_at_start_up(train, match) -> None:
    with pytest.raises(ValueError, match=match):
        _config(**train)


def test_evaluation_skips_an_adversary_vs_policy_run(rarl_run: Path, adversary_run: Path) -> None:
    from cz150_marl.evaluation.config import EvalConfig
    from cz150_marl.evaluation.pipeline import collect_controllers

    cfg = EvalConfig(runs=(str(rarl_run), str(adversary_run)), baselines=("zero",),
                     compile=False)
    controllers, _, notes = collect_controllers(cfg, torch.device("cpu"))
    assert len(controllers) == 2  # the RARL run's aircraft and the zero action
    assert any("adversary_vs_policy run" in n and str(adversary_run) in n for n in notes)


def test_validation_adversary_flies_the_learning_curve_trials(rarl_run: Path,
                                                              tmp_path) -> None:
    from cz150_marl.training.rarl import selection_score

    cfg = _config(mode="stochastic", eval_every=1, eval_trials=3, select_best=True,
                  validation_adversary=str(rarl_run))
    run = train_run(cfg, tmp_path / "run")
    row = next(csv.DictReader(open(run / "metrics.csv")))
    point = {k: float(v) for k, v in row.items() if k.startswith("eval/")}
    for k in ("eval/adv_mpe", "eval/adv_maxpe", "eval/adv_failure_rate"):
        assert k in point and point[k] == point[k]  # logged, not NaN
    assert point["eval/adv_mpe"] != point["eval/mpe"]  # other trials' outcome: Delta_C differs
    plain = {k: point[k] for k in ("eval/mpe", "eval/maxpe", "eval/failure_rate")}
    adv = (point["eval/adv_mpe"] / 3.0 + point["eval/adv_maxpe"] / 8.0
           + point["eval/adv_failure_rate"] / 0.02)
    assert point["eval/score"] == pytest.approx(selection_score(plain) + adv)
    # the learning-curve figure reads the adversarial columns and draws them (dashed)
    from cz150_marl.evaluation.curves import learning_curve_figure, load_curve

    curve = load_curve(run)
    assert curve.values["eval/adv_failure_rate"].tolist() == [point["eval/adv_failure_rate"]]
    assert learning_curve_figure([curve], tmp_path / "curves.png").stat().st_size > 0
    with pytest.raises(ValueError, match="validation_adversary"):
        _config(mode="stochastic", eval_every=0, validation_adversary=str(rarl_run))


def test_validation_adversary_leaves_the_training_unchanged(rarl_run: Path, tmp_path) -> None:
    """Loading and flying the validation adversary draws nothing from the run's seeded
    stream: the weights after two iterations equal those of the run without it."""
    weights = []
    for name, extra in (("plain", {}), ("adv", {"validation_adversary": str(rarl_run)})):
        t = Trainer(_config(mode="stochastic", n_iter=2, eval_every=1, eval_trials=2, **extra),
                    tmp_path / name)
        t.run()
        weights.append(_params(t.actor["aircraft"]))
    assert same_tensors(*weights)
