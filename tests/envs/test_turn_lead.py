"""Turn anticipation (``env.turn_lead``): the aircraft flies by the segment trims ``turn_lead``
metres ahead of the virtual vehicle (its observation's trim references and its action map),
while the geometric references, the adversary's observation, the reported tracking error and
the path error keep the reference at s."""

from __future__ import annotations

import pytest
import torch
from _compare import state_on_path

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import KAPPA_SCALE, TRACKING_NAMES
from cz150_marl.physics import state as S

LEAD = 8.0
OFF = 1.5  # off the path, so the position errors are not zero
OPTS = dict(uncertainty="stochastic", dtype="float64", path_integrator=True, auto_trim=True)


@pytest.fixture(scope="module")
def cores() -> tuple[GameCore, GameCore]:
    return GameCore(EnvConfig(turn_lead=LEAD, **OPTS)), GameCore(EnvConfig(**OPTS))


@pytest.mark.parametrize("name", ["turn_lead", "turn_blend"])
def test_bad_lead_or_blend_raises_and_it_is_part_of_the_interface(name) -> None:
    """Both anticipation settings (the lead, and test_turn_blend.py's blend) are arc lengths
    checked alike and part of the aircraft interface."""
    for bad in (-1.0, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match=name):
            EnvConfig(**{name: bad})
    with pytest.raises(ValueError, match=f"{name} must be at most the shortest segment"):
        GameCore(EnvConfig(**{name: 150.0}))
    assert EnvConfig(**{name: LEAD}).interface_key() != EnvConfig().interface_key()
    assert name in EnvConfig().interface_differences(EnvConfig(**{name: LEAD}))


def test_mid_segment_the_game_is_unchanged(cores) -> None:
    on, off = cores
    state = state_on_path(on, on.bank.seg_starts[:, 1] + 40.0, OFF)
    obs_on, obs_off = on.observe(state), off.observe(state)
    for key in ("aircraft", "adversary", "tracking_error", "cmd_ref", "kappa", "path_error"):
        torch.testing.assert_close(obs_on[key], obs_off[key], rtol=0, atol=0)
    a = torch.full((on.n_patterns, 4), 0.1, dtype=torch.float64)
    new_on, out_on = on.step(state, a)
    new_off, out_off = off.step(state, a)
    torch.testing.assert_close(new_on["x"], new_off["x"], rtol=0, atol=0)
    torch.testing.assert_close(out_on["reward"], out_off["reward"], rtol=0, atol=0)


def test_within_the_lead_the_aircraft_flies_by_the_next_trim(cores) -> None:
    on, off = cores
    p = torch.arange(on.n_patterns)
    for k in range(1, on.bank.seg_starts.shape[1]):
        state = state_on_path(on, on.bank.seg_starts[:, k] - LEAD / 2, OFF)
        obs_on, obs_off = on.observe(state), off.observe(state)
        nxt, cur = on.bank.seg_state[p, k], on.bank.seg_state[p, k - 1]
        # the trim channels are the next segment's ...
        torch.testing.assert_close(obs_on["cmd_ref"], on.bank.seg_cmd[p, k])
        torch.testing.assert_close(obs_off["cmd_ref"], on.bank.seg_cmd[p, k - 1])
        torch.testing.assert_close(obs_on["kappa"], on.bank.seg_kg[p, k, 0])
        kappa = on.aircraft_obs_names.index("kappa")
        torch.testing.assert_close(obs_on["aircraft"][:, kappa],
                                   (on.bank.seg_kg[p, k, 0] / KAPPA_SCALE).clamp(-1, 1))
        err_on, err_off = on.aircraft_error(obs_on), obs_off["tracking_error"]
        phi = TRACKING_NAMES.index("phi")
        rates = slice(0, 3)
        torch.testing.assert_close(err_on[:, phi] - err_off[:, phi],
                                   cur[:, S.EULER][:, 0] - nxt[:, S.EULER][:, 0])
        torch.testing.assert_close(err_on[:, rates] - err_off[:, rates],
                                   cur[:, S.RATES] - nxt[:, S.RATES])
        # ... the geometric errors (airspeed, heading, position) are the same
        for name in ("V_r", "psi", "along", "cross", "down"):
            i = TRACKING_NAMES.index(name)
            torch.testing.assert_close(err_on[:, i], err_off[:, i], rtol=0, atol=0)
        # the adversary, the reported tracking error and the path error keep s
        for key in ("adversary", "tracking_error", "path_error"):
            torch.testing.assert_close(obs_on[key], obs_off[key], rtol=0, atol=0)
        # the action map is centred on the next trim: a zero action commands it
        zero = torch.zeros(on.n_patterns, 4, dtype=torch.float64)
        cmd = on.command(state, zero, protect=False)
        torch.testing.assert_close(cmd, on.bank.seg_cmd[p, k].clamp(on.cmd_min, on.cmd_max))
        _, out = on.step(state, zero)
        torch.testing.assert_close(out["cmd"], on.command(state, zero))
    # past the boundary both are on the new segment again
    state = state_on_path(on, on.bank.seg_starts[:, 1] + 1.0, OFF)
    torch.testing.assert_close(on.observe(state)["aircraft"], off.observe(state)["aircraft"])
