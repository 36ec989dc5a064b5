"""Reference paths and the virtual vehicle on them.

See docs/modelling.md, "Trims and paths" and "Virtual vehicle and path error".
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cz150_marl import simulate
from cz150_marl.aircraft import AircraftParams
from cz150_marl.paths import (
    GAMMA_REF,
    K_REF,
    PathBank,
    ReferencePath,
    default_patterns,
    reference_path,
)
from cz150_marl.trim import trim

F64 = torch.float64
V, DT = 21.0, 0.04
PATTERNS = default_patterns()


@pytest.fixture(scope="module")
def bank() -> PathBank:
    return PathBank(dtype=F64)


@pytest.fixture(scope="module")
def paths(bank) -> list[ReferencePath]:
    return bank.paths


def _right_normal(tangent: np.ndarray) -> np.ndarray:
    """Horizontal unit normal to the right of the course (NED: (-t_y, t_x, 0))."""
    n = np.stack([-tangent[..., 1], tangent[..., 0], np.zeros_like(tangent[..., 0])], -1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# patterns and their geometry
# ---------------------------------------------------------------------------------------------


def test_twenty_default_patterns():
    assert len(PATTERNS) == 20
    assert PATTERNS == [(k, g) for k in K_REF for g in GAMMA_REF]
    assert len(set(PATTERNS)) == 20
    assert all(k != 0.0 for k, _ in PATTERNS)
    # The set is closed under (kappa, gamma) -> (-kappa, -gamma): T2's trim is in the grid too.
    assert {(-k, -g) for k, g in PATTERNS} == set(PATTERNS)


def test_bank_holds_default_patterns(bank):
    assert len(bank) == 20 and bank.patterns == PATTERNS
    for i, (k, g) in enumerate(PATTERNS):
        assert bank.pattern_index(k, g) == i
    with pytest.raises(ValueError, match="unknown pattern"):
        bank.pattern_index(0.05, 0.0)


@pytest.mark.parametrize("i", range(20))
def test_pattern_closes(paths, i):
    p = paths[i]
    err = p.closure_error()
    assert np.hypot(err[0], err[1]) < 1.0  # back within 1 m horizontally
    assert abs(err[2]) < 1e-6  # T2 undoes T1's height change
    end = p.sample(p.length)["position"]
    np.testing.assert_allclose(end, err, atol=1e-9)
    np.testing.assert_allclose(p.sample(0.0)["position"], [0.0, 0.0, 0.0], atol=0)


@pytest.mark.parametrize("i", range(20))
def test_segment_table(paths, i):
    p = paths[i]
    k, g = p.kappa, p.gamma
    table = p.segment_table()
    assert [row["name"] for row in table] == ["S1", "T1", "S2", "T2"]
    assert [(row["kappa"], row["gamma"]) for row in table] == [(0.0, 0.0), (k, g), (0.0, 0.0),
                                                               (-k, -g)]
    for row in (table[0], table[2]):
        assert row["length"] == pytest.approx(2.0 / abs(k), rel=1e-12)
        assert row["psi_dot"] == 0.0
    for row in (table[1], table[3]):
        # 270 deg of heading at psi_dot = kappa V cos(gamma): 3D length 1.5 pi / (|k| cos g).
        assert abs(row["psi_dot"]) * row["duration"] == pytest.approx(1.5 * math.pi, rel=1e-12)
        assert row["length"] == pytest.approx(1.5 * math.pi / (abs(k) * math.cos(g)), rel=1e-12)
    assert table[1]["psi_dot"] * k > 0 and table[3]["psi_dot"] * k < 0
    # Contiguous arc-length intervals starting at 0.
    assert table[0]["s_start"] == 0.0
    for a, b in zip(table[:-1], table[1:], strict=True):
        assert a["s_end"] == b["s_start"]
    assert table[-1]["s_end"] == pytest.approx(p.length)
    assert p.duration == pytest.approx(p.length / V)
    # Headings: S1 north, T1 turns 270 deg towards sign(kappa), T2 turns back.
    segs = p.segments
    assert segs[0].psi_start == 0.0
    assert segs[2].psi_start == pytest.approx(math.copysign(1.5 * math.pi, k), abs=1e-12)
    assert segs[3].psi_start == pytest.approx(segs[2].psi_start, abs=1e-12)
    assert float(p.sample(p.length)["psi"]) == pytest.approx(0.0, abs=1e-12)
    # Height: T1 changes z by -L sin(gamma) (climbs for gamma > 0), S2 is level.
    dz = segs[2].p_start[2] - segs[1].p_start[2]
    assert dz == pytest.approx(-table[1]["length"] * math.sin(g), rel=1e-12, abs=1e-12)
    assert segs[3].p_start[2] == pytest.approx(segs[2].p_start[2], abs=1e-12)


@pytest.mark.parametrize("i", [0, 7, 19])
def test_n_steps(paths, bank, i):
    p = paths[i]
    assert p.n_steps() == round(p.length / V / DT)
    assert p.n_steps(0.02) == round(p.length / V / 0.02)
    assert bank.n_steps()[i].item() == p.n_steps()


def test_sample_is_continuous_and_follows_the_trims(paths):
    """Positions/headings are continuous across segment boundaries, and each segment is the
    flown trim: simulate a segment from its start state and compare with sample()."""
    p = paths[PATTERNS.index((0.02, 0.0))]
    for seg in p.segments[1:]:
        before = p.sample(seg.s_start - 1e-7)
        after = p.sample(seg.s_start)
        np.testing.assert_allclose(before["position"], after["position"], atol=1e-5)
        assert float(before["psi"]) == pytest.approx(float(after["psi"]), abs=1e-8)
    steps = 50
    for seg in p.segments:
        x0 = p.sample(seg.s_start)["state"].copy()
        traj = simulate(x0, np.tile(seg.trim.delta_cmd, (steps, 1)), dt=DT)
        s = seg.s_start + V * DT * np.arange(steps + 1)
        ref = p.sample(s)
        np.testing.assert_allclose(traj[:, 0:3], ref["position"], atol=1e-6)
        np.testing.assert_allclose(traj[:, 8], ref["psi"], atol=1e-9)
        np.testing.assert_allclose(traj[:, 3:8], ref["state"][:, 3:8], atol=1e-9)


def test_climbing_segment_follows_trim_with_constant_density():
    params = AircraftParams(constant_density=True)
    p = reference_path(0.012, 0.11, params=params)
    seg = p.segments[1]
    steps = 50
    x0 = p.sample(seg.s_start)["state"].copy()
    traj = simulate(x0, np.tile(seg.trim.delta_cmd, (steps, 1)), dt=DT, params=params)
    ref = p.sample(seg.s_start + V * DT * np.arange(steps + 1))
    np.testing.assert_allclose(traj[:, 0:3], ref["position"], atol=1e-6)
    np.testing.assert_allclose(traj[:, 8], ref["psi"], atol=1e-9)


def test_sample_fields(paths):
    p = paths[3]
    s = np.linspace(0, p.length, 36).reshape(3, 12)
    out = p.sample(s)
    assert out["position"].shape == (3, 12, 3) and out["state"].shape == (3, 12, 16)
    assert out["delta_cmd"].shape == (3, 12, 4) and out["psi"].shape == (3, 12)
    np.testing.assert_allclose(np.linalg.norm(out["tangent"], axis=-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(out["segment"], p.segment_index(s))
    np.testing.assert_array_equal(out["state"][..., 0:3], out["position"])
    np.testing.assert_array_equal(out["state"][..., 8], out["psi"])
    # Clamping beyond the ends.
    np.testing.assert_allclose(p.sample(-10.0)["position"], p.sample(0.0)["position"])
    np.testing.assert_allclose(p.sample(p.length + 10)["position"],
                               p.sample(p.length)["position"])


def test_dense_rows_equal_samples(paths):
    p = paths[5]
    rows = p.dense(2.0)
    s = np.minimum(np.arange(rows.shape[0]) * 2.0, p.length)
    out = p.sample(s)
    np.testing.assert_allclose(rows[:, 0:3], out["position"], atol=1e-12)
    np.testing.assert_allclose(rows[:, 3], out["psi"], atol=1e-12)
    np.testing.assert_allclose(rows[:, 5:8], out["tangent"], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# PathBank.lookup
# ---------------------------------------------------------------------------------------------


def _near_kink(p: ReferencePath, s: float, margin: float) -> bool:
    """Within margin of a segment join or of the last table interval."""
    joins = [seg.s_start for seg in p.segments[1:]]
    return min(abs(s - j) for j in joins) < margin or s > p.length - margin


def test_lookup_agrees_with_sample(bank, paths):
    """Linear interpolation of the 0.5 m table against the exact closed form.

    Inside a segment: chord error <= ds^2 / (8 R) = 6e-4 m (R >= 50 m); psi and course are
    linear in s there, so exact. Across a join the path has a kink (flight-path angle jumps by
    up to 0.21 rad, and the course by up to 0.06 rad because each trim's course-heading offset
    differs), so there the interpolation error is bounded by ds/4 * jump: 0.03 m, 0.07 rad.
    """
    g = torch.Generator().manual_seed(0)
    n = 400
    pattern = torch.randint(0, 20, (n,), generator=g)
    s = torch.rand(n, generator=g, dtype=F64) * (bank.lengths[pattern] - bank.ds)
    ref = bank.lookup(pattern, s)
    n_kink = 0
    for i in range(n):
        p = paths[pattern[i].item()]
        si = s[i].item()
        exp = p.sample(si)
        kink = _near_kink(p, si, bank.ds)
        n_kink += kink
        tol_pos, tol_ang, tol_t = (0.03, 0.07, 0.07) if kink else (1e-3, 1e-9, 1e-4)
        np.testing.assert_allclose(ref.position[i].numpy(), exp["position"], atol=tol_pos)
        assert ref.psi[i].item() == pytest.approx(float(exp["psi"]), abs=max(tol_ang, 3e-3 * kink))
        assert ref.course[i].item() == pytest.approx(float(exp["course"]), abs=tol_ang)
        np.testing.assert_allclose(ref.tangent[i].numpy(), exp["tangent"], atol=tol_t)
        assert ref.segment[i].item() == int(exp["segment"])
        np.testing.assert_array_equal(ref.delta_cmd[i].numpy(), exp["delta_cmd"])
        assert ref.kappa[i].item() == float(exp["kappa"])
        assert ref.gamma[i].item() == float(exp["gamma"])
        # The lookup's state is the segment trim, position and heading not filled in.
        seg = p.segments[int(exp["segment"])]
        np.testing.assert_array_equal(ref.state[i].numpy(), seg.trim.state)
        np.testing.assert_array_equal(ref.f_b[i].numpy(), seg.trim.specific_force)
        np.testing.assert_array_equal(ref.state[i, 3:8].numpy(), exp["state"][3:8])
    assert n_kink < n // 4  # most samples were checked at the tight tolerance
    torch.testing.assert_close(ref.tangent.norm(dim=-1), torch.ones(n, dtype=F64))


def test_lookup_interpolation_is_exact_away_from_kinks(bank, paths):
    """Inside a segment psi is linear in s, so the interpolated heading is exact there."""
    i = PATTERNS.index((-0.012, 0.21))
    p = paths[i]
    seg = p.segments[1]
    s = torch.linspace(seg.s_start + 1.0, seg.s_end - 1.0, 101, dtype=F64)
    ref = bank.lookup(torch.full((101,), i), s)
    np.testing.assert_allclose(ref.psi.numpy(), p.sample(s.numpy())["psi"], atol=1e-10)


def test_lookup_clamps_to_two_laps(bank, paths):
    """Below 0 the start; beyond the length a second lap; beyond two lengths its end."""
    pattern = torch.tensor([0, 0, 11, 11])
    s = torch.tensor([-5.0, 1e6, 1e6, -1.0], dtype=F64)
    ref = bank.lookup(pattern, s)
    np.testing.assert_allclose(ref.position[0].numpy(), [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(ref.position[3].numpy(), [0, 0, 0], atol=1e-12)
    assert ref.segment.tolist() == [0, 3, 3, 0]
    at_end = bank.lookup(pattern[1:3], 2.0 * bank.lengths[pattern[1:3]])
    torch.testing.assert_close(ref.position[1:3], at_end.position, rtol=0, atol=0)


def test_second_lap_repeats_the_closed_loop(bank, paths):
    """The patterns are closed loops: s = length + x looks up what s = x does (shifted by the
    closure error, ~0), segment, trim and heading included, and the virtual vehicle projects
    across the end onto the second lap instead of stopping at the end point."""
    pattern = torch.arange(len(paths))
    length = bank.lengths[pattern]
    for x in (0.3, 7.0, 150.0):
        a = bank.lookup(pattern, torch.full_like(length, x))
        b = bank.lookup(pattern, length + x)
        closure = torch.tensor(np.stack([p.closure_error() for p in paths]), dtype=F64)
        torch.testing.assert_close(b.position, a.position + closure, rtol=0, atol=1e-6)
        torch.testing.assert_close(b.psi, a.psi, rtol=0, atol=1e-6)
        assert torch.equal(b.segment, a.segment) and torch.equal(b.delta_cmd, a.delta_cmd)
    # an aircraft 6 m past the end point, on the S1 line: projected there, not onto the end
    s_prev = length - 2.0
    ahead = bank.lookup(pattern, length + 6.0).position
    s = bank.project(pattern, s_prev, ahead)
    torch.testing.assert_close(s, length + 6.0, rtol=0, atol=1e-3)


def test_lookup_at_the_path_end_is_the_end_point(bank, paths):
    """The last table row sits at s = length, less than ds after the row before it. Looking up
    s in that last, shorter interval must interpolate over its true width; in particular
    lookup(length) is the path's end point (a table row, so exact up to rounding)."""
    pattern = torch.arange(20)
    ref = bank.lookup(pattern, bank.lengths.clone())
    end = np.stack([p.sample(p.length)["position"] for p in paths])
    err = np.abs(ref.position.numpy() - end).max(axis=-1)
    assert err.max() < 1e-6, f"lookup(length) misses the end point by up to {err.max():.3f} m"


