"""Tests of the N-eventually time-invariant UIC synthesis (cz150_marl.baselines.uic.synthesis).

Small seeded plants (n=4, nu=2, ny=2, nd=3, nz=4, Lam 4x2, N=2), ZOH-discretised at dt = 0.1 s.
Each synthesis takes well under a second with Clarabel, so the whole file runs in a few seconds.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

pytest.importorskip("cvxpy")
pytest.importorskip("clarabel")

from cz150_marl.baselines.uic.certification import (  # noqa: E402
    analyze,
    certified_level,
    lower_bound,
    verify,
)
from cz150_marl.baselines.uic.synthesis import synthesize  # noqa: E402
from cz150_marl.baselines.uic.systems import (  # noqa: E402
    Plant,
    UICController,
    closed_loop,
    scale_plant,
    unscale_controller,
    zero_controller,
)

RELAX = 1.3
TOL = 1e-4
N_HORIZON = 2


def _c2d(Ac: np.ndarray, Bc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ac, Bc
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def make_plant(seed: int, unstable: bool, singular: bool, dt: float = 0.1) -> Plant:
    """Random plant, n=4, nu=2, ny=2, nd=3 (1 process disturbance + 2 sensor noises), nz=4.

    ``unstable`` shifts the continuous-time spectrum so that its rightmost eigenvalue is +0.5
    (else -0.3). ``singular``: z = x (all four states weighted), D12 = 0; otherwise
    z = [x_1; x_2; u] with D12 = [0; I].
    """
    n, nu, ny, nd, nz = 4, 2, 2, 3, 4
    rng = np.random.default_rng(seed)
    Ac = rng.standard_normal((n, n))
    Ac -= (np.max(np.linalg.eigvals(Ac).real) - (0.5 if unstable else -0.3)) * np.eye(n)
    Bc = rng.standard_normal((n, nu + nd - ny))
    A, B = _c2d(Ac, Bc, dt)
    B2 = B[:, :nu]
    B1 = np.hstack([B[:, nu:], np.zeros((n, ny))])
    C2 = rng.standard_normal((ny, n))
    D21 = np.hstack([np.zeros((ny, nd - ny)), 0.1 * np.eye(ny)])
    if singular:
        C1, D12 = np.eye(nz, n), np.zeros((nz, nu))
    else:
        C1 = np.vstack([np.eye(n)[: nz - nu], np.zeros((nu, n))])
        D12 = np.vstack([np.zeros((nz - nu, nu)), np.eye(nu)])
    Lam = np.zeros((n, 2))
    Lam[:2, :2] = 0.5 * np.eye(2)
    return Plant(A=A, B1=B1, B2=B2, C1=C1, D11=np.zeros((nz, nd)), D12=D12, C2=C2, D21=D21, Lam=Lam)


def _pbh_ok(A: np.ndarray, B: np.ndarray) -> bool:
    """Every eigenvalue with |lambda| >= 1 is controllable through B (PBH test)."""
    n = A.shape[0]
    return all(
        np.linalg.matrix_rank(np.hstack([lam * np.eye(n) - A, B])) == n
        for lam in np.linalg.eigvals(A)
        if abs(lam) >= 1
    )


@pytest.fixture(scope="module")
def unstable_plant() -> Plant:
    return make_plant(seed=1, unstable=True, singular=False)


@pytest.fixture(scope="module")
def singular_plant() -> Plant:
    return make_plant(seed=1, unstable=True, singular=True)


@pytest.fixture(scope="module")
def stable_plant() -> Plant:
    return make_plant(seed=3, unstable=False, singular=False)


@pytest.fixture(scope="module")
def designs(unstable_plant: Plant, singular_plant: Plant) -> dict[str, UICController]:
    return {
        "regular": synthesize(unstable_plant, N=N_HORIZON, relax=RELAX),
        "singular": synthesize(singular_plant, N=N_HORIZON, relax=RELAX),
    }


# ------------------------------------------------------------------------------------------------
# containers and plumbing
# ------------------------------------------------------------------------------------------------
def test_plant_validates_shapes(unstable_plant: Plant) -> None:
    p = unstable_plant
    assert p.dims == {"n": 4, "nd": 3, "nu": 2, "nz": 4, "ny": 2, "nx0": 2}
    assert p.A.dtype == np.float64 and not p.A.flags.writeable
    fields = {k: getattr(p, k) for k in ("A", "B1", "B2", "C1", "D11", "D12", "C2", "D21", "Lam")}
    with pytest.raises(ValueError, match="D12"):
        Plant(**{**fields, "D12": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="square"):
        Plant(**{**fields, "A": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="Lam"):
        Plant(**{**fields, "Lam": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="2-D"):
        Plant(**{**fields, "B1": np.zeros(4)})


def test_test_plants_are_open_loop_unstable_and_stabilisable(
    unstable_plant: Plant, singular_plant: Plant
) -> None:
    for p in (unstable_plant, singular_plant):
        assert np.max(np.abs(np.linalg.eigvals(p.A))) > 1.0
        assert _pbh_ok(p.A, p.B2)  # stabilisable
        assert _pbh_ok(p.A.T, p.C2.T)  # detectable


def test_closed_loop_matches_step_by_step_simulation(
    unstable_plant: Plant, designs: dict[str, UICController]
) -> None:
    p, ctrl = unstable_plant, designs["regular"]
    rng = np.random.default_rng(0)
    x, xk = p.Lam @ rng.standard_normal(2), np.zeros(ctrl.nK)
    xi = np.concatenate([x, xk])
    for k in range(ctrl.N + 3):  # crosses into the time-invariant tail
        d = rng.standard_normal(3)
        AK, BK, CK, DK = ctrl.matrices(k)
        y = p.C2 @ x + p.D21 @ d
        u = CK @ xk + DK @ y
        z = p.C1 @ x + p.D11 @ d + p.D12 @ u
        x, xk = p.A @ x + p.B1 @ d + p.B2 @ u, AK @ xk + BK @ y
        Acl, Bcl, Ccl, Dcl = closed_loop(p, ctrl, k)
        np.testing.assert_allclose(Ccl @ xi + Dcl @ d, z, atol=1e-12)
        xi = Acl @ xi + Bcl @ d
        np.testing.assert_allclose(xi, np.concatenate([x, xk]), atol=1e-12)


def test_controller_shapes_clamping_and_npz_roundtrip(
    tmp_path, designs: dict[str, UICController]
) -> None:
    ctrl = designs["regular"]
    assert ctrl.AK.shape == (N_HORIZON + 1, 4, 4)
    assert ctrl.BK.shape == (N_HORIZON + 1, 4, 2)
    assert ctrl.CK.shape == (N_HORIZON + 1, 2, 4)
    assert ctrl.DK.shape == (N_HORIZON + 1, 2, 2)
    for a, b in zip(ctrl.matrices(N_HORIZON + 7), ctrl.matrices(N_HORIZON), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError):
        ctrl.matrices(-1)
    path = tmp_path / "uic.npz"
    np.savez(path, **ctrl.to_npz_dict())
    with np.load(path) as f:  # no pickle needed
        back = UICController.from_npz_dict(f)
    for name in ("AK", "BK", "CK", "DK"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ctrl, name))
    assert (back.xi_min, back.xi, back.level_target) == (ctrl.xi_min, ctrl.xi, ctrl.level_target)
    assert back.info["verification"]["ok"] == ctrl.info["verification"]["ok"]


def test_scaling_leaves_closed_loop_response_unchanged(
    unstable_plant: Plant, designs: dict[str, UICController]
) -> None:
    p, ctrl = unstable_plant, designs["regular"]
    tx, tu, ty = np.array([10.0, 0.1, 3.0, 1e-2]), np.array([4.0, 0.25]), np.array([0.5, 20.0])
    ps = scale_plant(p, Tx=tx, Tu=tu, Ty=ty)
    # the controller for the scaled plant that unscales to ctrl
    ctrl_s = UICController(
        AK=ctrl.AK,
        BK=ctrl.BK * ty[None, None, :],
        CK=ctrl.CK / tu[None, :, None],
        DK=ctrl.DK * ty[None, None, :] / tu[None, :, None],
    )
    back = unscale_controller(ctrl_s, Tu=tu, Ty=ty)
    np.testing.assert_allclose(back.DK, ctrl.DK, rtol=1e-12, atol=1e-14)
    for k in range(ctrl.N + 1):
        A1, B1, C1, D1 = closed_loop(p, ctrl, k)
        A2, B2, C2, D2 = closed_loop(ps, ctrl_s, k)
        np.testing.assert_allclose(D2, D1, atol=1e-10)
        for _ in range(3):  # Markov parameters C A^j B agree
            np.testing.assert_allclose(C2 @ B2, C1 @ B1, rtol=1e-8, atol=1e-10)
            B1, B2 = A1 @ B1, A2 @ B2
    assert lower_bound(ps, ctrl_s, horizon=60) == pytest.approx(
        lower_bound(p, ctrl, horizon=60), rel=1e-8
    )


def test_lower_bound_matches_explicit_operator_norm(stable_plant: Plant) -> None:
    # with Lam = 0 the supremum over the truncated operator is its largest singular value
    p = stable_plant
    fields = {k: getattr(p, k) for k in ("A", "B1", "B2", "C1", "D11", "D12", "C2", "D21")}
    p0 = Plant(**fields, Lam=np.zeros((4, 1)))
    ctrl = zero_controller(p0)
    T = 40
    G = np.zeros((T * 4, T * 3))
    for j in range(T):  # z_i = sum_{j<i} C A^{i-1-j} B d_j + D d_i
        G[4 * j : 4 * j + 4, 3 * j : 3 * j + 3] = p.D11
        M = p.B1
        for i in range(j + 1, T):
            G[4 * i : 4 * i + 4, 3 * j : 3 * j + 3] = p.C1 @ M
            M = p.A @ M
    exact = np.linalg.norm(G, 2)
    lb = lower_bound(p0, ctrl, horizon=T, iters=300)
    assert lb <= exact * (1 + 1e-12)
    assert lb >= exact * (1 - 1e-6)


# ------------------------------------------------------------------------------------------------
# synthesis and the three verification checks
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["regular", "singular"])
def test_synthesis_verifies(case: str, designs: dict[str, UICController]) -> None:
    ctrl = designs[case]
    v = ctrl.info["verification"]
    assert v["errors"] == []
    assert np.isfinite(ctrl.xi_min) and ctrl.xi_min > 0
    assert ctrl.level_target == pytest.approx(RELAX * ctrl.xi_min)
    # (a) the analysis certifies the relaxed level; it cannot beat the synthesis optimum
    assert ctrl.xi <= RELAX * ctrl.xi_min * (1 + TOL)
    assert ctrl.xi >= ctrl.xi_min * (1 - TOL)
    # (b) the time-invariant tail is stable (frozen k < N loops may be unstable)
    assert v["rho_tail"] < 1.0
    # (c) the truncated-operator lower bound stays below the certified level
    assert 0 < v["lower_bound"] <= ctrl.xi * (1 + TOL)
    assert v["ok_level"] and v["ok_stable"] and v["ok_lower"] and v["ok"]
    # the synthesis certificate (P_k from R_k, S_k) certifies the target on its own
    assert ctrl.info["synthesis_certificate"]["level"] <= ctrl.level_target * (1 + TOL)


def test_analyze_recomputes_the_stored_level(
    singular_plant: Plant, designs: dict[str, UICController]
) -> None:
    ctrl = designs["singular"]
    level, det = analyze(singular_plant, ctrl, details=True)
    assert level == pytest.approx(ctrl.xi, rel=1e-3)
    assert det["certificate"]["ok"]
    # a longer time-varying window (k clamped to N) certifies at least as well
    assert analyze(singular_plant, ctrl, N=ctrl.N + 2) <= level * (1 + TOL)
    with pytest.raises(ValueError):
        analyze(singular_plant, ctrl, N=ctrl.N - 1)


def test_certified_level_rejects_bad_lyapunov_matrices(
    singular_plant: Plant, designs: dict[str, UICController]
) -> None:
    ctrl = designs["singular"]
    mats = [closed_loop(singular_plant, ctrl, k) for k in range(ctrl.N + 1)]
    lam0 = np.vstack([singular_plant.Lam, np.zeros((ctrl.nK, 2))])
    level, det = certified_level(mats, [np.eye(8)] * (ctrl.N + 1), lam0)
    assert level == float("inf") and not det["ok"]


@pytest.mark.slow
def test_controller_beats_open_loop_on_stable_plant(stable_plant: Plant) -> None:
    p = stable_plant
    assert np.max(np.abs(np.linalg.eigvals(p.A))) < 1.0
    open_loop = zero_controller(p)
    ol_lower = lower_bound(p, open_loop)
    ol_upper = analyze(p, open_loop)
    assert ol_lower <= ol_upper * (1 + TOL)
    ctrl = synthesize(p, N=N_HORIZON)
    assert ctrl.info["verification"]["ok"]
    # the certified closed-loop level is below what the open loop provably reaches
    assert ctrl.xi < ol_lower
    assert ctrl.xi_min <= ol_upper * (1 + TOL)


def test_verify_reports_instead_of_raising(unstable_plant: Plant) -> None:
    v = verify(unstable_plant, zero_controller(unstable_plant), relax=RELAX)
    assert not v["ok_stable"] and v["rho_tail"] > 1.0
    assert not v["ok"]
    assert not v["ok_level"]  # analysis infeasible for an unstable loop: reported, not raised


@pytest.mark.slow
def test_full_lmi_and_reduced_lmi_both_work(singular_plant: Plant) -> None:
    full = synthesize(singular_plant, N=1, reduce_lmi=False)
    reduced = synthesize(singular_plant, N=1)
    assert full.info["controller"]["per_k"][0]["lmi_size"] == 2 * 8 + 3 + 4
    assert reduced.info["controller"]["per_k"][0]["lmi_size"] < 2 * 8 + 3 + 4
    for c in (full, reduced):
        assert c.info["verification"]["ok"]
        assert c.xi_min == pytest.approx(full.xi_min, rel=1e-5)
