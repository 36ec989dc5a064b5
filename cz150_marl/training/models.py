"""Per-agent actor and critic networks (paper III-C: separate MLPs, 2 x 64, tanh).

SB3-parity choices (the paper trained with Stable-Baselines3 PPO defaults):

* Gaussian policy with a state-independent log standard deviation (initialised to 0), actions
  sampled *unsquashed*; the environment clips them to [-1, 1] (SB3 clips before ``env.step``
  and keeps the log-probability of the unclipped sample). The deterministic action is the mean,
  clipped to [-1, 1] by the environment.
* Orthogonal initialisation: hidden layers gain sqrt(2), policy output 0.01, value output 1,
  zero biases (SB3 ``ortho_init=True``).

Networks act on a group's (..., 1, obs_dim) observation, so the same modules work on the
native batched env and on TorchRL's ``PettingZooWrapper``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

__all__ = ["mlp", "GaussianPolicyNet", "EnsemblePolicyNet", "make_actor", "make_critic",
           "DeterministicPolicy", "save_policy", "load_policy", "policy_net_from_blob",
           "smoothness_penalty"]


def mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...] = (64, 64), out_gain: float = 1.0,
        activation: type[nn.Module] = nn.Tanh) -> nn.Sequential:
    """Tanh MLP with SB3's orthogonal initialisation."""
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        lin = nn.Linear(d, h)
        nn.init.orthogonal_(lin.weight, math.sqrt(2.0))
        nn.init.zeros_(lin.bias)
        layers += [lin, activation()]
        d = h
    out = nn.Linear(d, out_dim)
    nn.init.orthogonal_(out.weight, out_gain)
    nn.init.zeros_(out.bias)
    layers.append(out)
    return nn.Sequential(*layers)