# ---------------------------------------------------------------------------------------------
# PathBank.project (virtual vehicle)
# ---------------------------------------------------------------------------------------------


def test_projection_recovers_s_of_laterally_offset_points(bank, paths):
    """Points offset +-5 m horizontally, perpendicular to the path: the closest point is the one
    they were offset from. Near a join the path has a small course kink (see the lookup test),
    where the closest point is ill-conditioned; there the projection must still be (nearly)
    the closest point in distance."""
    g = torch.Generator().manual_seed(1)
    n = 600
    pattern = torch.randint(0, 20, (n,), generator=g)
    s = 5.0 + torch.rand(n, generator=g, dtype=F64) * (bank.lengths[pattern] - 10.0)
    offset = 10.0 * torch.rand(n, generator=g, dtype=F64) - 5.0
    pos = np.empty((n, 3))
    for i in range(n):
        smp = paths[pattern[i].item()].sample(s[i].item())
        pos[i] = smp["position"] + offset[i].item() * _right_normal(smp["tangent"])
    s_prev = s - 2.0 * torch.rand(n, generator=g, dtype=F64)
    s_hat = bank.project(pattern, s_prev, torch.as_tensor(pos))
    kink = np.array([_near_kink(paths[pattern[i].item()], s[i].item(), 1.0) for i in range(n)])
    err = (s_hat - s).abs().numpy()
    assert err[~kink].max() < 0.05, err[~kink].max()
    dist = np.array([np.linalg.norm(pos[i] - paths[pattern[i].item()].sample(
        s_hat[i].item())["position"]) for i in range(n)])
    assert np.all(dist <= np.abs(offset.numpy()) + 0.01)


