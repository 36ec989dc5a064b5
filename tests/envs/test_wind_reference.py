"""The wind-corrected attitude reference (``env.wind_reference``): the aircraft's rate, roll
and heading errors (observation and reward) about the bank, yaw rate and ground course that
hold the path's curvature over ground in the measured wind; the adversary keeps the trim's."""

from __future__ import annotations

import math

import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import TRACKING_NAMES
from cz150_marl.physics import state as S
from cz150_marl.physics.airdata import body_to_ned

#: The entries the wind reference changes: p, q, r, phi, psi.
CHANGED = [TRACKING_NAMES.index(n) for n in ("p", "q", "r", "phi", "psi")]
UNCHANGED = [i for i in range(len(TRACKING_NAMES)) if i not in CHANGED]


def _on_trim(core: GameCore, s: float, wind: torch.Tensor) -> tuple[dict, object]:
    """Every pattern's state flying its trim at arc length s (its air-relative velocity and
    attitude, the reference position and heading) in the steady ``wind`` (3,) [m/s, NED]."""
    b = core.n_patterns
    state, _ = core.fresh(torch.arange(b), torch.zeros(b, dtype=torch.long), torch.arange(b),
                          torch.zeros(b, 3, dtype=core.dtype), torch.zeros(b, dtype=torch.long))
    state = dict(state)
    state["s"] = torch.full((b,), s, dtype=core.dtype)
    ref = core.bank.lookup(state["pattern"], state["s"])
    x = ref.state.clone()
    x[:, S.POS] = ref.position
    x[:, S.EULER.stop - 1] = ref.psi
    w = wind.to(core.dtype).expand(b, 3)
    # inertial velocity = air-relative + wind, in body axes
    rot = torch.stack([body_to_ned(x[:, S.EULER], torch.eye(3, dtype=core.dtype)[i].expand(b, 3))
                       for i in range(3)], dim=-1)
    ground = body_to_ned(x[:, S.EULER], x[:, S.VEL]) + w
    x[:, S.VEL] = torch.linalg.solve(rot, ground.unsqueeze(-1)).squeeze(-1)
    state["x"], state["wind"] = x, w.clone()
    return state, ref


@pytest.fixture(scope="module")
def core() -> GameCore:
    return GameCore(EnvConfig.quiet(wind_reference="full", dtype="float64"))


def test_bad_config_raises_and_part_of_the_interface() -> None:
    for bad in (True, "on", 1):
        with pytest.raises(ValueError, match="wind_reference must be one of"):
            EnvConfig(wind_reference=bad)
    assert EnvConfig(wind_reference="full").interface_key() != EnvConfig().interface_key()
    # "reward" shapes only the training reward: the same aircraft interface as "off"
    assert EnvConfig(wind_reference="reward").interface_key() == EnvConfig().interface_key()
    assert EnvConfig(wind_reference="reward").interface_differences(EnvConfig()) == []
    assert EnvConfig(wind_reference="bank").interface_differences(
        EnvConfig(wind_reference="reward")) == ["wind_reference"]
    # an evaluation flies a reward-only policy in a core without the option (same reward
    # for every controller), a bank / full one through its own interface
    world = EnvConfig(uncertainty="stochastic")
    assert world.with_interface_of(EnvConfig(wind_reference="reward")).wind_reference == "off"
    assert world.with_interface_of(EnvConfig(wind_reference="full")).wind_reference == "full"


@pytest.mark.parametrize("s", [30.0, 150.0, 300.0, 600.0])
def test_still_air_on_the_trim_is_the_trim_reference(core, s) -> None:
    """In still air on the trim, f = 1: the errors are the trim's, straight or turning."""
    state, ref = _on_trim(core, s, torch.zeros(3))
    err, _, ref = core._errors(state, noisy=False)
    torch.testing.assert_close(core.wind_referenced(err, state, ref, noisy=False), err,
                               atol=1e-9, rtol=0.0)