class GaussianPolicyNet(nn.Module):
    """obs (..., obs_dim) -> (loc, scale), each (..., act_dim); scale = exp(log_std) (state-free).

    Args:
        obs_dim, act_dim: dimensions. hidden: hidden widths. log_std_init: initial log std.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64),
                 log_std_init: float = 0.0) -> None:
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.mean = mlp(obs_dim, act_dim, self.hidden, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        return loc, self.log_std.exp().expand_as(loc)


class _MeanOfMembers(nn.Module):
    def __init__(self, members: list[GaussianPolicyNet]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([m.mean(obs) for m in self.members]).mean(0)


class EnsemblePolicyNet(nn.Module):
    """The mean action of several :class:`GaussianPolicyNet` of one interface (a population's
    members, ``train.population_policy=ensemble``): ``mean(obs)`` is the average of the members'
    means, so it stands wherever a :class:`GaussianPolicyNet` is flown (evaluation, the ONNX
    export); ``scale`` is the average of the members' standard deviations.

    Args:
        members: the member nets (at least one), all with the same obs_dim, act_dim, hidden.
    """

    def __init__(self, members: list[GaussianPolicyNet]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        first = members[0]
        if any((m.obs_dim, m.act_dim, m.hidden) != (first.obs_dim, first.act_dim, first.hidden)
               for m in members):
            raise ValueError("ensemble members must share obs_dim, act_dim and hidden")
        self.obs_dim, self.act_dim, self.hidden = first.obs_dim, first.act_dim, first.hidden
        self.mean = _MeanOfMembers(members)  # owns the members (each parameter saved once)

    @property
    def members(self) -> nn.ModuleList:
        return self.mean.members

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        std = torch.stack([m.log_std.exp() for m in self.members]).mean(0)
        return loc, std.expand_as(loc)


def make_actor(group: str, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (64, 64),
               log_std_init: float = 0.0) -> ProbabilisticActor:
    """Stochastic actor reading (group, "observation") and writing (group, "action") and
    (group, "action_log_prob").
    """
    net = TensorDictModule(
        GaussianPolicyNet(obs_dim, act_dim, hidden, log_std_init),
        in_keys=[(group, "observation")],
        out_keys=[(group, "loc"), (group, "scale")],
    )
    return ProbabilisticActor(
        net,
        in_keys={"loc": (group, "loc"), "scale": (group, "scale")},
        out_keys=[(group, "action")],
        distribution_class=IndependentNormal,
        return_log_prob=True,
        log_prob_key=(group, "action_log_prob"),
    )


def make_critic(group: str, obs_dim: int, hidden: tuple[int, ...] = (64, 64),
                in_key: str = "observation") -> ValueOperator:
    """State-value critic reading (group, in_key) and writing (group, "state_value");
    ``in_key="critic_observation"`` for a privileged critic (``ppo.critic_observation``).
    """
    return ValueOperator(
        mlp(obs_dim, 1, hidden, out_gain=1.0),
        in_keys=[(group, in_key)],
        out_keys=[(group, "state_value")],
    )


class DeterministicPolicy(nn.Module):
    """Plain module obs (N, obs_dim) -> action (N, act_dim) = the actor's mean (no TorchRL).

    This is what evaluation, fixed opponents and the ONNX export use.
    """

    def __init__(self, net: GaussianPolicyNet) -> None:
        super().__init__()
        self.net = net

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net.mean(obs.to(next(self.net.parameters()).dtype))


def policy_net(actor: ProbabilisticActor) -> GaussianPolicyNet:
    """The :class:`GaussianPolicyNet` inside an actor built by :func:`make_actor`."""
    for m in actor.modules():
        if isinstance(m, GaussianPolicyNet):
            return m
    raise TypeError("actor does not contain a GaussianPolicyNet")


def smoothness_penalty(net: GaussianPolicyNet, coef: float,
                       sigma: float) -> Callable[[torch.Tensor], torch.Tensor]:
    """``ppo.smoothness``: a spatial smoothness loss on the policy's mean (CAPS, Mysore et al.
    2021): ``coef * mean ||mu(o) - mu(o + sigma * n)||^2`` over a minibatch of observations o,
    n standard normal. It penalises the policy's gain around the states it visits, the high
    gains that trade stability margin for tracking (docs/learning.md, section 4).
    """

    def penalty(obs: torch.Tensor) -> torch.Tensor:
        noisy = obs + sigma * torch.randn_like(obs)
        return coef * (net.mean(obs) - net.mean(noisy)).square().sum(-1).mean()

    return penalty


def save_policy(path: str | Path, net: GaussianPolicyNet | EnsemblePolicyNet,
                metadata: dict[str, Any]) -> None:
    """Save a policy net (or an ensemble: ``members`` says how many) with the metadata needed
    to rebuild it (atomic write).
    """
    from cz150_marl.training.checkpoint import atomic_save

    blob = {"state_dict": net.state_dict(), "obs_dim": net.obs_dim, "act_dim": net.act_dim,
            "hidden": list(net.hidden), "metadata": metadata}
    if isinstance(net, EnsemblePolicyNet):
        blob["members"] = len(net.members)
    atomic_save(blob, path)


def policy_net_from_blob(blob: dict[str, Any]) -> GaussianPolicyNet | EnsemblePolicyNet:
    """Rebuild the net of a :func:`save_policy` file's contents (KeyError / RuntimeError /
    TypeError when it is not one).
    """
    dims = (blob["obs_dim"], blob["act_dim"], tuple(blob["hidden"]))
    if blob.get("members"):
        net: nn.Module = EnsemblePolicyNet([GaussianPolicyNet(*dims)
                                            for _ in range(int(blob["members"]))])
    else:
        net = GaussianPolicyNet(*dims)
    net.load_state_dict(blob["state_dict"])
    return net


def load_policy(path: str | Path, device: str | torch.device = "cpu") -> DeterministicPolicy:
    """Load a policy saved by :func:`save_policy` as a :class:`DeterministicPolicy`.

    Raises:
        ValueError: naming the file when it is unreadable or not a saved policy.
    """
    from cz150_marl.training.checkpoint import load_file

    blob = load_file(path, device)
    try:
        net = policy_net_from_blob(blob)
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a cz150_marl policy file ({exc})") from exc
    pol = DeterministicPolicy(net.to(device))
    pol.metadata = blob.get("metadata", {})
    return pol.eval()
