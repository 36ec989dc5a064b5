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
4. Verification: the analysis SDP on the closed loop (:func:`analyze`), the spectral radius of the
   tail closed loop and a lower bound from the truncated closed-loop operator (:func:`verify`).

Numerics: the SDPs are solved by Clarabel through cvxpy (SCS only on explicit request: at its
default tolerances SCS returned a level 7x too small). Every LMI is built with ``cp.bmat`` and
symmetrised before ``>>``. Because the controller only sees ``y`` and produces ``u``, a state
scaling ``x = Tx x_s`` of the plant leaves the controller unchanged;
:func:`synthesize` and :func:`analyze` accept ``Tx`` (a vector for a diagonal scaling, a matrix,
or ``"auto"`` for :func:`balance_scaling`, the default) and solve all SDPs on the scaled plant.
Input / output scalings ``Tu, Ty`` (``u = Tu u_s``, ``y = Ty y_s``) are performance-invariant
too and undone on the controller (:func:`scale_plant`, :func:`unscale_controller`). Every reported
level is re-certified a posteriori from the solver's Lyapunov matrices in floating point
(:func:`certified_level`), so solver tolerance cannot make a level look smaller than it is.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import block_diag, matrix_balance, null_space, orth, solve_discrete_lyapunov

__all__ = [
    "Plant",
    "UICController",
    "analyze",
    "balance_scaling",
    "certificate_level",
    "certified_level",
    "closed_loop",
    "lower_bound",
    "scale_plant",
    "synthesize",
    "unscale_controller",
    "verify",
    "zero_controller",
]

_ACCEPTED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


