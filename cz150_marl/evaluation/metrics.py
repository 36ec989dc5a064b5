"""Per-trial evaluation metrics (paper IV; docs/modelling.md, "Evaluation metrics").

For one trial of N steps (k = 1..N are the states reached after each control step, so the
initial state at reset is not counted):

* ``mpe``    mean path error  mean_k e_k, e_k = ||p_k - p_ref(s_k)|| [m] (true state;
  docs/modelling.md, "Virtual vehicle and path error");
* ``maxpe``  maximum path error  max_k e_k [m];
* ``effort`` control effort  sum_k ||a_k||_2 of the aircraft action in normalised units
  (clipped to [-1, 1] as the env applies it); ``effort_per_step`` = effort / N;
* ``sat_<ch>`` share of steps in which channel ch (dE, dA, dR, dT) of delta_cmd sits at a
  command limit; ``sat_any`` share of steps with any channel saturated;
* ``failed`` the trial terminated early (docs/modelling.md, "Reset and termination"), not at
  the time limit.
* ``dc_<c>`` the mean of the coefficient perturbation Delta_C_k over the trial's steps, for
  each coefficient c (X, Y, Z, L, M, N; in coefficient units): what the stochastic process or
  the adversary held in that trial (docs/evaluation.md, "Per-trial Delta_C").

Steps whose state is non-finite (a numerical departure, always a failure) are left out of the
path-error statistics. The functional forms (:func:`trial_metrics` and friends) take whole
histories; :class:`TrialAccumulator` computes the same quantities step by step for a batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["CHANNELS", "COEFFICIENTS", "METRIC_COLUMNS", "full_episode_mpe", "mean_path_error",
           "max_path_error", "control_effort", "saturation_share", "trial_metrics",
           "TrialAccumulator"]

#: Aircraft command channels, in delta_cmd order.
CHANNELS = ("dE", "dA", "dR", "dT")
#: The perturbed aerodynamic coefficients, in Delta_C order.
COEFFICIENTS = ("X", "Y", "Z", "L", "M", "N")
#: Per-trial metric columns, in the order of the raw results table.
METRIC_COLUMNS = ("steps", "failed", "mpe", "maxpe", "effort", "effort_per_step",
                  *(f"sat_{c}" for c in CHANNELS), "sat_any", "return",
                  *(f"dc_{c}" for c in COEFFICIENTS))


def full_episode_mpe(res: dict[str, np.ndarray], limit: float) -> np.ndarray:
    """Per-trial MPE over the nominal episode: a trial that ended early counts ``limit`` (the
    termination threshold, m) for each nominal step it did not fly (``res`` as run_trials
    returns it: ``mpe``, ``steps``, ``nominal_steps``).
    """
    steps, nominal = res["steps"].astype(float), res["nominal_steps"].astype(float)
    return (res["mpe"] * steps + limit * np.maximum(nominal - steps, 0.0)) / nominal


def _errors(path_error: Sequence[float] | np.ndarray) -> np.ndarray:
    e = np.asarray(path_error, dtype=np.float64).reshape(-1)
    return e[np.isfinite(e)]


def mean_path_error(path_error: Sequence[float] | np.ndarray) -> float:
    """MPE = mean of the per-step path errors e_k [m] (non-finite steps ignored)."""
    e = _errors(path_error)
    return float(e.mean()) if e.size else float("nan")


def max_path_error(path_error: Sequence[float] | np.ndarray) -> float:
    """MaxPE = max of the per-step path errors e_k [m] (non-finite steps ignored)."""
    e = _errors(path_error)
    return float(e.max()) if e.size else float("nan")


def control_effort(actions: Sequence[Sequence[float]] | np.ndarray, clip: bool = True) -> float:
    """Control effort sum_k ||a_k||_2 of an (N, act_dim) action history (paper IV)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if clip:
        a = np.clip(a, -1.0, 1.0)
    return float(np.linalg.norm(a, axis=-1).sum())


def saturation_share(saturated: Sequence[Sequence[bool]] | np.ndarray) -> np.ndarray:
    """Share of steps (per channel) with the command at a limit, from an (N, 4) bool history."""
    s = np.asarray(saturated, dtype=np.float64)
    if s.ndim == 1:
        s = s.reshape(-1, 1)
    return s.mean(axis=0) if s.shape[0] else np.full(s.shape[1], np.nan)


def trial_metrics(path_error: np.ndarray, actions: np.ndarray, saturated: np.ndarray,
                  terminated: bool, rewards: np.ndarray | None = None,
                  delta_c: np.ndarray | None = None) -> dict[str, float]:
    """Every metric of the module docstring for one trial, from its histories (k = 1..N).

    Args:
        path_error: (N,) e_k [m].
        actions: (N, 4) aircraft actions.
        saturated: (N, 4) bool.
        terminated: whether the trial ended by termination.
        rewards: optional (N,) rewards.
        delta_c: optional (N, 6) Delta_C_k of the steps (the ``dc_<c>`` columns are NaN
            without it).

    """
    n = int(np.asarray(path_error).reshape(-1).shape[0])
    sat = np.asarray(saturated, dtype=bool).reshape(n, -1)
    share = saturation_share(sat)
    effort = control_effort(actions)
    out: dict[str, float] = {
        "steps": n, "failed": bool(terminated),
        "mpe": mean_path_error(path_error), "maxpe": max_path_error(path_error),
        "effort": effort, "effort_per_step": effort / n if n else float("nan"),
    }
    out.update({f"sat_{c}": float(share[i]) for i, c in enumerate(CHANNELS)})
    out["sat_any"] = float(sat.any(-1).mean()) if n else float("nan")
    out["return"] = float(np.sum(rewards)) if rewards is not None else float("nan")
    dc = (np.asarray(delta_c, dtype=np.float64).reshape(n, len(COEFFICIENTS)).mean(0)
          if delta_c is not None and n else np.full(len(COEFFICIENTS), np.nan))
    out.update({f"dc_{c}": float(dc[i]) for i, c in enumerate(COEFFICIENTS)})
    return out


