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

__all__ = ["mlp", "GaussianPolicyNet", "EnsemblePolicyNet", "MirrorPolicyNet", "ensemble_of",
           "make_actor", "make_critic",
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


class _MirrorAverage(nn.Module):
    def __init__(self, base: nn.Module, obs_sign: torch.Tensor, obs_offset: torch.Tensor,
                 act_sign: torch.Tensor) -> None:
        super().__init__()
        self.base = base
        self.register_buffer("obs_sign", obs_sign)
        self.register_buffer("obs_offset", obs_offset)
        self.register_buffer("act_sign", act_sign)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mirrored = (obs * self.obs_sign + self.obs_offset).clamp(-1.0, 1.0)
        return 0.5 * (self.base.mean(obs) + self.act_sign * self.base.mean(mirrored))


class MirrorPolicyNet(nn.Module):
    """The mirror-averaged policy of a net (``train.mirror_policy``; evaluate.py
    ``mirror=true``): ``mean(o) = (mu(o) + A mu(M o)) / 2``, where ``M`` is the left-right
    mirror of the scaled observation (``M o = sign * o + offset``,
    :func:`cz150_marl.envs.channels.mirror_map`, clipped to [-1, 1] as the env clips) and
    ``A`` the mirror of the action (aileron and rudder flip,
    :data:`~cz150_marl.envs.channels.ACTION_MIRROR`). The aircraft is (nearly) symmetric
    about its plane of symmetry, so the mirrored answer to the mirrored situation is a second
    opinion on the same situation; averaging the two is an ensemble of two that costs one
    network (docs/modelling.md, "The mirror-averaged policy"). Like :class:`EnsemblePolicyNet`
    it stands wherever a :class:`GaussianPolicyNet` is flown; ``scale`` is the base net's.

    Args:
        base: a :class:`GaussianPolicyNet` or :class:`EnsemblePolicyNet`.
        obs_sign, obs_offset: the observation mirror (obs_dim each). act_sign: the action
            mirror (act_dim).
    """

    def __init__(self, base: nn.Module, obs_sign: Any, obs_offset: Any, act_sign: Any) -> None:
        super().__init__()
        if isinstance(base, MirrorPolicyNet):
            raise ValueError("the net is mirror-averaged already")
        self.obs_dim, self.act_dim, self.hidden = base.obs_dim, base.act_dim, base.hidden
        ref = next(base.parameters())
        vectors = [torch.as_tensor(v, dtype=ref.dtype, device=ref.device).reshape(-1)
                   for v in (obs_sign, obs_offset, act_sign)]
        if vectors[0].numel() != self.obs_dim or vectors[1].numel() != self.obs_dim:
            raise ValueError(f"the observation mirror needs {self.obs_dim} entries, got "
                             f"{vectors[0].numel()} signs and {vectors[1].numel()} offsets")
        if vectors[2].numel() != self.act_dim:
            raise ValueError(f"the action mirror needs {self.act_dim} entries, got "
                             f"{vectors[2].numel()}")
        self.mean = _MirrorAverage(base, *vectors)  # owns the base (each parameter saved once)

    @property
    def base(self) -> nn.Module:
        """The net that is mirror-averaged."""
        return self.mean.base

    @property
    def members(self) -> nn.ModuleList | None:
        """The base ensemble's members (None for a single net)."""
        return getattr(self.base, "members", None)

    @classmethod
    def for_env(cls, base: nn.Module, env: Any, aircraft: Any) -> MirrorPolicyNet:
        """The mirror-averaged ``base`` for the aircraft observation of an
        :class:`~cz150_marl.envs.config.EnvConfig` (its channels) and the command limits of
        :class:`~cz150_marl.aircraft.AircraftParams` ``aircraft``.
        """
        from cz150_marl.envs.channels import ACTION_MIRROR, mirror_map
        from cz150_marl.physics.actuators import command_limits

        lo, hi = command_limits(aircraft)
        sign, offset = mirror_map(tuple(env.aircraft_obs_names), (0.5 * (lo + hi)).tolist(),
                                  (0.5 * (hi - lo)).tolist())
        return cls(base, sign, offset, ACTION_MIRROR)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        _, std = self.base(obs)
        return loc, std


def ensemble_of(nets: list[nn.Module]) -> EnsemblePolicyNet | MirrorPolicyNet:
    """One policy net flying the mean action of ``nets`` (plain nets, ensembles, whose members
    it takes over, or mirror-averaged nets): with mirror-averaged nets one mirror around the
    ensemble of their trained nets, which is exactly the mean of their averages (the average
    is linear in the action).

    Raises:
        ValueError: some nets are mirror-averaged and some not.
    """
    mirrored = [n for n in nets if isinstance(n, MirrorPolicyNet)]
    if mirrored and len(mirrored) != len(nets):
        raise ValueError("mirror-averaged (train.mirror_policy) and plain nets cannot be one "
                         "ensemble: give the mirror-averaged members' trained nets "
                         "(RUN@last or RUN@iter_XXXX) or only mirror-averaged members")
    members: list[GaussianPolicyNet] = []
    for n in nets:
        base = n.base if isinstance(n, MirrorPolicyNet) else n
        members += list(base.members) if isinstance(base, EnsemblePolicyNet) else [base]
    ensemble = EnsemblePolicyNet(members)
    if not mirrored:
        return ensemble
    m = mirrored[0].mean
    return MirrorPolicyNet(ensemble, m.obs_sign, m.obs_offset, m.act_sign)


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


def save_policy(path: str | Path, net: GaussianPolicyNet | EnsemblePolicyNet | MirrorPolicyNet,
                metadata: dict[str, Any]) -> None:
    """Save a policy net (or an ensemble: ``members`` says how many; mirror-averaged:
    ``mirror``) with the metadata needed to rebuild it (atomic write).
    """
    from cz150_marl.training.checkpoint import atomic_save

    blob = {"state_dict": net.state_dict(), "obs_dim": net.obs_dim, "act_dim": net.act_dim,
            "hidden": list(net.hidden), "metadata": metadata}
    base = net.base if isinstance(net, MirrorPolicyNet) else net
    if isinstance(base, EnsemblePolicyNet):
        blob["members"] = len(base.members)
    if isinstance(net, MirrorPolicyNet):
        blob["mirror"] = True
    atomic_save(blob, path)


def policy_net_from_blob(blob: dict[str, Any]
                         ) -> GaussianPolicyNet | EnsemblePolicyNet | MirrorPolicyNet:
    """Rebuild the net of a :func:`save_policy` file's contents (KeyError / RuntimeError /
    TypeError when it is not one).
    """
    dims = (blob["obs_dim"], blob["act_dim"], tuple(blob["hidden"]))
    if blob.get("members"):
        net: nn.Module = EnsemblePolicyNet([GaussianPolicyNet(*dims)
                                            for _ in range(int(blob["members"]))])
    else:
        net = GaussianPolicyNet(*dims)
    if blob.get("mirror"):
        net = MirrorPolicyNet(net, torch.ones(dims[0]), torch.zeros(dims[0]),
                              torch.ones(dims[1]))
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
