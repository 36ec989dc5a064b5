"""Each trained policy is evaluated with the observation it was trained on, in the same world.

A run trained with other observation options (filtered errors, softsign, the paper's layout)
flies the evaluation's world in a core with its own observation; the trials keep their common
random numbers, and the evaluation adversary sees what it sees against every other controller.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import yaml

from cz150_marl.envs.config import INTERFACE_FIELDS, EnvConfig
from cz150_marl.evaluation.policies import ZeroPolicy
from cz150_marl.evaluation.trials import AdversaryView, make_core, run_trials, trial_seeds

pytestmark = pytest.mark.slow  # builds several cores and flies trials (10-20 s each)

RECIPE = dict(integral_channels=("V_r", "cross", "down"), integral_scale=(2.0, 2.0, 2.0),
              obs_squash="softsign")
N = 6


class _RandomAdversary(torch.nn.Module):
    """A fixed random 19 -> 6 tanh net: reacts to its observation, so any change shows."""

    def __init__(self) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(3)
        self.w1 = torch.randn(19, 32, generator=g)
        self.w2 = torch.randn(32, 6, generator=g) * 0.5

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(torch.tanh(obs @ self.w1.to(obs.dtype)) @ self.w2.to(obs.dtype))


def _same(a: dict, b: dict) -> None:
    for k, v in a.items():
        if isinstance(v, torch.Tensor):
            assert torch.equal(v, b[k]), k
        elif isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, b[k], err_msg=k)


def test_observation_fields_are_not_the_world() -> None:
    base = EnvConfig()
    trained = EnvConfig(observation="paper", disturbances=dataclasses.replace(
        base.disturbances, wind=False), action_half_range=(0.4, 0.55, 0.55, 60.0), **RECIPE)
    seen = base.with_interface_of(trained)
    assert seen.interface_key() == trained.interface_key()
    assert seen.action_half_range == (0.4, 0.55, 0.55, 60.0)  # the policy's action map
    assert seen.disturbances == base.disturbances  # the world stays the evaluation's
    assert {f.name for f in dataclasses.fields(EnvConfig)} >= set(INTERFACE_FIELDS)


@pytest.mark.parametrize("condition", ["stochastic", "adversarial"])
def test_other_observation_same_trials_same_adversary(condition) -> None:
    """The zero-action controller flown in a core with the recipe's observation gives the same
    trials as in the evaluation env's core; under the adversary, the AdversaryView keeps the
    adversary's actions those of the evaluation env (and in that env it changes nothing)."""
    base = make_core(EnvConfig(), condition)
    other = make_core(EnvConfig().with_interface_of(EnvConfig(**RECIPE)), condition)
    assert other.obs_dim["aircraft"] == base.obs_dim["aircraft"] + 3
    seeds = trial_seeds(N, 5000)
    adv = _RandomAdversary() if condition == "adversarial" else None
    ref = run_trials(base, ZeroPolicy(), seeds, adversary=adv, batch_size=N)
    viewed = run_trials(other, ZeroPolicy(), seeds,
                        adversary=None if adv is None else AdversaryView(adv, base),
                        batch_size=N)
    _same(ref, viewed)
    if adv is not None:
        same_env = run_trials(base, ZeroPolicy(), seeds, adversary=AdversaryView(adv, base),
                              batch_size=N)
        _same(ref, same_env)
        plain = run_trials(other, ZeroPolicy(), seeds, adversary=adv, batch_size=N)
        assert not np.array_equal(np.asarray(plain["mpe"]), np.asarray(ref["mpe"]))


def test_evaluate_a_run_with_its_own_observation(tmp_path) -> None:
    """evaluate.py's pipeline flies a run trained with the recipe's observation (33 channels)
    and a wider action map beside the zero baseline, in both conditions, with the example
    episode."""
    from cz150_marl.evaluation.config import eval_config_from_dict
    from cz150_marl.evaluation.pipeline import evaluate
    from cz150_marl.training.config import LoggingConfig, PPOConfig, RunConfig, TrainConfig
    from cz150_marl.training.rarl import Trainer

    run = tmp_path / "run"
    from cz150_marl.envs.config import RewardConfig

    cfg = RunConfig(env=EnvConfig(reward=RewardConfig(termination_penalty=50.0),
                                  action_half_range=(0.4, 0.55, 0.55, 60.0), **RECIPE),
                    train=TrainConfig(n_iter=1, n_envs=4, compile_env=False,
                                      compile_update=False, compile_policy=False, eval_every=0),
                    ppo=PPOConfig(n_steps=16, minibatch_size=16, n_epochs=1),
                    logging=LoggingConfig(csv=True, tensorboard=False, progress=False))
    Trainer(cfg, run).run()
    (run / "config.yaml").write_text(yaml.safe_dump(json.loads(json.dumps(cfg.to_dict()))))
    ecfg = eval_config_from_dict({
        "runs": [str(run)], "baselines": ["zero"], "n_trials": 4, "batch_size": 4,
        "compile": False, "progress": False, "figures": False,
        "adversary": {"run": str(run)}})
    record = evaluate(ecfg, tmp_path / "eval")
    import csv

    with open(tmp_path / "eval" / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 4
    assert {(r["kind"], r["condition"]) for r in rows} == {
        (k, c) for k in ("rl", "zero") for c in ("stochastic", "adversarial")}
    assert len(record["example"]["controllers"]) >= 1
    # the observation, the action map and the reward are not the world: no "other env
    # settings" warning
    assert not [w for w in record["warnings"] if "env settings" in w]
