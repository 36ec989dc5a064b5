"""Matplotlib pictures of a flight against its reference path (imported only when rendering).

Two panels: a top view (East right, North up, equal axes) and a 3D view (East, North, height
h = -z). Positions come in NED [m], shape (N, 3). ``render_rgb`` draws off-screen with the Agg
canvas (no pyplot, no global state) and returns an (H, W, 3) uint8 image; :class:`HumanViewer`
keeps one pyplot window and redraws it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["draw_flight", "render_rgb", "HumanViewer"]


def _require_matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "rendering needs matplotlib: pip install 'cz150-marl[plot]' (or matplotlib)"
        ) from exc
    return matplotlib


def draw_flight(fig: Any, reference: np.ndarray, flown: np.ndarray, title: str = "") -> None:
    """Draw the reference (N, 3) and the flown path (M, 3), both NED [m], into ``fig``.

    The current position (last row of ``flown``) is marked; ``fig`` is cleared first.
    """
    fig.clear()
    ref = np.asarray(reference, dtype=np.float64).reshape(-1, 3)
    path = np.asarray(flown, dtype=np.float64).reshape(-1, 3)
    top = fig.add_subplot(1, 2, 1)
    top.plot(ref[:, 1], ref[:, 0], "--", color="0.5", lw=1.0, label="reference")
    top.plot(path[:, 1], path[:, 0], color="C0", lw=1.5, label="flown")
    if len(path):
        top.plot(path[-1:, 1], path[-1:, 0], "o", color="C3", ms=4)
    top.set_xlabel("East [m]")
    top.set_ylabel("North [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.set_title("top view")
    top.legend(loc="best", fontsize="small")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.plot(ref[:, 1], ref[:, 0], -ref[:, 2], "--", color="0.5", lw=1.0)
    ax3.plot(path[:, 1], path[:, 0], -path[:, 2], color="C0", lw=1.5)
    if len(path):
        ax3.scatter(path[-1:, 1], path[-1:, 0], -path[-1:, 2], color="C3", s=10)
    ax3.set_xlabel("East [m]")
    ax3.set_ylabel("North [m]")
    ax3.set_zlabel("h [m]")
    if title:
        fig.suptitle(title, fontsize="medium")


def render_rgb(reference: np.ndarray, flown: np.ndarray, title: str = "",
               size: tuple[float, float] = (9.0, 4.5), dpi: int = 80) -> np.ndarray:
    """Off-screen picture of :func:`draw_flight`: (H, W, 3) uint8 RGB array."""
    _require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    draw_flight(fig, reference, flown, title)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class HumanViewer:
    """One interactive pyplot window, redrawn by :meth:`show` at about ``fps`` frames/s."""

    def __init__(self, fps: float = 25.0, size: tuple[float, float] = (9.0, 4.5)) -> None:
        _require_matplotlib()
        import matplotlib.pyplot as plt

        self._plt = plt
        self.fps = fps
        plt.ion()
        self.fig = plt.figure(figsize=size)

    def show(self, reference: np.ndarray, flown: np.ndarray, title: str = "") -> None:
        draw_flight(self.fig, reference, flown, title)
        self.fig.canvas.draw_idle()
        self._plt.pause(1.0 / self.fps)

    def close(self) -> None:
        self._plt.close(self.fig)
