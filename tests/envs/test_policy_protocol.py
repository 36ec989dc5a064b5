"""The fixed-policy protocol (:mod:`cz150_marl.envs.policy`)."""

from __future__ import annotations

import torch

from cz150_marl.envs.policy import (
    ContextPolicy,
    ResettablePolicy,
    call_policy,
    clips_action,
    reset_policy,
    wants_context,
)


class _Plain:
    def __call__(self, obs):
        return torch.zeros(obs.shape[0], 4)


class _Full:
    uses_context = True
    clip_action = False

    def __init__(self):
        self.resets = []

    def __call__(self, obs, context):
        return context["x"]

    def reset(self, mask):
        self.resets.append(mask.clone())


def test_plain_callable_has_no_optional_capabilities() -> None:
    p = _Plain()
    assert not wants_context(p) and clips_action(p) and not isinstance(p, ResettablePolicy)
    assert call_policy(p, torch.ones(3, 2), {"x": torch.ones(3, 4)}).shape == (3, 4)
    reset_policy(p, torch.ones(3, dtype=torch.bool))  # no-op
    reset_policy(None, torch.ones(3, dtype=torch.bool))


def test_context_unclipped_resettable_policy() -> None:
    p = _Full()
    assert isinstance(p, ContextPolicy) and wants_context(p) and not clips_action(p)
    ctx = {"x": torch.full((2, 4), 3.0)}
    assert torch.equal(call_policy(p, torch.ones(2, 5), ctx), ctx["x"])
    reset_policy(p, torch.tensor([True, False]))
    assert len(p.resets) == 1 and p.resets[0].tolist() == [True, False]


def test_flags_set_false_count_as_absent() -> None:
    p = _Full()
    p.uses_context, p.clip_action = False, True
    assert not wants_context(p) and clips_action(p)
