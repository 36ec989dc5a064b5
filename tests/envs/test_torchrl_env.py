"""Native batched TorchRL env and TorchRL's PettingZooWrapper around ``cz150_rarl_v1``."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.core import GameCore
from cz150_marl.envs.pettingzoo_env import parallel_env
from cz150_marl.envs.torchrl_env import INFO_KEYS, make_torchrl_env
from cz150_marl.uncertainty import UncertaintyProcess

MODES = ("adversarial", "stochastic", "none")
SHORT = dict(kappas=(0.02,), gammas=(0.0,))


def set_actions(env, td, gen, scale=1.0):
    for g in env.groups:
        dim = env.core.act_dim[g]
        td[g, "action"] = scale * (2 * torch.rand(env.batch_size[0], 1, dim, generator=gen) - 1)
    return td


# ---------------------------------------------------------------------- specs
@pytest.mark.parametrize("mode", MODES)
def test_check_env_specs_native(mode):
    env = make_torchrl_env(4, seed=0, uncertainty=mode)
    check_env_specs(env, seed=0)
    want = ("aircraft", "adversary") if mode == "adversarial" else ("aircraft",)
    assert env.groups == want
    for g in want:
        assert set(env.observation_spec[g, "info"].keys()) == set(INFO_KEYS)


def test_check_env_specs_with_fixed_adversary():
    env = make_torchrl_env(3, seed=0, opponents={"adversary": lambda obs: -obs[:, 13:19]})
    check_env_specs(env, seed=0)
    assert env.groups == ("aircraft",)
    for spec in (env.observation_spec, env.action_spec, env.reward_spec):
        assert "adversary" not in spec.keys()


def test_check_env_specs_pettingzoo_wrapper_and_layout():
    wrapped = PettingZooWrapper(parallel_env(), seed=0)
    check_env_specs(wrapped, seed=0)
    assert wrapped.group_map == {"aircraft": ["aircraft"], "adversary": ["adversary"]}
    native = make_torchrl_env(2)
    # the native env is laid out exactly like the wrapper, plus its batch dimension
    for name in ("observation_spec", "action_spec", "reward_spec", "done_spec"):
        w, n = getattr(wrapped, name), getattr(native, name)
        w_keys = set(w.keys(True, True))
        assert w_keys == set(n.keys(True, True)), name
        for key in w_keys:
            assert n[key].shape[1:] == w[key].shape, (name, key)
            assert n[key].dtype == w[key].dtype, (name, key)


@pytest.mark.parametrize("mode", ["stochastic", "none"])
def test_check_env_specs_pettingzoo_wrapper_single_agent(mode):
    wrapped = PettingZooWrapper(parallel_env(uncertainty=mode, **SHORT), seed=0)
    check_env_specs(wrapped, seed=0)
    assert wrapped.group_map == {"aircraft": ["aircraft"]}


# ------------------------------------------------------------- step semantics
def test_zero_sum_and_observation_bounds():
    env = make_torchrl_env(8, seed=1)
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    for _ in range(60):
        out, td = env.step_and_maybe_reset(set_actions(env, td, gen))
        nxt = out["next"]
        assert torch.equal(nxt["adversary", "reward"], -nxt["aircraft", "reward"])
        for g in env.groups:
            obs = nxt[g, "observation"]
            assert obs.dtype == torch.float32 and torch.isfinite(obs).all()
            assert (obs.abs() <= 1.0).all()
            assert env.observation_spec[g, "observation"].is_in(obs)


def test_out_of_range_actions_are_clipped():
    big, clipped = make_torchrl_env(4, seed=2, **SHORT), make_torchrl_env(4, seed=2, **SHORT)
    gen = torch.Generator().manual_seed(1)
    td_big, td_clip = big.reset(), clipped.reset()
    for _ in range(25):
        set_actions(big, td_big, gen, scale=3.0)
        for g in big.groups:
            td_clip[g, "action"] = td_big[g, "action"].clamp(-1.0, 1.0)
        out_big, td_big = big.step_and_maybe_reset(td_big)
        out_clip, td_clip = clipped.step_and_maybe_reset(td_clip)
        assert (out_big["next"] == out_clip["next"]).all()


def test_fixed_aircraft_without_clip_is_limited_by_spec1_only():
    """A fixed aircraft policy with ``clip_action = False`` (the UIC) reaches the command limits
    beyond the half range; with the default it is clipped to [-1, 1] like any agent."""
    class Big:
        def __init__(self, clip):
            self.clip_action = clip

        def __call__(self, obs):
            return torch.tensor([[0.0, 3.0, -3.0, 0.0]]).expand(obs.shape[0], 4)

    cmds = {}
    for clip in (True, False):
        env = make_torchrl_env(2, seed=4, opponents={"aircraft": Big(clip)}, **SHORT)
        td = env.reset()
        td["adversary", "action"] = torch.zeros(2, 1, 6)
        pattern, s0 = env.state["pattern"].clone(), env.state["s"].clone()
        cmds[clip] = env.step(td)["next", "adversary", "info", "cmd"][:, 0]
        ref = env.core.bank.lookup(pattern, s0)
    half = env.core.action_half
    lo, hi = env.core.cmd_min, env.core.cmd_max
    torch.testing.assert_close(cmds[True][:, 1:3] - ref.delta_cmd[:, 1:3],
                               torch.stack([half[1], -half[2]]).expand(2, 2).float())
    torch.testing.assert_close(cmds[False][:, 1], hi[1].expand(2).float())  # at the limit
    torch.testing.assert_close(cmds[False][:, 2], lo[2].expand(2).float())
    assert (cmds[False][:, 1] > cmds[True][:, 1]).all()
    assert GameCore.clips_action(object()) and not GameCore.clips_action(Big(False))


def test_invalid_actions_raise_naming_the_agent():
    env = make_torchrl_env(2, seed=0, **SHORT)
    td = env.reset()
    td["aircraft", "action"] = torch.zeros(2, 1, 4)
    td["adversary", "action"] = torch.zeros(2, 1, 6)
    bad = td.clone()
    bad["adversary", "action"][0, 0, 2] = float("nan")
    with pytest.raises(ValueError, match="adversary.*non-finite"):
        env.step(bad)
    bad = td.clone()
    bad["aircraft", "action"][1, 0, 0] = float("inf")
    with pytest.raises(ValueError, match="aircraft.*non-finite"):
        env.step(bad)
    bad = td.clone()
    bad["aircraft", "action"] = torch.zeros(2, 1, 3)  # the wrong shape
    with pytest.raises(ValueError, match="aircraft.*shape"):
        env.step(bad)
    env.step(td)  # the env still works


def test_departure_terminates_with_finite_observations():
    env = make_torchrl_env(3, seed=0, **SHORT)
    td = env.reset()
    td["aircraft", "action"] = torch.ones(3, 1, 4)  # full deflection on every channel
    td["adversary", "action"] = torch.ones(3, 1, 6)
    done = torch.zeros(3, dtype=torch.bool)
    for _ in range(500):
        nxt = env.step(td)["next"]
        for g in env.groups:
            assert torch.isfinite(nxt[g, "observation"]).all()
        done |= nxt["terminated"][:, 0]
        assert not nxt["truncated"].any()
        if done.all():
            break
        for g in env.groups:  # keep the (constant) actions
            nxt[g, "action"] = td[g, "action"]
        td = nxt
    assert done.all()
    # a hand-set absurd state: a NaN velocity terminates that env (only), finitely
    env.reset()
    env.state["x"][1, 4] = float("nan")
    nxt = env.step(td)["next"]
    assert nxt["terminated"][:, 0].tolist() == [False, True, False]
    assert torch.isfinite(nxt["aircraft", "observation"]).all()
    assert torch.isfinite(nxt["aircraft", "reward"]).all()


# ----------------------------------------------------------- fixed opponents
def test_fixed_adversary_drives_delta_c():
    calls = []

    def adversary(obs):
        assert obs.shape == (4, 19)
        k = len(calls)
        a = torch.full((4, 6), 1.0 if k < 150 else -0.2)  # envs 2, 3: up, then down
        a[0] = 1.0  # env 0 pushes up all the time, env 1 down
        a[1] = -1.0
        calls.append(a)
        return a

    env = make_torchrl_env(4, seed=3, opponents={"adversary": adversary}, **SHORT,
                           disturbances=DisturbanceConfig.quiet())
    assert env.groups == ("aircraft",)
    assert "adversary" not in env.observation_spec.keys()
    process = UncertaintyProcess(env.core.params.uncertainty, "adversarial", dt=env.core.cfg.dt)
    td = env.reset()
    d0 = env._state["delta_c"].clone()
    delta_c = d0.clone()
    td["aircraft", "action"] = torch.zeros(4, 1, 4)
    n = 0
    for _ in range(160):
        nxt = env.step(td)["next"]
        if nxt["done"].any():
            break
        n += 1
        delta_c = process.step(delta_c, calls[-1])
        assert torch.equal(nxt["aircraft", "info", "delta_c"][:, 0], delta_c)
        nxt["aircraft", "action"] = td["aircraft", "action"]
        td = nxt
    assert n >= 10
    # env 0 pushed up, env 1 down at the full per-step rate, until the amplitude box stops them
    torch.testing.assert_close(delta_c[0], torch.minimum(d0[0] + n * process.step_max,
                                                         process.delta_max))
    torch.testing.assert_close(delta_c[1], torch.maximum(d0[1] + n * process.step_min,
                                                         process.delta_min))


def test_fixed_adversary_with_context():
    seen = []

    class Scheduled:
        uses_context = True

        def __call__(self, obs, context):
            seen.append(sorted(context))
            return torch.zeros(obs.shape[0], 6)

        def reset(self, mask):
            seen.append(("reset", mask.tolist()))

    env = make_torchrl_env(2, seed=0, opponents={"adversary": Scheduled()}, **SHORT)
    td = env.reset()
    td["aircraft", "action"] = torch.zeros(2, 1, 4)
    env.step(td)
    assert seen[0] == ("reset", [True, True])
    assert {"tracking_error", "cmd_ref", "kappa", "gamma", "t"} <= set(seen[1])


def test_unknown_opponent_rejected():
    with pytest.raises(ValueError, match="adversary"):
        make_torchrl_env(2, uncertainty="none", opponents={"adversary": lambda o: o})
    with pytest.raises(ValueError, match="nothing left"):
        make_torchrl_env(2, uncertainty="none", opponents={"aircraft": lambda o: o})


def test_config_and_fields_are_exclusive():
    with pytest.raises(ValueError, match="not both"):
        make_torchrl_env(2, config=EnvConfig(), uncertainty="none")


def test_info_keys_subset_and_unknown_key() -> None:
    env = make_torchrl_env(num_envs=3, info_keys=("path_error",))
    check_env_specs(env)
    td = env.rand_step(env.reset())
    assert set(td["next", "aircraft", "info"].keys()) == {"path_error"}
    with pytest.raises(ValueError, match="unknown info key"):
        make_torchrl_env(num_envs=2, info_keys=("bogus",))


def test_adversary_mask_draws_stochastic_delta_c_where_off():
    """Envs with the mask off evolve exactly as the stochastic mode (same seeded draws); envs
    with it on follow the adversary."""
    n = 4
    adv = make_torchrl_env(n, seed=5, uncertainty="adversarial", **SHORT)
    sto = make_torchrl_env(n, seed=5, uncertainty="stochastic", **SHORT)
    mask = torch.tensor([True, False, True, False])
    adv.set_adversary_mask(mask)
    ta, ts = adv.reset(), sto.reset()
    for _ in range(15):
        ta["aircraft", "action"] = torch.zeros(n, 1, 4)
        ta["adversary", "action"] = torch.ones(n, 1, 6)
        ts["aircraft", "action"] = torch.zeros(n, 1, 4)
        na, ns = adv.step(ta)["next"], sto.step(ts)["next"]
        da = na["aircraft", "info", "delta_c"][:, 0]
        ds = ns["aircraft", "info", "delta_c"][:, 0]
        assert torch.equal(da[~mask], ds[~mask])
        assert not torch.equal(da[mask], ds[mask])
        ta, ts = na, ns
    adv.set_adversary_mask(None)
    with pytest.raises(ValueError, match="shape"):
        adv.set_adversary_mask(torch.ones(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="adversarial"):
        sto.set_adversary_mask(torch.ones(n, dtype=torch.bool))
