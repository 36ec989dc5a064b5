"""Synthesis of N-eventually time-invariant output-feedback UIC controllers for one LTI plant.

The "uncertain initial condition" (UIC) design of Farhood & Dullerud (2008), as used for the
switched UIC baseline of the paper (appendix "Switched UIC Controller Design"; summarised in
docs/uic.md, "Plants, synthesis, shipped set, policy"). One discrete-time plant

.. code-block:: text

    x_{k+1} = A x_k + B1 d_k + B2 u_k,     x_0 = Lam x~        (x~ the uncertain initial value)
    z_k     = C1 x_k + D11 d_k + D12 u_k                      (performance output)
    y_k     = C2 x_k + D21 d_k                                (measurement)

is closed by a full-order (nK = n) controller whose matrices change for k = 0..N-1 and stay at their
k = N value afterwards (the time-invariant tail),

.. code-block:: text

    xK_{k+1} = AK_k xK_k + BK_k y_k,   u_k = CK_k xK_k + DK_k y_k,   xK_0 = 0.

Performance is the level ``xi`` with ``sup{||z||_l2 : |x~| <= 1, ||d||_l2 <= 1} <= xi``.

Certificate (closed loop ``xi_k = [x_k; xK_k]``, matrices ``Acl, Bcl, Ccl, Dcl`` at time k):
positive definite ``P_k`` (``P_k = P_N`` for k >= N) and scalars ``e, f1, f2 > 0`` with

.. code-block:: text

    [Acl Bcl; Ccl Dcl]_k^T diag(P_{k+1}, I/e) [Acl Bcl; Ccl Dcl]_k - diag(P_k, f2 I) < 0,  k = 0..N
    Lam^T (P_0)_11 Lam <= f1 I

give ``||z||^2 <= e (f1 |x~|^2 + f2 ||d||^2)``, hence ``xi = sqrt(e (f1 + f2))``. The certificate is
invariant under ``(P, e, f1, f2) -> (a P, e / a, a f1, a f2)``, so minimising ``(e + f1 + f2) / 2``
over it gives exactly ``min sqrt(e (f1 + f2))`` (AM-GM at the optimal ``a``).

Pipeline of :func:`synthesize` (the authors' MATLAB scripts ``LTIoptsolUIC.m`` /
``LTIcontrollerUIC.m`` follow the same two-SDP recipe with YALMIP + MOSEK):

1. SDP 1, elimination form in ``R_k, S_k`` (k = 0..N): minimise ``gamma`` -> ``xi_min = gamma_min``.
2. SDP 2: the same constraints with ``gamma = relax * xi_min`` fixed, pure feasibility (moves
   ``R_k - S_k^{-1}`` off singularity so that the controller is well conditioned).
3. Controller reconstruction per k: ``E_k = sqrtm(R_k - S_k^{-1})``, ``P_k`` from
   ``(S_k, E_k)``, and an LMI affine in ``J_k = [AK BK; CK DK]_k`` solved by margin maximisation
   then gain minimisation (on an exactly equivalent reduced LMI by default, see
   ``_controller_step``).
4. Verification (:mod:`.certification`): the analysis SDP on the closed loop (:func:`analyze`),
   the spectral radius of the tail closed loop and a lower bound from the truncated closed-loop
   operator (:func:`verify`).

Numerics: the SDPs are solved by Clarabel through cvxpy (SCS only on explicit request: at its
default tolerances SCS returned a level 7x too small). Every LMI is built with ``cp.bmat`` and
symmetrised before ``>>``. Because the controller only sees ``y`` and produces ``u``, a state
scaling ``x = Tx x_s`` of the plant leaves the controller unchanged;
:func:`synthesize` and :func:`analyze` accept ``Tx`` (a vector for a diagonal scaling, a matrix,
or ``"auto"`` for :func:`balance_scaling`, the default) and solve all SDPs on the scaled plant.
Input / output scalings ``Tu, Ty`` (``u = Tu u_s``, ``y = Ty y_s``) are performance-invariant
too and undone on the controller (:func:`scale_plant`, :func:`unscale_controller`; these and the
containers are in :mod:`.systems`, the cvxpy helpers in :mod:`.lmi`). Every reported level is
re-certified a posteriori from the solver's Lyapunov matrices in floating point
(:func:`certified_level`), so solver tolerance cannot make a level look smaller than it is.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import block_diag, null_space, orth

from cz150_marl.baselines.uic.certification import certified_level, verify
from cz150_marl.baselines.uic.lmi import _lam_max, _s11, _solve, _sym
from cz150_marl.baselines.uic.systems import (
    Plant,
    UICController,
    _closed_loop_list,
    _resolve_tx,
    scale_plant,
    unscale_controller,
)

__all__ = ["synthesize"]


# ------------------------------------------------------------------------------------------------
# synthesis SDPs (elimination form)
# ------------------------------------------------------------------------------------------------
def _elimination_sdp(
    plant: Plant,
    N: int,  # noqa: N803
    gamma: float | None,
    margin: float,
    solver: str,
    verbose: bool,
) -> dict[str, Any]:
    """SDP 1 / 2 of the module docstring in (R_k, S_k, gamma, e, f1, f2, p, t); gamma None
    means minimise it.
    """
    dm = plant.dims
    n, nx0 = dm["n"], dm["nx0"]
    L = np.block([[plant.A, plant.B1], [plant.C1, plant.D11]])  # (n+nz, n+nd)
    Nc = null_space(np.hstack([plant.B2.T, plant.D12.T]))  # (n+nz, mc)
    No = null_space(np.hstack([plant.C2, plant.D21]))  # (n+nd, mo)
    In = np.eye(n)

    R = [cp.Variable((n, n), symmetric=True, name=f"R{k}") for k in range(N + 1)]
    S = [cp.Variable((n, n), symmetric=True, name=f"S{k}") for k in range(N + 1)]
    e, f1, f2, p, t = (cp.Variable(name=s) for s in ("e", "f1", "f2", "p", "t"))
    g = cp.Variable(name="gamma") if gamma is None else float(gamma)

    one = np.ones((1, 1))
    cons = [
        e + f1 + f2 + margin <= 2 * g,
        _sym(cp.bmat([[_s11(p), one], [one, _s11(f2)]])) >> 0,  # p >= 1 / f2
        _sym(cp.bmat([[_s11(t), one], [one, _s11(e)]])) >> 0,  # t >= 1 / e
    ]
    if nx0:
        cons.append(
            _sym(f1 * np.eye(nx0) - plant.Lam.T @ S[0] @ plant.Lam) - margin * np.eye(nx0) >> 0
        )
    else:
        cons.append(f1 >= 0)

    # Nc^T (L diag(R_k, p I) L^T - diag(R_{k+1}, e I)) Nc, split into constant factors
    mc, mo = Nc.shape[1], No.shape[1]
    if mc:
        Wc = Nc.T @ L[:, :n]  # (mc, n)
        Gc = Nc.T @ L[:, n:]
        Gc = Gc @ Gc.T
        Ncx, Ncz = Nc[:n], Nc[n:]
        Hz = Ncz.T @ Ncz
    if mo:
        Wo = L[:n, :] @ No  # (n, mo)
        Go = L[n:, :] @ No
        Go = Go.T @ Go
        Nox, Nod = No[:n], No[n:]
        Hd = Nod.T @ Nod
    for k in range(N + 1):
        kn = min(k + 1, N)
        if mc:
            Xc = Wc @ R[k] @ Wc.T + p * Gc - Ncx.T @ R[kn] @ Ncx - e * Hz
            cons.append(-_sym(Xc) - margin * np.eye(mc) >> 0)
        if mo:
            Xo = Wo.T @ S[kn] @ Wo + t * Go - Nox.T @ S[k] @ Nox - f2 * Hd
            cons.append(-_sym(Xo) - margin * np.eye(mo) >> 0)
        cons.append(_sym(cp.bmat([[R[k], In], [In, S[k]]])) >> 0)

    obj = cp.Minimize(g) if gamma is None else cp.Minimize(0)
    prob = cp.Problem(obj, cons)
    what = "SDP 1 (minimise gamma)" if gamma is None else "SDP 2 (feasibility at fixed gamma)"
    stats = _solve(prob, solver, verbose, what)
    out = {
        "R": [np.asarray((Rk.value + Rk.value.T) / 2) for Rk in R],
        "S": [np.asarray((Sk.value + Sk.value.T) / 2) for Sk in S],
        "gamma": float(g.value) if gamma is None else float(gamma),
        "stats": stats,
    }
    for name, var in zip(("e", "f1", "f2", "p", "t"), (e, f1, f2, p, t), strict=True):
        out[name] = float(var.value)
    return out


# ------------------------------------------------------------------------------------------------
# controller reconstruction (step 3)
# ------------------------------------------------------------------------------------------------
def _lyapunov_from_rs(R: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:  # noqa: N803
    """P_k and P_k^{-1} (2n x 2n) from (R_k, S_k) with E_k = sqrtm(R_k - S_k^{-1}).

    The symmetric square root is taken through an eigendecomposition with negative eigenvalues
    (solver round-off) clipped to 0, which equals the real part of ``sqrtm`` for PSD arguments.
    ``P = [S, -S E; -E S, I + E S E]`` and its exact inverse ``[S^{-1} + E E, E; E, I]`` are
    returned, so the pair is consistent to round-off even when clipping changed ``R`` slightly.
    """
    n = S.shape[0]
    Sinv = np.linalg.inv(S)
    Sinv = (Sinv + Sinv.T) / 2
    M = R - Sinv
    w, V = np.linalg.eigh((M + M.T) / 2)
    E = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    SE = S @ E
    P = np.block([[S, -SE], [-SE.T, np.eye(n) + E @ SE]])
    Pinv = np.block([[Sinv + E @ E, E], [E, np.eye(n)]])
    return (P + P.T) / 2, (Pinv + Pinv.T) / 2, {"eig_min_R_minus_Sinv": float(w[0])}


def _controller_lmi_data(
    plant: Plant, e: float, f2: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Constant parts of the controller LMI that do not depend on k.

    LMI in J = [AK BK; CK DK], ordering w = [xi_k, d_k, xi_{k+1}, z_k], d scaled by f2^-1/2 and z by
    e^-1/2 (the closed-loop bounded-real inequality of the certificate in Schur form)::

        H_k + U J V + (U J V)^T < 0,
        H_k = [ -diag(P_k, I)   K0^T ;  K0   -diag(P_{k+1}^{-1}, I) ],
        K0 = [A0 B0; C0 D0] = [diag(A, 0)  [B1; 0] f2^-1/2 ; [C1 0] e^-1/2  D11 (e f2)^-1/2],
        U = [0; Lx; Lz],  Lx = [0 B2; I 0],  Lz = [0 D12] e^-1/2,
        V = [Rxi  Rd  0],  Rxi = [0 I; C2 0],  Rd = [0; D21] f2^-1/2,

    so that [A0 B0; C0 D0] + [Lx; Lz] J [Rxi Rd] is the scaled [Acl Bcl; Ccl Dcl].

    Returns:
        (K0 (2n+nz, 2n+nd), U (m, nK+nu), V (nK+ny, m), m) with m = 4n + nd + nz.

    """
    dm = plant.dims
    n, nd, nu, nz, ny = dm["n"], dm["nd"], dm["nu"], dm["nz"], dm["ny"]
    nk = n
    se, sf = 1.0 / np.sqrt(e), 1.0 / np.sqrt(f2)
    A0 = block_diag(plant.A, np.zeros((nk, nk)))
    B0 = np.vstack([plant.B1, np.zeros((nk, nd))]) * sf
    C0 = np.hstack([plant.C1, np.zeros((nz, nk))]) * se
    D0 = plant.D11 * (se * sf)
    K0 = np.block([[A0, B0], [C0, D0]])
    Lx = np.block([[np.zeros((n, nk)), plant.B2], [np.eye(nk), np.zeros((nk, nu))]])
    Lz = np.hstack([np.zeros((nz, nk)), plant.D12]) * se
    Rxi = np.block([[np.zeros((nk, n)), np.eye(nk)], [plant.C2, np.zeros((ny, nk))]])
    Rd = np.vstack([np.zeros((nk, nd)), plant.D21]) * sf
    nin = n + nk + nd  # size of [xi, d]
    m = 2 * nin - nd + nz
    U = np.vstack([np.zeros((nin, nk + nu)), Lx, Lz])
    V = np.hstack([Rxi, Rd, np.zeros((nk + ny, m - nin))])
    return K0, U, V, m


