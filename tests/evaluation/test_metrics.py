from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cz150_marl.envs.config import EnvConfig
from cz150_marl.envs.core import GameCore
from cz150_marl.evaluation.metrics import (
    METRIC_COLUMNS,
    TrialAccumulator,
    control_effort,
    max_path_error,
    mean_path_error,
    saturation_share,
    trial_metrics,
)


def test_straight_path_constant_offset():
    # reference: straight line along x; aircraft flies parallel, 3 m right and 4 m below
    k = np.arange(50, dtype=float)
    ref = np.stack([k * 0.84, np.zeros_like(k), np.zeros_like(k)], axis=1)
    pos = ref + np.array([0.0, 3.0, 4.0])
    e = np.linalg.norm(pos - ref, axis=1)
    assert mean_path_error(e) == pytest.approx(5.0)
    assert max_path_error(e) == pytest.approx(5.0)


def test_straight_path_growing_offset():
    # lateral offset grows 0, 0.1, ..., 9.9 m: MPE = 4.95, MaxPE = 9.9
    k = np.arange(100, dtype=float)
    ref = np.stack([k, np.zeros_like(k), np.zeros_like(k)], axis=1)
    pos = ref + np.stack([np.zeros_like(k), 0.1 * k, np.zeros_like(k)], axis=1)
    e = np.linalg.norm(pos - ref, axis=1)
    assert mean_path_error(e) == pytest.approx(4.95)
    assert max_path_error(e) == pytest.approx(9.9)


def test_path_error_ignores_non_finite_steps():
    assert mean_path_error([1.0, 3.0, float("nan")]) == pytest.approx(2.0)
    assert max_path_error([1.0, 3.0, float("inf")]) == pytest.approx(3.0)
    assert math.isnan(mean_path_error([]))


def test_env_straight_leg_offset_gives_known_path_error():
    # first leg S1 of every pattern is straight and level: an offset perpendicular to it
    core = GameCore(EnvConfig.quiet())
    seeds = torch.arange(2)
    st = core.initial_state(seeds, torch.zeros_like(seeds), pattern=torch.tensor([0, 7]))
    ref = core.bank.lookup(st["pattern"], st["s"])
    right = torch.stack([-torch.sin(ref.course), torch.cos(ref.course),
                         torch.zeros_like(ref.course)], -1)
    down = torch.tensor([0.0, 0.0, 1.0])
    st["x"][:, 0:3] = ref.position + 3.0 * right + 4.0 * down
    st["s"] = core.bank.project(st["pattern"], st["s"], st["x"][:, 0:3])
    e = core.observe(st)["path_error"]
    torch.testing.assert_close(e, torch.full((2,), 5.0), atol=1e-3, rtol=0)


def test_control_effort_of_known_sequence():
    a = [[0.3, 0.4, 0.0, 0.0],   # 0.5
         [1.0, 0.0, 0.0, 0.0],   # 1.0
         [0.0, 0.0, 0.0, 0.0],   # 0
         [2.0, 0.0, 0.0, 0.0],   # clipped to 1 -> 1.0
         [0.5, 0.5, 0.5, 0.5]]   # 1.0
    assert control_effort(a) == pytest.approx(3.5)
    assert control_effort(a, clip=False) == pytest.approx(4.5)


def test_saturation_share_and_trial_metrics():
    sat = np.zeros((10, 4), dtype=bool)
    sat[:2, 0] = True
    sat[5, 3] = True
    np.testing.assert_allclose(saturation_share(sat), [0.2, 0.0, 0.0, 0.1])
    m = trial_metrics(np.full(10, 2.0), np.full((10, 4), 0.5), sat, terminated=True,
                      rewards=np.ones(10))
    assert m["mpe"] == 2.0 and m["maxpe"] == 2.0 and m["failed"] is True
    assert m["effort"] == pytest.approx(10.0) and m["effort_per_step"] == pytest.approx(1.0)
    assert m["sat_dE"] == pytest.approx(0.2) and m["sat_dT"] == pytest.approx(0.1)
    assert m["sat_any"] == pytest.approx(0.3) and m["return"] == pytest.approx(10.0)


def test_accumulator_matches_functional_metrics():
    g = np.random.default_rng(0)
    b, t = 3, 40
    e = g.uniform(0, 10, (t, b))
    a = g.uniform(-1.5, 1.5, (t, b, 4))
    sat = g.uniform(size=(t, b, 4)) < 0.1
    r = g.normal(size=(t, b))
    dc = g.uniform(-0.05, 0.05, (t, b, 6))
    stop = [40, 25, 10]  # slot i is active for its first stop[i] steps
    acc = TrialAccumulator(b)
    for k in range(t):
        active = torch.tensor([k < s for s in stop])
        acc.update(active, torch.tensor(e[k]), torch.ones(b, dtype=torch.bool),
                   torch.tensor(a[k]), torch.tensor(sat[k]), torch.tensor(r[k]),
                   delta_c=torch.tensor(dc[k]))
    res = acc.result(torch.arange(b), torch.tensor([False, True, True]))
    assert set(res) == set(METRIC_COLUMNS)
    for i, s in enumerate(stop):
        want = trial_metrics(e[:s, i], a[:s, i], sat[:s, i], i > 0, r[:s, i], dc[:s, i])
        assert set(want) == set(METRIC_COLUMNS)
        for key, v in want.items():
            assert res[key][i] == pytest.approx(v, rel=1e-9, abs=1e-12), key
        assert res["dc_N"][i] == pytest.approx(dc[:s, i, 5].mean())
    acc.reset(torch.tensor([True, False, False]))
    assert acc.steps[0] == 0 and acc.steps[1] == 25


def test_delta_c_means_are_nan_without_the_history() -> None:
    acc = TrialAccumulator(2)
    acc.update(torch.ones(2, dtype=torch.bool), torch.ones(2), torch.ones(2, dtype=torch.bool),
               torch.zeros(2, 4), torch.zeros(2, 4, dtype=torch.bool), torch.zeros(2))
    res = acc.result(torch.arange(2), torch.zeros(2, dtype=torch.bool))
    assert np.isnan(res["dc_X"]).all() and res["mpe"][0] == 1.0
    m = trial_metrics(np.ones(3), np.zeros((3, 4)), np.zeros((3, 4), bool), False)
    assert np.isnan(m["dc_L"])


def test_mean_curve_interpolates_runs_logged_at_different_intervals() -> None:
    from pathlib import Path

    from cz150_marl.evaluation.curves import Curve, mean_curve

    a = Curve("x", Path("a"), np.array([1.0, 2.0, 3.0, 4.0]),
              {"eval/mpe": np.array([4.0, 3.0, 2.0, 1.0])})
    b = Curve("x", Path("b"), np.array([2.0, 4.0]), {"eval/mpe": np.array([2.0, 0.0])})
    grid, mean = mean_curve([a, b], "eval/mpe")
    np.testing.assert_allclose(grid, [2.0, 4.0])
    np.testing.assert_allclose(mean, [2.5, 0.5])