def test_tail_wind_banks_steeper_head_wind_shallower(core) -> None:
    """A 7 m/s wind along the heading in the tightest turns: the reference bank is the
    coordinated turn at the ground speed, steeper downwind, shallower upwind; the heading
    entry is the ground course error; every other entry is the trim's."""
    s = 150.0  # inside the first turn of every pattern
    _, ref0 = _on_trim(core, s, torch.zeros(3))
    for sign in (1.0, -1.0):
        psi = float(ref0.psi[0])
        wind = sign * 7.0 * torch.tensor([math.cos(psi), math.sin(psi), 0.0])
        state, ref = _on_trim(core, s, wind)
        err, _, ref = core._errors(state, noisy=False)
        own = core.wind_referenced(err, state, ref, noisy=False)
        torch.testing.assert_close(own[:, UNCHANGED], err[:, UNCHANGED])
        tight = ref.kappa.abs() > 0.019
        phi_t = ref.state[:, S.ROLL_PITCH][:, 0]
        phi_w = phi_t - (own[:, 4] - err[:, 4])  # the error is phi - phi_ref
        if sign > 0:
            assert bool((phi_w.abs() > phi_t.abs() + math.radians(8.0))[0])
        else:
            assert bool((phi_w.abs() < phi_t.abs() - math.radians(8.0))[0])
        assert bool(tight[0])
        # the aircraft holds the still-air trim, so it drifts: its course error is the drift
        v = body_to_ned(state["x"][:, S.EULER], state["x"][:, S.VEL])
        chi_g = torch.atan2(v[:, 1], v[:, 0])
        want = torch.remainder(chi_g - ref.course + math.pi, 2 * math.pi) - math.pi
        torch.testing.assert_close(own[:, 6], want)
        # the coordinated turn at ground speed V_g (no crab: the wind is along the heading)
        vg2 = v[0, 0] ** 2 + v[0, 1] ** 2
        vh2 = 21.0 ** 2 * (ref.tangent[0, 0] ** 2 + ref.tangent[0, 1] ** 2)
        rates = ref.state[0, S.RATES]
        psi_dot = (rates[1] * torch.sin(phi_t[0]) + rates[2] * torch.cos(phi_t[0])) / torch.cos(
            ref.state[0, S.ROLL_PITCH][1])
        f = vg2 / (vh2 * torch.cos(torch.remainder(
            ref.psi[0] - chi_g[0] + ref.course[0] - ref.psi[0] + math.pi, 2 * math.pi) - math.pi))
        want_phi = torch.atan(torch.tan(phi_t[0]) + (f - 1) * vh2.sqrt() * psi_dot / 9.81)
        torch.testing.assert_close(phi_w[0], want_phi)


@pytest.mark.parametrize("mode, changed", [
    ("reward", []), ("bank", CHANGED[:4]), ("full", CHANGED)])
def test_adversary_and_context_keep_the_trim_reference(mode, changed) -> None:
    """The option changes the aircraft's observation (its rate and roll channels with
    "bank", and the heading with "full"; nothing with "reward") and nothing the adversary or
    a fixed controller reads."""
    opts = dict(uncertainty="adversarial", dtype="float64")
    on, off = GameCore(EnvConfig(wind_reference=mode, **opts)), GameCore(EnvConfig(**opts))
    state, _ = _on_trim(on, 150.0, torch.tensor([2.0, 5.0, 0.0]))  # in the first turn
    n = state["x"].shape[0]
    gen = torch.Generator().manual_seed(0)
    for _ in range(40):
        a = 0.3 * (2 * torch.rand(n, 4, generator=gen, dtype=torch.float64) - 1)
        b = 2 * torch.rand(n, 6, generator=gen, dtype=torch.float64) - 1
        obs_on, obs_off = on.observe(state), off.observe(state)
        torch.testing.assert_close(obs_on["adversary"], obs_off["adversary"])
        torch.testing.assert_close(obs_on["tracking_error"], obs_off["tracking_error"])
        keep = [i for i in range(obs_on["aircraft"].shape[1]) if i not in changed]
        torch.testing.assert_close(obs_on["aircraft"][:, keep], obs_off["aircraft"][:, keep])
        # the raw observation (what an exported policy takes) is the error the policy reads
        raw = on.raw_observation(state, obs_on)
        torch.testing.assert_close(raw[:, :13], on.aircraft_error(obs_on))
        state, _ = on.step(state, a, b)
    # with steady wind the aircraft's changed channels do differ
    for i in changed:
        assert not torch.allclose(obs_on["aircraft"][:, i], obs_off["aircraft"][:, i])


@pytest.mark.parametrize("mode", ["reward", "bank", "full"])
def test_reward_pays_the_wind_referenced_attitude(mode) -> None:
    """The attitude and rate terms of the reward are the paper's exp terms of the true
    wind-referenced errors (the heading term on the ground course error) in every mode; the
    position terms are unchanged."""
    opts = dict(uncertainty="stochastic", dtype="float64")
    on, off = GameCore(EnvConfig(wind_reference=mode, **opts)), GameCore(EnvConfig(**opts))
    n = 4
    state, _ = on.fresh(torch.arange(n), torch.zeros(n, dtype=torch.long))
    a = torch.full((n, 4), 0.1, dtype=torch.float64)
    new, out_on = on.step(state, a)
    _, out_off = off.step(state, a)
    err, _, ref = on._errors(new, noisy=False)
    own = on.wind_referenced(err, new, ref, noisy=False)
    rc = on.cfg.reward
    torch.testing.assert_close(out_on["reward_tracking_attitude"],
                               (rc.k1_attitude * torch.exp(-rc.k2_attitude * own[:, 4:7].abs())
                                ).sum(-1))
    torch.testing.assert_close(out_on["reward_tracking_rates"],
                               (rc.k1_rates * torch.exp(-rc.k2_rates * own[:, 0:3].abs())).sum(-1))
    torch.testing.assert_close(out_on["reward_tracking_position"],
                               out_off["reward_tracking_position"])
    assert not torch.allclose(out_on["reward_tracking_attitude"],
                              out_off["reward_tracking_attitude"])