def test_projection_of_on_path_points_is_exact_on_straights(bank, paths):
    i = PATTERNS.index((0.02, 0.11))
    p = paths[i]
    s = torch.tensor([3.3, 20.7, 77.7, p.segments[2].s_start + 11.1], dtype=F64)
    pos = torch.as_tensor(p.sample(s.numpy())["position"])
    s_hat = bank.project(torch.full((4,), i), s - 1.0, pos)
    torch.testing.assert_close(s_hat, s, rtol=0, atol=1e-9)


def _crossing(p: ReferencePath) -> tuple[float, float]:
    """Arc lengths on S1 and S2 of the horizontal crossing of the two straight legs."""
    s1, s2 = p.segments[0], p.segments[2]
    a0 = p.sample(s1.s_start)["position"][:2]
    a1 = p.sample(s1.s_end - 1e-9)["position"][:2]
    b0 = p.sample(s2.s_start)["position"][:2]
    b1 = p.sample(s2.s_end - 1e-9)["position"][:2]
    da, db = a1 - a0, b1 - b0
    t, u = np.linalg.solve(np.column_stack([da, -db]), b0 - a0)
    assert 0.0 < t < 1.0 and 0.0 < u < 1.0  # the straight legs do cross
    return s1.s_start + t * s1.length, s2.s_start + u * s2.length


