"""The compiled one-graph PPO minibatch step equals the eager backward / clip / Adam loop."""

from __future__ import annotations

import pytest
import torch
from torchrl.objectives import ClipPPOLoss

from cz150_marl.training import update as update_mod
from cz150_marl.training.models import make_actor, make_critic
from cz150_marl.training.update import (
    LOSS_KEYS,
    compiled_update_step,
    eager_update_step,
    init_adam_state,
)

#: Parameter tensors of the actor (3 linear layers + log_std).
N_ACTOR = sum(1 for _ in make_actor("aircraft", 27, 4, (64, 64), 0.0).parameters())


def _setup(seed: int):
    torch.manual_seed(seed)
    actor = make_actor("aircraft", 27, 4, (64, 64), 0.0)
    critic = make_critic("aircraft", 27, (64, 64))
    loss = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_bonus=False,
                       critic_coeff=0.5, loss_critic_type="l2", normalize_advantage=True)
    loss.set_keys(action=("aircraft", "action"), sample_log_prob=("aircraft", "action_log_prob"),
                  value=("aircraft", "state_value"), advantage=("aircraft", "advantage"),
                  value_target=("aircraft", "value_target"), reward=("aircraft", "reward"),
                  done=("aircraft", "done"), terminated=("aircraft", "terminated"))
    params = list(actor.parameters()) + list(critic.parameters())
    optim = torch.optim.Adam(params, lr=3e-4, eps=1e-5)
    return loss, optim, params


def _batch(n: int, g: torch.Generator) -> list[torch.Tensor]:
    shapes = {"observation": (n, 1, 27), "action": (n, 1, 4), "action_log_prob": (n, 1),
              "advantage": (n, 1, 1), "value_target": (n, 1, 1), "state_value": (n, 1, 1)}
    out = [torch.randn(*shapes[k], generator=g) for k in LOSS_KEYS]
    out[1] = out[1].clamp(-1, 1)
    out[2] = out[2] - 3.0
    return out


def _assert_same_steps(eager, compiled, params_e, params_c, n: int) -> None:
    """n minibatch steps of both variants give the same outputs and parameters."""
    g = torch.Generator().manual_seed(1)
    for _ in range(n):
        mb = _batch(64, g)
        out_e = eager(*mb)
        out_c = compiled(*[t.clone() for t in mb])
        for a, b in zip(out_c, out_e, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
        for p, q in zip(params_c, params_e, strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


@pytest.mark.slow  # compiles
def test_compiled_update_step_matches_eager() -> None:
    loss_e, optim_e, params_e = _setup(0)
    loss_c, optim_c, params_c = _setup(0)
    eager = eager_update_step(loss_e, optim_e, "aircraft", 0.5)
    compiled = compiled_update_step(loss_c, optim_c, "aircraft", 0.5)
    _assert_same_steps(eager, compiled, params_e, params_c, 4)
    # the optimizer state is Adam's own: identical layout and values
    for p, q in zip(params_c, params_e, strict=True):
        sc, se = optim_c.state[p], optim_e.state[q]
        assert sc.keys() == se.keys() and float(sc["step"]) == float(se["step"]) == 4.0
        torch.testing.assert_close(sc["exp_avg_sq"], se["exp_avg_sq"], rtol=1e-4, atol=1e-9)


def test_init_adam_state_matches_adams_lazy_init() -> None:
    _, optim_a, params_a = _setup(0)
    _, optim_b, params_b = _setup(0)
    init_adam_state(optim_a)
    for p in params_b:
        p.grad = torch.zeros_like(p)
    optim_b.step()  # zero gradient: state created, parameters unchanged
    for p, q in zip(params_a, params_b, strict=True):
        sa, sb = optim_a.state[p], optim_b.state[q]
        assert sa.keys() == sb.keys()
        assert sa["step"].dtype == sb["step"].dtype and sa["step"].shape == sb["step"].shape
        assert sa["exp_avg"].shape == sb["exp_avg"].shape


@pytest.mark.slow  # compiles
def test_compiled_options_match_eager_options() -> None:
    """The optional parts of the step, in one compile: ppo.separate_grad_clip (actor and critic
    clipped to the norm each) and a regularizer (ppo.smoothness's slot; here a deterministic
    stand-in of the policy mean, so both paths see the same numbers).
    """
    from cz150_marl.training.models import policy_net

    loss_e, optim_e, params_e = _setup(0)
    loss_c, optim_c, params_c = _setup(0)
    split = N_ACTOR  # the actor's parameters come first in the optimizer

    def reg(loss):
        net = policy_net(loss.actor_network)
        return lambda obs: 3.0 * net.mean(obs).square().mean()

    eager = eager_update_step(loss_e, optim_e, "aircraft", 0.5, split, reg(loss_e))
    compiled = compiled_update_step(loss_c, optim_c, "aircraft", 0.5, split, reg(loss_c))
    _assert_same_steps(eager, compiled, params_e, params_c, 3)


def test_split_clip_parts_and_reported_norm() -> None:
    """The reported norm is the total pre-clip norm; a split must lie inside the parameters."""
    loss, optim, params = _setup(0)
    n_actor = N_ACTOR
    mb = _batch(64, torch.Generator().manual_seed(2))
    mb[4] = mb[4] * 100.0  # large value targets: the critic's gradient dominates one norm
    total, _ = update_mod._loss_terms(loss, update_mod.loss_keys("aircraft"), mb)
    grads = torch.autograd.grad(total, params)
    actor_norm = torch.nn.utils.get_total_norm(grads[:n_actor])
    critic_norm = torch.nn.utils.get_total_norm(grads[n_actor:])
    assert critic_norm > 10 * actor_norm  # the situation the option is for
    loss2, optim2, _ = _setup(0)
    out = eager_update_step(loss2, optim2, "aircraft", 0.5, n_actor)(*[t.clone() for t in mb])
    torch.testing.assert_close(out[4], torch.hypot(actor_norm, critic_norm), rtol=1e-4, atol=0)
    assert update_mod._clip_parts(10, None) == [slice(0, 10)]
    assert update_mod._clip_parts(10, 4) == [slice(0, 4), slice(4, 10)]
    with pytest.raises(ValueError, match="split"):
        eager_update_step(loss, optim, "aircraft", 0.5, len(params))
