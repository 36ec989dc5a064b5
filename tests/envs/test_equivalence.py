"""PettingZoo env (seed s + i) == sub-env i of the native batched env (seed s), bit for bit.

Same seeds, same actions: identical observations, rewards, terminations / truncations and
infos over whole episodes, including the episode that follows the native auto-reset
(``step_and_maybe_reset``), which the PettingZoo env replays with a plain second ``reset()``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cz150_marl.envs.pettingzoo_env import parallel_env
from cz150_marl.envs.torchrl_env import INFO_KEYS, make_torchrl_env

SEED = 100
N_ENVS = 3
# termination limits wide enough that an open-loop flight lasts the whole pattern
NO_TERMINATION = dict(max_path_error=1e9, min_airspeed=0.0, max_airspeed=1e9,
                      max_roll_deg=1e6, max_pitch_deg=1e6)


def action_table(agents, n_steps, scale, seed=0):
    """Seeded actions A[agent][env, episode % 2, step] (float32)."""
    rng = np.random.default_rng(seed)
    dims = {"aircraft": 4, "adversary": 6}
    return {a: (scale[a] * rng.uniform(-1, 1, (N_ENVS, 2, n_steps, dims[a]))).astype(np.float32)
            for a in agents}


def record_native(env, table, max_steps, stop_after_second=None):
    """Drive the native env with ``step_and_maybe_reset``; split its data per env and episode.

    Returns:
        episodes[i] = list of episodes of env i, each a dict with ``reset_obs`` (per agent) and
        ``steps``: list of (obs per agent, reward per agent, terminated, truncated, info).
        Stops once every env has finished episode 0 and has played ``stop_after_second``
        steps of episode 1 (or finished it), or after ``max_steps``.
    """
    groups = env.groups
    td = env.reset()
    episodes = [[{"reset_obs": {g: td[g, "observation"][i, 0].numpy().copy() for g in groups},
                  "steps": []}] for i in range(N_ENVS)]
    for _ in range(max_steps):
        for g in groups:
            a = [table[g][i, (len(episodes[i]) - 1) % 2, len(episodes[i][-1]["steps"])]
                 for i in range(N_ENVS)]
            td[g, "action"] = torch.from_numpy(np.stack(a)).unsqueeze(1)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        for i in range(N_ENVS):
            step = (
                {g: nxt[g, "observation"][i, 0].numpy().copy() for g in groups},
                {g: nxt[g, "reward"][i, 0, 0].numpy().copy() for g in groups},
                bool(nxt["terminated"][i, 0]),
                bool(nxt["truncated"][i, 0]),
                {k: nxt[groups[0], "info", k][i, 0].numpy().copy() for k in INFO_KEYS},
            )
            episodes[i][-1]["steps"].append(step)
            if step[2] or step[3]:
                # the root td now holds the reset observation of env i's next episode
                episodes[i].append({"reset_obs": {g: td[g, "observation"][i, 0].numpy().copy()
                                                  for g in groups}, "steps": []})
        if stop_after_second is not None and all(
            len(ep) >= 3 or (len(ep) == 2 and len(ep[1]["steps"]) >= stop_after_second)
            for ep in episodes
        ):
            break
    return episodes


def replay_pettingzoo(pz, i, table, native_episodes, max_episodes=2):
    """Replay env i's recorded native episodes on the PettingZoo env and compare exactly."""
    compared = 0
    for e, native in enumerate(native_episodes[:max_episodes]):
        obs, infos = pz.reset(seed=SEED + i) if e == 0 else pz.reset()
        assert pz.seed_and_episode == (SEED + i, e)
        for g, o in native["reset_obs"].items():
            assert o.dtype == obs[g].dtype == np.float32
            assert np.array_equal(obs[g], o), f"env {i} episode {e}: reset observation of {g}"
        for t, (n_obs, n_rew, n_term, n_trunc, n_info) in enumerate(native["steps"]):
            actions = {g: table[g][i, e, t] for g in pz.agents}
            obs, rew, term, trunc, info = pz.step(actions)
            where = f"env {i} episode {e} step {t}"
            for g in n_obs:
                assert np.array_equal(obs[g], n_obs[g]), f"{where}: observation of {g}"
                assert np.float32(rew[g]) == n_rew[g], f"{where}: reward of {g}"
                assert term[g] == n_term and trunc[g] == n_trunc, f"{where}: done flags"
                for k, v in n_info.items():
                    assert np.array_equal(np.asarray(info[g][k]), v), f"{where}: info {k}"
            compared += 1
        if native["steps"] and (native["steps"][-1][2] or native["steps"][-1][3]):
            assert not pz.agents, "PettingZoo agents must be empty after the episode ends"
    return compared


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["adversarial", "stochastic", "none"])
def test_episodes_with_auto_reset_match(mode):
    """Default disturbances, every pattern, random actions: short terminated episodes."""
    env = make_torchrl_env(N_ENVS, seed=SEED, uncertainty=mode)
    pz = parallel_env(uncertainty=mode)
    n_max = int(env.core.n_steps.max())
    table = action_table(env.groups, n_max, {"aircraft": 1.0, "adversary": 1.0})
    episodes = record_native(env, table, max_steps=400, stop_after_second=25)
    for i in range(N_ENVS):
        assert len(episodes[i]) >= 2, f"env {i} did not finish its first episode"
        # episode 0 is whole; episode 1 is whole or at least its first 25 steps
        assert replay_pettingzoo(pz, i, table, episodes[i]) > 0