@pytest.mark.parametrize("pattern", [(0.02, 0.0), (-0.012, 0.0), (0.012, -0.21)])
def test_walk_along_s1_through_the_crossing(bank, paths, pattern):
    """A point flying S1 (1 m to the right of it) through the figure-eight crossing: the
    virtual vehicle keeps moving forward along S1 and never jumps to S2."""
    i = PATTERNS.index(pattern)
    p = paths[i]
    s_cross, _ = _crossing(p)
    s1_end = p.segments[0].s_end
    steps = int((s1_end - 1.0) / (V * DT))
    s_true = V * DT * np.arange(1, steps + 1)
    smp = p.sample(s_true)
    pos = torch.as_tensor(smp["position"] + 1.0 * _right_normal(smp["tangent"]))
    pat = torch.tensor([i])
    s_prev = torch.zeros(1, dtype=F64)
    history = []
    for k in range(steps):
        s_prev = bank.project(pat, s_prev, pos[k:k + 1])
        history.append(s_prev.item())
        ref = bank.lookup(pat, s_prev)
        assert ref.segment.item() == 0, (k, s_prev.item())
        e = (pos[k] - ref.position[0]).norm().item()
        assert e < 1.05, (k, e)
    history = np.array(history)
    assert np.all(np.diff(history) > 0.0)  # strictly forward
    np.testing.assert_allclose(history, s_true, atol=0.05)
    assert history[0] < s_cross < history[-1]  # the walk went through the crossing


