"""The path-error integrator (``env.path_integrator``): a bias b on the observed cross-track and
down errors, b_k+1 = clip(b_k + dt * gain * e_k+1, -limit, limit), that only the aircraft's
observation sees."""

from __future__ import annotations

import pytest
import torch
from _compare import aircraft_observations_match

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import TRACKING_NAMES
from cz150_marl.export import observation_normaliser

CROSS, DOWN = TRACKING_NAMES.index("cross"), TRACKING_NAMES.index("down")
N = 6


def _cores(**changes) -> tuple[GameCore, GameCore]:
    cfg = EnvConfig(uncertainty="adversarial", dtype="float64", **changes)
    on = GameCore(cfg.replace(path_integrator=True))
    return on, GameCore(cfg)


def _actions(n: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    return (0.3 * (2 * torch.rand(n, 4, generator=gen, dtype=torch.float64) - 1),
            2 * torch.rand(n, 6, generator=gen, dtype=torch.float64) - 1)


@pytest.mark.parametrize("changes, match", [
    (dict(path_integrator="yes"), "path_integrator must be"),
    (dict(path_integral_gain=0.0), "path_integral_gain"),
    (dict(path_integral_gain=float("inf")), "path_integral_gain"),
    (dict(path_integral_limit=-1.0), "path_integral_limit"),
])
def test_bad_config_raises(changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        EnvConfig(**changes)


def test_default_off_and_part_of_the_interface() -> None:
    plain = GameCore(EnvConfig(uncertainty="stochastic"))
    state, obs = plain.fresh(torch.arange(2), torch.zeros(2, dtype=torch.long))
    assert "path_bias" not in state and "path_bias" not in obs
    for changes in (dict(path_integrator=True), dict(path_integral_gain=0.1),
                    dict(path_integral_limit=3.0)):
        assert EnvConfig(**changes).interface_key() != EnvConfig().interface_key()


def test_bias_law_with_clipping_and_what_each_agent_sees() -> None:
    """b_0 = 0; b_k+1 = clip(b_k + dt g e_k+1) on the measured, unbiased errors; the aircraft
    observes squash((e + b) / scale) in the cross and down channels and every other channel
    as without the integrator; the adversary, the reported tracking error and the reward
    (true errors) do not see b."""
    on, off = _cores(path_integral_gain=2.0, path_integral_limit=0.3)
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    (s_on, o_on), (s_off, o_off) = on.fresh(seeds, ep), off.fresh(seeds, ep)
    assert torch.equal(s_on["path_bias"], torch.zeros(N, 2, dtype=torch.float64))
    gen = torch.Generator().manual_seed(3)
    g, lim = on.cfg.dt * 2.0, 0.3
    b = torch.zeros(N, 2, dtype=torch.float64)
    clipped = False
    for _ in range(60):
        a, adv = _actions(N, gen)
        s_on, o_on = on.step(s_on, a, adv)
        # the same world state stepped without the integrator: the same physics and draws
        s_off = {k: v for k, v in s_on.items() if k != "path_bias"}
        o_off = off.observe(s_off)
        torch.testing.assert_close(o_on["path_bias"], b)
        torch.testing.assert_close(o_on["tracking_error"], o_off["tracking_error"])
        torch.testing.assert_close(o_on["adversary"], o_off["adversary"])
        shifted = o_off["tracking_error"][:, [CROSS, DOWN]] + b
        want = (shifted / on.track_scale[[CROSS, DOWN]]).clamp(-1, 1)
        torch.testing.assert_close(o_on["aircraft"][:, [CROSS, DOWN]], want)
        rest = [i for i in range(on.obs_dim["aircraft"]) if i not in (CROSS, DOWN)]
        torch.testing.assert_close(o_on["aircraft"][:, rest], o_off["aircraft"][:, rest])
        b_new = b + g * o_on["tracking_error"][:, [CROSS, DOWN]]
        clipped |= bool((b_new.abs() > lim).any())
        b = b_new.clamp(-lim, lim)
        torch.testing.assert_close(s_on["path_bias"], b)
    assert clipped and b.abs().max() == pytest.approx(lim)


def test_reward_and_dynamics_ignore_the_bias() -> None:
    on, off = _cores()
    seeds, ep = torch.arange(N), torch.zeros(N, dtype=torch.long)
    state, _ = on.fresh(seeds, ep)
    state["path_bias"] = torch.full((N, 2), 4.0, dtype=torch.float64)
    gen = torch.Generator().manual_seed(4)
    a, adv = _actions(N, gen)
    new_on, out_on = on.step(state, a, adv)
    new_off, out_off = off.step({k: v for k, v in state.items() if k != "path_bias"}, a, adv)
    for k in ("reward", "path_error", "cmd", "delta_c"):
        torch.testing.assert_close(out_on[k], out_off[k])
    torch.testing.assert_close(new_on["x"], new_off["x"])


def test_raw_observation_carries_the_shifted_errors() -> None:
    """What an exported policy takes: its normalised form is the env's observation."""
    on, _ = _cores(obs_squash="clip", integral_channels=("cross",))
    state, obs = on.fresh(torch.arange(N), torch.zeros(N, dtype=torch.long))
    state["path_bias"] = torch.linspace(-5.0, 5.0, 2 * N, dtype=torch.float64).reshape(N, 2)
    obs = on.observe(state)
    raw = on.raw_observation(state, obs)
    torch.testing.assert_close(raw[:, [CROSS, DOWN]],
                               obs["tracking_error"][:, [CROSS, DOWN]] + state["path_bias"])
    offset, scale = observation_normaliser(on)
    torch.testing.assert_close(((raw - offset.double()) / scale.double()).clamp(-1, 1),
                               obs["aircraft"])


def test_filtered_channels_filter_the_shifted_error() -> None:
    on, _ = _cores(integral_channels=("cross",), integral_tau=0.5)
    state, _ = on.fresh(torch.arange(N), torch.zeros(N, dtype=torch.long))
    state["path_bias"] = torch.full((N, 2), 2.0, dtype=torch.float64)
    m = state["integ"].clone()
    gen = torch.Generator().manual_seed(5)
    a, adv = _actions(N, gen)
    new, out = on.step(state, a, adv)
    e = out["tracking_error"][:, CROSS:CROSS + 1] + 2.0
    torch.testing.assert_close(new["integ"], m + on.cfg.dt / 0.5 * (e - m))


def test_pettingzoo_equals_the_native_env_with_the_integrator() -> None:
    options = dict(uncertainty="stochastic", path_integrator=True, path_integral_gain=1.0)
    steps = aircraft_observations_match(options, seed=7, action=0.05, max_steps=40)
    assert steps > 5
