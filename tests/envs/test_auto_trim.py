"""The integrating trim (``env.auto_trim``): a bias b on the command, delta_cmd_k = clip(c_k + b_k),
b_k+1 = clip(b_k + dt / tau (delta_cmd_k - delta_cmd_ref,k - b_k)) within the command limits and
+-auto_trim_limit * half_range, on the channels of ``auto_trim_channels``."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore

N = 5
F64 = torch.float64


def _core(**changes) -> GameCore:
    return GameCore(EnvConfig.quiet(dtype="float64", **changes))


@pytest.mark.parametrize("changes, match", [
    (dict(auto_trim="yes"), "auto_trim must be"),
    (dict(auto_trim_tau=0.0), "auto_trim_tau"),
    (dict(auto_trim_tau=float("nan")), "auto_trim_tau"),
    (dict(auto_trim_limit=-0.5), "auto_trim_limit"),
    (dict(auto_trim_channels=("dA", "dX")), "auto_trim_channels"),
    (dict(auto_trim_channels=("dA", "dA")), "auto_trim_channels"),
    (dict(auto_trim_channels=()), "auto_trim_channels"),
])
def test_bad_config_raises(changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        EnvConfig(**changes)


def test_default_off_and_part_of_the_interface() -> None:
    plain = _core()
    state, _ = plain.fresh(torch.arange(2), torch.zeros(2, dtype=torch.long))
    assert "trim_bias" not in state
    for changes in (dict(auto_trim=True), dict(auto_trim_tau=2.0),
                    dict(auto_trim_channels=("dA",)), dict(auto_trim_limit=0.5)):
        assert EnvConfig(**changes).interface_key() != EnvConfig().interface_key()


def test_bias_integrates_a_held_action_on_its_channels_up_to_its_limit() -> None:
    """A constant action a: while nothing clips, delta_cmd - delta_cmd_ref = a h + b and
    b grows by dt / tau * a h a step, until |b| reaches limit * h (aileron only here)."""
    tau, limit = 0.4, 0.5
    on = _core(auto_trim=True, auto_trim_tau=tau, auto_trim_channels=("dA",),
               auto_trim_limit=limit)
    off = _core()
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    s_on, _ = on.fresh(seeds, ep)
    s_off, _ = off.fresh(seeds, ep)
    assert torch.equal(s_on["trim_bias"], torch.zeros(N, 4, dtype=F64))
    a = torch.tensor([0.0, 0.2, 0.0, 0.0], dtype=F64).expand(N, 4)
    h = on.action_half
    g = on.cfg.dt / tau
    want = torch.zeros(N, 4, dtype=F64)
    for _ in range(40):
        ref = on.bank.lookup(s_on["pattern"], s_on["s"]).delta_cmd
        cmd = on.command(s_on, a)
        torch.testing.assert_close(cmd - ref, a * h + want)  # the bias is in the command
        torch.testing.assert_close(on.command(s_on, a, protect=False), off.command(s_on, a))
        s_on, out = on.step(s_on, a)
        torch.testing.assert_close(out["cmd"], cmd)
        torch.testing.assert_close(s_on["cmd_prev"], cmd)  # the command sent, bias included
        want = torch.minimum(want + g * a * h, limit * h)
        torch.testing.assert_close(s_on["trim_bias"], want)
        s_off, _ = off.step(s_off, a)
    assert float(want[0, 1]) == pytest.approx(limit * float(h[1]))  # it reached the limit
    assert torch.equal(s_on["trim_bias"][:, [0, 2, 3]], torch.zeros(N, 3, dtype=F64))
    assert not torch.allclose(s_on["x"], s_off["x"])  # and the aircraft flew differently


def test_bias_and_command_stay_inside_the_command_limits() -> None:
    on = _core(auto_trim=True, auto_trim_tau=0.1, auto_trim_limit=10.0)
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    state, _ = on.fresh(seeds, ep)
    a = torch.ones(N, 4, dtype=F64)
    for _ in range(30):
        ref = on.bank.lookup(state["pattern"], state["s"]).delta_cmd
        state, out = on.step(state, a)
        assert (out["cmd"] <= on.cmd_max).all() and (out["cmd"] >= on.cmd_min).all()
        b = state["trim_bias"]
        assert (ref + b <= on.cmd_max + 1e-12).all() and (ref + b >= on.cmd_min - 1e-12).all()
    assert out["saturated"].all()  # full action plus a grown bias: every channel at its limit


def test_reset_clears_the_bias() -> None:
    on = _core(auto_trim=True, auto_trim_tau=0.2)
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    state, _ = on.fresh(seeds, ep)
    for _ in range(5):
        state, _ = on.step(state, torch.full((N, 4), 0.5, dtype=F64))
    assert state["trim_bias"].abs().sum() > 0
    new, _ = on.fresh(seeds, ep + 1)
    assert torch.equal(new["trim_bias"], torch.zeros(N, 4, dtype=F64))


def test_bias_does_not_wind_up_at_a_command_limit() -> None:
    """Conditional integration: once the command sits at a limit, b stops growing towards it
    (the deviation there is the limit's, not the policy's) and starts back at once."""
    on = _core(auto_trim=True, auto_trim_tau=0.2, auto_trim_limit=10.0,
               auto_trim_channels=("dE",))
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    state, _ = on.fresh(seeds, ep)
    up = torch.zeros(N, 4, dtype=F64)
    up[:, 0] = 1.0
    held = None
    for _ in range(40):
        state, out = on.step(state, up)
        if held is None and out["saturated"][:, 0].all():
            held = state["trim_bias"][:, 0].clone()
    assert held is not None
    ref = on.bank.lookup(state["pattern"], state["s"]).delta_cmd
    assert (state["trim_bias"][:, 0] <= held + 1e-12).all()  # no growth while at the limit
    assert (ref[:, 0] + state["trim_bias"][:, 0] < on.cmd_max[0] + 1e-12).all()
    b0 = state["trim_bias"][:, 0].clone()
    state, _ = on.step(state, -up)  # the policy reverses: the bias unwinds at once
    assert (state["trim_bias"][:, 0] < b0).all()
