"""Disturbances: Dryden turbulence statistics, steady wind, counter-based RNG.

See docs/modelling.md, "Disturbances".
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import torch

from cz150_marl import rng
from cz150_marl.disturbances import DisturbanceConfig, DrydenModel, dryden_parameters, sample_wind

F64 = torch.float64
DT = 0.04

# ---------------------------------------------------------------------------------------------
# Dryden parameters and filters
# ---------------------------------------------------------------------------------------------


def test_dryden_parameters_match_spec():
    """docs/modelling.md, "Disturbances", at W20 = 30 kt, h = 100 m (328.08 ft).

    By hand: sigma_w = 0.1 * 30 kt * 0.514444 = 1.54333 m/s; 0.177 + 0.000823 * 328.084 =
    0.447013; sigma_u = 1.54333 / 0.447013^0.4 = 2.12976 m/s; L_u = 100 / 0.447013^1.2 =
    262.794 m; L_w = 100 m. The short values 1.543, 2.129 and 262.7 given there are
    truncated, not rounded (2.12976 -> 2.129, 262.794 -> 262.7), so compare with a one-unit band.
    """
    p = dryden_parameters(30.0, 100.0)
    h_ft = 100.0 / 0.3048
    denom = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * 30.0 * 0.514444
    assert p["sigma_w"] == pytest.approx(sigma_w, rel=1e-12)
    assert p["sigma_u"] == pytest.approx(sigma_w / denom**0.4, rel=1e-12)
    assert p["sigma_v"] == p["sigma_u"]
    assert p["L_u"] == pytest.approx(100.0 / denom**1.2, rel=1e-12)
    assert p["L_v"] == p["L_u"] and p["L_w"] == 100.0
    # The short values of docs/modelling.md (truncated to the shown digits).
    assert 1.543 <= p["sigma_w"] < 1.544
    assert 2.129 <= p["sigma_u"] < 2.130
    assert 262.7 <= p["L_u"] < 262.8
    # Moderate turbulence numbers to 3 significant digits.
    assert p["sigma_u"] == pytest.approx(2.13, abs=5e-3)
    assert p["L_u"] == pytest.approx(262.8, abs=0.05)


@pytest.fixture(scope="module")
def dryden() -> DrydenModel:
    return DrydenModel(30.0, 100.0, 21.0, DT)


def test_model_parameters_and_stationary_std(dryden):
    p = dryden_parameters(30.0, 100.0)
    np.testing.assert_allclose(dryden.sigma, [p["sigma_u"], p["sigma_v"], p["sigma_w"]])
    np.testing.assert_allclose(dryden.length, [p["L_u"], p["L_v"], p["L_w"]])
    # The continuous filters' stationary std is exactly sigma (noise intensity pi).
    np.testing.assert_allclose(dryden.stationary_std(), dryden.sigma, rtol=1e-10)
    # u filter pole: Ad[0, 0] = exp(-V dt / L_u).
    assert dryden.Ad[0, 0] == pytest.approx(math.exp(-21.0 * DT / p["L_u"]), rel=1e-13)


def test_discretisation_is_exact(dryden):
    """Ad = expm(A dt), and the discrete noise keeps the stationary covariance:
    Pinf = Ad Pinf Ad^T + Ld Ld^T (discrete Lyapunov equation of the exact discretisation)."""
    np.testing.assert_allclose(dryden.Ad, scipy.linalg.expm(dryden.A * DT), atol=1e-14)
    lhs = dryden.Ad @ dryden.Pinf @ dryden.Ad.T + dryden.Ld @ dryden.Ld.T
    np.testing.assert_allclose(lhs, dryden.Pinf, rtol=1e-9, atol=1e-12 * np.abs(dryden.Pinf).max())
    assert np.allclose(dryden.Ld, np.tril(dryden.Ld))  # a Cholesky factor
    # Stationary initial state: initial_state(n) = n Lp^T with Lp Lp^T = Pinf.
    s = dryden.initial_state(torch.eye(5, dtype=F64)).numpy()
    np.testing.assert_allclose(s.T @ s, dryden.Pinf, rtol=1e-9, atol=1e-12)


def test_row_convention_tensors(dryden):
    t = dryden.tensors(F64, "cpu")
    np.testing.assert_array_equal(t["AdT"].numpy(), dryden.Ad.T)
    np.testing.assert_array_equal(t["LdT"].numpy(), dryden.Ld.T)
    np.testing.assert_array_equal(t["CT"].numpy(), dryden.C.T)
    assert dryden.tensors(torch.float32, "cpu")["AdT"].dtype == torch.float32


def test_analytic_autocorrelation(dryden):
    """u: sigma^2 exp(-V tau / L); v, w: sigma^2 (1 - V tau / (2 L)) exp(-V tau / L)."""
    r = dryden.autocorrelation(np.array([0.0, 1.0, -1.0]))
    np.testing.assert_allclose(r[0], dryden.sigma**2)
    np.testing.assert_allclose(r[1], r[2])  # even in the lag
    x = 21.0 / dryden.length
    np.testing.assert_allclose(r[1, 0], dryden.sigma[0] ** 2 * math.exp(-x[0]))
    np.testing.assert_allclose(r[1, 1], dryden.sigma[1] ** 2 * (1 - 0.5 * x[1]) * math.exp(-x[1]))
    # The lateral correlation crosses zero at tau = 2 L / V.
    zero = dryden.autocorrelation(np.array([2 * dryden.length[2] / 21.0]))[0, 2]
    assert abs(zero) < 1e-12


STEPS, FILTERS = 20000, 256


@pytest.fixture(scope="module")
def gust_sample(dryden) -> torch.Tensor:
    """(STEPS, FILTERS, 3) gusts from 256 stationary filters driven by torch standard normals."""
    t = dryden.tensors(F64, "cpu")
    g = torch.Generator().manual_seed(1234)
    x = dryden.initial_state(torch.randn(FILTERS, 5, generator=g, dtype=F64))
    out = torch.empty(STEPS, FILTERS, 3, dtype=F64)
    chunk = 1000
    for c in range(0, STEPS, chunk):
        noise = torch.randn(chunk, FILTERS, 5, generator=g, dtype=F64)
        for k in range(chunk):
            out[c + k] = x @ t["CT"]
            x = x @ t["AdT"] + noise[k] @ t["LdT"]
    return out


def _acf(sample: torch.Tensor, lag_steps: int) -> np.ndarray:
    """Empirical autocovariance at a lag, using the known zero mean (no mean removal bias)."""
    if lag_steps == 0:
        return (sample * sample).mean(dim=(0, 1)).numpy()
    return (sample[:-lag_steps] * sample[lag_steps:]).mean(dim=(0, 1)).numpy()


def test_row_update_equals_column_update(dryden):
    """One step of x+ = Ad x + Ld n, gust = C x, in both conventions."""
    g = torch.Generator().manual_seed(7)
    x = torch.randn(4, 5, generator=g, dtype=F64)
    n = torch.randn(4, 5, generator=g, dtype=F64)
    t = dryden.tensors(F64, "cpu")
    row = (x @ t["AdT"] + n @ t["LdT"]).numpy()
    col = (dryden.Ad @ x.numpy().T + dryden.Ld @ n.numpy().T).T
    np.testing.assert_allclose(row, col, atol=1e-14)


def test_gust_variance_matches_sigma(gust_sample, dryden):
    """Sampling error of the variance ~ sqrt(2 (L/V) / T_total) ~ 1-2 % here; allow 6 %."""
    var = _acf(gust_sample, 0)
    np.testing.assert_allclose(var, dryden.sigma**2, rtol=0.06)
    np.testing.assert_allclose(var, [2.129**2, 2.129**2, 1.543**2], rtol=0.06)
    mean = gust_sample.mean(dim=(0, 1)).numpy()
    assert np.all(np.abs(mean) < 0.1 * dryden.sigma)


@pytest.mark.parametrize("lag_s", [1.0, 5.0, 10.0])
def test_gust_autocorrelation_matches_dryden(gust_sample, dryden, lag_s):
    k = int(round(lag_s / DT))
    emp = _acf(gust_sample, k)
    ana = dryden.autocorrelation(np.array([lag_s]))[0]
    tol = 0.06 * dryden.sigma**2
    assert np.all(np.abs(emp - ana) <= tol), f"acf at {lag_s} s: {emp} vs analytic {ana}"
    # Normalised correlation coefficient of u at 10 s: exp(-210 / 262.8) = 0.45.
    if lag_s == 10.0:
        rho_u = emp[0] / _acf(gust_sample, 0)[0]
        assert rho_u == pytest.approx(math.exp(-210.0 / dryden.length[0]), abs=0.05)


@pytest.mark.slow
def test_integral_correlation_time(gust_sample, dryden):
    """int_0^inf R_u / sigma_u^2 dtau = L_u / V = 12.5 s (and L_v / (2 V) for v). Trapezoid on a
    1 s grid up to 60 s, where the u tail exp(-60 / 12.5) = 0.8 % is left out."""
    lags = np.arange(0, 61)
    r = np.stack([_acf(gust_sample, int(round(lag / DT))) for lag in lags])
    r0 = r[0]
    t_int = np.trapezoid(r, lags, axis=0) / r0
    expected_u = dryden.length[0] / 21.0 * (1 - math.exp(-60.0 * 21.0 / dryden.length[0]))
    assert t_int[0] == pytest.approx(expected_u, rel=0.1)
    assert t_int[0] == pytest.approx(dryden.length[0] / 21.0, rel=0.12)
    assert t_int[1] == pytest.approx(dryden.length[1] / 42.0, rel=0.15)


# ---------------------------------------------------------------------------------------------
# steady wind
# ---------------------------------------------------------------------------------------------


def _keys(n: int, episode: int = 0) -> torch.Tensor:
    seeds = torch.arange(n, dtype=torch.int64)
    return rng.episode_key(seeds, torch.full_like(seeds, episode))


def test_sample_wind_range_and_direction():
    cfg = DisturbanceConfig()
    wind = sample_wind(_keys(4000), cfg, F64)
    assert wind.shape == (4000, 3) and wind.dtype == F64
    speed = wind[:, :2].norm(dim=-1)
    assert (speed >= 3.0).all() and (speed <= 7.0).all()
    assert (wind[:, 2] == 0).all()  # horizontal
    assert speed.mean().item() == pytest.approx(5.0, abs=0.1)  # U[3, 7]
    heading = torch.rad2deg(torch.atan2(wind[:, 1], wind[:, 0])) % 360.0
    counts = torch.histc(heading, bins=4, min=0.0, max=360.0)
    assert (counts > 900).all()  # all four quadrants ~1000 each
    # Reproducible and different per episode.
    torch.testing.assert_close(sample_wind(_keys(4000), cfg, F64), wind, rtol=0, atol=0)
    other = sample_wind(_keys(4000, episode=1), cfg, F64)
    assert (other - wind).norm(dim=-1).min() > 0


def test_sample_wind_disabled_and_custom_range():
    quiet = DisturbanceConfig.quiet()
    assert (sample_wind(_keys(10), quiet, F64) == 0).all()
    cfg = DisturbanceConfig(wind_speed=(4.0, 4.0), wind_heading=(90.0, 90.0))
    w = sample_wind(_keys(10), cfg, F64)
    torch.testing.assert_close(w, torch.tensor([[0.0, 4.0, 0.0]], dtype=F64).expand(10, 3),
                               rtol=0, atol=1e-12)  # 90 deg: blowing towards east


# ---------------------------------------------------------------------------------------------
# counter-based RNG
# ---------------------------------------------------------------------------------------------


def _lowbias32(h: int) -> int:
    """Reference lowbias32 in Python integers."""
    h &= 0xFFFFFFFF
    h ^= h >> 16
    h = (h * 0x7FEB352D) & 0xFFFFFFFF
    h ^= h >> 15
    h = (h * 0x846CA68B) & 0xFFFFFFFF
    return h ^ (h >> 16)


def test_mix32_matches_reference_hash():
    g = torch.Generator().manual_seed(3)
    vals = torch.randint(0, 2**32, (200,), generator=g, dtype=torch.int64)
    vals = torch.cat([vals, torch.tensor([0, 1, 2**32 - 1, 2**31, 0xDEADBEEF])])
    out = rng.mix32(vals)
    assert out.dtype == torch.int64
    assert [int(v) for v in out] == [_lowbias32(int(v)) for v in vals]
    assert (out >= 0).all() and (out < 2**32).all()


def test_channel_blocks_do_not_overlap():
    # normal(n) consumes 2n uniform channels (Box-Muller).
    assert rng.CH_DRYDEN + 2 * 5 <= rng.CH_SENSOR
    assert rng.CH_SENSOR + 2 * 13 <= rng.CH_STOCHASTIC
    assert rng.CH_STOCHASTIC + 6 <= rng.CH_RESET


def test_normal_moments():
    keys = _keys(1000)
    draws = torch.cat([rng.normal(keys, torch.full_like(keys, k), rng.CH_SENSOR, 13, F64)
                       for k in range(50)])
    assert draws.shape == (50000, 13) and draws.dtype == F64
    assert torch.isfinite(draws).all()
    assert abs(draws.mean().item()) < 0.01
    assert draws.std().item() == pytest.approx(1.0, abs=0.01)
    assert (draws**4).mean().item() == pytest.approx(3.0, abs=0.1)  # Gaussian kurtosis
    # Each channel separately.
    np.testing.assert_allclose(draws.mean(0).numpy(), 0.0, atol=0.03)
    np.testing.assert_allclose(draws.std(0).numpy(), 1.0, atol=0.03)


def test_uniform_range():
    keys = _keys(2000)
    u = rng.uniform(keys, torch.zeros_like(keys), rng.CH_STOCHASTIC, 6, F64)
    assert (u > 0).all() and (u < 1).all()
    assert u.mean().item() == pytest.approx(0.5, abs=0.01)
    assert u.var().item() == pytest.approx(1 / 12, abs=0.003)
    assert rng.uniform(keys[:3], torch.zeros(3, dtype=torch.int64), 0, 2).dtype == torch.float32


def test_draws_do_not_depend_on_batch_composition():
    seeds = torch.arange(100, dtype=torch.int64) * 7919 + 11
    episodes = torch.arange(100, dtype=torch.int64) % 3
    steps = torch.arange(100, dtype=torch.int64) * 13
    keys = rng.episode_key(seeds, episodes)
    batch = rng.normal(keys, steps, rng.CH_DRYDEN, 5, F64)
    for i in (0, 17, 99):
        key_i = rng.episode_key(seeds[i:i + 1], episodes[i:i + 1])
        single = rng.normal(key_i, steps[i:i + 1], rng.CH_DRYDEN, 5, F64)
        torch.testing.assert_close(single[0], batch[i], rtol=0, atol=0)
    # A reversed batch gives the reversed rows.
    rev = rng.normal(keys.flip(0), steps.flip(0), rng.CH_DRYDEN, 5, F64)
    torch.testing.assert_close(rev.flip(0), batch, rtol=0, atol=0)
    # A scalar step tensor equals a broadcast one.
    a = rng.normal(keys, torch.tensor(5), rng.CH_SENSOR, 13, F64)
    b = rng.normal(keys, torch.full_like(keys, 5), rng.CH_SENSOR, 13, F64)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_draws_differ_per_episode_and_step():
    seeds = torch.arange(500, dtype=torch.int64)
    k0 = rng.episode_key(seeds, torch.zeros_like(seeds))
    k1 = rng.episode_key(seeds, torch.ones_like(seeds))
    assert len(set(k0.tolist())) == 500  # distinct keys per seed
    assert (k0 != k1).all()
    zero = torch.zeros_like(seeds)
    d00 = rng.normal(k0, zero, rng.CH_DRYDEN, 5, F64)
    d10 = rng.normal(k1, zero, rng.CH_DRYDEN, 5, F64)
    d01 = rng.normal(k0, zero + 1, rng.CH_DRYDEN, 5, F64)
    assert (d00 != d10).all() and (d00 != d01).all()
    # Uncorrelated across episodes, steps and neighbouring channels (|r| < 4 / sqrt(2500)).
    for other in (d10, d01):
        r = np.corrcoef(d00.reshape(-1).numpy(), other.reshape(-1).numpy())[0, 1]
        assert abs(r) < 0.08
    r = np.corrcoef(d00[:, 0].numpy(), d00[:, 1].numpy())[0, 1]
    assert abs(r) < 0.18  # 500 samples: 4 / sqrt(500)
    # Large seeds use their high bits too.
    big = rng.episode_key(torch.tensor([5 + 2**40]), torch.tensor([0]))
    assert big.item() != k0[5].item()
