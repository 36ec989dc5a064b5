"""The envelope protection: the angle-of-attack limiter (``env.alpha_limiter``, a floor on the
elevator command) and the low-speed protection (``env.speed_protection``, on the throttle)."""

from __future__ import annotations

import math

import pytest
import torch

from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.physics.airdata import air_data, euler_rates
from cz150_marl.physics.dynamics import relative_velocity

F64 = torch.float64


def _core(**changes) -> GameCore:
    cfg = EnvConfig(uncertainty="stochastic", dtype="float64", **changes)
    return GameCore(cfg.replace(disturbances=DisturbanceConfig(sensor_noise=False)))


def _states(core: GameCore, n: int, pitch_up: float = 0.0, slow: float = 1.0):
    """n states whose body velocity is rotated nose-up by 0 .. ``pitch_up`` rad of extra
    alpha and scaled by 1 .. ``slow``."""
    state = core.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    x = state["x"].clone()
    extra = torch.linspace(0.0, pitch_up, n, dtype=F64)
    scale = torch.linspace(1.0, slow, n, dtype=F64)
    u, w = x[:, 3].clone(), x[:, 5].clone()  # body velocity: rotate it in the x-z plane
    x[:, 3] = (u * torch.cos(extra) - w * torch.sin(extra)) * scale
    x[:, 4] = x[:, 4] * scale
    x[:, 5] = (u * torch.sin(extra) + w * torch.cos(extra)) * scale
    state["x"] = x
    return state


def test_validation() -> None:
    with pytest.raises(ValueError, match="alpha_limiter must be"):
        EnvConfig(alpha_limiter="on")
    with pytest.raises(ValueError, match="alpha_limit_deg"):
        EnvConfig(alpha_limit_deg=0.0)
    with pytest.raises(ValueError, match="alpha_limit_gain"):
        EnvConfig(alpha_limit_gain=float("nan"))
    with pytest.raises(ValueError, match="speed_protection must be"):
        EnvConfig(speed_protection=1)
    with pytest.raises(ValueError, match="protect_airspeed must be"):
        EnvConfig(protect_airspeed=-3.0)
    with pytest.raises(ValueError, match="protect_airspeed_gain"):
        EnvConfig(protect_airspeed_gain=0.0)
    # part of the aircraft interface: evaluation flies a policy with the limiter it trained with
    assert EnvConfig(alpha_limiter=True).interface_key() != EnvConfig().interface_key()


def test_floor_holds_for_any_action_and_only_the_elevator_changes() -> None:
    off, on = _core(), _core(alpha_limiter=True, alpha_limit_deg=8.0, alpha_limit_gain=4.0)
    state = _states(on, 64, math.radians(25.0))
    _, alpha, _ = air_data(relative_velocity(state["x"], state["wind"], on.gust(state)))
    ref = on.bank.lookup(state["pattern"], state["s"]).delta_cmd
    floor = ref[:, 0] - on.action_half[0] + 4.0 * (alpha - math.radians(8.0))
    gen = torch.Generator().manual_seed(0)
    for a in (-torch.ones(64, 4, dtype=F64), torch.ones(64, 4, dtype=F64),
              2 * torch.rand(64, 4, generator=gen, dtype=F64) - 1):
        c_off, c_on = off.command(state, a), on.command(state, a)
        torch.testing.assert_close(c_on[:, 1:], c_off[:, 1:])
        want = torch.minimum(torch.maximum(c_off[:, 0], floor), on.cmd_max[0])
        torch.testing.assert_close(c_on[:, 0], want)
        assert (c_on[:, 0] >= c_off[:, 0]).all()  # only ever more nose-down
        assert (c_on[:, 0] <= on.cmd_max[0]).all()
    # below the limit the full nose-up action is left alone; far beyond it nose-down wins
    low = alpha < math.radians(8.0)
    full_up = on.command(state, -torch.ones(64, 4, dtype=F64))[:, 0]
    torch.testing.assert_close(full_up[low], off.command(state, -torch.ones(64, 4,
                                                                             dtype=F64))[low, 0])
    assert low.any() and (full_up[~low][-5:] > ref[~low][-5:, 0]).all()


def test_step_applies_the_limited_command() -> None:
    on = _core(alpha_limiter=True, alpha_limit_deg=4.0, alpha_limit_gain=4.0)
    state = _states(on, 8, math.radians(20.0))
    a = -torch.ones(8, 4, dtype=F64)
    _, out = on.step_eager(state, a)
    torch.testing.assert_close(out["cmd"], on.command(state, a))
    off = _core()
    _, out_off = off.step_eager(state, a)
    assert (out["cmd"][:, 0] > out_off["cmd"][:, 0]).any()


