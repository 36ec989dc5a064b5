"""Training-time pattern weights at reset (``env.kappa_weights``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.evaluation.trials import make_core

N = 20000


def _patterns(core: GameCore) -> np.ndarray:
    seeds = torch.arange(N)
    return core.initial_state(seeds, torch.zeros_like(seeds))["pattern"].numpy()


def test_weights_set_the_kappa_frequencies_gammas_stay_uniform() -> None:
    w = (2.0, 1.0, 1.0, 2.0)
    core = GameCore(EnvConfig(uncertainty="stochastic", kappa_weights=w))
    pat = _patterns(core)
    n_g = len(core.cfg.gammas)
    kappa_freq = np.bincount(pat // n_g, minlength=4) / N
    np.testing.assert_allclose(kappa_freq, np.array(w) / sum(w), atol=0.015)
    gamma_freq = np.bincount(pat % n_g, minlength=n_g) / N
    np.testing.assert_allclose(gamma_freq, 1.0 / n_g, atol=0.015)
    only = GameCore(EnvConfig(uncertainty="stochastic", kappa_weights=(0.0, 0.0, 0.0, 1.0)))
    assert set(_patterns(only) // n_g) == {3}


def test_default_uniform_and_evaluation_ignores_the_weights() -> None:
    plain = _patterns(GameCore(EnvConfig(uncertainty="stochastic")))
    assert np.allclose(np.bincount(plain, minlength=20) / N, 1 / 20, atol=0.006)
    weighted = EnvConfig(uncertainty="stochastic", kappa_weights=(5.0, 1.0, 1.0, 5.0))
    assert np.array_equal(_patterns(make_core(weighted, "stochastic")), plain)


@pytest.mark.parametrize("w", [(1.0, 1.0), (1.0, -1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0),
                               (1.0, float("inf"), 1.0, 1.0)])
def test_bad_weights_raise(w) -> None:
    with pytest.raises(ValueError, match="kappa_weights"):
        EnvConfig(kappa_weights=w)
