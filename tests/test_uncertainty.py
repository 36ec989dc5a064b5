"""Delta_C process: amplitude and per-step rate boxes hold for any action sequence; the action
maps onto the feasible interval; the stochastic mode is uniform on it; Delta_C_0 is drawn."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from cz150_marl.aircraft import AircraftParams, UncertaintyBounds
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.uncertainty import MODES, UncertaintyProcess

BOUNDS = AircraftParams().uncertainty
F64 = torch.float64
DT = 0.04


def _actions(kind: str, steps: int, batch: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    if kind == "uniform":
        return torch.rand(steps, batch, 6, generator=g, dtype=F64) * 2 - 1
    if kind == "extreme":  # far outside [-1, 1], bang-bang with random signs, plus inf and NaN
        a = torch.sign(torch.randn(steps, batch, 6, generator=g, dtype=F64)) * 1e6
        a[::7] = float("inf")
        a[3::7] = -float("inf")
        a[5::11] = float("nan")
        return a
    if kind == "saturate_up":
        return torch.full((steps, batch, 6), 5.0, dtype=F64)
    if kind == "adversarial":  # bang-bang that reverses at the bounds (a chattering adversary)
        return torch.sign(torch.sin(torch.arange(steps, dtype=F64) / 17.0)).view(-1, 1, 1) \
            .expand(steps, batch, 6).clone()
    raise ValueError(kind)


def test_rate_bounds_are_per_second_by_default() -> None:
    proc = UncertaintyProcess(BOUNDS, "adversarial", dtype=F64, dt=DT)
    torch.testing.assert_close(proc.step_max, DT * torch.tensor(BOUNDS.rate_max, dtype=F64))
    torch.testing.assert_close(proc.step_min, DT * torch.tensor(BOUNDS.rate_min, dtype=F64))
    per_step = UncertaintyProcess(dataclasses.replace(BOUNDS, rate_per="step"), dtype=F64, dt=DT)
    torch.testing.assert_close(per_step.step_max, torch.tensor(BOUNDS.rate_max, dtype=F64))
    with pytest.raises(ValueError, match="rate_per"):
        UncertaintyBounds(rate_per="minute")


@pytest.mark.parametrize("rate_per", ["second", "step"])
@pytest.mark.parametrize("kind", ["uniform", "extreme", "saturate_up", "adversarial"])
def test_delta_c_stays_in_both_boxes(kind: str, rate_per: str) -> None:
    bounds = dataclasses.replace(BOUNDS, rate_per=rate_per)
    proc = UncertaintyProcess(bounds, "adversarial", dtype=F64, dt=DT)
    acts = _actions(kind, 400, 64)
    d = proc.initial(torch.rand(64, 6, generator=torch.Generator().manual_seed(2), dtype=F64))
    lo, hi = proc.delta_min, proc.delta_max
    tol = 1e-12
    for a in acts:
        new = proc.step(d, a)
        assert torch.isfinite(new).all()
        assert (new >= lo - tol).all() and (new <= hi + tol).all()
        change = new - d
        assert (change >= proc.step_min - tol).all() and (change <= proc.step_max + tol).all()
        d = new
    if kind == "saturate_up":  # a constant push reaches the upper bound (the box is reachable)
        torch.testing.assert_close(d, hi.expand_as(d))


def test_action_maps_affinely_onto_the_feasible_interval() -> None:
    proc = UncertaintyProcess(BOUNDS, dtype=F64, dt=DT)
    # one env inside the box, one at the upper bound, one at the lower bound
    d = torch.stack((torch.zeros(6, dtype=F64), proc.delta_max, proc.delta_min))
    lo, hi = proc.interval(d)
    for a, want in ((-1.0, lo), (1.0, hi), (0.0, 0.5 * (lo + hi))):
        torch.testing.assert_close(proc.step(d, torch.full_like(d, a)), want)
    torch.testing.assert_close(lo[0], proc.step_min)
    torch.testing.assert_close(hi[1], proc.delta_max)  # at a bound the interval is one-sided
    torch.testing.assert_close(lo[2], proc.delta_min)
    # no dead zone: at the upper bound every action value still moves Delta_C differently
    vals = proc.step(proc.delta_max.expand(5, 6), torch.linspace(-1, 1, 5, dtype=F64)
                     .view(5, 1).expand(5, 6))
    assert (vals.diff(dim=0) > 0).all()


def test_stochastic_mean_change_matches_the_analytic_value_inside_the_box() -> None:
    proc = UncertaintyProcess(BOUNDS, "stochastic", dtype=F64, dt=DT)
    g = torch.Generator().manual_seed(3)
    n = 200_000
    d = torch.zeros(n, 6, dtype=F64)  # far from the bounds: the interval is the full rate box
    a = torch.rand(n, 6, generator=g, dtype=F64) * 2 - 1  # the stochastic mode's draw
    change = proc.step(d, a) - d
    mean = 0.5 * (proc.step_min + proc.step_max)
    half = 0.5 * (proc.step_max - proc.step_min)
    # uniform on [step_min, step_max]: mean the midpoint, mean absolute deviation half / 2
    torch.testing.assert_close(change.mean(0), mean, atol=float(4 * half.max() / n ** 0.5),
                               rtol=0)
    torch.testing.assert_close((change - mean).abs().mean(0), 0.5 * half, rtol=0.01, atol=0)


def test_initial_draw_fills_the_amplitude_box_and_none_mode() -> None:
    proc = UncertaintyProcess(BOUNDS, dtype=F64, dt=DT)
    torch.testing.assert_close(proc.initial(torch.zeros(1, 6, dtype=F64))[0], proc.delta_min)
    torch.testing.assert_close(proc.initial(torch.ones(1, 6, dtype=F64))[0], proc.delta_max)
    none = UncertaintyProcess(BOUNDS, "none", dtype=F64)
    assert (none.step(torch.ones(3, 6, dtype=F64), torch.ones(3, 6, dtype=F64)) == 0).all()
    assert (none.initial(torch.rand(3, 6, dtype=F64)) == 0).all()
    with pytest.raises(ValueError, match="uncertainty mode"):
        UncertaintyProcess(BOUNDS, "bogus")
    with pytest.raises(ValueError, match="dt"):
        UncertaintyProcess(BOUNDS, dt=0.0)
    assert set(MODES) == {"adversarial", "stochastic", "none"}


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["adversarial", "stochastic"])
def test_game_core_delta_c_respects_bounds_in_both_modes(mode: str) -> None:
    """Through the game core: Delta_C_0 from the seed, stochastic draws, extreme actions."""
    cfg = EnvConfig(uncertainty=mode, dtype="float64")
    core = GameCore(cfg)
    n = 16
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    proc = core.process
    d0 = state["delta_c"]
    assert (d0 >= proc.delta_min).all() and (d0 <= proc.delta_max).all()
    assert (d0.std(0) > 0.2 * (proc.delta_max - proc.delta_min) / 2).all()  # really drawn
    again = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    assert torch.equal(again["delta_c"], d0)  # a pure function of the seed
    ended = torch.zeros(n, dtype=torch.bool)
    prev = d0.clone()
    g = torch.Generator().manual_seed(1)
    for _ in range(150):
        adv = torch.sign(torch.randn(n, 6, generator=g, dtype=F64)) * 3.0
        state, out = core.step(state, torch.zeros(n, 4, dtype=F64),
                               adv if mode == "adversarial" else None)
        live = ~ended
        d = out["delta_c"][live]
        assert (d >= proc.delta_min - 1e-12).all() and (d <= proc.delta_max + 1e-12).all()
        step = d - prev[live]
        assert (step >= proc.step_min - 1e-12).all() and (step <= proc.step_max + 1e-12).all()
        ended |= out["terminated"] | out["truncated"]
        prev = out["delta_c"].clone()
    assert (~ended).any()


def test_none_mode_starts_at_zero() -> None:
    core = GameCore(EnvConfig(uncertainty="none"))
    state = core.initial_state(torch.arange(4), torch.zeros(4, dtype=torch.long))
    assert (state["delta_c"] == 0).all()


def _dwell_actions(p: float, n: int = 64, steps: int = 600, dwell_time: float = 4.0,
                   same: float | None = None):
    core = GameCore(EnvConfig(uncertainty="stochastic", stochastic_dwell=p,
                              dwell_time=dwell_time, dwell_roll_yaw_same=same, dtype="float64"))
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    acts = []
    for k in range(steps):
        acts.append(core._stochastic_action({**state, "t": torch.full((n,), k)}))
    return core, state, torch.stack(acts, 1)  # (n, steps, 6)


def test_dwell_process_holds_bounds_and_redraws_them() -> None:
    """env.stochastic_dwell=1: every action is +-1, constant between re-draws that come at
    most once per dwell_time per channel; Delta_C then sits at its bounds most of the time."""
    core, state, a = _dwell_actions(1.0)
    period = round(4.0 / core.cfg.dt)
    assert set(a.unique().tolist()) == {-1.0, 1.0}
    flips = (a[:, 1:] != a[:, :-1]).sum(1)  # (n, 6) re-draws that changed the bound
    assert (flips <= a.shape[1] // period + 1).all() and flips.sum() > 0
    assert (a[:, :, 0] > 0).float().mean().item() == pytest.approx(0.5, abs=0.1)
    proc, d, at_bound = core.process, state["delta_c"], []
    for k in range(a.shape[1]):
        d = proc.step(d, a[:, k])
        at_bound.append(((d - proc.delta_min).abs() < 1e-12) | ((d - proc.delta_max).abs() < 1e-12))
    assert torch.stack(at_bound).float().mean().item() > 0.5


def test_dwell_share_and_default_uniform() -> None:
    """stochastic_dwell=p picks about p of the episodes; 0 (the default) is the uniform
    process bit for bit; evaluation cores fly the uniform process."""
    from cz150_marl.evaluation.trials import make_core

    _, _, a = _dwell_actions(0.5, n=400, steps=3)
    picked = (a.abs() == 1.0).all(-1).all(-1)
    assert picked.float().mean().item() == pytest.approx(0.5, abs=0.08)
    _, _, uniform = _dwell_actions(0.0, n=8, steps=5)
    core = GameCore(EnvConfig(uncertainty="stochastic", dtype="float64"))
    state = core.initial_state(torch.arange(8), torch.zeros(8, dtype=torch.long))
    ref = torch.stack([core._stochastic_action({**state, "t": torch.full((8,), k)})
                       for k in range(5)], 1)
    assert torch.equal(uniform, ref) and (uniform.abs() < 1).all()
    ev = make_core(EnvConfig(stochastic_dwell=0.7), "stochastic")
    assert ev.cfg.stochastic_dwell == 0.0
    for bad in ({"stochastic_dwell": 1.5}, {"stochastic_dwell": -0.1}, {"dwell_time": 0.0}):
        with pytest.raises(ValueError, match="env.stochastic_dwell|env.dwell_time"):
            EnvConfig(**bad)


@pytest.mark.parametrize("same", [0.0, 0.9, 1.0])
def test_dwell_roll_yaw_coupling(same: float) -> None:
    """env.dwell_roll_yaw_same=q: Delta_C_N holds the bound of Delta_C_L's sign with
    probability q per dwell block, switching when Delta_C_L switches; the other channels are
    the independent process, number for number; the option is validated."""
    _, _, ref = _dwell_actions(1.0, n=300, steps=200)
    _, _, a = _dwell_actions(1.0, n=300, steps=200, same=same)
    assert torch.equal(a[..., :5], ref[..., :5]) and set(a.unique().tolist()) == {-1.0, 1.0}
    agree = (a[..., 5] == a[..., 3]).float()
    assert agree.mean().item() == pytest.approx(same, abs=0.06)
    if same in (0.0, 1.0):  # deterministic coupling: dCN flips exactly when dCL does
        assert torch.equal(a[:, 1:, 5] != a[:, :-1, 5], a[:, 1:, 3] != a[:, :-1, 3])
    assert (ref[..., 5] == ref[..., 3]).float().mean().item() == pytest.approx(0.5, abs=0.06)
    for bad in (1.2, -0.1):
        with pytest.raises(ValueError, match="env.dwell_roll_yaw_same"):
            EnvConfig(dwell_roll_yaw_same=bad)
