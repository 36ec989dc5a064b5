"""Certification of a UIC design: the floating-point check of a certificate, the analysis SDP,
the lower bound from the truncated closed-loop operator and the three verifications (a)-(c) of
docs/uic.md (:func:`verify`).

The certificate (Lyapunov matrices ``P_k``, scalars ``e, f1, f2``) is the one stated in the
docstring of :mod:`cz150_marl.baselines.uic.synthesis`. Every reported level is re-certified a
posteriori from the Lyapunov matrices in floating point (:func:`certified_level`), so solver
tolerance cannot make a level look smaller than it is.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from cz150_marl.baselines.uic.lmi import _lam_max, _solve, _sym
from cz150_marl.baselines.uic.systems import (
    Plant,
    UICController,
    _closed_loop_list,
    _resolve_tx,
    closed_loop,
    scale_plant,
)

__all__ = [
    "analyze",
    "certificate_level",
    "certified_level",
    "lower_bound",
    "verify",
]


# ------------------------------------------------------------------------------------------------
# certificate check (floating point, independent of solver tolerances)
# ------------------------------------------------------------------------------------------------
def certified_level(
    mats: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    P: Sequence[np.ndarray],  # noqa: N803
    Lam0: np.ndarray,  # noqa: N803
) -> tuple[float, dict[str, Any]]:
    """Smallest level certified by given Lyapunov matrices ``P_k`` (e normalised to 1).

    For fixed ``P_k`` the certificate of the :mod:`.synthesis` docstring with ``e = 1`` holds for
    ``f1 = lam_max(Lam0^T P_0 Lam0)`` and
    ``f2 = max_k lam_max(Bdd_k + Bxd_k^T (-Axx_k)^{-1} Bxd_k)`` provided every ``P_k > 0`` and
    every state block ``Axx_k = Acl^T P_{k+1} Acl + Ccl^T Ccl - P_k`` is negative definite.
    (A certificate with general ``e`` maps to this one by ``P -> e P``.)

    Args:
        mats: closed-loop ``(Acl, Bcl, Ccl, Dcl)`` for k = 0..N (k = N repeated afterwards).
        P: Lyapunov matrices ``P_k`` (nxi, nxi), k = 0..N.
        Lam0: (nxi, nx0) initial-state map of the closed loop, ``xi_0 = Lam0 x~``.

    Returns:
        (level, details): ``level = sqrt(f1 + f2)`` or ``inf`` if P fails the test; details holds
        f1, f2, the worst ``lam_max(Axx_k)`` and ``lam_min(P_k)``.

    """
    N = len(mats) - 1  # noqa: N806
    pmin = min(float(np.linalg.eigvalsh((Pk + Pk.T) / 2)[0]) for Pk in P)
    axx_max = -np.inf
    f2 = 0.0
    ok = pmin > 0
    for k, (A, B, C, D) in enumerate(mats):
        Pn = P[min(k + 1, N)]
        Axx = A.T @ Pn @ A + C.T @ C - P[k]
        Axx = (Axx + Axx.T) / 2
        lam = _lam_max(Axx)
        axx_max = max(axx_max, lam)
        if lam >= 0:
            ok = False
            continue
        Bxd = A.T @ Pn @ B + C.T @ D
        Bdd = B.T @ Pn @ B + D.T @ D
        f2 = max(f2, _lam_max(Bdd + Bxd.T @ np.linalg.solve(-Axx, Bxd)))
    f1 = max(_lam_max(Lam0.T @ P[0] @ Lam0), 0.0) if Lam0.shape[1] else 0.0
    level = float(np.sqrt(f1 + f2)) if ok else float("inf")
    return level, {"f1": f1, "f2": f2, "lam_max_Axx": float(axx_max), "lam_min_P": pmin, "ok": ok}


# ------------------------------------------------------------------------------------------------
# analysis
# ------------------------------------------------------------------------------------------------
def _analysis_sdp(
    mats: Sequence[tuple[np.ndarray, ...]],
    lam0: np.ndarray,
    margin: float,
    solver: str,
    verbose: bool,
) -> dict[str, Any]:
    """Analysis SDP with e normalised to 1: minimise f1 + f2 over P_k > 0 (level sqrt(f1 + f2))."""
    N = len(mats) - 1  # noqa: N806
    nxi, nd = mats[0][1].shape
    nx0 = lam0.shape[1]
    P = [cp.Variable((nxi, nxi), symmetric=True, name=f"P{k}") for k in range(N + 1)]
    f1, f2 = cp.Variable(name="f1"), cp.Variable(name="f2")
    cons = [f2 >= 0, f1 >= 0]
    for k, (A, B, C, D) in enumerate(mats):
        Mx = np.hstack([A, B])
        Mz = np.hstack([C, D])
        Pn = P[min(k + 1, N)]
        rhs = cp.bmat([[P[k], np.zeros((nxi, nd))], [np.zeros((nd, nxi)), f2 * np.eye(nd)]])
        lmi = Mx.T @ Pn @ Mx + Mz.T @ Mz - rhs
        cons.append(-_sym(lmi) - margin * np.eye(nxi + nd) >> 0)
    # P_N > 0; then P_k > Acl_k^T P_{k+1} Acl_k >= 0 for k < N follows from the LMIs
    cons.append(_sym(P[N]) - margin * np.eye(nxi) >> 0)
    if nx0:
        cons.append(_sym(f1 * np.eye(nx0) - lam0.T @ P[0] @ lam0) - margin * np.eye(nx0) >> 0)
    prob = cp.Problem(cp.Minimize(f1 + f2), cons)
    stats = _solve(prob, solver, verbose, "analysis SDP")
    Pv = [np.asarray((Pk.value + Pk.value.T) / 2) for Pk in P]
    level, det = _polish_certificate(mats, Pv, lam0)
    return {
        "level": level,
        "solver_level": float(np.sqrt(max(f1.value + f2.value, 0.0))),
        "certificate": det,
        "stats": stats,
    }


def _polish_certificate(
    mats: Sequence[tuple[np.ndarray, ...]],
    P: list[np.ndarray],  # noqa: N803
    lam0: np.ndarray,
) -> tuple[float, dict[str, Any]]:
    """Best a posteriori level from solver ``P_k`` and ``P_k + delta Q_k`` over a grid of delta.

    At the SDP optimum the state blocks ``Axx_k`` are nearly singular, so the solver's round-off
    (relative 1e-8 of ``||P||``) can break the strict test or inflate ``f2`` through
    ``(-Axx)^{-1}``. ``Q_N = Acl_N^T Q_N Acl_N + I`` (needs rho(Acl_N) < 1) and
    ``Q_k = Acl_k^T Q_{k+1} Acl_k + I`` make every ``Axx_k`` exactly ``delta`` more negative and
    every ``P_k`` more positive; the smallest level over delta = 0 and 16 values from
    ``max(2 x violation, 1e-13 ||P||)`` up by factors of 3 is returned, with ``repair_delta``.
    """
    level, det = certified_level(mats, P, lam0)
    det["repair_delta"] = 0.0
    A_N = mats[-1][0]  # noqa: N806
    if not np.max(np.abs(np.linalg.eigvals(A_N))) < 1:
        return level, det
    nxi = A_N.shape[0]
    Q = [np.zeros((nxi, nxi))] * len(mats)  # noqa: N806
    Q[-1] = solve_discrete_lyapunov(A_N.T, np.eye(nxi))
    for k in range(len(mats) - 2, -1, -1):
        Ak = mats[k][0]
        Q[k] = Ak.T @ Q[k + 1] @ Ak + np.eye(nxi)
    Q = [(Qk + Qk.T) / 2 for Qk in Q]  # noqa: N806
    scale = max(np.linalg.norm(Pk, 2) for Pk in P)
    delta0 = max(2.0 * max(det["lam_max_Axx"], -det["lam_min_P"], 0.0), 1e-13 * scale)
    for i in range(16):
        delta = delta0 * 3.0**i
        Pd = [Pk + delta * Qk for Pk, Qk in zip(P, Q, strict=True)]  # noqa: N806
        lvl, new = certified_level(mats, Pd, lam0)
        if lvl < level:
            level, det = lvl, {**new, "repair_delta": float(delta)}
    return level, det


def analyze(
    plant: Plant,
    ctrl: UICController,
    N: int | None = None,  # noqa: N803
    *,
    solver: str = "CLARABEL",
    margin: float = 1e-9,
    Tx: np.ndarray | Sequence[float] | str | None = "auto",  # noqa: N803
    verbose: bool = False,
    details: bool = False,
) -> float | tuple[float, dict[str, Any]]:
    """Certified level of the closed loop: min sqrt(e (f1 + f2)) over the synthesis certificate.

    The closed loop is time varying for k < N and invariant afterwards; one ``P_k`` per k = 0..N
    (``P_{N+1} = P_N``). e is normalised to 1 (scaling invariance), the SDP minimises ``f1 + f2``
    and the returned level is re-certified in floating point from the solver's ``P_k``
    (:func:`certified_level`), also from ``P_k + delta Q_k`` with Lyapunov-recursion ``Q_k``
    (``_polish_certificate``), which undoes solver round-off; the smallest level is returned. It is
    ``inf`` only if no tried ``P_k`` passes the strict test (e.g. an unstable tail).

    Args:
        plant: the plant.
        ctrl: the controller.
        N: number of distinct time indices minus one (default ``ctrl.N``; must be >= ctrl.N).
        solver: "CLARABEL" or "SCS".
        margin: margin of the strict LMIs.
        Tx: plant state scaling for the SDP (default "auto", see :func:`.synthesis.synthesize`);
            does not change the level.
        verbose: print solver output.
        details: also return a dict with solver level, certificate details and timings.

    Returns:
        The certified level (float), or (level, details) if ``details``.

    """
    N = ctrl.N if N is None else int(N)  # noqa: N806
    if N < ctrl.N:
        raise ValueError(f"N={N} is smaller than the controller horizon {ctrl.N}")
    tx = _resolve_tx(plant, Tx)
    ps = scale_plant(plant, Tx=tx)
    mats = _closed_loop_list(ps, ctrl, N)
    lam0 = np.vstack([ps.Lam, np.zeros((ctrl.nK, ps.Lam.shape[1]))])
    out = _analysis_sdp(mats, lam0, margin, solver, verbose)
    return (out["level"], out) if details else out["level"]


def certificate_level(
    plant: Plant, ctrl: UICController, *, polish: bool = True
) -> tuple[float, dict[str, Any]]:
    """Level certified by the controller's stored Lyapunov matrices ``ctrl.P`` (no solver).

    A floating-point re-check of the synthesis certificate on the closed loop of ``plant`` and
    ``ctrl`` (:func:`certified_level`; with ``polish`` also from ``P_k + delta Q_k``, see
    ``_polish_certificate``), independent of solver tolerances: the level is an upper bound on
    ``sup{||z|| : |x~| <= 1, ||d|| <= 1}`` whenever it is finite.

    Args:
        plant: the plant (original coordinates).
        ctrl: a controller with ``P`` (from :func:`.synthesis.synthesize`, or loaded from npz).
        polish: also try the Lyapunov-recursion repair of round-off.

    Returns:
        (level, details); level is ``inf`` if the stored P fails the strict test.

    """
    if ctrl.P is None:
        raise ValueError("controller has no stored Lyapunov matrices P")
    mats = _closed_loop_list(plant, ctrl, ctrl.N)
    lam0 = np.vstack([plant.Lam, np.zeros((ctrl.nK, plant.Lam.shape[1]))])
    P = [np.asarray(Pk) for Pk in ctrl.P]  # noqa: N806
    if len(P) != ctrl.N + 1:
        raise ValueError(f"controller has {len(P)} Lyapunov matrices, expected {ctrl.N + 1}")
    if polish:
        return _polish_certificate(mats, P, lam0)
    return certified_level(mats, P, lam0)


# ------------------------------------------------------------------------------------------------
# lower bound from the truncated closed-loop operator
# ------------------------------------------------------------------------------------------------
def lower_bound(
    plant: Plant,
    ctrl: UICController,
    horizon: int = 300,
    iters: int = 50,
    seed: int = 0,
) -> float:
    """Lower bound on ``sup{||z||_l2 : |x~| <= 1, ||d||_l2 <= 1}`` from T = horizon steps.

    The truncated operator ``(x~, d_0..d_{T-1}) -> z_0..z_{T-1} = G0 x~ + G1 d`` is applied
    implicitly (forward simulation; its adjoint by a backward sweep). Power iteration on
    ``G1^T G1`` and an SVD of the explicit ``G0`` (T nz x nx0) give starting points; then the
    alternating ascent ``w = z / ||z||, x~ = G0^T w / |G0^T w|, d = G1^T w / ||G1^T w||``, which
    never decreases ``||z||``, maximises over the product of the two balls. Any feasible pair gives
    a lower bound (d = 0 after T only shortens z), so the result is <= the analysis bound.

    Args:
        plant: the plant.
        ctrl: the controller (k clamped to ctrl.N).
        horizon: T.
        iters: iterations of each of the two phases.
        seed: seed of the random start of the power iteration.

    Returns:
        The lower bound (float, >= 0).

    """
    T = int(horizon)  # noqa: N806
    mats = _closed_loop_list(plant, ctrl, ctrl.N)
    N = ctrl.N  # noqa: N806
    nxi, nd = mats[0][1].shape
    nz = mats[0][2].shape[0]
    lam0 = np.vstack([plant.Lam, np.zeros((ctrl.nK, plant.Lam.shape[1]))])

    def forward(xi0: np.ndarray, d: np.ndarray) -> np.ndarray:
        z = np.empty((T, nz))
        xi = xi0.copy()
        for k in range(T):
            A, B, C, D = mats[min(k, N)]
            z[k] = C @ xi + D @ d[k]
            xi = A @ xi + B @ d[k]
        return z

    def adjoint(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lam = np.zeros(nxi)
        ds = np.empty((T, nd))
        for k in range(T - 1, -1, -1):
            A, B, C, D = mats[min(k, N)]
            ds[k] = B.T @ lam + D.T @ w[k]
            lam = A.T @ lam + C.T @ w[k]
        return lam, ds

    def unit(v: np.ndarray) -> np.ndarray:
        nv = np.linalg.norm(v)
        return v / nv if nv > 0 else v

    zeros_d = np.zeros((T, nd))
    # explicit G0: columns are z responses to x~ = unit vectors
    nx0 = lam0.shape[1]
    G0 = np.stack([forward(lam0[:, i], zeros_d).ravel() for i in range(nx0)], axis=1)
    best = 0.0
    a = np.zeros(nx0)
    if nx0:
        _, s, vt = np.linalg.svd(G0, full_matrices=False)
        a = vt[0]
        best = float(s[0])
    # power iteration for the disturbance direction
    rng = np.random.default_rng(seed)
    d = unit(rng.standard_normal((T, nd)))
    zero_xi = np.zeros(nxi)
    for _ in range(iters):
        _, d = adjoint(forward(zero_xi, d))
        d = unit(d)
    z1 = forward(zero_xi, d)
    best = max(best, float(np.linalg.norm(z1)))
    z0 = (G0 @ a).reshape(T, nz) if nx0 else np.zeros((T, nz))
    if np.sum(z0 * z1) < 0:
        d = -d
    # alternating ascent over the product of balls
    for _ in range(iters):
        z = (G0 @ a).reshape(T, nz) + forward(zero_xi, d) if nx0 else forward(zero_xi, d)
        val = float(np.linalg.norm(z))
        best = max(best, val)
        if val == 0:
            break
        w = z / val
        _, ds = adjoint(w)
        if nx0:
            a = unit(G0.T @ w.ravel())
        d = unit(ds)
    return best


# ------------------------------------------------------------------------------------------------
# verification
# ------------------------------------------------------------------------------------------------
def verify(
    plant: Plant,
    ctrl: UICController,
    *,
    N: int | None = None,  # noqa: N803
    relax: float | None = None,
    tol: float = 1e-4,
    solver: str = "CLARABEL",
    margin: float = 1e-9,
    Tx: np.ndarray | Sequence[float] | str | None = "auto",  # noqa: N803
    horizon: int = 300,
    iters: int = 50,
    analysis: bool = True,
) -> dict[str, Any]:
    """The three checks (a)-(c) of docs/uic.md; never raises, reports.

    With ``analysis=False`` the level of (a) is the floating-point re-check of the stored
    synthesis certificate (:func:`certificate_level`, needs ``ctrl.P``) instead of the analysis
    SDP (minutes per model at n = 16); ``xi_method`` says which was used.

    (a) analysis level <= relax * xi_min * (1 + tol) (relax * xi_min = ``ctrl.level_target`` unless
    ``relax`` is given); (b) spectral radius of the tail closed loop ``Acl_N`` < 1; (c) lower bound
    <= analysis level * (1 + tol).

    Args:
        plant: the plant.
        ctrl: the controller.
        N: analysis horizon (default ctrl.N).
        relax: relaxation factor (default: use ``ctrl.level_target``).
        tol: relative tolerance of (a) and (c).
        solver: SDP solver for the analysis.
        margin: LMI margin for the analysis.
        Tx: plant state scaling for the analysis SDP (default "auto").
        horizon: horizon of the lower bound.
        iters: iterations of the lower bound.

    Returns:
        Dict with ``xi_analysis, xi_target, ok_level, rho_tail, rho_k, ok_stable, lower_bound,
        ok_lower, ok`` and ``errors`` (messages of anything that failed to run).

    """
    out: dict[str, Any] = {"errors": []}
    target = ctrl.level_target if relax is None else relax * ctrl.xi_min
    out["xi_target"] = float(target)
    t0 = time.perf_counter()
    try:
        if analysis:
            lvl, det = analyze(plant, ctrl, N, solver=solver, margin=margin, Tx=Tx, details=True)
            out["xi_method"] = "analysis_sdp"
            out["xi_analysis"] = float(lvl)
            out["xi_analysis_solver"] = det["solver_level"]
            out["analysis_wall_s"] = det["stats"]["wall_s"]
        else:
            lvl, det = certificate_level(plant, ctrl)
            out["xi_method"] = "synthesis_certificate"
            out["xi_analysis"] = float(lvl)
            out["certificate"] = det
    except Exception as exc:  # noqa: BLE001 - report, never raise
        out["xi_analysis"] = float("nan")
        out["errors"].append(f"analysis: {exc!r}")
    out["ok_level"] = bool(out["xi_analysis"] <= target * (1 + tol))
    try:
        rho = [
            float(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, ctrl, k)[0]))))
            for k in range(ctrl.N + 1)
        ]
    except Exception as exc:  # noqa: BLE001
        rho = [float("nan")]
        out["errors"].append(f"closed loop: {exc!r}")
    out["rho_k"] = rho
    out["rho_tail"] = rho[-1]
    out["ok_stable"] = bool(rho[-1] < 1.0)
    try:
        out["lower_bound"] = float(lower_bound(plant, ctrl, horizon=horizon, iters=iters))
    except Exception as exc:  # noqa: BLE001
        out["lower_bound"] = float("nan")
        out["errors"].append(f"lower bound: {exc!r}")
    out["ok_lower"] = bool(out["lower_bound"] <= out["xi_analysis"] * (1 + tol))
    out["ok"] = bool(out["ok_level"] and out["ok_stable"] and out["ok_lower"])
    out["wall_s"] = time.perf_counter() - t0
    return out