def test_speed_floor_holds_and_leaves_the_other_channels() -> None:
    off = _core()
    on = _core(speed_protection=True, protect_airspeed=15.0, protect_airspeed_gain=30.0)
    state = _states(on, 64, slow=0.4)  # 21 m/s down to about 8.5 m/s
    va, _, _ = air_data(relative_velocity(state["x"], state["wind"], on.gust(state)))
    ref = on.bank.lookup(state["pattern"], state["s"]).delta_cmd
    floor = ref[:, 3] - on.action_half[3] + 30.0 * (15.0 - va)
    gen = torch.Generator().manual_seed(1)
    for a in (-torch.ones(64, 4, dtype=F64), 2 * torch.rand(64, 4, generator=gen,
                                                            dtype=F64) - 1):
        c_off, c_on = off.command(state, a), on.command(state, a)
        torch.testing.assert_close(c_on[:, :3], c_off[:, :3])
        want = torch.minimum(torch.maximum(c_off[:, 3], floor), on.cmd_max[3])
        torch.testing.assert_close(c_on[:, 3], want)
        assert (c_on[:, 3] >= c_off[:, 3]).all() and (c_on[:, 3] <= on.cmd_max[3]).all()
        torch.testing.assert_close(on.command(state, a, protect=False), c_off)
    fast = va > 15.0
    assert fast.any() and (~fast).any()
    full_back = -torch.ones(64, 4, dtype=F64)
    torch.testing.assert_close(on.command(state, full_back)[fast, 3],
                               off.command(state, full_back)[fast, 3])
    # slow enough, the protection adds thrust beyond the trim throttle on its own
    slowest = va < 15.0 - on.action_half[3] / 30.0
    assert slowest.any() and (on.command(state, full_back)[slowest, 3] > ref[slowest, 3]).all()


def test_measured_values_carry_the_sensor_noise() -> None:
    """With sensor noise on, the floors use the probe's noisy alpha (the air-data channel's
    draw) and the noisy airspeed (the V_r channel's), so the protection sees what the
    observation shows."""
    cfg = EnvConfig(uncertainty="stochastic", dtype="float64", air_data=True,
                    alpha_limiter=True, alpha_limit_deg=1.0, alpha_limit_gain=4.0,
                    speed_protection=True, protect_airspeed=60.0, protect_airspeed_gain=0.5)
    core = GameCore(cfg)
    state = _states(core, 16, pitch_up=math.radians(10.0))
    obs = core.observe(state)
    alpha_m = obs["air_data"][:, 0]
    err, _, _ = core._errors(state, noisy=True)
    v_m = err[:, 3] + cfg.airspeed
    ref = obs["cmd_ref"]
    a = -torch.ones(16, 4, dtype=F64)
    cmd, plain = core.command(state, a), core.command(state, a, protect=False)
    floor_e = ref[:, 0] - core.action_half[0] + 4.0 * (alpha_m - math.radians(1.0))
    floor_t = ref[:, 3] - core.action_half[3] + 0.5 * (60.0 - v_m)
    assert (floor_e > plain[:, 0]).sum() > 8 and (floor_t > plain[:, 3]).all()
    torch.testing.assert_close(cmd[:, 0], torch.maximum(plain[:, 0], floor_e)
                               .clamp(max=core.cmd_max[0]))
    torch.testing.assert_close(cmd[:, 3], torch.maximum(plain[:, 3], floor_t)
                               .clamp(max=core.cmd_max[3]))


def _check_attitude_limiter(option: str, angle: int, channel: int, limit_deg: float,
                            span_deg: float, seed: int):
    """The shared part of the bank and pitch limiter tests: ``option`` on (gain 3, limit
    ``limit_deg``) for 32 envs whose attitude angle ``x[:, angle]`` spans +-``span_deg``. Past
    the limit in the positive sense the command on ``channel`` is held at or above delta_ref -
    h + 3 (|angle| - limit), in the negative sense at or below the mirror image; the other
    channels never change, and inside the limit nothing at all. Returns what the callers'
    own checks need: the protected core, the state, the reference command, the angle and h."""
    off = _core()
    kind = option.removesuffix("_limiter")  # bank / pitch
    on = _core(**{option: True, f"{kind}_limit_deg": limit_deg, f"{kind}_limit_gain": 3.0})
    n = 32
    state = on.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    x = state["x"].clone()
    x[:, angle] = torch.linspace(-math.radians(span_deg), math.radians(span_deg), n, dtype=F64)
    state["x"] = x
    ref = on.bank.lookup(state["pattern"], state["s"]).delta_cmd
    ang = x[:, angle]
    push = 3.0 * (ang.abs() - math.radians(limit_deg))
    h = on.action_half[channel]
    others = [k for k in range(4) if k != channel]
    gen = torch.Generator().manual_seed(seed)
    for a in (-torch.ones(n, 4, dtype=F64), torch.ones(n, 4, dtype=F64),
              2 * torch.rand(n, 4, generator=gen, dtype=F64) - 1):
        plain, cmd = off.command(state, a), on.command(state, a)
        torch.testing.assert_close(cmd[:, others], plain[:, others])
        floor = (ref[:, channel] - h + push).clamp(max=on.cmd_max[channel])
        ceiling = (ref[:, channel] + h - push).clamp(min=on.cmd_min[channel])
        pos, neg = ang > 0, ang < 0
        assert (cmd[pos, channel] >= floor[pos] - 1e-12).all()
        assert (cmd[neg, channel] <= ceiling[neg] + 1e-12).all()
        inside = ang.abs() < math.radians(limit_deg)
        torch.testing.assert_close(cmd[inside, channel], plain[inside, channel])
    return on, state, ref, ang, h


