"""The path preview (``env.path_preview``): the flight plan's next segment (its kappa and gamma
and the arc length to its start), observed after every other aircraft channel."""

from __future__ import annotations

import pytest
import torch
from _compare import aircraft_observations_match

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import GAMMA_SCALE, KAPPA_SCALE, PREVIEW_NAMES
from cz150_marl.export import observation_normaliser

N = 4


@pytest.mark.parametrize("changes, match", [
    (dict(path_preview=1), "path_preview must be"),
    (dict(preview_scale=0.0), "preview_scale"),
    (dict(preview_scale=float("nan")), "preview_scale"),
])
def test_bad_config_raises(changes, match) -> None:
    with pytest.raises(ValueError, match=match):
        EnvConfig(**changes)


def test_channels_last_and_part_of_the_interface() -> None:
    cfg = EnvConfig(path_preview=True, air_data=True, integral_channels=("cross",))
    assert cfg.aircraft_obs_names[-3:] == PREVIEW_NAMES
    assert cfg.aircraft_obs_names[-5:-3] == ("alpha", "beta")
    assert len(cfg.aircraft_obs_names) == len(EnvConfig(air_data=True,
                                                        integral_channels=("cross",))
                                              .aircraft_obs_names) + 3
    assert EnvConfig(path_preview=True).interface_key() != EnvConfig().interface_key()
    assert EnvConfig(preview_scale=50.0).interface_key() != EnvConfig().interface_key()


def test_preview_walks_the_figure_eight() -> None:
    """Along each pattern the preview names the segment after the current one (S1 -> T1 ->
    S2 -> T2 -> the next lap's S1) and the arc length left to it, which falls one for one
    with s inside a segment and jumps at each segment start."""
    core = GameCore(EnvConfig(path_preview=True, dtype="float64"))
    bank = core.bank
    for p in (0, 7, 19):
        kappa, gamma = bank.patterns[p]
        length = float(bank.lengths[p])
        starts = bank.seg_starts[p].tolist() + [length]
        want_next = [(kappa, gamma), (0.0, 0.0), (-kappa, -gamma), (0.0, 0.0)]
        for seg in range(4):
            for frac in (0.001, 0.3, 0.99):
                s = starts[seg] + frac * (starts[seg + 1] - starts[seg])
                for lap in (0.0, length):  # the second lap of the closed loop as well
                    pv = bank.preview(torch.tensor([p]), torch.tensor([s + lap],
                                                                       dtype=torch.float64))
                    assert pv[0, :2].tolist() == pytest.approx(want_next[seg])
                    assert float(pv[0, 2]) == pytest.approx(starts[seg + 1] - s, abs=1e-9)


def test_observed_scaled_and_squashed_and_raw_for_the_export() -> None:
    for squash in ("clip", "softsign"):
        core = GameCore(EnvConfig(uncertainty="stochastic", path_preview=True,
                                  preview_scale=80.0, obs_squash=squash, dtype="float64"))
        plain = GameCore(EnvConfig(uncertainty="stochastic", obs_squash=squash,
                                   dtype="float64"))
        state, obs = core.fresh(torch.arange(N), torch.zeros(N, dtype=torch.long))
        pv = core.bank.preview(state["pattern"], state["s"])
        torch.testing.assert_close(obs["preview"], pv)
        z = pv / torch.tensor([KAPPA_SCALE, GAMMA_SCALE, 80.0], dtype=torch.float64)
        want = z / (1 + z.abs()) if squash == "softsign" else z.clamp(-1, 1)
        torch.testing.assert_close(obs["aircraft"][:, -3:], want)
        # every other channel is what the core without the preview observes
        torch.testing.assert_close(obs["aircraft"][:, :-3], plain.observe(state)["aircraft"])
        raw = core.raw_observation(state, obs)
        torch.testing.assert_close(raw[:, -3:], pv)
        offset, scale = observation_normaliser(core)
        assert scale[-3:].tolist() == pytest.approx([KAPPA_SCALE, GAMMA_SCALE, 80.0])
        torch.testing.assert_close(((raw[:, -3:] - offset[-3:].double())
                                    / scale[-3:].double()), z)


def test_pettingzoo_equals_the_native_env_with_the_preview() -> None:
    options = dict(uncertainty="stochastic", path_preview=True)
    steps = aircraft_observations_match(options, seed=5, action=0.05, max_steps=40,
                                        obs_dim=33)
    assert steps > 5
