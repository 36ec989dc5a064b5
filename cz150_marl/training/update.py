"""One PPO minibatch step: ClipPPOLoss, gradient-norm clipping, Adam (SB3's order of operations).

Two implementations of the same step, chosen by ``train.compile_update``:

* :func:`eager_update_step` -- ``loss.backward()``, ``clip_grad_norm_``, ``optimizer.step()``,
  ``zero_grad()``: the textbook loop.
* :func:`compiled_update_step` -- the same arithmetic as *one* ``torch.compile`` graph: the
  ClipPPOLoss forward, its gradients by ``torch.autograd.grad`` (traced with dynamo's
  ``trace_autograd_ops``), the clipping and PyTorch's functional Adam (``torch.optim.adam.adam``,
  the routine ``Adam.step`` runs) updating the parameters and the optimizer's own state tensors
  in place. With tiny networks and minibatches of 64 the cost is all per-call overhead, so one
  graph instead of a forward graph + autograd engine + optimizer calls is about twice as fast
  per minibatch (docs/benchmarks.md). The ``torch.optim.Adam`` object stays
  the source of truth: its state is initialised up front in the layout ``Adam.step`` uses, so
  checkpoints, ``load_state_dict`` and the eager path all see the same optimizer.

Both take the minibatch as the tuple of tensors listed in :data:`LOSS_KEYS` (per group) and
return ``(loss_objective, loss_critic, kl_approx, clip_fraction, grad_norm)`` as detached
scalars. ``tests/training/test_update.py`` checks that the two give the same parameters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss

__all__ = ["LOSS_KEYS", "loss_keys", "eager_update_step", "compiled_update_step",
           "init_adam_state"]

#: What ClipPPOLoss reads from a minibatch, under the group's key.
LOSS_KEYS = ("observation", "action", "action_log_prob", "advantage", "value_target",
             "state_value")

UpdateStep = Callable[..., tuple[torch.Tensor, ...]]


def loss_keys(group: str, privileged: bool = False) -> list[tuple[str, str]]:
    """The nested keys ``(group, k)`` for ``k`` in :data:`LOSS_KEYS`, and ``(group,
    "critic_observation")`` last when the critic reads it (``privileged``).
    """
    keys = [(group, k) for k in LOSS_KEYS]
    return keys + [(group, "critic_observation")] if privileged else keys


Regularizer = Callable[[torch.Tensor], torch.Tensor]


def _loss_terms(loss: ClipPPOLoss, keys: Sequence[tuple[str, str]],
                tensors: Sequence[torch.Tensor],
                regularizer: Regularizer | None = None) -> tuple[torch.Tensor, TensorDict]:
    sub = TensorDict(dict(zip(keys, tensors, strict=True)), batch_size=tensors[0].shape[:1])
    out = loss(sub)
    total = out["loss_objective"] + out["loss_critic"]
    if "loss_entropy" in out.keys():
        total = total + out["loss_entropy"]
    if regularizer is not None:  # reads the minibatch's observations (LOSS_KEYS[0])
        total = total + regularizer(tensors[0])
    return total, out


def _stats(out: TensorDict, grad_norm: torch.Tensor) -> tuple[torch.Tensor, ...]:
    return (out["loss_objective"].detach(), out["loss_critic"].detach(),
            out["kl_approx"].detach(), out["clip_fraction"].detach(), grad_norm.detach())


def _clip_parts(n: int, split: int | None) -> list[slice]:
    """The parameter slices whose gradients are clipped as one norm each."""
    if split is None:
        return [slice(0, n)]
    if not 0 < split < n:
        raise ValueError(f"clip split {split} must lie strictly inside the {n} parameters")
    return [slice(0, split), slice(split, n)]


def eager_update_step(loss: ClipPPOLoss, optim: torch.optim.Adam, group: str,
                      max_grad_norm: float, split: int | None = None,
                      regularizer: Regularizer | None = None,
                      privileged: bool = False) -> UpdateStep:
    """The minibatch step as backward + ``clip_grad_norm_`` + ``Adam.step`` (module docstring).

    ``split``: clip the first ``split`` parameters (the actor's) and the rest (the critic's)
    to ``max_grad_norm`` separately (``ppo.separate_grad_clip``); None clips all of them as one
    norm (SB3). The reported gradient norm is always the total norm before clipping.
    ``regularizer``: an extra loss term of the minibatch's observations, added to ClipPPOLoss's
    (``ppo.smoothness``: :func:`cz150_marl.training.models.smoothness_penalty`).
    ``privileged``: the minibatch also carries the critic's ``critic_observation``
    (:func:`loss_keys`).
    """
    keys = loss_keys(group, privileged)
    params = [p for grp in optim.param_groups for p in grp["params"]]
    parts = _clip_parts(len(params), split)

    def step(*tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        total, out = _loss_terms(loss, keys, tensors, regularizer)
        total.backward()
        norms = [torch.nn.utils.clip_grad_norm_(params[sl], max_grad_norm) for sl in parts]
        gn = torch.stack(norms).square().sum().sqrt()
        optim.step()
        optim.zero_grad(set_to_none=False)
        return _stats(out, gn)

    return step


def init_adam_state(optim: torch.optim.Adam) -> None:
    """Create Adam's per-parameter state now, exactly as its first ``step()`` would.

    (``step`` a float32 scalar tensor, ``exp_avg`` / ``exp_avg_sq`` zeros like the parameter.)
    Parameters that already have state (a loaded checkpoint) are left alone.
    """
    for grp in optim.param_groups:
        if grp.get("amsgrad") or grp.get("fused") or grp.get("capturable"):
            raise ValueError("compiled_update_step supports plain Adam (no amsgrad, fused, "
                             "capturable)")
        for p in grp["params"]:
            if not optim.state[p]:
                optim.state[p] = {
                    "step": torch.zeros((), dtype=torch.float32),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                }


def compiled_update_step(loss: ClipPPOLoss, optim: torch.optim.Adam, group: str,
                         max_grad_norm: float, split: int | None = None,
                         regularizer: Regularizer | None = None,
                         privileged: bool = False) -> UpdateStep:
    """The minibatch step as one compiled graph (module docstring).

    The optimizer must be a single-group ``torch.optim.Adam`` without weight decay, amsgrad,
    fused or capturable; its hyperparameters are read at compile time (changing ``lr`` later
    recompiles). Falls back to :func:`eager_update_step` if this torch lacks dynamo's
    ``trace_autograd_ops``. ``split``, ``regularizer`` and ``privileged`` as in
    :func:`eager_update_step`.
    """
    from torch.optim.adam import adam as functional_adam

    if not hasattr(torch._dynamo.config, "trace_autograd_ops"):
        return eager_update_step(loss, optim, group, max_grad_norm, split, regularizer,
                                 privileged)
    if len(optim.param_groups) != 1 or optim.param_groups[0]["weight_decay"]:
        raise ValueError("compiled_update_step needs one Adam param group, no weight decay")
    keys = loss_keys(group, privileged)
    grp = optim.param_groups[0]
    params = list(grp["params"])
    parts = _clip_parts(len(params), split)
    beta1, beta2 = grp["betas"]
    init_adam_state(optim)

    def step(*tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        total, out = _loss_terms(loss, keys, tensors, regularizer)
        grads = torch.autograd.grad(total, params)
        with torch.no_grad():
            # clip_grad_norm_'s arithmetic per part: 2-norm, coefficient max / (norm + 1e-6) <= 1
            clipped, norms = [], []
            for sl in parts:
                norm = torch.nn.utils.get_total_norm(grads[sl])
                coef = (max_grad_norm / (norm + 1e-6)).clamp(max=1.0)
                clipped += [g * coef for g in grads[sl]]
                norms.append(norm)
            gn = torch.stack(norms).square().sum().sqrt()
            grads = clipped
            state = [optim.state[p] for p in params]
            functional_adam(
                params, grads, [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                [], [s["step"] for s in state], foreach=False, capturable=False,
                differentiable=False, fused=None, has_complex=False, amsgrad=False,
                beta1=beta1, beta2=beta2, lr=grp["lr"], weight_decay=0.0, eps=grp["eps"],
                maximize=grp["maximize"],
            )
        return _stats(out, gn)

    compiled = torch.compile(step)

    def run(*tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        with torch._dynamo.config.patch(trace_autograd_ops=True):
            return compiled(*tensors)

    return run
