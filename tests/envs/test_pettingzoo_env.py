"""PettingZoo ParallelEnv ``cz150_rarl_v1``: API conformance, determinism, pickling, physics."""

from __future__ import annotations

import inspect
import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test

import cz150_marl
from cz150_marl.envs.channels import KAPPA_SCALE, PRIVILEGED_NAMES, REWARD_TERMS
from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.pettingzoo_env import Cz150ParallelEnv, parallel_env, space_tables
from cz150_marl.envs.torchrl_env import INFO_KEYS

MODES = ("adversarial", "stochastic", "none")
# one pattern (the shortest, ~800 steps): cheap to build and to fly
SHORT = dict(kappas=(0.02,), gammas=(0.0,))
# EnvConfig.quiet() as plain options: no wind, turbulence, noise, delay, uncertainty, offset
QUIET = dict(
    uncertainty="none",
    disturbances=dict(wind=False, turbulence=False, sensor_noise=False, max_delay=0),
    initial_offset=dict(position=0.0, velocity=0.0, attitude=0.0, rates=0.0),
)


def random_actions(env, rng, scale=1.0):
    return {a: (scale * rng.uniform(-1, 1, env.action_space(a).shape)).astype(np.float32)
            for a in env.agents}


def play(env, seed, n_steps, scale=1.0, action_seed=0, options=None):
    """Reset with ``seed`` and play seeded random actions; list of (actions, step output)."""
    rng = np.random.default_rng(action_seed)
    first = env.reset(seed=seed, options=options)
    steps = []
    while env.agents and len(steps) < n_steps:
        actions = random_actions(env, rng, scale)
        steps.append((actions, env.step(actions)))
    return first, steps