def _controller_lmi_constant(
    K0: np.ndarray,  # noqa: N803
    m: int,
    Pk: np.ndarray,  # noqa: N803
    Pinv_next: np.ndarray,  # noqa: N803
) -> np.ndarray:
    """The J-independent part ``H_k`` (m, m) of the controller LMI (``_controller_lmi_data``)."""
    nin = m - K0.shape[0]
    nout = K0.shape[0]
    X = block_diag(Pk, np.eye(nin - Pk.shape[0]))
    Y = block_diag(Pinv_next, np.eye(nout - Pinv_next.shape[0]))
    H = np.block([[-X, K0.T], [K0, -Y]])
    H = (H + H.T) / 2
    return H


def _reduced_lmi(
    H: np.ndarray,  # noqa: N803
    U: np.ndarray,  # noqa: N803
    V: np.ndarray,  # noqa: N803
    J: cp.Variable,  # noqa: N803
    k: int,
) -> tuple[cp.Expression, int, float]:
    """The exactly equivalent reduced, equilibrated controller LMI (see ``_controller_step``).

    Returns:
        (the LMI in J, not yet symmetrised; its size rank(U) + rank(V); ``lam_max`` of the removed
        J-independent block H00).

    Raises:
        RuntimeError: if H00 is not negative definite (the SDP 2 solution is not usable).
    """
    Qu = orth(U)
    Qv = orth(V.T)
    Q0 = null_space(np.hstack([U, V.T]).T)
    ru, rv = Qu.shape[1], Qv.shape[1]
    T = np.hstack([Qu, Qv, Q0])
    Hb = T.T @ H @ T
    r = ru + rv
    H00 = (Hb[r:, r:] + Hb[r:, r:].T) / 2
    lam00 = _lam_max(H00) if H00.size else -np.inf
    if not lam00 < 0:
        raise RuntimeError(
            f"controller LMI k={k}: J-independent block not negative definite "
            f"(lam_max={lam00:.3e}); SDP 2 solution is not usable"
        )
    Hr = Hb[:r, :r] - Hb[:r, r:] @ np.linalg.solve(H00, Hb[r:, :r]) if H00.size else Hb
    Hr = (Hr + Hr.T) / 2
    dsc = 1.0 / np.sqrt(np.abs(np.diag(Hr)))
    Hr = dsc[:, None] * Hr * dsc[None, :]
    Ut = dsc[:ru, None] * (Qu.T @ U)
    Vt = (V @ Qv) * dsc[None, ru:]
    G = Ut @ J @ Vt
    lmi = Hr + cp.bmat([[np.zeros((ru, ru)), G], [G.T, np.zeros((rv, rv))]])
    return lmi, r, float(lam00)