def test_bank_limiter_bounds_the_aileron_in_both_directions() -> None:
    """``env.bank_limiter``: past bank_limit_deg of right bank the aileron is held at or above
    delta_A,ref - h + K (phi_m - limit) (positive aileron rolls left), in left bank at or below
    the mirror image; nothing else changes, and below the limit nothing at all."""
    on, state, ref, phi, h = _check_attitude_limiter("bank_limiter", angle=6, channel=1,
                                                     limit_deg=40.0, span_deg=80.0, seed=4)
    # far past the limit the protection rolls back against a full roll-in command
    steep = phi > math.radians(40.0) + h / 3.0 + 0.05
    assert steep.any()
    rolled_in = on.command(state, -torch.ones(len(phi), 4, dtype=F64))[:, 1]
    assert (rolled_in[steep] > ref[steep, 1]).all()
    with pytest.raises(ValueError, match="bank_limit_deg"):
        EnvConfig(bank_limit_deg=90.0)
    with pytest.raises(ValueError, match="bank_limiter must be"):
        EnvConfig(bank_limiter="yes")
    assert EnvConfig(bank_limiter=True).interface_key() != EnvConfig().interface_key()


def test_bank_limit_trimmed_moves_the_bounds_with_the_trim_bias() -> None:
    """``env.bank_limit_trimmed``: with the integrating trim the bank limiter's bounds are about
    delta_A,ref + b; with b = 0, or without the option, they are the plain limiter's."""
    common = dict(bank_limiter=True, bank_limit_deg=40.0, bank_limit_gain=3.0, auto_trim=True,
                  auto_trim_channels=("dA",))
    plain, moved = _core(**common), _core(bank_limit_trimmed=True, **common)
    n = 32
    state = plain.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    x = state["x"].clone()
    x[:, 6] = torch.linspace(-math.radians(80.0), math.radians(80.0), n, dtype=F64)
    state["x"] = x
    a = 2 * torch.rand(n, 4, generator=torch.Generator().manual_seed(5), dtype=F64) - 1
    torch.testing.assert_close(moved.command(state, a), plain.command(state, a))  # b = 0
    bias = torch.zeros(n, 4, dtype=F64)
    bias[:, 1] = 0.1
    state["trim_bias"] = bias
    ref = plain.bank.lookup(state["pattern"], state["s"]).delta_cmd
    phi = x[:, 6]
    push = 3.0 * (phi.abs() - math.radians(40.0))
    h = plain.action_half[1]
    for act in (-torch.ones(n, 4, dtype=F64), torch.ones(n, 4, dtype=F64), a):
        cmd, old = moved.command(state, act), plain.command(state, act)
        torch.testing.assert_close(cmd[:, [0, 2, 3]], old[:, [0, 2, 3]])
        floor = (ref[:, 1] + 0.1 - h + push).clamp(max=moved.cmd_max[1])
        ceiling = (ref[:, 1] + 0.1 + h - push).clamp(min=moved.cmd_min[1])
        right, left = phi > 0, phi < 0
        assert (cmd[right, 1] >= floor[right] - 1e-12).all()
        assert (cmd[left, 1] <= ceiling[left] + 1e-12).all()
    # a full left-roll command in steep left bank: the plain ceiling is 0.1 lower
    steep_left = phi < -(math.radians(40.0) + 0.05)
    full = torch.ones(n, 4, dtype=F64)
    gap = moved.command(state, full)[steep_left, 1] - plain.command(state, full)[steep_left, 1]
    assert (gap > 0.05).any() and (gap >= -1e-12).all()
    with pytest.raises(ValueError, match="bank_limit_trimmed must be"):
        EnvConfig(bank_limit_trimmed="yes")
    assert (EnvConfig(bank_limiter=True, bank_limit_trimmed=True).interface_key()
            != EnvConfig(bank_limiter=True).interface_key())


