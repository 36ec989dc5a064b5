"""The private TorchRL fast path (:mod:`cz150_marl.envs._torchrl_fast`) against the generic one."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from cz150_marl.envs._torchrl_fast import new_tensordict
from cz150_marl.envs.torchrl_env import make_torchrl_env


def test_new_tensordict_equals_the_public_constructor() -> None:
    data = {"a": torch.zeros(3, 2), "b": {"c": torch.ones(3, 1, dtype=torch.bool)}}
    fast = new_tensordict({"a": data["a"], "b": new_tensordict(dict(data["b"]),
                                                                 batch_size=(3,))},
                          batch_size=(3,))
    public = TensorDict(data, batch_size=(3,))
    assert fast.batch_size == public.batch_size
    assert set(fast.keys(True, True)) == set(public.keys(True, True))
    for k in public.keys(True, True):
        assert torch.equal(fast[k], public[k])


@pytest.mark.slow
def test_fast_step_and_maybe_reset_equals_torchrl_generic_path() -> None:
    """The env's one-pass step-and-reset gives what EnvBase's generic partial reset gives."""
    from torchrl.envs import EnvBase

    fast = make_torchrl_env(num_envs=6, uncertainty="adversarial", seed=3)
    slow = make_torchrl_env(num_envs=6, uncertainty="adversarial", seed=3)
    g = torch.Generator().manual_seed(0)
    td_f, td_s = fast.reset(), slow.reset()
    resets = 0
    for _ in range(60):
        act = {"aircraft": 2 * torch.rand(6, 1, 4, generator=g) - 1,
               "adversary": 2 * torch.rand(6, 1, 6, generator=g) - 1}
        for grp, a in act.items():
            td_f[grp, "action"] = a
            td_s[grp, "action"] = a.clone()
        out_f, td_f = fast.step_and_maybe_reset(td_f)
        out_s, td_s = EnvBase._step_and_maybe_reset(slow, td_s)
        resets += int(out_f["next", "done"].sum())
        assert set(td_f.keys(True, True)) == set(td_s.keys(True, True))
        for key in td_s.keys(True, True):
            if key[-1] == "action":  # the last action, overwritten by the policy next step
                continue  # (the generic path zeroes it where an env was reset)
            assert torch.equal(td_f[key], td_s[key]), key
        for key in out_s["next"].keys(True, True):
            assert torch.equal(out_f["next", key], out_s["next", key]), key
    assert resets > 0  # the comparison covered partial resets