# ------------------------------------------------------------------------------------------------
# containers
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Plant:
    """Discrete-time LTI plant with an uncertain initial condition ``x_0 = Lam x~``.

    Attributes:
        A: (n, n) state matrix.
        B1: (n, nd) disturbance input matrix (disturbance weights folded in).
        B2: (n, nu) control input matrix.
        C1: (nz, n) performance output matrix (performance weights folded in).
        D11: (nz, nd) disturbance feedthrough to z.
        D12: (nz, nu) control feedthrough to z (may be zero: singular problem).
        C2: (ny, n) measurement matrix.
        D21: (ny, nd) disturbance (sensor noise) feedthrough to y.
        Lam: (n, nx0) the matrix Lambda of ``x_0 = Lam x~`` with ``|x~| <= 1``.

    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    Lam: np.ndarray

    def __post_init__(self) -> None:
        names = ("A", "B1", "B2", "C1", "D11", "D12", "C2", "D21", "Lam")
        for name in names:
            val = np.array(getattr(self, name), dtype=np.float64)
            if val.ndim != 2:
                raise ValueError(f"Plant.{name} must be a 2-D array, got shape {val.shape}")
            if not np.all(np.isfinite(val)):
                raise ValueError(f"Plant.{name} contains non-finite entries")
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"Plant.A must be square, got shape {self.A.shape}")
        nd, nu = self.B1.shape[1], self.B2.shape[1]
        nz, ny, nx0 = self.C1.shape[0], self.C2.shape[0], self.Lam.shape[1]
        expected = {
            "B1": (n, nd),
            "B2": (n, nu),
            "C1": (nz, n),
            "D11": (nz, nd),
            "D12": (nz, nu),
            "C2": (ny, n),
            "D21": (ny, nd),
            "Lam": (n, nx0),
        }
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(
                    f"Plant.{name} has shape {got}, expected {shape} "
                    f"(n={n}, nd={nd}, nu={nu}, nz={nz}, ny={ny}, nx0={nx0})"
                )

    @property
    def dims(self) -> dict[str, int]:
        """Dimensions ``n, nd, nu, nz, ny, nx0``."""
        return {
            "n": self.A.shape[0],
            "nd": self.B1.shape[1],
            "nu": self.B2.shape[1],
            "nz": self.C1.shape[0],
            "ny": self.C2.shape[0],
            "nx0": self.Lam.shape[1],
        }


@dataclass
class UICController:
    """N-eventually time-invariant controller ``xK+ = AK_k xK + BK_k y``, ``u = CK_k xK + DK_k y``.

    Index k = 0..N of the stacked arrays is the time since the (sub)controller was switched in;
    index N is the time-invariant tail used for all k >= N. ``xK_0 = 0``.

    Attributes:
        AK: (N+1, nK, nK) controller state matrices.
        BK: (N+1, nK, ny) controller input matrices.
        CK: (N+1, nu, nK) controller output matrices.
        DK: (N+1, nu, ny) controller feedthrough matrices.
        xi_min: minimal level of SDP 1 (``gamma_min``, an upper bound on the best achievable
            ``sup ||z||`` over N-eventually time-invariant controllers of this certificate form).
        xi: level certified for this controller by the analysis SDP (:func:`analyze`).
        level_target: the level SDP 2 was solved for, ``relax * xi_min``.
        info: solver times, intermediate scalars and verification results (JSON-friendly).
        P: optional (N+1, n+nK, n+nK) Lyapunov matrices of the synthesis certificate in the
            plant's original coordinates, normalised to e = 1 (see :func:`certified_level`);
            lets anyone re-check the level in floating point without a solver.

    """

    AK: np.ndarray
    BK: np.ndarray
    CK: np.ndarray
    DK: np.ndarray
    xi_min: float = float("nan")
    xi: float = float("nan")
    level_target: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict)
    P: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.AK, self.BK, self.CK, self.DK = (
            np.asarray(m, dtype=np.float64) for m in (self.AK, self.BK, self.CK, self.DK)
        )
        for name in ("AK", "BK", "CK", "DK"):
            if getattr(self, name).ndim != 3:
                raise ValueError(f"UICController.{name} must be 3-D (N+1, rows, cols)")
        n1, nk = self.AK.shape[0], self.AK.shape[1]
        nu, ny = self.DK.shape[1], self.DK.shape[2]
        for name, shape in {
            "AK": (n1, nk, nk),
            "BK": (n1, nk, ny),
            "CK": (n1, nu, nk),
            "DK": (n1, nu, ny),
        }.items():
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"UICController.{name} has shape {getattr(self, name).shape}, expected {shape}"
                )

    @property
    def N(self) -> int:  # noqa: N802 - the paper's name
        """Horizon after which the controller is time invariant."""
        return self.AK.shape[0] - 1

    @property
    def nK(self) -> int:  # noqa: N802 - the paper's name
        """Controller order."""
        return self.AK.shape[1]

    def matrices(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Controller matrices at time index k (clamped to N).

        Args:
            k: time since switch-in, k >= 0.

        Returns:
            (AK (nK, nK), BK (nK, ny), CK (nu, nK), DK (nu, ny)).

        """
        if k < 0:
            raise ValueError(f"time index must be >= 0, got {k}")
        i = min(int(k), self.N)
        return self.AK[i], self.BK[i], self.CK[i], self.DK[i]

    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """Arrays for ``np.savez(path, **ctrl.to_npz_dict())`` (no pickling needed to load)."""
        return {
            "AK": self.AK,
            "BK": self.BK,
            "CK": self.CK,
            "DK": self.DK,
            "xi_min": np.array(self.xi_min),
            "xi": np.array(self.xi),
            "level_target": np.array(self.level_target),
            "info_json": np.array(json.dumps(_jsonable(self.info))),
            **({"P": self.P} if self.P is not None else {}),
        }

    @classmethod
    def from_npz_dict(cls, d: Mapping[str, Any]) -> UICController:
        """Inverse of :meth:`to_npz_dict`; accepts a dict or an opened ``np.load`` file."""
        info = json.loads(str(d["info_json"])) if "info_json" in d else {}
        return cls(
            AK=np.array(d["AK"]),
            BK=np.array(d["BK"]),
            CK=np.array(d["CK"]),
            DK=np.array(d["DK"]),
            xi_min=float(d["xi_min"]),
            xi=float(d["xi"]),
            level_target=float(d["level_target"]),
            info=info,
            P=np.array(d["P"]) if "P" in d else None,
        )


