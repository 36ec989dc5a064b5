"""The TorchRL / tensordict private API the native env's hot path relies on, in one place.

Two shortcuts make :class:`~cz150_marl.envs.torchrl_env.Cz150TorchRLEnv` cost less than its
physics at 1024 envs; both use names that are not public API and may change in a minor release
(pyproject caps torchrl and tensordict below their next minor version):

- :func:`new_tensordict`: ``TensorDict._new_unsafe``, which builds a TensorDict without per-entry
  validation (the env builds every entry with the right shape, dtype and device itself); falls
  back to the public constructor where it does not exist.
- :func:`step_and_maybe_reset`: the env's override of ``EnvBase._step_and_maybe_reset``: step,
  then restart only the finished sub-envs in one pass, using ``EnvBase._step_mdp`` and
  ``EnvBase._assert_tensordict_shape``, instead of TorchRL's generic partial-reset path (a
  ``_reset`` mask, a reset call and a masked ``where`` over the whole TensorDict).

``tests/envs/test_torchrl_fast.py`` checks both against TorchRL's generic path, step for step.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["new_tensordict", "step_and_maybe_reset"]

#: ``TensorDict(...)`` without validation of the entries (private ``_new_unsafe``).
new_tensordict: Callable[..., TensorDict] = getattr(TensorDict, "_new_unsafe", TensorDict)


def step_and_maybe_reset(env: EnvBase, tensordict: TensorDictBase,
                         reset_envs: Callable[[torch.Tensor], TensorDictBase]
                         ) -> tuple[TensorDictBase, TensorDictBase]:
    """What ``EnvBase.step_and_maybe_reset`` gives, in one pass.

    Args:
        env: the env (its ``_step`` must return a complete ``"next"`` TensorDict).
        tensordict: the root with the actions.
        reset_envs: ``mask (N,) -> root TensorDict`` for all N envs with fresh episodes where
            ``mask`` is set and the last outputs elsewhere.

    Returns:
        ``(tensordict with the step under "next", root of the next step)``. Inputs carrying
        ``"_step"`` or a preset ``"next"`` take TorchRL's generic path.
    """
    if tensordict.device != env.device:
        tensordict = tensordict.to(env.device)
    if "_step" in tensordict.keys() or "next" in tensordict.keys():
        return EnvBase._step_and_maybe_reset(env, tensordict)
    env._assert_tensordict_shape(tensordict)
    tensordict.set("next", env._step(tensordict))  # complete: no _step_proc_data needed
    root = env._step_mdp(tensordict)
    done = tensordict.get(("next", "done")).reshape(-1)
    if bool(done.any()):
        root.update(reset_envs(done))
    return tensordict, root
