"""Linear systems of the UIC synthesis: plant and controller containers, coordinate scalings and
the closed loop (numpy / scipy only; no SDP solver needed).

:class:`Plant` is the discrete-time LTI plant with an uncertain initial condition ``x_0 = Lam x~``
and :class:`UICController` the N-eventually time-invariant output-feedback controller of
:mod:`cz150_marl.baselines.uic.synthesis` (its docstring states the problem and the certificate).
:func:`scale_plant` / :func:`unscale_controller` change the plant's state / input / measurement
coordinates for the SDPs and undo the change on the controller (:func:`balance_scaling` is the
default state scaling); :func:`closed_loop` gives the closed-loop matrices at time index k.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import matrix_balance

__all__ = [
    "Plant",
    "UICController",
    "balance_scaling",
    "closed_loop",
    "scale_plant",
    "unscale_controller",
    "zero_controller",
]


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
        xi: level certified for this controller by the analysis SDP (``certification.analyze``).
        level_target: the level SDP 2 was solved for, ``relax * xi_min``.
        info: solver times, intermediate scalars and verification results (JSON-friendly).
        P: optional (N+1, n+nK, n+nK) Lyapunov matrices of the synthesis certificate in the
            plant's original coordinates, normalised to e = 1 (see
            ``certification.certified_level``); lets anyone re-check the level in floating point
            without a solver.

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
        ``Tx`` to :func:`.synthesis.synthesize` / :func:`.certification.analyze` /
        :func:`scale_plant`.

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
# JSON
# ------------------------------------------------------------------------------------------------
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