def _margin_then_gain(
    lmi: cp.Expression,
    J: cp.Variable,  # noqa: N803
    size: int,
    jmax: float,
    solver: str,
    verbose: bool,
    k: int,
) -> tuple[np.ndarray, float, list[Any]]:
    """(i) max tau s.t. LMI <= -tau I, ||J|| <= jmax; (ii) min ||J|| s.t. LMI <= -tau/2 I (if (ii)
    fails, the margin solution of (i), feasible with margin tau, is kept).

    Returns:
        (J (nK+nu, nK+ny), tau, [status of (i), status of (ii)]).

    Raises:
        RuntimeError: if (i) has no solution or no strict margin (tau <= 0).
    """
    eye = np.eye(size)
    tau = cp.Variable(name="tau")
    p_margin = cp.Problem(
        cp.Maximize(tau), [-lmi - tau * eye >> 0, cp.sigma_max(J) <= jmax, tau <= 1.0]
    )
    st1 = _solve(p_margin, solver, verbose, f"controller LMI k={k} (margin)")
    tau_v = float(tau.value)
    if not tau_v > 0:
        raise RuntimeError(f"controller LMI k={k}: no strict margin (tau={tau_v:.3e})")
    J_margin = np.asarray(J.value)  # noqa: N806
    p_norm = cp.Problem(cp.Minimize(cp.sigma_max(J)), [-lmi - (tau_v / 2) * eye >> 0])
    try:
        st2 = _solve(p_norm, solver, verbose, f"controller LMI k={k} (gain)")
        Jv = np.asarray(J.value)
    except RuntimeError as exc:  # the margin solution is feasible (with margin tau): keep it
        st2 = {"status": f"failed, kept margin solution: {exc}"}
        Jv = J_margin
    return Jv, tau_v, [st1["status"], st2["status"]]


