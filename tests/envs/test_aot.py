"""The ahead-of-time compiled step (the single envs' fast path) equals the eager core."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from cz150_marl.envs import aot
from cz150_marl.envs.pettingzoo_env import parallel_env

pytestmark = pytest.mark.slow  # subprocess runs / compiles: pytest -m 'not slow' skips


@pytest.fixture(scope="module")
def cache(aot_cache_dir):
    """The default config's batch-of-one packages (compiled once per session, conftest.py)."""
    return aot_cache_dir


@pytest.fixture
def fast_env(cache, monkeypatch):
    monkeypatch.setenv("CZ150_CACHE_DIR", str(cache))
    monkeypatch.setenv("CZ150_AOT", "1")
    return parallel_env()


def test_whole_episodes_match_the_eager_core(fast_env):
    eager = parallel_env(fast=False)
    rng = np.random.default_rng(0)
    total = 0
    for seed in (3, 4, 5, 6):
        o_f, _ = fast_env.reset(seed=seed)
        o_e, _ = eager.reset(seed=seed)
        steps = 0
        while fast_env.agents:
            act = {a: (0.05 * rng.uniform(-1, 1, fast_env.action_space(a).shape)
                       ).astype(np.float32) for a in fast_env.agents}
            o_f, r_f, t_f, tr_f, i_f = fast_env.step(act)
            o_e, r_e, t_e, tr_e, i_e = eager.step(act)
            assert fast_env._core_step.compiled and fast_env._core_step.ready
            for a in o_e:
                np.testing.assert_allclose(o_f[a], o_e[a], rtol=1e-3, atol=1e-4)
            np.testing.assert_allclose(r_f["aircraft"], r_e["aircraft"], rtol=1e-4, atol=1e-4)
            assert t_f == t_e and tr_f == tr_e
            np.testing.assert_allclose(i_f["aircraft"]["delta_c"], i_e["aircraft"]["delta_c"],
                                       rtol=1e-4, atol=1e-5)
            steps += 1
        assert not eager.agents  # the same step ended both
        total += steps
    assert total > 150


def test_no_package_means_eager_steps_and_a_background_build(tmp_path, monkeypatch):
    monkeypatch.setenv("CZ150_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CZ150_AOT", "1")
    spawned = []
    monkeypatch.setattr(aot, "_spawn_build", lambda core, b: spawned.append(b))
    env = parallel_env(uncertainty="stochastic")
    assert spawned == [1]
    env.reset(seed=0)
    env.step({"aircraft": np.zeros(4, np.float32)})
    assert not env._core_step.compiled


def test_cache_key_follows_the_configuration(tmp_path, monkeypatch):
    monkeypatch.setenv("CZ150_CACHE_DIR", str(tmp_path))
    a, b = parallel_env(fast=False).core, parallel_env(fast=False, uncertainty="none").core
    assert aot.package_path(a, 1) != aot.package_path(b, 1)
    assert aot.package_path(a, 1) != aot.package_path(a, 8)
    assert aot.package_path(a, 1) == aot.package_path(parallel_env(fast=False).core, 1)
    assert aot.package_path(a, 1).parent.parent == tmp_path


def test_a_damaged_package_falls_back_to_eager(tmp_path, monkeypatch):
    monkeypatch.setenv("CZ150_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CZ150_AOT", "1")
    core = parallel_env(fast=False).core
    path = aot.package_path(core, 1)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a package")
    step = aot.AotStep(core, 1)
    assert not step.enabled and not step.ready
    state, _ = core.fresh(torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long))
    step(state, torch.zeros(1, 4), torch.zeros(1, 6))
    assert not step.compiled
    # no background rebuild over the damaged file (it would outlive the test, and the suite)
    assert not path.with_suffix(".lock").exists() and not path.with_suffix(".spec").exists()


def test_lock_of_a_dead_process_is_cleared(tmp_path):
    stale = tmp_path / "stale.lock"
    stale.write_text("999999999")  # no such process
    assert aot._take_lock(stale)
    assert not aot._take_lock(stale)  # now held (by nobody's pid yet: too young to be stale)
    alive = tmp_path / "alive.lock"
    alive.write_text(str(os.getpid()))
    assert not aot._take_lock(alive)


def test_vector_env_on_the_packages_matches_eager(cache, monkeypatch):
    """AircraftVectorEnv(1) uses the same batch-of-one packages: compiled step and compiled
    whole-batch reset (merged where done) against the eager engine, through autoresets."""
    from cz150_marl.envs.vector import AircraftVectorEnv

    monkeypatch.setenv("CZ150_CACHE_DIR", str(cache))
    monkeypatch.setenv("CZ150_AOT", "1")
    fast, eager = AircraftVectorEnv(1), AircraftVectorEnv(1, fast=False)
    assert fast.engine._step.ready
    np.testing.assert_allclose(fast.reset(seed=7)[0], eager.reset(seed=7)[0], atol=1e-5)
    rng = np.random.default_rng(1)
    resets = 0
    for _ in range(400):
        act = rng.uniform(-1, 1, (1, 4)).astype(np.float32)
        r_f, r_e = fast.step(act), eager.step(act)
        if fast._autoreset.any() or r_e[2].any() or r_e[3].any():
            resets += 1
        np.testing.assert_array_equal(r_f[2], r_e[2])
        np.testing.assert_array_equal(r_f[3], r_e[3])
        np.testing.assert_allclose(r_f[0], r_e[0], rtol=1e-3, atol=1e-4)
    assert resets >= 2
