"""The linear path-error penalty of the reward (``env.reward.k_path``)."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.config import RewardConfig

N = 5


def _step_with_and_without(reward: RewardConfig, seed: int) -> tuple[dict, dict]:
    """One step of N aircraft 0-8 m off the path, with ``reward`` and with the default reward,
    from the same state and actions; asserts the dynamics are the same. Returns both outputs."""
    base = EnvConfig(uncertainty="adversarial", dtype="float64")
    on, off = GameCore(base.replace(reward=reward)), GameCore(base)
    state, _ = off.fresh(torch.arange(N), torch.zeros(N, dtype=torch.long))
    state["x"] = state["x"].clone()
    state["x"][:, 0:3] += torch.linspace(-8.0, 8.0, 3 * N, dtype=torch.float64).reshape(N, 3)
    gen = torch.Generator().manual_seed(seed)
    a = 0.2 * (2 * torch.rand(N, 4, generator=gen, dtype=torch.float64) - 1)
    adv = 2 * torch.rand(N, 6, generator=gen, dtype=torch.float64) - 1
    new_on, out_on = on.step(state, a, adv)
    new_off, out_off = off.step(state, a, adv)
    torch.testing.assert_close(new_on["x"], new_off["x"])
    return out_on, out_off


@pytest.mark.parametrize("k", [-0.1, float("inf"), float("nan")])
def test_bad_weight_raises(k) -> None:
    with pytest.raises(ValueError, match="k_path"):
        RewardConfig(k_path=k)


def test_penalty_is_linear_in_the_true_path_error() -> None:
    """With k_path the tracking_position term (and so the reward) is lower by k_path times the
    true position error at k+1; the dynamics and the other terms do not change."""
    out_on, out_off = _step_with_and_without(RewardConfig(k_path=0.03), seed=2)
    assert out_on["path_error"].min() > 1.0
    torch.testing.assert_close(out_on["reward"], out_off["reward"] - 0.03 * out_on["path_error"])
    torch.testing.assert_close(out_on["reward_tracking_position"],
                               out_off["reward_tracking_position"] - 0.03 * out_on["path_error"])
    for term in ("tracking_rates", "tracking_attitude", "margin", "rate"):
        torch.testing.assert_close(out_on[f"reward_{term}"], out_off[f"reward_{term}"])


@pytest.mark.parametrize("field,value", [("k_excess", -0.1), ("k_excess", float("nan")),
                                         ("excess_from", -1.0), ("excess_from", float("inf"))])
def test_bad_excess_settings_raise(field, value) -> None:
    with pytest.raises(ValueError, match=field):
        RewardConfig(**{field: value})


def test_excess_penalty_is_quadratic_beyond_the_dead_zone() -> None:
    """With k_excess the tracking_position term is lower by k_excess max(e - e0, 0)^2 of the
    true position error e at k+1: nothing inside the dead zone, the square beyond it."""
    out_on, out_off = _step_with_and_without(RewardConfig(k_excess=0.02, excess_from=5.0),
                                             seed=3)
    e = out_on["path_error"]
    assert (e < 5.0).any() and (e > 5.0).any()  # both sides of the dead zone are exercised
    expected = 0.02 * (e - 5.0).clamp(min=0.0) ** 2
    torch.testing.assert_close(out_on["reward_tracking_position"],
                               out_off["reward_tracking_position"] - expected)
    torch.testing.assert_close(out_on["reward"], out_off["reward"] - expected)
