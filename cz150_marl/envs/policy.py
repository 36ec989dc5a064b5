"""The protocol of a fixed (not learning) policy: what the envs and the evaluation call.

A fixed policy maps a batch of observations (B, obs_dim) to actions (B, act_dim) as a tensor
(the trained :class:`~cz150_marl.training.models.DeterministicPolicy`, the UIC, the zero
action, a frozen adversary). Three optional capabilities, each its own protocol:

- :class:`ContextPolicy`: sets ``uses_context = True`` and is called ``policy(obs, context)``
  with :meth:`~cz150_marl.envs.core.GameCore.policy_context` (the raw tracking error, delta_cmd_ref,
  kappa, gamma, t, segment_start); the UIC uses it.
- :class:`UnclippedPolicy`: sets ``clip_action = False``: the env does not clip its action to
  [-1, 1], only the command limits bound it (the UIC's case).
- :class:`ResettablePolicy`: has ``reset(mask)``, called with the (B,) bool mask of the envs that
  start a new episode (a policy with internal state clears it there).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import torch

__all__ = ["FixedPolicy", "ContextPolicy", "UnclippedPolicy", "ResettablePolicy",
           "BlockPolicy", "call_policy", "clips_action", "reset_policy", "wants_context"]


@runtime_checkable
class FixedPolicy(Protocol):
    """``policy(obs)`` (B, obs_dim) -> (B, act_dim)."""

    def __call__(self, obs: torch.Tensor, /, *args: Any) -> torch.Tensor: ...


@runtime_checkable
class ContextPolicy(Protocol):
    """``policy(obs, context)`` when ``uses_context`` is true."""

    uses_context: bool

    def __call__(self, obs: torch.Tensor, context: Mapping[str, torch.Tensor], /
                 ) -> torch.Tensor: ...


@runtime_checkable
class UnclippedPolicy(Protocol):
    """An aircraft policy whose action the env leaves unclipped when ``clip_action`` is false."""

    clip_action: bool


@runtime_checkable
class ResettablePolicy(Protocol):
    """A policy with per-env internal state, cleared by ``reset(mask)`` at episode starts."""

    def reset(self, mask: torch.Tensor, /) -> None: ...


def wants_context(policy: object) -> bool:
    """Whether ``policy`` is a :class:`ContextPolicy` with ``uses_context`` set."""
    return isinstance(policy, ContextPolicy) and bool(policy.uses_context)


def call_policy(policy: FixedPolicy, obs: torch.Tensor,
                context: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """``policy(obs)``, or ``policy(obs, context)`` for a :class:`ContextPolicy`."""
    if wants_context(policy):
        return policy(obs, context)
    return policy(obs)


def clips_action(policy: object) -> bool:
    """Whether the env clips this aircraft policy's action to [-1, 1] (True unless it is an
    :class:`UnclippedPolicy` with ``clip_action = False``).
    """
    return not isinstance(policy, UnclippedPolicy) or bool(policy.clip_action)


def reset_policy(policy: object, mask: torch.Tensor) -> None:
    """``policy.reset(mask)`` for a :class:`ResettablePolicy`; nothing for None or others."""
    if isinstance(policy, ResettablePolicy):
        policy.reset(mask)


class BlockPolicy:
    """Several plain fixed policies over one batch, each driving its own block of envs.

    Env ``i < active`` is driven by policy ``i * len(policies) // active`` (equal contiguous
    blocks over the first ``active`` envs); envs from ``active`` on by the last policy (the
    trainer masks the adversary out there, ``train.adversary_share``). Every policy is
    evaluated on the whole batch and the rows picked, which for small MLPs costs less than
    splitting the batch.

    Args:
        policies: plain :class:`FixedPolicy` objects (no context, no internal state).
        num_envs: batch size B every call must have.
        active: envs shared out among the policies (default ``num_envs``).
    """

    def __init__(self, policies: list[FixedPolicy], num_envs: int,
                 active: int | None = None) -> None:
        if not policies:
            raise ValueError("BlockPolicy needs at least one policy")
        active = int(num_envs if active is None else active)
        if not 1 <= active <= num_envs:
            raise ValueError(f"active must be in [1, {num_envs}], got {active}")
        for p in policies:
            if wants_context(p) or isinstance(p, ResettablePolicy):
                raise ValueError("BlockPolicy takes plain policies only (no context, no state)")
        self.policies = list(policies)
        self.num_envs = int(num_envs)
        idx = torch.arange(self.num_envs) * len(self.policies) // active
        #: (B,) index of the policy driving each env
        self.index = idx.clamp(max=len(self.policies) - 1)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.shape[0] != self.num_envs:
            raise ValueError(f"BlockPolicy was built for {self.num_envs} envs, got a batch of "
                             f"{obs.shape[0]}")
        acts = torch.stack([torch.as_tensor(p(obs)) for p in self.policies])  # (P, B, A)
        idx = self.index.to(acts.device).view(1, -1, 1).expand(1, *acts.shape[1:])
        return acts.gather(0, idx).squeeze(0)