class TrialAccumulator:
    """Running per-slot sums of the metrics of :func:`trial_metrics` for a batch of B slots.

    Args:
        batch: number of slots B. device: torch device of the sums.

    """

    def __init__(self, batch: int, device: torch.device | str = "cpu") -> None:
        dev = torch.device(device)
        f64 = torch.float64
        self.steps = torch.zeros(batch, dtype=torch.long, device=dev)
        self.n_err = torch.zeros(batch, dtype=torch.long, device=dev)
        self.err_sum = torch.zeros(batch, dtype=f64, device=dev)
        self.err_max = torch.full((batch,), float("-inf"), dtype=f64, device=dev)
        self.effort = torch.zeros(batch, dtype=f64, device=dev)
        self.sat = torch.zeros(batch, len(CHANNELS), dtype=f64, device=dev)
        self.sat_any = torch.zeros(batch, dtype=f64, device=dev)
        self.ret = torch.zeros(batch, dtype=f64, device=dev)
        self.dc = torch.zeros(batch, len(COEFFICIENTS), dtype=f64, device=dev)
        self.n_dc = torch.zeros(batch, dtype=torch.long, device=dev)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the slots where mask (B,) is true."""
        for name in ("steps", "n_err", "err_sum", "effort", "sat_any", "ret", "n_dc"):
            t = getattr(self, name)
            t.masked_fill_(mask, 0)
        self.err_max.masked_fill_(mask, float("-inf"))
        self.sat.masked_fill_(mask.unsqueeze(-1), 0.0)
        self.dc.masked_fill_(mask.unsqueeze(-1), 0.0)

    def update(self, active: torch.Tensor, path_error: torch.Tensor, finite: torch.Tensor,
               action: torch.Tensor, saturated: torch.Tensor, reward: torch.Tensor,
               clip: bool = True, delta_c: torch.Tensor | None = None) -> None:
        """Add one step for the active slots.

        Args:
            active: (B,) bool slots that count.
            path_error: (B,) e_k [m].
            finite: (B,) bool, the state is finite.
            action: (B, 4) aircraft action (clipped to [-1, 1] here).
            saturated: (B, 4) bool.
            reward: (B,) aircraft reward.
            clip: False for a controller the env does not clip (the UIC): ``action`` is then
                its applied command deviation in action units and is counted as it is.
            delta_c: optional (B, 6) Delta_C of the step (the ``dc_<c>`` means); steps
                without it do not count towards them.

        """
        a = active
        ok = a & finite & torch.isfinite(path_error)
        e = torch.where(ok, path_error.to(torch.float64), torch.zeros((), dtype=torch.float64))
        self.steps += a.long()
        self.n_err += ok.long()
        self.err_sum += e
        self.err_max = torch.where(ok, torch.maximum(self.err_max, e), self.err_max)
        norm = (action.clamp(-1.0, 1.0) if clip else action).to(torch.float64).norm(dim=-1)
        self.effort += torch.where(a, torch.nan_to_num(norm, 0.0), 0.0)
        s = saturated.to(torch.float64)
        self.sat += s * a.unsqueeze(-1)
        self.sat_any += (saturated.any(-1) & a).to(torch.float64)
        self.ret += torch.where(a, torch.nan_to_num(reward.to(torch.float64), 0.0), 0.0)
        if delta_c is not None:
            self.dc += torch.nan_to_num(delta_c.to(torch.float64), 0.0) * a.unsqueeze(-1)
            self.n_dc += a.long()

    def result(self, slots: torch.Tensor, terminated: torch.Tensor) -> dict[str, np.ndarray]:
        """Metrics (numpy arrays) of the given slot indices; terminated: their failure flags."""
        steps = self.steps[slots].to(torch.float64)
        n_err = self.n_err[slots].to(torch.float64)
        nan = torch.full_like(steps, float("nan"))
        out = {
            "steps": self.steps[slots].cpu().numpy(),
            "failed": terminated.cpu().numpy().astype(bool),
            "mpe": torch.where(n_err > 0, self.err_sum[slots] / n_err.clamp(min=1), nan),
            "maxpe": torch.where(n_err > 0, self.err_max[slots], nan),
            "effort": self.effort[slots],
            "effort_per_step": self.effort[slots] / steps.clamp(min=1),
        }
        share = self.sat[slots] / steps.clamp(min=1).unsqueeze(-1)
        out.update({f"sat_{c}": share[:, i] for i, c in enumerate(CHANNELS)})
        out["sat_any"] = self.sat_any[slots] / steps.clamp(min=1)
        out["return"] = self.ret[slots]
        n_dc = self.n_dc[slots].to(torch.float64).unsqueeze(-1)
        dc = torch.where(n_dc > 0, self.dc[slots] / n_dc.clamp(min=1), float("nan"))
        out.update({f"dc_{c}": dc[:, i] for i, c in enumerate(COEFFICIENTS)})
        return {k: (v.cpu().numpy() if isinstance(v, torch.Tensor) else v) for k, v in out.items()}
