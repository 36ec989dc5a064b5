"""LMI / SDP helpers shared by the UIC synthesis and certification: symmetrised cvxpy blocks, the
solver call (Clarabel with retries, or SCS at tight tolerances) and the largest eigenvalue of a
symmetric part.

Every LMI is built with ``cp.bmat`` and symmetrised (:func:`_sym`) before ``>>``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import cvxpy as cp
import numpy as np

_ACCEPTED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _sym(X: cp.Expression) -> cp.Expression:  # noqa: N803
    return (X + X.T) / 2


def _s11(x: cp.Expression) -> cp.Expression:
    return cp.reshape(x, (1, 1), order="C")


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