def test_pitch_limiter_bounds_the_elevator_in_both_directions() -> None:
    """``env.pitch_limiter``: past pitch_limit_deg nose up the elevator is held at or above
    delta_E,ref - h + K (theta_m - limit) (positive elevator pitches nose down), nose down at
    or below the mirror image; nothing else changes, and inside the limit nothing at all."""
    on, state, ref, theta, h = _check_attitude_limiter("pitch_limiter", angle=7, channel=0,
                                                       limit_deg=30.0, span_deg=55.0, seed=6)
    # far past the limit nose up, a full nose-up command is turned into a nose-down one
    steep = theta > math.radians(30.0) + h / 3.0 + 0.05
    assert steep.any()
    full_up = -torch.ones(len(theta), 4, dtype=F64)
    assert (on.command(state, full_up)[steep, 0] > ref[steep, 0]).all()
    with pytest.raises(ValueError, match="pitch_limit_deg"):
        EnvConfig(pitch_limit_deg=60.0)
    with pytest.raises(ValueError, match="pitch_limiter must be"):
        EnvConfig(pitch_limiter=1)
    with pytest.raises(ValueError, match="pitch_limit_gain"):
        EnvConfig(pitch_limit_gain=0.0)
    assert EnvConfig(pitch_limiter=True).protected
    assert EnvConfig(pitch_limiter=True).interface_key() != EnvConfig().interface_key()


def test_attitude_lead_bounds_the_predicted_attitude() -> None:
    """``env.attitude_lead`` T: the bank and pitch limiters bound the attitude predicted T
    seconds ahead, (phi, theta) + T (phi_dot, theta_dot) from the body rates. Without rates
    that is the plain limiters' bound; rolling or pitching towards a limit, the bound comes
    earlier, and away from it later."""
    common = dict(bank_limiter=True, bank_limit_deg=40.0, bank_limit_gain=3.0,
                  pitch_limiter=True, pitch_limit_deg=30.0, pitch_limit_gain=3.0)
    plain, led = _core(**common), _core(attitude_lead=0.4, **common)
    n = 32
    state = plain.initial_state(torch.arange(n), torch.zeros(n, dtype=torch.long))
    x = state["x"].clone()
    x[:, 6] = torch.linspace(-math.radians(70.0), math.radians(70.0), n, dtype=F64)
    x[:, 7] = torch.linspace(math.radians(50.0), -math.radians(50.0), n, dtype=F64)
    x[:, 9:12] = 0.0
    state["x"] = x
    gen = torch.Generator().manual_seed(8)
    acts = (-torch.ones(n, 4, dtype=F64), torch.ones(n, 4, dtype=F64),
            2 * torch.rand(n, 4, generator=gen, dtype=F64) - 1)
    for a in acts:  # no body rates: no lead
        torch.testing.assert_close(led.command(state, a), plain.command(state, a))
    rates = torch.empty(n, 3, dtype=F64).uniform_(-1.0, 1.0, generator=gen)
    x[:, 9:12] = rates
    state["x"] = x
    ahead = x[:, 6:8] + 0.4 * euler_rates(x[:, 6:9], rates)[:, :2]
    moved = dict(state, x=torch.cat((x[:, :6], ahead, x[:, 8:]), dim=-1))
    for a in acts:  # the led limiters are the plain ones on the predicted attitude
        cmd = led.command(state, a)
        expect = plain.command(moved, a)
        torch.testing.assert_close(cmd[:, :2], expect[:, :2])
        torch.testing.assert_close(cmd[:, 2:], plain.command(state, a)[:, 2:])
    # rolling right at 1 rad/s from 30 deg of right bank: led, a full right-roll command is
    # bounded already (predicted 53 deg), plain not yet
    x[:, 6], x[:, 7], x[:, 9:12] = math.radians(30.0), 0.0, 0.0
    x[:, 9] = 1.0
    state["x"] = x
    right = -torch.ones(n, 4, dtype=F64)
    assert (led.command(state, right)[:, 1] > plain.command(state, right)[:, 1] + 0.1).all()
    for bad in (-0.1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="attitude_lead must be"):
            EnvConfig(bank_limiter=True, attitude_lead=bad)
    with pytest.raises(ValueError, match="needs env.bank_limiter or env.pitch_limiter"):
        EnvConfig(attitude_lead=0.3)
    assert (EnvConfig(bank_limiter=True, attitude_lead=0.3).interface_key()
            != EnvConfig(bank_limiter=True).interface_key())
