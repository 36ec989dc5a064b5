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
           "call_policy", "clips_action", "reset_policy", "wants_context"]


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