def _controller_step(
    plant: Plant,
    data: tuple[np.ndarray, np.ndarray, np.ndarray, int],
    Pk: np.ndarray,  # noqa: N803
    Pinv_next: np.ndarray,  # noqa: N803
    jmax: float,
    reduce: bool,
    solver: str,
    verbose: bool,
    k: int,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Solve the controller LMI for one k: (i) max tau s.t. LMI <= -tau I, ||J|| <= jmax;
    (ii) min ||J|| s.t. LMI <= -tau/2 I.

    With ``reduce`` the LMI is first replaced by an exactly equivalent smaller one: in orthonormal
    coordinates [range(U), range(V^T), rest] J enters only the (range U, range V^T) block, so the
    J-independent "rest" block H00 (< 0 is necessary) is removed by a Schur complement, giving an
    LMI of size rank(U) + rank(V) (46 instead of 93 for the paper's plant; ~20x faster). Its
    diagonal is equilibrated by a congruence, so tau is a margin of the reduced, equilibrated LMI.
    """
    K0, U, V, m = data
    H = _controller_lmi_constant(K0, m, Pk, Pinv_next)
    nj_r, nj_c = U.shape[1], V.shape[0]
    J = cp.Variable((nj_r, nj_c), name="J")
    det: dict[str, Any] = {}
    if reduce:
        lmi, size, lam00 = _reduced_lmi(H, U, V, J, k)
        det["lam_max_H00"] = lam00
    else:
        G = U @ J @ V
        lmi = H + G + G.T
        size = m
    lmi = _sym(lmi)
    t0 = time.perf_counter()
    Jv, tau_v, status = _margin_then_gain(lmi, J, size, jmax, solver, verbose, k)
    UJV = U @ Jv @ V
    det.update(
        {
            "lmi_size": size,
            "tau": tau_v,
            "norm_J": float(np.linalg.norm(Jv, 2)),
            "lam_max_full_lmi": _lam_max(H + UJV + UJV.T),
            "status": status,
            "wall_s": time.perf_counter() - t0,
        }
    )
    return Jv, det


# ------------------------------------------------------------------------------------------------
# synthesis stages
# ------------------------------------------------------------------------------------------------
def _minimal_level_sdp(
    ps: Plant, N: int, margin: float, solver: str, verbose: bool  # noqa: N803
) -> dict[str, Any]:
    """SDP 1 (minimise gamma); raises RuntimeError unless ``gamma_min`` is a positive number."""
    sdp1 = _elimination_sdp(ps, N, None, margin, solver, verbose)
    xi_min = sdp1["gamma"]
    if not np.isfinite(xi_min) or xi_min <= 0:
        raise RuntimeError(f"SDP 1 returned a meaningless level {xi_min}")
    return sdp1


def _sdp_info(sdp1: Mapping[str, Any], sdp2: Mapping[str, Any], target: float
              ) -> dict[str, dict[str, Any]]:
    """``info["sdp1"]``, ``info["sdp2"]`` of :func:`synthesize`: levels, scalars, solver stats."""
    e, f1, f2 = sdp2["e"], sdp2["f1"], sdp2["f2"]
    return {
        "sdp1": {"gamma_min": sdp1["gamma"], **sdp1["stats"]},
        "sdp2": {
            "gamma": target,
            "e": e,
            "f1": f1,
            "f2": f2,
            "sqrt_e_f1_f2": float(np.sqrt(e * (f1 + f2))),
            **sdp2["stats"],
        },
    }


def _reconstruct_controller(
    ps: Plant,
    sdp2: Mapping[str, Any],
    N: int,  # noqa: N803
    xi_min: float,
    target: float,
    jmax: float,
    reduce_lmi: bool,
    solver: str,
    verbose: bool,
) -> tuple[UICController, list[tuple[np.ndarray, np.ndarray, dict]], dict[str, Any]]:
    """Step 3 of the module docstring, k = 0..N (decoupled once R, S, e, f2 are fixed).

    Returns:
        (the controller for the plant ``ps`` the SDPs were solved on; ``(P_k, P_k^{-1}, details)``
        of ``_lyapunov_from_rs`` per k; ``info["controller"]``: wall time and per-k details).
    """
    n = ps.dims["n"]
    t0 = time.perf_counter()
    lyap = [_lyapunov_from_rs(R, S) for R, S in zip(sdp2["R"], sdp2["S"], strict=True)]
    data = _controller_lmi_data(ps, sdp2["e"], sdp2["f2"])
    J_list, per_k = [], []
    for k in range(N + 1):
        Pk, _, lk = lyap[k]
        _, Pinv_next, _ = lyap[min(k + 1, N)]
        J, det = _controller_step(ps, data, Pk, Pinv_next, jmax, reduce_lmi, solver, verbose, k)
        J_list.append(J)
        per_k.append({"eig_min_R_minus_Sinv": lk["eig_min_R_minus_Sinv"], **det})
    info = {"wall_s": time.perf_counter() - t0, "per_k": per_k}
    Js = np.stack(J_list)
    ctrl_s = UICController(
        AK=Js[:, :n, :n],
        BK=Js[:, :n, n:],
        CK=Js[:, n:, :n],
        DK=Js[:, n:, n:],
        xi_min=xi_min,
        level_target=target,
    )
    return ctrl_s, lyap, info


def _synthesis_certificate(
    ps: Plant,
    ctrl_s: UICController,
    lyap: Sequence[tuple[np.ndarray, np.ndarray, dict]],
    e: float,
    N: int,  # noqa: N803
) -> dict[str, Any]:
    """Level certified by the synthesis certificate itself (P_k built from R_k, S_k, scaled by e),
    on the plant ``ps`` the SDPs were solved on (:func:`.certification.certified_level`).
    """
    n = ps.dims["n"]
    mats_s = _closed_loop_list(ps, ctrl_s, N)
    lam0 = np.vstack([ps.Lam, np.zeros((n, ps.Lam.shape[1]))])
    lvl_cert, det = certified_level(mats_s, [e * lk[0] for lk in lyap], lam0)
    return {"level": lvl_cert, **det}


def _original_lyapunov(
    lyap: Sequence[tuple[np.ndarray, np.ndarray, dict]], e: float, tx: np.ndarray | None, n: int
) -> np.ndarray:
    """The certificate's P_k (N+1, 2n, 2n), normalised to e = 1, in the plant's original
    coordinates: xi_s = diag(Tx^-1, I) xi, so P = Ti^T P_s Ti.
    """
    ti = np.eye(2 * n) if tx is None else block_diag(np.linalg.inv(tx), np.eye(n))
    P = np.stack([ti.T @ (e * lk[0]) @ ti for lk in lyap])  # noqa: N806
    P = (P + P.transpose(0, 2, 1)) / 2  # noqa: N806
    return P


def synthesize(
    plant: Plant,
    N: int = 5,  # noqa: N803
    relax: float = 1.3,
    solver: str = "CLARABEL",
    margin: float = 1e-9,
    verbose: bool = False,
    *,
    Tx: np.ndarray | Sequence[float] | str | None = "auto",  # noqa: N803
    Tu: np.ndarray | Sequence[float] | None = None,  # noqa: N803
    Ty: np.ndarray | Sequence[float] | None = None,  # noqa: N803
    jmax: float = 1e3,
    reduce_lmi: bool = True,
    check: bool = True,
    horizon: int = 300,
    analysis: bool = True,
) -> UICController:
    """Design an N-eventually time-invariant UIC controller (full order, nK = n).

    Level conventions: SDP 1 minimises ``gamma`` subject to ``e + f1 + f2 <= 2 gamma``; by the
    scaling invariance of the certificate its optimum is ``gamma_min = min (e + f1 + f2) / 2 =
    min sqrt(e (f1 + f2))``, returned as ``xi_min``, the smallest certified bound on
    ``sup{||z||_l2 : |x~| <= 1, ||d||_l2 <= 1}``. SDP 2 fixes ``gamma = relax * xi_min``, so any
    feasible point certifies ``sqrt(e (f1 + f2)) <= (e + f1 + f2) / 2 <= relax * xi_min``
    (``level_target``); the reconstructed controller is then analysed (``xi``).

    Args:
        plant: the plant (original coordinates; the returned controller is for it).
        N: horizon of the N-eventually time-invariant controller (N >= 0).
        relax: relaxation factor of SDP 2 (> 1).
        solver: "CLARABEL" (default) or "SCS" (explicit fallback, tight tolerances).
        margin: margin of the strict LMIs (``LMI + margin I <= 0``).
        verbose: print solver output.
        Tx: state scaling ``x = Tx x_s`` used for all SDPs: (n,) diagonal, (n, n), "auto"
            (default, :func:`balance_scaling`, powers of 2, identity for a balanced A) or None.
            Does not change the controller, only the conditioning of the SDPs.
        Tu: input scaling ``u = Tu u_s`` used for the SDPs, undone on the result.
        Ty: measurement scaling ``y = Ty y_s`` used for the SDPs, undone on the result.
        jmax: bound on ``||[AK BK; CK DK]_k||_2`` during margin maximisation (scaled coordinates).
        reduce_lmi: solve the exactly equivalent reduced controller LMI (see
            ``_controller_step``); False solves the full LMI (step 3 of the module docstring;
            about 20x slower at n=16).
        check: run :func:`verify` (analysis SDP, tail stability, lower bound) and store it in
            ``info["verification"]``; ``xi`` is NaN when False.
        horizon: horizon of the lower bound in the verification.
        analysis: in the verification, solve the analysis SDP (slow for n = 16: minutes);
            False re-certifies the level from the synthesis Lyapunov matrices instead
            (:func:`certificate_level`, floating point, no solver).

    Returns:
        UICController with AK (N+1, n, n), BK (N+1, n, ny), CK (N+1, nu, n), DK (N+1, nu, ny).

    Raises:
        RuntimeError: if an SDP has no usable solution or the controller LMI has no margin.

    """
    if N < 0:
        raise ValueError(f"N must be >= 0, got {N}")
    if not relax >= 1.0:
        raise ValueError(f"relax must be >= 1, got {relax}")
    t_all = time.perf_counter()
    tx = _resolve_tx(plant, Tx)
    ps = scale_plant(plant, Tx=tx, Tu=Tu, Ty=Ty)
    info: dict[str, Any] = {
        "N": N,
        "relax": relax,
        "solver": solver,
        "margin": margin,
        "reduce_lmi": reduce_lmi,
    }
    info["scaled"] = {"Tx": tx is not None, "Tu": Tu is not None, "Ty": Ty is not None}

    # SDP 1 -> xi_min; SDP 2 (feasibility at gamma = relax * xi_min)
    sdp1 = _minimal_level_sdp(ps, N, margin, solver, verbose)
    xi_min = sdp1["gamma"]
    target = relax * xi_min
    sdp2 = _elimination_sdp(ps, N, target, margin, solver, verbose)
    e = sdp2["e"]
    info.update(_sdp_info(sdp1, sdp2, target))

    # controller reconstruction and the level of the synthesis certificate
    ctrl_s, lyap, controller_info = _reconstruct_controller(
        ps, sdp2, N, xi_min, target, jmax, reduce_lmi, solver, verbose
    )
    info["controller"] = controller_info
    info["synthesis_certificate"] = _synthesis_certificate(ps, ctrl_s, lyap, e, N)

    ctrl = unscale_controller(ctrl_s, Tu=Tu, Ty=Ty)
    ctrl.xi_min, ctrl.level_target = xi_min, target
    ctrl.info = info
    if Tu is None and Ty is None:
        ctrl.P = _original_lyapunov(lyap, e, tx, ps.dims["n"])
    if check:
        res = verify(plant, ctrl, N=N, solver=solver, margin=margin, Tx=tx, horizon=horizon,
                     analysis=analysis)
        ctrl.xi = res["xi_analysis"]
        info["verification"] = res
    info["wall_s"] = time.perf_counter() - t_all
    return ctrl
