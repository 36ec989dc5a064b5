"""Evaluation figures (matplotlib, Agg backend, PNG), after the paper's Figs. 1-4.

* ``distributions_<condition>.png``: box plots of MPE, MaxPE and control effort per method
  group (pooled over seeds), one file per condition (Fig. 1).
* ``rl_vs_uic.png``: the same metrics, RL groups against the baselines, under every
  condition side by side (Fig. 2).
* ``example_delta_c.png``: Delta_C history of the example episode with its bounds (Fig. 3).
* ``example_states.png``: rates, body velocities, attitude, position, controls and the 3D path
  against the reference for the example episode (Fig. 4).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cz150_marl.evaluation.trials import EpisodeRecord  # noqa: E402

__all__ = ["distribution_figure", "rl_vs_uic_figure", "example_delta_c_figure",
           "example_states_figure"]

_METRICS = (("mpe", "MPE (m)"), ("maxpe", "MaxPE (m)"), ("effort", "Control effort"))
_DC_NAMES = ("$\\Delta C_X$", "$\\Delta C_Y$", "$\\Delta C_Z$", "$\\Delta C_L$",
             "$\\Delta C_M$", "$\\Delta C_N$")
_STYLES = ("-", "--", ":", "-.")


def _groups(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    seen: dict[str, None] = {}
    for r in rows:
        seen.setdefault(r["group"], None)
    return list(seen)


def _values(rows: Sequence[Mapping[str, Any]], group: str, cond: str, key: str) -> np.ndarray:
    v = np.array([float(r[key]) for r in rows if r["group"] == group and r["condition"] == cond])
    return v[np.isfinite(v)]


def distribution_figure(rows: Sequence[Mapping[str, Any]], condition: str, path: Path) -> Path:
    """Box plots of MPE, MaxPE and effort per method group under one condition."""
    groups = [g for g in _groups(rows) if any(r["group"] == g and r["condition"] == condition
                                              for r in rows)]
    fig, axes = plt.subplots(1, 3, figsize=(4.2 * 3, 3.8), constrained_layout=True)
    for ax, (key, label) in zip(axes, _METRICS, strict=True):
        data = [_values(rows, g, condition, key) for g in groups]
        data = [d if d.size else np.array([np.nan]) for d in data]
        ax.boxplot(data, showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(groups) + 1), groups, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"Per-trial metrics, {condition} uncertainty")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def rl_vs_uic_figure(rows: Sequence[Mapping[str, Any]], conditions: Sequence[str],
                     path: Path) -> Path:
    """Grouped box plots: every group (RL first, then baselines) under every condition."""
    kinds = {r["group"]: r["kind"] for r in rows}
    groups = sorted(_groups(rows), key=lambda g: kinds[g] != "rl")
    n_g = max(len(groups), 1)
    width = 0.8 / n_g
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1, 3, figsize=(4.2 * 3, 3.8), constrained_layout=True)
    for ax, (key, label) in zip(axes, _METRICS, strict=True):
        for j, g in enumerate(groups):
            pos = [i + (j - (n_g - 1) / 2) * width for i in range(len(conditions))]
            data = [_values(rows, g, c, key) for c in conditions]
            data = [d if d.size else np.array([np.nan]) for d in data]
            bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                            showfliers=True, flierprops={"markersize": 2}, manage_ticks=False)
            for box in bp["boxes"]:
                box.set_facecolor(colors[j % len(colors)])
                box.set_alpha(0.6)
            ax.plot([], [], "s", color=colors[j % len(colors)], label=g)
        ax.set_xticks(range(len(conditions)), list(conditions))
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("RL controllers vs baselines")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def example_delta_c_figure(records: Mapping[str, EpisodeRecord], path: Path) -> Path:
    """Delta_C_k of the example episode (one line per controller) with its bounds."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.5), sharex=True, constrained_layout=True)
    first = next(iter(records.values()))
    for i, ax in enumerate(axes.flat):
        for j, (name, rec) in enumerate(records.items()):
            ax.plot(rec.t, rec.delta_c[:, i], _STYLES[j % 4], lw=1.0, label=name)
        ax.axhline(first.dc_min[i], color="k", ls="--", lw=0.8)
        ax.axhline(first.dc_max[i], color="k", ls="--", lw=0.8)
        ax.set_ylabel(_DC_NAMES[i])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=7)
    k, g = first.pattern
    fig.suptitle(f"Aerodynamic perturbations Delta_C, pattern (kappa, gamma) = ({k:g}, {g:g}); "
                 "dashed: bounds")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def example_states_figure(records: Mapping[str, EpisodeRecord], path: Path) -> Path:
    """States, controls and the 3D path of the example episode (one style per controller)."""
    fig = plt.figure(figsize=(15, 8.5), constrained_layout=True)
    axes = [fig.add_subplot(2, 3, i + 1) for i in range(5)]
    ax3 = fig.add_subplot(2, 3, 6, projection="3d")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    panels = (
        ("Angular rates (deg/s)", (9, 10, 11), ("p", "q", "r"), np.degrees),
        ("Body velocity (m/s)", (3, 4, 5), ("u", "v", "w"), lambda v: v),
        ("Attitude (deg)", (6, 7, 8), ("phi", "theta", "psi"), np.degrees),
    )
    first = next(iter(records.values()))
    for ax, (title, idx, names, f) in zip(axes[:3], panels, strict=True):
        for j, (name, rec) in enumerate(records.items()):
            for c, (i, n) in enumerate(zip(idx, names, strict=True)):
                y = rec.x[:, i]
                if n == "psi":
                    y = np.unwrap(y)
                ax.plot(rec.t, f(y), _STYLES[j % 4], color=colors[c], lw=1.0,
                        label=f"{n} {name}")
        ax.set_title(title, fontsize=10)
    ax = axes[3]
    for j, (name, rec) in enumerate(records.items()):
        pos = rec.x[:, 0:3] * np.array([1.0, 1.0, -1.0])
        for c, n in enumerate(("north", "east", "altitude")):
            ax.plot(rec.t, pos[:, c], _STYLES[j % 4], color=colors[c], lw=1.0,
                    label=f"{n} {name}")
    ref = first.ref * np.array([1.0, 1.0, -1.0])
    for c in range(3):
        ax.plot(first.t, ref[:, c], color="k", lw=0.6, alpha=0.6)
    ax.set_title("Position (m); thin black: reference", fontsize=10)
    ax = axes[4]
    ch = ("dE", "dA", "dR")
    for j, (name, rec) in enumerate(records.items()):
        tt = rec.t[1:]
        for c in range(3):
            ax.plot(tt, np.degrees(rec.cmd[:, c]), _STYLES[j % 4], color=colors[c], lw=0.8,
                    label=f"{ch[c]} {name}")
    ax.set_ylabel("surface command (deg)")
    ax2 = ax.twinx()
    for j, (name, rec) in enumerate(records.items()):
        ax2.plot(rec.t[1:], rec.cmd[:, 3], _STYLES[j % 4], color=colors[3], lw=0.8,
                 label=f"dT {name}")
    ax2.set_ylabel("throttle command (rev/s)")
    for c in range(3):
        for b in (first.cmd_min[c], first.cmd_max[c]):
            ax.axhline(np.degrees(b), color=colors[c], ls=":", lw=0.5)
    ax.set_title("Controls (dotted: surface limits)", fontsize=10)
    for a in axes:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
    for a in axes[:4]:
        a.legend(fontsize=6, ncol=len(records))
    path_ref = first.path
    ax3.plot(path_ref[:, 1], path_ref[:, 0], -path_ref[:, 2], "k--", lw=0.8, label="reference")
    for name, rec in records.items():
        ax3.plot(rec.x[:, 1], rec.x[:, 0], -rec.x[:, 2], lw=1.0, label=name)
    ax3.set_xlabel("east (m)")
    ax3.set_ylabel("north (m)")
    ax3.set_zlabel("altitude (m)")
    ax3.legend(fontsize=7)
    k, g = first.pattern
    fig.suptitle(f"Example episode, pattern (kappa, gamma) = ({k:g}, {g:g}), seed {first.seed}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
