"""``ppo.smoothness``: the CAPS spatial smoothness loss and its place in the PPO update."""

from __future__ import annotations

import pytest
import torch
from test_update import N_ACTOR, _batch, _setup

from cz150_marl.training.config import PPOConfig, RunConfig
from cz150_marl.training.models import GaussianPolicyNet, policy_net, smoothness_penalty
from cz150_marl.training.update import eager_update_step


def test_penalty_of_a_linear_policy_is_its_gain() -> None:
    """For mu(o) = W o + b, E ||W sigma n||^2 = sigma^2 ||W||_F^2."""
    torch.manual_seed(0)
    net = GaussianPolicyNet(6, 3, hidden=())
    sigma, coef = 0.1, 2.0
    w = net.mean[0].weight
    with torch.no_grad():
        w.copy_(torch.randn_like(w))
    pen = smoothness_penalty(net, coef, sigma)(torch.randn(200_000, 6))
    expect = coef * sigma**2 * w.square().sum()
    torch.testing.assert_close(pen, expect.detach(), rtol=0.02, atol=0.0)


def test_penalty_is_zero_for_a_constant_policy() -> None:
    net = GaussianPolicyNet(5, 2, hidden=(8,))
    with torch.no_grad():
        for p in net.mean.parameters():
            p.zero_()
    assert smoothness_penalty(net, 1.0, 0.05)(torch.randn(64, 5)).item() == 0.0


def test_update_with_smoothness_moves_only_the_policy_mean() -> None:
    """Adam is elementwise: the extra term changes the mean net's step, nothing else."""
    runs = []
    for reg in (False, True):
        loss, optim, params = _setup(0)
        net = policy_net(loss.actor_network)
        step = eager_update_step(loss, optim, "aircraft", 0.5, split=N_ACTOR,
                                 regularizer=smoothness_penalty(net, 5.0, 0.1) if reg else None)
        g = torch.Generator().manual_seed(1)
        for _ in range(3):
            step(*_batch(64, g))
        runs.append([p.detach().clone() for p in params])
    names = [n for n, _ in _setup(0)[0].actor_network.named_parameters()]
    for k, (a, b) in enumerate(zip(*runs, strict=True)):
        if k < N_ACTOR and "log_std" not in names[k]:
            assert not torch.equal(a, b), names[k]
        else:
            torch.testing.assert_close(a, b)  # log_std and the critic


@pytest.mark.parametrize("field,value", [("smoothness", -0.1), ("smoothness_sigma", 0.0),
                                         ("smoothness_sigma", float("nan"))])
def test_bad_smoothness_config_is_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"ppo.{field}"):
        RunConfig(ppo=PPOConfig(**{field: value}))