@pytest.mark.slow
def test_whole_truncated_episode_and_next_start_match():
    """A flight that lasts the whole pattern (truncation), then the auto-reset episode."""
    options = dict(uncertainty="stochastic", kappas=(0.02,), gammas=(0.0,),
                   termination=NO_TERMINATION)
    env = make_torchrl_env(N_ENVS, seed=SEED, **options)
    n_steps = int(env.core.n_steps[0])
    table = action_table(env.groups, n_steps, {"aircraft": 0.05})
    episodes = record_native(env, table, max_steps=n_steps + 10, stop_after_second=10)
    i = N_ENVS - 1  # the last sub-env: seed offset and batch position both matter
    first = episodes[i][0]["steps"]
    assert len(first) == n_steps and first[-1][3] and not first[-1][2], "expected truncation"
    assert len(episodes[i]) == 2 and len(episodes[i][1]["steps"]) == 10
    pz = parallel_env(**options)
    assert replay_pettingzoo(pz, i, table, episodes[i]) == n_steps + 10


@pytest.mark.slow
def test_state_is_the_native_critic_observation():
    """``state()`` of the PettingZoo env == the native env's ("aircraft", "critic_observation"),
    at resets, steps and across the native auto-reset."""
    env = make_torchrl_env(N_ENVS, seed=SEED, uncertainty="adversarial", critic_observation=True)
    table = action_table(env.groups, 400, {"aircraft": 1.0, "adversary": 1.0})
    td = env.reset()
    key = ("aircraft", "critic_observation")
    states = [[[td[key][i, 0].numpy().copy()]] for i in range(N_ENVS)]  # [env][episode][t]
    for _ in range(400):
        for g in env.groups:
            a = [table[g][i, (len(states[i]) - 1) % 2, len(states[i][-1]) - 1]
                 for i in range(N_ENVS)]
            td[g, "action"] = torch.from_numpy(np.stack(a)).unsqueeze(1)
        out, td = env.step_and_maybe_reset(td)
        for i in range(N_ENVS):
            states[i][-1].append(out["next"][key][i, 0].numpy().copy())
            if out["next", "done"][i, 0]:
                states[i].append([td[key][i, 0].numpy().copy()])
        if all(len(s) >= 2 and len(s[1]) > 20 for s in states):
            break
    pz = parallel_env(uncertainty="adversarial")
    for i in range(N_ENVS):
        assert len(states[i]) >= 2, f"env {i} did not finish its first episode"
        for e, episode in enumerate(states[i][:2]):
            pz.reset(seed=SEED + i) if e == 0 else pz.reset()
            assert np.array_equal(pz.state(), episode[0]), f"env {i} episode {e}: reset state"
            for t, want in enumerate(episode[1:]):
                pz.step({g: table[g][i, e, t] for g in pz.agents})
                assert np.array_equal(pz.state(), want), f"env {i} episode {e} step {t}"


@pytest.mark.slow
def test_extended_observation_matches():
    """The optional aircraft channels (the quick recipe's filtered errors, softsign, and the
    air data, the path preview), the envelope protection (thresholds low enough to act often),
    the path-error integrator, the integrating trim (fast enough to matter) and the turn
    anticipation (a long lead, a blended switch) agree too:
    both envs observe and act through the one core."""
    options = dict(uncertainty="adversarial", air_data=True, obs_squash="softsign",
                   integral_channels=("V_r", "cross", "down"), integral_scale=(2.0, 2.0, 2.0),
                   alpha_limiter=True, alpha_limit_deg=6.0, speed_protection=True,
                   protect_airspeed=18.0, path_integrator=True, path_integral_gain=0.5,
                   path_preview=True, auto_trim=True, auto_trim_tau=0.5, bank_limiter=True,
                   bank_limit_deg=10.0, pitch_limiter=True, pitch_limit_deg=8.0,
                   attitude_lead=0.3, wind_reference="full", turn_lead=30.0, turn_blend=40.0)
    env = make_torchrl_env(N_ENVS, seed=SEED, **options)
    assert env.core.aircraft_obs_names[-5:] == ("alpha", "beta", "next_kappa", "next_gamma",
                                                "to_next")
    table = action_table(env.groups, int(env.core.n_steps.max()),
                         {"aircraft": 1.0, "adversary": 1.0})
    episodes = record_native(env, table, max_steps=400, stop_after_second=25)
    pz = parallel_env(**options)
    assert pz.observation_space("aircraft").shape == (env.core.obs_dim["aircraft"],)
    for i in range(N_ENVS):
        assert len(episodes[i]) >= 2, f"env {i} did not finish its first episode"
        assert replay_pettingzoo(pz, i, table, episodes[i]) > 0