@pytest.mark.parametrize("pattern", [(0.02, 0.0), (-0.02, 0.0)])
def test_point_on_s2_at_the_crossing_stays_on_s1(bank, paths, pattern):
    """At the crossing, a point lying exactly on S2 (3 m from S1) is still projected onto S1
    when the previous arc length is on S1, although a global search would pick S2."""
    i = PATTERNS.index(pattern)
    p = paths[i]
    s_cross1, s_cross2 = _crossing(p)
    on_s2 = p.sample(s_cross2 + 3.0)["position"]
    # Sanity: the nearest point of the whole path to this point is on S2.
    dense = p.dense(0.1)
    j = np.argmin(np.linalg.norm(dense[:, 0:3] - on_s2, axis=-1))
    assert p.segment_index(min(j * 0.1, p.length)) == 2
    for back in (0.5, 2.0, 5.0):
        s_hat = bank.project(torch.tensor([i]), torch.tensor([s_cross1 - back], dtype=F64),
                             torch.as_tensor(on_s2).unsqueeze(0))
        assert p.segment_index(s_hat.item()) == 0
        assert abs(s_hat.item() - s_cross1) < 0.1
    # ... and the exact crossing point itself.
    cross = torch.as_tensor(p.sample(s_cross1)["position"]).unsqueeze(0)
    s_hat = bank.project(torch.tensor([i]), torch.tensor([s_cross1 - 1.0], dtype=F64), cross)
    assert s_hat.item() == pytest.approx(s_cross1, abs=0.05)


def test_projection_never_moves_back_more_than_window_back(bank, paths):
    g = torch.Generator().manual_seed(2)
    n = 500
    pattern = torch.randint(0, 20, (n,), generator=g)
    s_prev = 40.0 + torch.rand(n, generator=g, dtype=F64) * (bank.lengths[pattern] - 80.0)
    # Points well behind the virtual vehicle on the path, and arbitrary points nearby.
    behind = s_prev - 5.0 - 25.0 * torch.rand(n, generator=g, dtype=F64)
    pos = np.stack([paths[pattern[i].item()].sample(behind[i].item())["position"]
                    for i in range(n)])
    pos = torch.as_tensor(pos)
    s_hat = bank.project(pattern, s_prev, pos)
    assert bank.window_back == 3.0
    assert (s_hat >= s_prev - bank.window_back - 1e-9).all()
    torch.testing.assert_close(s_hat, s_prev - bank.window_back)  # clamped at the window edge
    rnd = pos + 40.0 * torch.randn(n, 3, generator=g, dtype=F64)
    s_hat = bank.project(pattern, s_prev, rnd)
    assert (s_hat >= s_prev - bank.window_back - 1e-9).all()
    # ... nor jumps ahead past the search window.
    assert (s_hat <= s_prev + bank.window_ahead + bank.ds + 1e-9).all()


