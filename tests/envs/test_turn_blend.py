"""The blended switch (``env.turn_blend``): within turn_blend / 2 of a boundary (at s +
turn_lead) the segment trims the aircraft flies by are the linear blend of both segments'
trims, a ramp instead of a step; everything the turn lead keeps at s stays at s."""

from __future__ import annotations

import pytest
import torch
from _compare import state_on_path

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import KAPPA_SCALE, TRACKING_NAMES

LEAD, BLEND = 8.0, 16.0
OFF = 1.5  # off the path, so the position errors are not zero
OPTS = dict(uncertainty="stochastic", dtype="float64", path_integrator=True, auto_trim=True)


@pytest.fixture(scope="module")
def cores() -> tuple[GameCore, GameCore, GameCore]:
    """(lead + blend, lead only, neither)."""
    return (GameCore(EnvConfig(turn_lead=LEAD, turn_blend=BLEND, **OPTS)),
            GameCore(EnvConfig(turn_lead=LEAD, **OPTS)), GameCore(EnvConfig(**OPTS)))


def test_away_from_the_boundaries_the_blend_changes_nothing(cores) -> None:
    blend, lead, _ = cores
    state = state_on_path(blend, blend.bank.seg_starts[:, 1] + 40.0, OFF)
    ob, ol = blend.observe(state), lead.observe(state)
    for key in ("aircraft", "adversary", "tracking_error", "cmd_ref", "kappa", "path_error"):
        torch.testing.assert_close(ob[key], ol[key], rtol=0, atol=0)
    a = torch.full((blend.n_patterns, 4), 0.1, dtype=torch.float64)
    (nb, outb), (nl, outl) = blend.step(state, a), lead.step(state, a)
    torch.testing.assert_close(nb["x"], nl["x"], rtol=0, atol=0)
    torch.testing.assert_close(outb["reward"], outl["reward"], rtol=0, atol=0)


@pytest.mark.parametrize("w", [0.25, 0.5, 0.75])
def test_the_switch_is_a_linear_ramp_over_the_blend(cores, w) -> None:
    """At a share w of the ramp (which ends turn_blend / 2 - turn_lead past the boundary),
    the trims are (1 - w) the segment's and w the next one's."""
    blend, _, plain = cores
    p = torch.arange(blend.n_patterns)
    for k in range(1, blend.bank.seg_starts.shape[1]):
        s = blend.bank.seg_starts[:, k] - LEAD - BLEND / 2 + w * BLEND
        state = state_on_path(blend, s, OFF)
        ob, op = blend.observe(state), plain.observe(state)
        mix = {name: (1 - w) * table[p, k - 1] + w * table[p, k] for name, table in (
            ("cmd", blend.bank.seg_cmd), ("state", blend.bank.seg_state),
            ("kg", blend.bank.seg_kg))}
        torch.testing.assert_close(ob["cmd_ref"], mix["cmd"])
        torch.testing.assert_close(ob["kappa"], mix["kg"][:, 0])
        kappa = blend.aircraft_obs_names.index("kappa")
        torch.testing.assert_close(ob["aircraft"][:, kappa],
                                   (mix["kg"][:, 0] / KAPPA_SCALE).clamp(-1, 1))
        # the roll error is about the blended roll; the geometric errors are those at s
        err_b, err_p = blend.aircraft_error(ob), op["tracking_error"]
        phi = TRACKING_NAMES.index("phi")
        ref = blend.bank.lookup(p, s).state
        torch.testing.assert_close(err_b[:, phi] - err_p[:, phi], ref[:, 6] - mix["state"][:, 6])
        for name in ("V_r", "psi", "along", "cross", "down"):
            i = TRACKING_NAMES.index(name)
            torch.testing.assert_close(err_b[:, i], err_p[:, i], rtol=0, atol=0)
        for key in ("adversary", "tracking_error", "path_error"):
            torch.testing.assert_close(ob[key], op[key], rtol=0, atol=0)
        # a zero action commands the blended trim
        zero = torch.zeros(blend.n_patterns, 4, dtype=torch.float64)
        torch.testing.assert_close(blend.command(state, zero, protect=False),
                                   mix["cmd"].clamp(blend.cmd_min, blend.cmd_max))


def test_the_trims_are_continuous_across_a_boundary(cores) -> None:
    """The lead alone steps delta_cmd_ref at the boundary; the blend moves it by at most its
    ramp's slope times the arc length."""
    blend, lead, _ = cores
    p = torch.arange(blend.n_patterns)
    ds = 0.05
    s = (blend.bank.seg_starts[:, 1].unsqueeze(-1) - LEAD
         + torch.arange(-200, 201, dtype=torch.float64) * ds)
    cb = torch.stack([blend.delta_cmd_ref(p, s[:, j]) for j in range(s.shape[1])], 1)
    cl = torch.stack([lead.delta_cmd_ref(p, s[:, j]) for j in range(s.shape[1])], 1)
    step = (blend.bank.seg_cmd[p, 1] - blend.bank.seg_cmd[p, 0]).abs()
    assert (cl.diff(dim=1).abs().amax(1) >= step - 1e-12).all()
    assert (cb.diff(dim=1).abs().amax(1) <= step * ds / BLEND * (1 + 1e-6) + 1e-12).all()
