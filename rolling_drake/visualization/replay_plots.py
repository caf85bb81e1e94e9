"""Figures of a replayed station log (`rolling-drake replay`, RD-9 item 6): the object's world
angle from the camera, the re-run estimator and the truth, the estimate's residual against the
camera and its error against the truth, and the replayed controller's joint torques against the
logged ones. Agg canvas, no display."""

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


def SaveReplayTruthErrorFigure(filename, t, error, *, title: str = "") -> Path:
    """The estimate minus the simulated truth at the truth's times: s_o [mrad], u_h [mm],
    their rates [mrad/s, mm/s] and the world angle [mrad], one panel each.

    Args:
        filename: the PNG to write.
        t: (N,) times [s]; error: (N, 5) (s_o [rad], u_h [m], ds_o [rad/s], du_h [m/s], world
            angle [rad]).
        title: the figure title.
    """
    error = np.asarray(error, dtype=float).reshape(-1, 5)
    labels = ("s_o [mrad]", "u_h [mm]", "ds_o [mrad/s]", "du_h [mm/s]", "world angle [mrad]")
    fig = Figure(figsize=(8.0, 8.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(5, 1, sharex=True)
    for ax, column, label in zip(axes, error.T, labels, strict=True):
        ax.plot(t, 1e3 * column, ".", color="tab:green", markersize=2.5)
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s] (driver clock)")
    if title:
        axes[0].set_title(title, fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path


def SaveReplayCommandFigure(filename, t, logged, replayed, *, title: str = "") -> Path:
    """The logged joint-torque commands and the replayed controller's, per joint, with their
    difference on a second axis.

    Args:
        filename: the PNG to write.
        t: (N,) command times [s]; logged, replayed: (N, 3) [N m].
        title: the figure title.
    """
    logged = np.asarray(logged, dtype=float).reshape(-1, 3)
    replayed = np.asarray(replayed, dtype=float).reshape(-1, 3)
    fig = Figure(figsize=(8.0, 7.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes[:3], ("shoulder", "elbow", "wrist"), strict=True)):
        ax.plot(t, logged[:, k], color="tab:gray", linewidth=2.0, label="logged")
        ax.plot(t, replayed[:, k], "--", color="tab:blue", linewidth=1.0, label="replayed")
        ax.set_ylabel(f"{name} [N m]", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    difference = replayed - logged
    for k, color in enumerate(("tab:red", "tab:orange", "tab:purple")):
        axes[3].plot(t, difference[:, k], color=color, linewidth=0.8, label=f"joint {k + 1}")
    axes[3].set_ylabel("replayed - logged [N m]", fontsize="small")
    axes[3].grid(True, alpha=0.3)
    axes[3].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s] (driver clock)")
    if title:
        axes[0].set_title(title, fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path
