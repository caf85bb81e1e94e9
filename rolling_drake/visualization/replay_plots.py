"""Figures of a replayed station log (`rolling-drake replay`, RD-9 item 6): the object's world
angle from the camera and from the re-run estimator, and the estimate's residual against the
camera. Agg canvas, no display."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def SaveReplayAngleFigure(filename, estimate, camera, *, truth=None, title: str = "") -> Path:
    """The object's angle about y_s over time: the estimate as a line (not drawn where NaN),
    the camera's frames as
    dots (and the truth, when the log has it).

    Args:
        filename: the PNG to write.
        estimate, camera, truth: (t (N,) [s], angle (N,) [rad]) each; truth may be None.
        title: the figure title.
    """
    fig = Figure(figsize=(8.0, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    t, angle = camera
    ax.plot(t, angle, ".", color="tab:gray", markersize=2.5, label=f"camera ({len(t)} frames)")
    t, angle = estimate
    ax.plot(t, angle, color="tab:blue", linewidth=1.2, label="estimate (replayed)")
    if truth is not None:
        t, angle = truth
        ax.plot(t, angle, "--", color="tab:green", linewidth=1.0, label="truth")
    ax.set_xlabel("t [s] (driver clock, from the first status)")
    ax.set_ylabel("object world angle [rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path


def SaveReplayResidualFigure(filename, t, residual, *, title: str = "") -> Path:
    """The estimate minus the camera at each frame's capture time: x_T, y_T [mm] and theta_T
    [mrad], one panel each.

    Args:
        filename: the PNG to write.
        t: (N,) capture times [s]; residual: (N, 3) (x_T [m], y_T [m], theta_T [rad]).
        title: the figure title.
    """
    residual = np.asarray(residual, dtype=float).reshape(-1, 3)
    fig = Figure(figsize=(8.0, 6.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    for ax, column, label in zip(
        axes, residual.T, ("x_T [mm]", "y_T [mm]", "theta_T [mrad]"), strict=True
    ):
        ax.plot(t, 1e3 * column, ".", color="tab:purple", markersize=2.5)
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("capture time [s] (driver clock, from the first status)")
    if title:
        axes[0].set_title(title, fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path