def zero_controller(plant: Plant, nK: int | None = None) -> UICController:  # noqa: N803
    """The controller u = 0 (open loop) as a time-invariant UICController with N = 0.

    Args:
        plant: the plant (for ny, nu).
        nK: controller order (default plant n).

    Returns:
        UICController with all matrices zero, shapes (1, nK, .).

    """
    dm = plant.dims
    nk = dm["n"] if nK is None else int(nK)
    return UICController(
        AK=np.zeros((1, nk, nk)),
        BK=np.zeros((1, nk, dm["ny"])),
        CK=np.zeros((1, dm["nu"], nk)),
        DK=np.zeros((1, dm["nu"], dm["ny"])),
    )


# ------------------------------------------------------------------------------------------------
# scaling
# ------------------------------------------------------------------------------------------------
def _as_transform(T: np.ndarray | Sequence[float] | None, m: int, name: str) -> np.ndarray | None:  # noqa: N803
    if T is None:
        return None
    T = np.asarray(T, dtype=np.float64)
    if T.ndim == 1:
        T = np.diag(T)
    if T.shape != (m, m):
        raise ValueError(f"{name} must have shape ({m},) or ({m}, {m}), got {T.shape}")
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e14:
        raise ValueError(f"{name} must be finite and invertible")
    return T


def balance_scaling(plant: Plant) -> np.ndarray:
    """Heuristic diagonal state scaling: the LAPACK balancing of A (powers of 2, no permutation).

    Args:
        plant: the plant.

    Returns:
        (n,) vector ``tx`` such that ``Tx = diag(tx)`` makes ``Tx^{-1} A Tx`` balanced; pass it as
        ``Tx`` to :func:`synthesize` / :func:`analyze` / :func:`scale_plant`.

    """
    _, (tx, _) = matrix_balance(plant.A, permute=False, separate=True)
    return np.asarray(tx, dtype=np.float64)


def _resolve_tx(plant: Plant, Tx: Any) -> np.ndarray | None:  # noqa: N803
    if isinstance(Tx, str):
        if Tx != "auto":
            raise ValueError(f"Tx must be None, 'auto' or an array, got {Tx!r}")
        return np.diag(balance_scaling(plant))
    return _as_transform(Tx, plant.dims["n"], "Tx")


def scale_plant(
    plant: Plant,
    Tx: np.ndarray | Sequence[float] | None = None,  # noqa: N803
    Tu: np.ndarray | Sequence[float] | None = None,  # noqa: N803
    Ty: np.ndarray | Sequence[float] | None = None,  # noqa: N803
) -> Plant:
    """Change of state / input / measurement coordinates ``x = Tx x_s, u = Tu u_s, y = Ty y_s``.

    d, z and x~ are left alone, so the performance problem is unchanged. A controller designed for
    the scaled plant maps ``y_s -> u_s``; :func:`unscale_controller` turns it back into ``y -> u``
    (a state scaling alone needs no unscaling at all).

    Args:
        plant: the plant.
        Tx: (n,) diagonal or (n, n) invertible state transform, or None.
        Tu: (nu,) or (nu, nu) input transform, or None.
        Ty: (ny,) or (ny, ny) measurement transform, or None.

    Returns:
        The scaled Plant.

    """
    dm = plant.dims
    tx = _as_transform(Tx, dm["n"], "Tx")
    tu = _as_transform(Tu, dm["nu"], "Tu")
    ty = _as_transform(Ty, dm["ny"], "Ty")
    A, B1, B2, C1, C2, D12, D21, Lam = (
        plant.A,
        plant.B1,
        plant.B2,
        plant.C1,
        plant.C2,
        plant.D12,
        plant.D21,
        plant.Lam,
    )
    if tx is not None:
        A = np.linalg.solve(tx, A @ tx)
        B1 = np.linalg.solve(tx, B1)
        B2 = np.linalg.solve(tx, B2)
        Lam = np.linalg.solve(tx, Lam)
        C1 = C1 @ tx
        C2 = C2 @ tx
    if tu is not None:
        B2 = B2 @ tu
        D12 = D12 @ tu
    if ty is not None:
        C2 = np.linalg.solve(ty, C2)
        D21 = np.linalg.solve(ty, D21)
    return Plant(A=A, B1=B1, B2=B2, C1=C1, D11=plant.D11, D12=D12, C2=C2, D21=D21, Lam=Lam)