def assert_same(a, b):
    """Deep exact equality of nested dicts / tuples / lists of arrays and scalars."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    else:
        assert np.array_equal(np.asarray(a), np.asarray(b)), (a, b)


# ------------------------------------------------------------------------ API
@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_parallel_api(mode):
    parallel_api_test(parallel_env(uncertainty=mode), num_cycles=300)


@pytest.mark.parametrize("mode", MODES)
def test_agents_spaces_metadata(mode):
    env = parallel_env(uncertainty=mode)
    want = ["aircraft", "adversary"] if mode == "adversarial" else ["aircraft"]
    assert env.possible_agents == want
    assert env.metadata["name"] == "cz150_rarl_v1"
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    assert env.metadata["is_parallelizable"] is True
    dims = {"aircraft": (30, 4), "adversary": (19, 6)}  # 27 paper channels + GPS velocity
    assert parallel_env(uncertainty=mode, observation="paper").observation_space(
        "aircraft").shape == (27,)
    for a in want:
        obs_space, act_space = env.observation_space(a), env.action_space(a)
        assert obs_space is env.observation_space(a) and act_space is env.action_space(a)
        assert obs_space.shape == (dims[a][0],) and act_space.shape == (dims[a][1],)
        assert obs_space.dtype == act_space.dtype == np.float32
        assert np.all(obs_space.low == -1) and np.all(obs_space.high == 1)
        assert np.all(act_space.low == -1) and np.all(act_space.high == 1)


def test_public_constructor_and_options():
    env = cz150_marl.parallel_env(uncertainty="stochastic", **SHORT)
    assert isinstance(env, Cz150ParallelEnv) and env.cfg.uncertainty == "stochastic"
    assert parallel_env(config=EnvConfig.quiet(**SHORT)).cfg == EnvConfig.quiet(**SHORT)
    with pytest.raises(ValueError, match="not both"):
        parallel_env(config=EnvConfig(), uncertainty="none")
    with pytest.raises(ValueError, match="unknown env config"):
        parallel_env(uncertainty_mode="none")
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="ascii")


def test_infos_have_the_torchrl_keys_at_reset_and_step():
    env = parallel_env(**SHORT)
    _, infos = env.reset(seed=0)
    _, _, _, _, step_infos = env.step(random_actions(env, np.random.default_rng(0), 0.1))
    for info in (*infos.values(), *step_infos.values()):
        assert list(info) == list(INFO_KEYS)
        for k, shape in INFO_KEYS.items():
            v = np.asarray(info[k])
            assert v.dtype == np.float32 and v.shape == shape, k
    assert all(infos["aircraft"][f"reward_{n}"] == 0 for n in REWARD_TERMS)
    assert infos["aircraft"]["path_error"] > 0  # the random initial offset


def test_step_after_done_and_before_reset_raise():
    env = parallel_env(**SHORT)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"aircraft": np.zeros(4), "adversary": np.zeros(6)})
    play(env, 0, 10_000)
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


# -------------------------------------------------------- seeding, determinism
def test_same_seed_same_whole_episode():
    a, b = parallel_env(**SHORT), parallel_env(**SHORT)
    first_a, steps_a = play(a, 11, 10_000, scale=0.5)
    first_b, steps_b = play(b, 11, 10_000, scale=0.5)
    assert not a.agents and not b.agents  # whole episodes
    assert_same(first_a, first_b)
    assert_same(steps_a, steps_b)
    # a different seed gives a different episode
    first_c, _ = play(parallel_env(**SHORT), 12, 1)
    assert not np.array_equal(first_a[0]["aircraft"], first_c[0]["aircraft"])


def test_episode_counter():
    env = parallel_env(**SHORT)
    obs0, _ = env.reset(seed=5)
    assert env.seed_and_episode == (5, 0)
    obs1, _ = env.reset()
    assert env.seed_and_episode == (5, 1)
    assert not np.array_equal(obs0["aircraft"], obs1["aircraft"])
    again, _ = env.reset(seed=5)  # a new seed restarts the count
    assert env.seed_and_episode == (5, 0)
    assert_same(obs0, again)


def test_pickle_round_trip_continues_identically():
    env = parallel_env(**SHORT)
    rng = np.random.default_rng(3)
    env.reset(seed=21)
    for _ in range(10):
        env.step(random_actions(env, rng, 0.3))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.agents == env.agents and clone.seed_and_episode == env.seed_and_episode
    for _ in range(20):
        actions = random_actions(env, rng, 0.3)
        assert_same(env.step(actions), clone.step(actions))
        if not env.agents:
            break
    assert_same(env.reset(), clone.reset())  # the episode counter travelled too


# ------------------------------------------------------------- step semantics
def test_zero_sum_observation_bounds_and_reward_terms():
    env = parallel_env(uncertainty="adversarial")
    first, steps = play(env, 2, 200, scale=0.5)
    for obs in [first[0]] + [out[0] for _, out in steps]:
        for a, o in obs.items():
            assert o.dtype == np.float32 and env.observation_space(a).contains(o)
            assert np.all(np.abs(o) <= 1.0)
    for _, (_, rewards, _, _, infos) in steps:
        assert rewards["adversary"] == -rewards["aircraft"]  # exactly
        terms = [infos["aircraft"][f"reward_{n}"] for n in REWARD_TERMS]
        assert rewards["aircraft"] == pytest.approx(float(sum(terms)), rel=1e-5, abs=1e-6)
        assert_same(infos["aircraft"], infos["adversary"])


def test_out_of_range_actions_are_clipped():
    big, clipped = parallel_env(**SHORT), parallel_env(**SHORT)
    big.reset(seed=4)
    clipped.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        actions = {a: 3.0 * v for a, v in random_actions(big, rng).items()}
        out_big = big.step(actions)
        out_clip = clipped.step({a: np.clip(v, -1, 1) for a, v in actions.items()})
        assert_same(out_big, out_clip)
        if not big.agents:
            break


def test_invalid_actions_raise_naming_the_agent():
    env = parallel_env(**SHORT)
    env.reset(seed=0)
    good = {"aircraft": np.zeros(4, np.float32), "adversary": np.zeros(6, np.float32)}
    with pytest.raises(ValueError, match="aircraft.*shape"):
        env.step({**good, "aircraft": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="aircraft.*shape"):
        env.step({**good, "aircraft": np.zeros((1, 4), np.float32)})
    with pytest.raises(ValueError, match="adversary.*non-finite"):
        env.step({**good, "adversary": np.array([0, 0, np.nan, 0, 0, 0], np.float32)})
    with pytest.raises(ValueError, match="aircraft.*non-finite"):
        env.step({**good, "aircraft": np.array([np.inf, 0, 0, 0])})
    with pytest.raises(ValueError, match="missing action for agent 'adversary'"):
        env.step({"aircraft": good["aircraft"]})
    assert env.game_state["t"].item() == 0  # nothing was stepped
    env.step(good)
    solo = parallel_env(uncertainty="none", **SHORT)
    solo.reset(seed=0)
    with pytest.raises(ValueError, match="adversary"):
        solo.step(good)


def test_departure_terminates_with_finite_observations():
    env = parallel_env(**SHORT)
    env.reset(seed=1)
    full = {"aircraft": np.ones(4, np.float32), "adversary": np.ones(6, np.float32)}
    for _ in range(500):
        obs, rewards, term, trunc, infos = env.step(full)
        assert all(np.isfinite(o).all() for o in obs.values())
        if not env.agents:
            break
    assert term["aircraft"] and not trunc["aircraft"], "no departure in 500 steps"
    # a hand-set absurd state (non-finite velocity) terminates at once, finitely
    env.reset(seed=1)
    env.game_state["x"][0, 3] = float("nan")
    obs, rewards, term, _, infos = env.step({a: np.zeros_like(v) for a, v in full.items()})
    assert term == {"aircraft": True, "adversary": True} and env.agents == []
    assert all(np.isfinite(o).all() for o in obs.values())
    assert np.isfinite(rewards["aircraft"])
    assert all(np.isfinite(v).all() for v in infos["aircraft"].values())


# --------------------------------------------------------------------- physics
@pytest.mark.slow
def test_quiet_trim_flight_stays_on_the_first_straight():
    """Zero action = reference (trim) inputs, no disturbances: the trim is exact on S1."""
    env = parallel_env(**QUIET)
    _, infos = env.reset(seed=0, options={"pattern": (0.02, 0.0)})
    s1_end = env.core.bank.paths[int(env.game_state["pattern"][0])].segments[0].s_end  # 100 m
    errors = [infos["aircraft"]["path_error"]]
    while float(env.game_state["s"][0]) < s1_end - 1.0:
        _, _, term, trunc, infos = env.step({"aircraft": np.zeros(4, np.float32)})
        assert not (term["aircraft"] or trunc["aircraft"])
        errors.append(infos["aircraft"]["path_error"])
    assert len(errors) > 100  # ~100 m at 21 m/s, 0.04 s steps
    assert max(errors) < 0.1


@pytest.mark.slow
def test_open_loop_flight_in_wind_and_turbulence_fails():
    """The same open-loop flight with the default disturbances ends far off the path."""
    env = parallel_env(uncertainty="none")
    env.reset(seed=0, options={"pattern": (0.02, 0.0)})
    errors, terminated = [], False
    while env.agents:
        _, _, term, _, infos = env.step({"aircraft": np.zeros(4, np.float32)})
        errors.append(infos["aircraft"]["path_error"])
        terminated = term["aircraft"]
    assert terminated or max(errors) > 20.0


def test_reset_options_fix_pattern_wind_delay():
    env = parallel_env()
    obs, _ = env.reset(seed=0, options={"pattern": (-0.012, 0.11), "wind": (1.0, -2.0, 0.0),
                                        "delay": 1})
    state = env.game_state
    assert env.core.bank.patterns[int(state["pattern"][0])] == (-0.012, 0.11)
    assert torch.equal(state["wind"][0], torch.tensor([1.0, -2.0, 0.0]))
    assert int(state["delay"][0]) == 1
    assert obs["aircraft"][25] == pytest.approx(0.0)  # S1 is straight: kappa = 0
    env.reset(seed=0, options={"pattern": 7, "delay": 0})
    assert int(env.game_state["pattern"][0]) == 7 and int(env.game_state["delay"][0]) == 0
    with pytest.raises(ValueError, match="unknown pattern"):
        env.reset(options={"pattern": (0.5, 0.0)})
    with pytest.raises(ValueError, match="delay"):
        env.reset(options={"delay": 2})
    with pytest.raises(ValueError, match="wind"):
        env.reset(options={"wind": (1.0, 2.0)})
    with pytest.warns(UserWarning, match="unknown reset option"):
        env.reset(options={"patern": 3})
    # the turn's curvature shows up once the virtual vehicle is on T1
    env.reset(seed=0, options={"pattern": (-0.012, 0.11)})
    t1 = env.core.bank.paths[int(env.game_state["pattern"][0])].segments[1]
    env.game_state["s"][0] = t1.s_start + 5.0  # > window_back past the start of T1
    obs, *_ = env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
    assert obs["aircraft"][25] == pytest.approx(-0.012 / KAPPA_SCALE)


def test_state_is_the_observation_and_the_hidden_variables():
    env = parallel_env()
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    obs, _ = env.reset(seed=3, options={"wind": (0.0, 4.0, 0.0), "delay": 1})
    for _ in range(5):
        obs, _, _, _, infos = env.step(random_actions(env, np.random.default_rng(1), 1.0))
    state = env.state()
    od = env.observation_space("aircraft").shape[0]
    assert state.dtype == np.float32 and env.state_space.contains(state)
    assert np.array_equal(state[:od], obs["aircraft"])
    hidden = dict(zip(PRIVILEGED_NAMES, state[od:], strict=True))
    # Delta_C as the adversary observes it, from the same state
    assert np.allclose(state[od:od + 6], obs["adversary"][13:19], atol=1e-6)
    assert hidden["delay"] == 1.0
    # a 4 m/s east wind in the path frame of the first (northbound) straight: from the left
    ref = env.core.bank.lookup(env.game_state["pattern"], env.game_state["s"])
    course = float(ref.course[0])
    assert hidden["wind_cross"] == pytest.approx(0.4 * np.cos(course), abs=1e-5)
    assert hidden["wind_along"] == pytest.approx(0.4 * np.sin(course), abs=1e-5)
    assert hidden["wind_down"] == 0.0


# ---------------------------------------------------------------------- render
def test_render_rgb_array():
    env = parallel_env(render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
    assert env.flown_positions().shape == (6, 3)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.min() < 128 < img.max()  # something was drawn
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert parallel_env(**SHORT).render() is None


@pytest.mark.slow
def test_matplotlib_is_imported_only_when_rendering():
    code = (
        "import sys, numpy as np, cz150_marl\n"
        "env = cz150_marl.parallel_env(kappas=[0.02], gammas=[0.0], render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported before render()'\n"
        "env.render()\n"
        "assert 'matplotlib' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# ---------------------------------------------------------------- documentation
def test_docstring_tables_match_the_constants():
    doc = inspect.cleandoc(Cz150ParallelEnv.__doc__)
    for name, table in space_tables().items():
        assert table in doc, f"{name} in the class docstring is out of date"
    for section in ("Description", "Agents", "Action Space", "Observation Space", "Rewards",
                    "Starting State", "Termination / Truncation", "Arguments",
                    "Version History"):
        assert f"\n{section}\n" in doc, section
    for term in REWARD_TERMS:
        assert f"``{term}``" in doc
