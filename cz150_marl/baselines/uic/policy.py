"""The switched UIC controller as a fixed aircraft policy of the batched env.

:class:`SwitchedUIC` drives the aircraft of the batched env as a fixed opponent
(``uses_context = True``, see :mod:`cz150_marl.envs.torchrl_env`). Per step and per env:

- the subcontroller is the grid point (kappa_i, gamma_j) nearest to the reference's
  (kappa, gamma) (nearest along each axis, as the authors' simulation);
- when it changes, the time index restarts at k = 0 and then counts up to N (the tail);
- the controller state is carried over at a switch (``reset_on_switch=False``, default; the
  authors' setting) or zeroed (``reset_on_switch=True``); it is zeroed at episode start;
- dy = y_meas - y_ref (from the env's tracking error, position in the path frame, height
  h = -down), u = CK_k xK + DK_k dy, xK <- AK_k xK + BK_k dy;
- the env command is delta_cmd_ref + u, so the returned normalised action is
  u / action_half_range; the policy sets ``clip_action = False``, so the env does not clip it
  to [-1, 1] as it does an RL policy's, and only the command limits (docs/modelling.md,
  "Aircraft model") bound the command (``clip_to_half_range=True`` restores the RL clip, for
  comparison).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from cz150_marl.baselines.uic.controller_set import load_controller_set

__all__ = ["SwitchedUIC", "load_uic_policy"]

#: tracking_error columns (core.TRACKING_NAMES) making up y = [p q r V phi theta psi x y h]
_Y_COLS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9)
_H_COL = 9  # "down" in the tracking error; the plant measures h = -down


class SwitchedUIC:
    """Batched switched UIC controller as a fixed aircraft policy (see the module docstring).

    Args:
        controllers: a controller set (:func:`load_controller_set`).
        num_envs: batch size B.
        action_half_range: (4,) the env's ``EnvConfig.action_half_range``.
        device: torch device.
        reset_on_switch: zero the controller state at each switch (default False: carried).
        clip_to_half_range: also clip the action to [-1, 1] like an RL policy's (default False:
            the command delta_cmd_ref + u is limited by the command limits only, as the
            authors' simulation does; the env reads this through ``clip_action``).
        dtype: dtype of the controller arithmetic (float64 default; the action is returned in
            float32).
    """

    uses_context = True

    def __init__(
        self,
        controllers: Mapping[str, Any],
        num_envs: int,
        action_half_range: Sequence[float],
        device: torch.device | str = "cpu",
        *,
        reset_on_switch: bool = False,
        clip_to_half_range: bool = False,
        dtype: torch.dtype = torch.float64,
    ) -> None:
        self.device = torch.device(device)
        self.dtype = dtype
        self.num_envs = int(num_envs)
        self.reset_on_switch = bool(reset_on_switch)
        #: read by the env (``GameCore.clips_action``): False = only the command limits apply
        self.clip_action = bool(clip_to_half_range)
        kap = np.asarray(controllers["kappa"], dtype=np.float64)
        gam = np.asarray(controllers["gamma"], dtype=np.float64)
        self.kappa_grid = np.unique(kap)
        self.gamma_grid = np.unique(gam)
        nk, ng = len(self.kappa_grid), len(self.gamma_grid)
        lookup = np.full((nk, ng), -1, dtype=np.int64)
        for m, (k, g) in enumerate(zip(kap, gam, strict=True)):
            lookup[np.searchsorted(self.kappa_grid, k), np.searchsorted(self.gamma_grid, g)] = m
        if (lookup < 0).any():
            missing = [(float(self.kappa_grid[i]), float(self.gamma_grid[j]))
                       for i, j in zip(*np.nonzero(lookup < 0), strict=True)]
            raise ValueError(f"controller set does not cover the grid; missing {missing}")

        def t(x: Any) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

        self._kg = t(self.kappa_grid)
        self._gg = t(self.gamma_grid)
        self._lookup = torch.as_tensor(lookup, device=self.device)
        self.AK, self.BK = t(controllers["AK"]), t(controllers["BK"])
        self.CK, self.DK = t(controllers["CK"]), t(controllers["DK"])
        self.N = int(self.AK.shape[1] - 1)
        self.nK = int(self.AK.shape[2])
        self.half = t(action_half_range)
        if self.half.shape != (4,):
            raise ValueError("action_half_range needs 4 values")
        b = self.num_envs
        self.xK = torch.zeros(b, self.nK, dtype=dtype, device=self.device)
        self.k = torch.zeros(b, dtype=torch.long, device=self.device)
        self.model = torch.full((b,), -1, dtype=torch.long, device=self.device)
        self.last_u = torch.zeros(b, 4, dtype=dtype, device=self.device)
        self.n_switches = torch.zeros(b, dtype=torch.long, device=self.device)

    # ------------------------------------------------------------------ API
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Zero controller state and switching memory of the envs in ``mask`` (B,) (all if None)."""
        if mask is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        mask = torch.as_tensor(mask, device=self.device).reshape(-1).bool()
        if mask.shape[0] != self.num_envs:
            raise ValueError(f"reset mask has {mask.shape[0]} entries, policy has {self.num_envs}")
        self.xK = torch.where(mask[:, None], torch.zeros_like(self.xK), self.xK)
        self.k = torch.where(mask, torch.zeros_like(self.k), self.k)
        self.model = torch.where(mask, torch.full_like(self.model, -1), self.model)
        self.n_switches = torch.where(mask, torch.zeros_like(self.n_switches), self.n_switches)

    def nearest(self, kappa: torch.Tensor, gamma: torch.Tensor) -> torch.Tensor:
        """Index (B,) of the subcontroller nearest to (kappa, gamma), per axis."""
        kappa = kappa.to(self.dtype).reshape(-1, 1)
        gamma = gamma.to(self.dtype).reshape(-1, 1)
        i = (kappa - self._kg).abs().argmin(-1)
        j = (gamma - self._gg).abs().argmin(-1)
        return self._lookup[i, j]

    @staticmethod
    def measurement(tracking_error: torch.Tensor) -> torch.Tensor:
        """Dy (B, 10) = [p q r V phi theta psi x y h] errors from the env's tracking error (13)."""
        y = tracking_error[:, list(_Y_COLS)].clone()
        y[:, _H_COL] = -y[:, _H_COL]
        return y

    def __call__(self, obs: torch.Tensor, context: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """One controller step for every env; returns the normalised action (B, 4)."""
        te = context["tracking_error"].to(self.device, self.dtype)
        if te.shape[0] != self.num_envs:
            raise ValueError(f"batch of {te.shape[0]} envs, policy built for {self.num_envs}")
        if "t" in context:  # an env at step 0 is always a fresh episode
            fresh = torch.as_tensor(context["t"], device=self.device).reshape(-1) == 0
            if bool(fresh.any()):
                self.reset(fresh)
        dy = self.measurement(te)
        m = self.nearest(context["kappa"].to(self.device), context["gamma"].to(self.device))
        switched = m != self.model
        self.n_switches = self.n_switches + (switched & (self.model >= 0)).long()
        self.k = torch.where(switched, torch.zeros_like(self.k), self.k)
        if self.reset_on_switch:
            self.xK = torch.where(switched[:, None], torch.zeros_like(self.xK), self.xK)
        self.model = m
        AK, BK = self.AK[m, self.k], self.BK[m, self.k]
        CK, DK = self.CK[m, self.k], self.DK[m, self.k]
        u = (CK @ self.xK.unsqueeze(-1) + DK @ dy.unsqueeze(-1)).squeeze(-1)
        self.xK = (AK @ self.xK.unsqueeze(-1) + BK @ dy.unsqueeze(-1)).squeeze(-1)
        self.k = torch.clamp(self.k + 1, max=self.N)
        # an env whose state went non-finite (terminated, awaiting reset) must not poison the
        # batch: zero its controller state and command u = 0 until the env resets it
        bad = ~(torch.isfinite(self.xK).all(-1) & torch.isfinite(u).all(-1))
        if bool(bad.any()):
            self.xK = torch.where(bad[:, None], torch.zeros_like(self.xK), self.xK)
            u = torch.where(bad[:, None], torch.zeros_like(u), u)
        self.last_u = u
        return (u / self.half).to(torch.float32)


def load_uic_policy(
    path: str | os.PathLike | None = None,
    *,
    num_envs: int,
    config: Any = None,
    aircraft: Any = None,
    device: torch.device | str = "cpu",
    reset_on_switch: bool = False,
    clip_to_half_range: bool = False,
) -> SwitchedUIC:
    """The switched UIC controller as a fixed aircraft policy for the batched env.

    Args:
        path: controller set (``.npz`` or directory); None = the shipped set.
        num_envs: batch size of the env it drives.
        config: the env's :class:`~cz150_marl.envs.config.EnvConfig` (for the action scaling and
            a check of dt); default ``EnvConfig()``.
        aircraft: aircraft parameters (unused: the set was designed for the default CZ-150;
            accepted for the trainer's call signature).
        device: torch device.
        reset_on_switch: zero the controller state at each switch (default: carried over).
        clip_to_half_range: clip the action to [-1, 1] as for an RL policy (default False:
            limited by the command limits only).

    Returns:
        A :class:`SwitchedUIC`.
    """
    del aircraft
    if config is None:
        from cz150_marl.envs.config import EnvConfig

        config = EnvConfig()
    ctrl = load_controller_set(path)
    dt = ctrl["meta"].get("dt")
    if dt is not None and not math.isclose(float(dt), float(config.dt), rel_tol=1e-9):
        raise ValueError(f"UIC set was designed for dt={dt}, env runs at dt={config.dt}")
    return SwitchedUIC(ctrl, num_envs, config.action_half_range, device,
                       reset_on_switch=reset_on_switch, clip_to_half_range=clip_to_half_range)
