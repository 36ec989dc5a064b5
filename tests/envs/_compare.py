"""Shared helpers of the env tests: the PettingZoo env and env 0 of the native TorchRL env
observe the same (:func:`aircraft_observations_match`); a state placed on the reference path
(:func:`state_on_path`)."""

from __future__ import annotations

import torch

from cz150_marl.envs.pettingzoo_env import parallel_env
from cz150_marl.envs.torchrl_env import make_torchrl_env
from cz150_marl.physics import state as S


def state_on_path(core, s: torch.Tensor, offset: float = 0.0) -> dict[str, torch.Tensor]:
    """Every pattern's fresh state of ``core`` moved onto its reference point at arc length s
    (P,), heading along the path, its position shifted by ``offset`` metres on every axis."""
    n = core.n_patterns
    state, _ = core.fresh(torch.arange(n), torch.zeros(n, dtype=torch.long), torch.arange(n))
    state = dict(state)
    ref = core.bank.lookup(state["pattern"], s)
    x = state["x"].clone()
    x[:, S.POS] = ref.position + offset
    x[:, S.EULER.stop - 1] = ref.psi
    state["x"], state["s"] = x, s.clone()
    return state


def aircraft_observations_match(options: dict, seed: int, action: float, max_steps: int,
                                obs_dim: int | None = None) -> int:
    """Step both envs (uncertainty without an adversary) with a constant aircraft action and
    assert the aircraft observations are equal at reset and every step, until env 0's first
    episode ends or ``max_steps``; returns the number of steps taken."""
    env = make_torchrl_env(2, seed=seed, **options)
    td = env.reset()
    pz = parallel_env(fast=False, **options)
    obs, _ = pz.reset(seed=seed)
    if obs_dim is not None:
        assert obs["aircraft"].shape == (obs_dim,)
    assert torch.equal(torch.from_numpy(obs["aircraft"]), td["aircraft", "observation"][0, 0])
    steps = 0
    for _ in range(max_steps):
        steps += 1
        td["aircraft", "action"] = torch.full((2, 1, 4), action)
        out, td = env.step_and_maybe_reset(td)
        obs, _, term, trunc, _ = pz.step({"aircraft": torch.full((4,), action).numpy()})
        assert torch.equal(torch.from_numpy(obs["aircraft"]),
                           out["next", "aircraft", "observation"][0, 0])
        if term["aircraft"] or trunc["aircraft"]:
            break
    return steps