def unscale_controller(
    ctrl: UICController,
    Tu: np.ndarray | Sequence[float] | None = None,  # noqa: N803
    Ty: np.ndarray | Sequence[float] | None = None,  # noqa: N803
) -> UICController:
    """Controller for the original plant from one for ``scale_plant(plant, Tx, Tu, Ty)``.

    ``BK = BK_s Ty^{-1}``, ``CK = Tu CK_s``, ``DK = Tu DK_s Ty^{-1}`` (levels and info are kept).

    Args:
        ctrl: controller designed for the scaled plant.
        Tu: the input transform used for scaling (or None).
        Ty: the measurement transform used for scaling (or None).

    Returns:
        A new UICController.

    """
    nu, ny = ctrl.DK.shape[1], ctrl.DK.shape[2]
    tu = _as_transform(Tu, nu, "Tu")
    ty = _as_transform(Ty, ny, "Ty")
    BK, CK, DK = ctrl.BK.copy(), ctrl.CK.copy(), ctrl.DK.copy()
    if ty is not None:
        tyi = np.linalg.inv(ty)
        BK = BK @ tyi
        DK = DK @ tyi
    if tu is not None:
        CK = tu @ CK
        DK = tu @ DK
    return UICController(
        AK=ctrl.AK.copy(),
        BK=BK,
        CK=CK,
        DK=DK,
        xi_min=ctrl.xi_min,
        xi=ctrl.xi,
        level_target=ctrl.level_target,
        info=dict(ctrl.info),
    )


