"""The batched vector envs equal the single envs they batch, under each library's own rules."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from cz150_marl.envs import AircraftGymEnv, AircraftVectorEnv, make_sb3_vec_env
from cz150_marl.envs.core import INFO_KEYS

N = 3
SEED = 40
# a tight path-error limit so that random actions end episodes within the test's steps
TIGHT = {"termination": {"max_path_error": 3.0}}


def _adv_row(obs):  # fixed adversary of one env: (19,) -> (6,)
    return np.tanh(3.0 * obs[:6] - obs[6:12])


def _adv_batch(obs):  # the same adversary, batched: (N, 19) -> (N, 6)
    return np.tanh(3.0 * obs[:, :6] - obs[:, 6:12])


def _actions(steps, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (steps, N, 4)).astype(np.float32)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["adversarial", "stochastic"])
def test_gymnasium_vector_env_equals_sync_vector_env(mode):
    adv = (_adv_batch, _adv_row) if mode == "adversarial" else (None, None)
    ours = AircraftVectorEnv(N, adv[0], uncertainty=mode, **TIGHT)
    ref = gym.vector.SyncVectorEnv(
        [lambda: AircraftGymEnv(adv[1], uncertainty=mode, **TIGHT) for _ in range(N)])
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    assert ours.observation_space == ref.observation_space
    o1, i1 = ours.reset(seed=SEED)
    o2, i2 = ref.reset(seed=SEED)
    np.testing.assert_array_equal(o1, o2)
    done_seen = 0
    for act in _actions(120):
        r1 = ours.step(act)
        r2 = ref.step(act)
        for a, b in zip(r1[:4], r2[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        for k in INFO_KEYS:
            np.testing.assert_array_equal(r1[4][k], r2[4][k], err_msg=k)
            assert r1[4][f"_{k}"].all()
        assert ours.observation_space.contains(r1[0])
        done_seen += int((r1[2] | r1[3]).sum())
    assert done_seen >= 2  # the autoreset path ran


@pytest.mark.slow
def test_gymnasium_vector_env_with_library_wrappers():
    envs = gym.wrappers.vector.RecordEpisodeStatistics(
        AircraftVectorEnv(N, uncertainty="stochastic", **TIGHT))
    envs.reset(seed=1)
    episodes = 0
    for act in _actions(120, seed=1):
        _, _, term, trunc, infos = envs.step(act)
        if "episode" in infos:
            episodes += int(infos["_episode"].sum())
    assert episodes >= 2


def test_vector_env_rejects_bad_actions():
    envs = AircraftVectorEnv(N, uncertainty="stochastic")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((N, 3), np.float32))
    bad = np.zeros((N, 4), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        envs.step(bad)
    with pytest.raises(ValueError, match="no adversary"):
        AircraftVectorEnv(N, _adv_batch, uncertainty="stochastic")
    with pytest.raises(ValueError, match="num_envs"):
        AircraftVectorEnv(0)


@pytest.mark.slow
def test_sb3_vec_env_equals_dummy_vec_env_and_passes_checks():
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan

    check_env(AircraftGymEnv(uncertainty="stochastic"))
    ours = VecCheckNan(make_sb3_vec_env(N, _adv_batch, **TIGHT), raise_exception=True)
    ref = DummyVecEnv([lambda: AircraftGymEnv(_adv_row, **TIGHT) for _ in range(N)])
    ours.seed(SEED)
    ref.seed(SEED)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    finished = 0
    for act in _actions(120, seed=2):
        o1, r1, d1, i1 = ours.step(act)
        o2, r2, d2, i2 = ref.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert ("terminal_observation" in a) == ("terminal_observation" in b)
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"],
                                              b["terminal_observation"])
                assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
                finished += 1
            for k in INFO_KEYS:
                np.testing.assert_array_equal(a[k], b[k])
    assert finished >= 2
