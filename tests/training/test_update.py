"""The compiled one-graph PPO minibatch step equals the eager backward / clip / Adam loop."""

from __future__ import annotations

import torch
from torchrl.objectives import ClipPPOLoss

from cz150_marl.training.models import make_actor, make_critic
from cz150_marl.training.update import (
    LOSS_KEYS,
    compiled_update_step,
    eager_update_step,
    init_adam_state,
)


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


def test_compiled_update_step_matches_eager() -> None:
    loss_e, optim_e, params_e = _setup(0)
    loss_c, optim_c, params_c = _setup(0)
    eager = eager_update_step(loss_e, optim_e, "aircraft", 0.5)
    compiled = compiled_update_step(loss_c, optim_c, "aircraft", 0.5)
    g = torch.Generator().manual_seed(1)
    for _ in range(4):
        mb = _batch(64, g)
        out_e = eager(*mb)
        out_c = compiled(*[t.clone() for t in mb])
        for a, b in zip(out_c, out_e, strict=True):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
        for p, q in zip(params_c, params_e, strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)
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