# ------------------------------------------------------------------------------------------------
# closed loop
# ------------------------------------------------------------------------------------------------
def closed_loop(
    plant: Plant, ctrl: UICController, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop matrices at time index k (clamped to ctrl.N), state ``[x; xK]``.

    Args:
        plant: the plant.
        ctrl: the controller.
        k: time since switch-in.

    Returns:
        (Acl (n+nK, n+nK), Bcl (n+nK, nd), Ccl (nz, n+nK), Dcl (nz, nd)).

    """
    AK, BK, CK, DK = ctrl.matrices(k)
    p = plant
    if DK.shape != (p.B2.shape[1], p.C2.shape[0]):
        raise ValueError(f"controller DK shape {DK.shape} does not match plant (nu, ny)")
    Acl = np.block([[p.A + p.B2 @ DK @ p.C2, p.B2 @ CK], [BK @ p.C2, AK]])
    Bcl = np.vstack([p.B1 + p.B2 @ DK @ p.D21, BK @ p.D21])
    Ccl = np.hstack([p.C1 + p.D12 @ DK @ p.C2, p.D12 @ CK])
    Dcl = p.D11 + p.D12 @ DK @ p.D21
    return Acl, Bcl, Ccl, Dcl


def _closed_loop_list(plant: Plant, ctrl: UICController, N: int) -> list[tuple[np.ndarray, ...]]:  # noqa: N803
    return [closed_loop(plant, ctrl, k) for k in range(N + 1)]


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def _sym(X: cp.Expression) -> cp.Expression:  # noqa: N803
    return (X + X.T) / 2


def _s11(x: cp.Expression) -> cp.Expression:
    return cp.reshape(x, (1, 1), order="C")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _solve(prob: cp.Problem, solver: str, verbose: bool, what: str) -> dict[str, Any]:
    """Solve with Clarabel (default) or SCS (explicit fallback); raise if no usable solution."""
    name = solver.upper()
    if name not in ("CLARABEL", "SCS"):
        raise ValueError(f"solver must be 'CLARABEL' or 'SCS', got {solver!r}")
    if name == "CLARABEL":
        # Clarabel occasionally stops with "InsufficientProgress" (cvxpy: SolverError) close to
        # the optimum; retry without chordal decomposition, then with shorter steps
        attempts = [{}, {"chordal_decomposition_enable": False}, {"max_step_fraction": 0.9}]
        kw: dict[str, Any] = {"solver": cp.CLARABEL}
    else:
        attempts = [{}]
        kw = {"solver": cp.SCS, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000}
    t0 = time.perf_counter()
    last, tries = "not run", 0
    for opts in attempts:
        tries += 1
        with warnings.catch_warnings():
            # "optimal_inaccurate" is recorded in the stats; levels are re-certified afterwards
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            try:
                prob.solve(verbose=verbose, **kw, **opts)
            except cp.error.SolverError as exc:
                last = f"SolverError({exc})"
                continue
        if prob.status in _ACCEPTED:
            break
        last = f"status {prob.status!r}"
    else:
        raise RuntimeError(f"{what}: solver {name} failed ({last}) after {len(attempts)} tries")
    wall = time.perf_counter() - t0
    stats = prob.solver_stats
    return {
        "status": prob.status,
        "tries": tries,
        "wall_s": wall,
        "solve_s": float(stats.solve_time) if stats.solve_time is not None else float("nan"),
        "iters": int(stats.num_iters) if stats.num_iters is not None else -1,
    }


def _lam_max(M: np.ndarray) -> float:  # noqa: N803
    return float(np.linalg.eigvalsh((M + M.T) / 2)[-1])


# ------------------------------------------------------------------------------------------------
# certificate check (floating point, independent of solver tolerances)
# ------------------------------------------------------------------------------------------------
def certified_level(
    mats: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    P: Sequence[np.ndarray],  # noqa: N803
    Lam0: np.ndarray,  # noqa: N803
) -> tuple[float, dict[str, Any]]:
    """Smallest level certified by given Lyapunov matrices ``P_k`` (e normalised to 1).

    For fixed ``P_k`` the certificate of the module docstring with ``e = 1`` holds for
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
    nin = m - K0.shape[0]
    nout = K0.shape[0]
    X = block_diag(Pk, np.eye(nin - Pk.shape[0]))
    Y = block_diag(Pinv_next, np.eye(nout - Pinv_next.shape[0]))
    H = np.block([[-X, K0.T], [K0, -Y]])
    H = (H + H.T) / 2
    nj_r, nj_c = U.shape[1], V.shape[0]
    J = cp.Variable((nj_r, nj_c), name="J")
    det: dict[str, Any] = {}
    if reduce:
        Qu = orth(U)
        Qv = orth(V.T)
        Q0 = null_space(np.hstack([U, V.T]).T)
        ru, rv = Qu.shape[1], Qv.shape[1]
        T = np.hstack([Qu, Qv, Q0])
        Hb = T.T @ H @ T
        r = ru + rv
        H00 = (Hb[r:, r:] + Hb[r:, r:].T) / 2
        lam00 = _lam_max(H00) if H00.size else -np.inf
        det["lam_max_H00"] = float(lam00)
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
        size = r
    else:
        G = U @ J @ V
        lmi = H + G + G.T
        size = m
    lmi = _sym(lmi)
    eye = np.eye(size)
    tau = cp.Variable(name="tau")
    t0 = time.perf_counter()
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
    UJV = U @ Jv @ V
    det.update(
        {
            "lmi_size": size,
            "tau": tau_v,
            "norm_J": float(np.linalg.norm(Jv, 2)),
            "lam_max_full_lmi": _lam_max(H + UJV + UJV.T),
            "status": [st1["status"], st2["status"]],
            "wall_s": time.perf_counter() - t0,
        }
    )
    return Jv, det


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
    dm = ps.dims
    n = dm["n"]
    info: dict[str, Any] = {
        "N": N,
        "relax": relax,
        "solver": solver,
        "margin": margin,
        "reduce_lmi": reduce_lmi,
    }
    info["scaled"] = {"Tx": tx is not None, "Tu": Tu is not None, "Ty": Ty is not None}

    # SDP 1 / SDP 2
    sdp1 = _elimination_sdp(ps, N, None, margin, solver, verbose)
    xi_min = sdp1["gamma"]
    if not np.isfinite(xi_min) or xi_min <= 0:
        raise RuntimeError(f"SDP 1 returned a meaningless level {xi_min}")
    target = relax * xi_min
    sdp2 = _elimination_sdp(ps, N, target, margin, solver, verbose)
    e, f1, f2 = sdp2["e"], sdp2["f1"], sdp2["f2"]
    info["sdp1"] = {"gamma_min": xi_min, **sdp1["stats"]}
    info["sdp2"] = {
        "gamma": target,
        "e": e,
        "f1": f1,
        "f2": f2,
        "sqrt_e_f1_f2": float(np.sqrt(e * (f1 + f2))),
        **sdp2["stats"],
    }

    # controller reconstruction, k = 0..N (decoupled once R, S, e, f2 are fixed)
    t0 = time.perf_counter()
    lyap = [_lyapunov_from_rs(R, S) for R, S in zip(sdp2["R"], sdp2["S"], strict=True)]
    data = _controller_lmi_data(ps, e, f2)
    J_list, per_k = [], []
    for k in range(N + 1):
        Pk, _, lk = lyap[k]
        _, Pinv_next, _ = lyap[min(k + 1, N)]
        J, det = _controller_step(ps, data, Pk, Pinv_next, jmax, reduce_lmi, solver, verbose, k)
        J_list.append(J)
        per_k.append({"eig_min_R_minus_Sinv": lk["eig_min_R_minus_Sinv"], **det})
    info["controller"] = {"wall_s": time.perf_counter() - t0, "per_k": per_k}
    Js = np.stack(J_list)
    ctrl_s = UICController(
        AK=Js[:, :n, :n],
        BK=Js[:, :n, n:],
        CK=Js[:, n:, :n],
        DK=Js[:, n:, n:],
        xi_min=xi_min,
        level_target=target,
    )

    # level certified by the synthesis certificate itself (P_k built from R_k, S_k, scaled by e)
    mats_s = _closed_loop_list(ps, ctrl_s, N)
    lam0 = np.vstack([ps.Lam, np.zeros((n, ps.Lam.shape[1]))])
    lvl_cert, det = certified_level(mats_s, [e * lk[0] for lk in lyap], lam0)
    info["synthesis_certificate"] = {"level": lvl_cert, **det}

    ctrl = unscale_controller(ctrl_s, Tu=Tu, Ty=Ty)
    ctrl.xi_min, ctrl.level_target = xi_min, target
    ctrl.info = info
    if Tu is None and Ty is None:
        # P in original coordinates: xi_s = diag(Tx^-1, I) xi, so P = Ti^T P_s Ti
        ti = np.eye(2 * n) if tx is None else block_diag(np.linalg.inv(tx), np.eye(n))
        ctrl.P = np.stack([ti.T @ (e * lk[0]) @ ti for lk in lyap])
        ctrl.P = (ctrl.P + ctrl.P.transpose(0, 2, 1)) / 2
    if check:
        res = verify(plant, ctrl, N=N, solver=solver, margin=margin, Tx=tx, horizon=horizon,
                     analysis=analysis)
        ctrl.xi = res["xi_analysis"]
        info["verification"] = res
    info["wall_s"] = time.perf_counter() - t_all
    return ctrl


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
    """Certified level of the closed loop: min sqrt(e (f1 + f2)) over the module's certificate.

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
        Tx: plant state scaling for the SDP (default "auto", see :func:`synthesize`); does not
            change the level.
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
        ctrl: a controller with ``P`` (from :func:`synthesize`, or loaded from npz).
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
