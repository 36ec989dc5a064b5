"""Counter-based draws: a wide uniform block reproduces the per-channel normal draws."""

from __future__ import annotations

import torch

from cz150_marl import rng


def test_box_muller_of_a_wide_block_equals_normal() -> None:
    key = rng.episode_key(torch.arange(6), torch.arange(6) % 2)
    step = torch.full_like(key, -1)
    wide = rng.uniform(key, step, 100, 40)
    assert torch.equal(rng.box_muller(wide[:, 8:32]), rng.normal(key, step, 108, 12))
    assert torch.equal(wide[:, 3:5], rng.uniform(key, step, 103, 2))