def test_projection_clamps_to_the_ends_of_the_two_laps(bank):
    pattern = torch.tensor([0, 0])
    far = torch.tensor([[-50.0, 0.0, 0.0], [1e4, 1e4, 0.0]], dtype=F64)
    s_prev = torch.tensor([0.0, 2.0 * bank.lengths[0].item()], dtype=F64)
    s_hat = bank.project(pattern, s_prev, far)
    assert s_hat[0].item() == 0.0
    assert 0.0 <= s_hat[1].item() <= 2.0 * bank.lengths[0].item()


# ---------------------------------------------------------------------------------------------
# path-frame error
# ---------------------------------------------------------------------------------------------


def test_path_frame_error_of_known_offsets(bank):
    g = torch.Generator().manual_seed(3)
    n = 200
    pattern = torch.randint(0, 20, (n,), generator=g)
    s = torch.rand(n, generator=g, dtype=F64) * bank.lengths[pattern]
    ref = bank.lookup(pattern, s)
    c, sn = torch.cos(ref.course), torch.sin(ref.course)
    along = torch.stack([c, sn, torch.zeros_like(c)], -1)
    right = torch.stack([-sn, c, torch.zeros_like(c)], -1)
    down = torch.tensor([0.0, 0.0, 1.0], dtype=F64).expand(n, 3)
    d = 10.0 * torch.rand(n, generator=g, dtype=F64) - 5.0
    # Pure lateral offset: (0, d, 0).
    e = PathBank.path_frame_error(ref.position + d.unsqueeze(-1) * right, ref)
    torch.testing.assert_close(e, torch.stack([torch.zeros_like(d), d, torch.zeros_like(d)], -1),
                               rtol=0, atol=1e-12)
    # General offset (a, d, h) along course / right / down.
    a = torch.randn(n, generator=g, dtype=F64)
    h = torch.randn(n, generator=g, dtype=F64)
    pos = ref.position + a.unsqueeze(-1) * along + d.unsqueeze(-1) * right + h.unsqueeze(-1) * down
    e = PathBank.path_frame_error(pos, ref)
    torch.testing.assert_close(e, torch.stack([a, d, h], -1), rtol=0, atol=1e-12)


def test_path_frame_error_sign_by_hand(bank):
    """Northbound on S1 (course ~0): a point 2 m east is 2 m to the right (cross-track +2)."""
    ref = bank.lookup(torch.tensor([0]), torch.tensor([10.0], dtype=F64))
    pos = ref.position + torch.tensor([[0.0, 2.0, -1.0]], dtype=F64)
    e = PathBank.path_frame_error(pos, ref)[0]
    assert e[1].item() == pytest.approx(2.0, abs=0.02)
    assert e[2].item() == pytest.approx(-1.0, abs=1e-12)  # 1 m above the path: z error -1
    assert abs(e[0].item()) < 0.02


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("args", [(0.0, 0.1), (0.0, 0.0), (math.nan, 0.0), (0.02, math.inf)])
def test_reference_path_rejects_bad_patterns(args):
    with pytest.raises(ValueError):
        reference_path(*args)


@pytest.mark.parametrize("kw", [{"ds": 0.0}, {"window_back": -1.0}, {"window_ahead": 0.0}])
def test_path_bank_rejects_bad_settings(kw):
    with pytest.raises(ValueError):
        PathBank(patterns=[(0.02, 0.0)], **kw)


def test_path_bank_rejects_an_empty_pattern_list():
    """PathBank documents 'ValueError: PathBank needs at least one pattern'; an empty list must
    not silently become the 20 default patterns."""
    with pytest.raises(ValueError, match="at least one pattern"):
        PathBank(patterns=[])


def test_bank_dtype_and_trim_consistency(bank):
    b32 = PathBank(patterns=[(0.02, 0.0)])
    assert b32.table.dtype == torch.float32
    assert bank.table.dtype == F64
    assert trim(0.02, 0.0) is bank.paths[PATTERNS.index((0.02, 0.0))].segments[1].trim
