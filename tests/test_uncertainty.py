"""Delta_C process (SPEC 6): amplitude and rate bounds hold for any action sequence."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.uncertainty import MODES, UncertaintyProcess

BOUNDS = AircraftParams().uncertainty
F64 = torch.float64


def _actions(kind: str, steps: int, batch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    if kind == "uniform":
        return torch.rand(steps, batch, 6, generator=g, dtype=F64) * 2 - 1
    if kind == "extreme":  # far outside [-1, 1], bang-bang with random signs, plus inf
        a = torch.sign(torch.randn(steps, batch, 6, generator=g, dtype=F64)) * 1e6
        a[::7] = float("inf")
        a[3::7] = -float("inf")
        return a
    if kind == "saturate_up":
        return torch.full((steps, batch, 6), 5.0, dtype=F64)
    raise ValueError(kind)


@pytest.mark.parametrize("kind", ["uniform", "extreme", "saturate_up"])
def test_delta_c_stays_in_box_and_rate_bounds(kind: str) -> None:
    proc = UncertaintyProcess(BOUNDS, "adversarial", dtype=F64)
    acts = _actions(kind, 400, 64)
    d = torch.zeros(64, 6, dtype=F64)
    lo, hi = proc.delta_min, proc.delta_max
    tol = 1e-12
    for a in acts:
        new = proc.step(d, a)
        assert torch.isfinite(new).all()
        assert (new >= lo - tol).all() and (new <= hi + tol).all()
        change = new - d
        assert (change >= proc.rate_min - tol).all() and (change <= proc.rate_max + tol).all()
        d = new
    if kind == "saturate_up":  # a constant push reaches the upper bound (the box is reachable)
        torch.testing.assert_close(d, hi.expand_as(d))


def test_rate_map_is_affine_onto_the_rate_box() -> None:
    proc = UncertaintyProcess(BOUNDS, dtype=F64)
    torch.testing.assert_close(proc.rate(-torch.ones(6, dtype=F64)), proc.rate_min)
    torch.testing.assert_close(proc.rate(torch.ones(6, dtype=F64)), proc.rate_max)
    torch.testing.assert_close(proc.rate(torch.zeros(6, dtype=F64)),
                               0.5 * (proc.rate_min + proc.rate_max))


def test_none_mode_keeps_zero_and_bad_mode_raises() -> None:
    proc = UncertaintyProcess(BOUNDS, "none", dtype=F64)
    assert (proc.step(torch.ones(3, 6, dtype=F64), torch.ones(3, 6, dtype=F64)) == 0).all()
    with pytest.raises(ValueError, match="uncertainty mode"):
        UncertaintyProcess(BOUNDS, "bogus")
    assert set(MODES) == {"adversarial", "stochastic", "none"}


@pytest.mark.parametrize("mode", ["adversarial", "stochastic"])
def test_game_core_delta_c_respects_bounds_in_both_modes(mode: str) -> None:
    """Through the game core: the stochastic draws and adversarial (extreme) actions."""
    cfg = EnvConfig(uncertainty=mode, dtype="float64")
    core = GameCore(cfg)
    n = 16
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    proc = core.process
    ended = torch.zeros(n, dtype=torch.bool)
    prev = state["delta_c"].clone()
    g = torch.Generator().manual_seed(1)
    for _ in range(150):
        adv = torch.sign(torch.randn(n, 6, generator=g, dtype=F64)) * 3.0
        state, out = core.step(state, torch.zeros(n, 4, dtype=F64),
                               adv if mode == "adversarial" else None)
        live = ~ended
        d = out["delta_c"][live]
        assert (d >= proc.delta_min - 1e-12).all() and (d <= proc.delta_max + 1e-12).all()
        step = d - prev[live]
        assert (step >= proc.rate_min - 1e-12).all() and (step <= proc.rate_max + 1e-12).all()
        ended |= out["terminated"] | out["truncated"]
        prev = out["delta_c"].clone()
    assert (~ended).any()
