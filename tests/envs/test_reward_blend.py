"""The blended reference of the reward (``env.reward.blend_length``): the reward's rate and
roll / pitch references pass linearly from one segment's trim to the next across each
boundary; the observation, and so the aircraft interface, keep the paper's stepped reference."""

from __future__ import annotations

import pytest
import torch
from _compare import state_on_path

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.config import RewardConfig
from cz150_marl.paths import PathBank

BLEND = 30.0


@pytest.fixture(scope="module")
def bank() -> PathBank:
    return PathBank(dtype=torch.float64)


def _at(bank: PathBank, s: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(blended state, lookup state) of every pattern at arc lengths s (P,)."""
    p = torch.arange(len(bank))
    return bank.blended_state(p, s, BLEND), bank.lookup(p, s).state


def test_blended_state_is_the_trim_away_from_boundaries_and_linear_across(bank) -> None:
    starts, lengths = bank.seg_starts, bank.lengths
    trims = bank.seg_state
    p = torch.arange(len(bank))
    for k in range(1, starts.shape[1]):
        b = starts[:, k]
        before, after = trims[p, k - 1], trims[p, k]
        # farther than BLEND / 2 from the boundary: the segment's own trim
        for off in (-BLEND / 2 - 0.5, BLEND / 2 + 0.5):
            blended, own = _at(bank, b + off)
            torch.testing.assert_close(blended, own)
        # at the boundary half of each, a quarter of the way in 3/4 : 1/4
        blended, _ = _at(bank, b)
        torch.testing.assert_close(blended, 0.5 * (before + after))
        blended, _ = _at(bank, b - BLEND / 4)
        torch.testing.assert_close(blended, 0.75 * before + 0.25 * after)
        blended, _ = _at(bank, b + BLEND / 4)
        torch.testing.assert_close(blended, 0.25 * before + 0.75 * after)
        # continuous where lookup steps
        lo, _ = _at(bank, b - 1e-6)
        hi, _ = _at(bank, b + 1e-6)
        assert (hi - lo).abs().max() < 1e-4  # slope * 2e-6 m; lookup jumps by O(1)
    # the first lap starts on S1's trim; the closed loop's T2 -> S1 boundary is blended
    torch.testing.assert_close(_at(bank, torch.zeros(len(bank), dtype=torch.float64))[0],
                               trims[:, 0])
    torch.testing.assert_close(_at(bank, lengths)[0], 0.5 * (trims[:, -1] + trims[:, 0]))


def test_bad_blend_raises_and_the_interface_is_unchanged() -> None:
    with pytest.raises(ValueError, match="blend_length must be non-negative"):
        RewardConfig(blend_length=-1.0)
    with pytest.raises(ValueError, match="blend_length must be at most the shortest segment"):
        GameCore(EnvConfig(reward=RewardConfig(blend_length=150.0)))
    blended = EnvConfig(reward=RewardConfig(blend_length=BLEND))
    assert blended.interface_key() == EnvConfig().interface_key()


def test_reward_pays_the_blended_reference_and_the_observation_keeps_the_step() -> None:
    opts = dict(uncertainty="stochastic", dtype="float64")
    on = GameCore(EnvConfig(reward=RewardConfig(blend_length=BLEND), **opts))
    off = GameCore(EnvConfig(**opts))
    a = torch.full((on.n_patterns, 4), 0.05, dtype=torch.float64)
    rc = on.cfg.reward
    # just before the S1 -> T1 boundary: the attitude and rate terms pay about the blend
    state = state_on_path(on, on.bank.seg_starts[:, 1] - 3.0)
    new, out_on = on.step(state, a)
    new_off, out_off = off.step(state, a)
    err, _, ref = on._errors(new, noisy=False)
    own, _ = on.blended_reference(err, new, ref)
    torch.testing.assert_close(out_on["reward_tracking_attitude"],
                               (rc.k1_attitude * torch.exp(-rc.k2_attitude * own[:, 4:7].abs())
                                ).sum(-1))
    torch.testing.assert_close(out_on["reward_tracking_rates"],
                               (rc.k1_rates * torch.exp(-rc.k2_rates * own[:, 0:3].abs())).sum(-1))
    assert not torch.allclose(out_on["reward_tracking_attitude"],
                              out_off["reward_tracking_attitude"])
    for key in ("reward_tracking_position", "reward_tracking_airspeed"):
        torch.testing.assert_close(out_on[key], out_off[key])
    # the world and the observation are the paper's either way
    torch.testing.assert_close(new["x"], new_off["x"])
    torch.testing.assert_close(out_on["aircraft"], out_off["aircraft"])
    # in the middle of a segment the reward is the paper's
    state = state_on_path(on, on.bank.seg_starts[:, 1] + 60.0)
    _, out_on = on.step(state, a)
    _, out_off = off.step(state, a)
    torch.testing.assert_close(out_on["reward"], out_off["reward"])
