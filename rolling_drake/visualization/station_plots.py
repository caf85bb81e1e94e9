"""Figures of the station experiments (RD-6): the object's angle over trials (Fig 5.12) and a
filmstrip of the arm, the plate and the ellipse (Fig 5.13). Agg canvas, no display."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

LOOP_COLORS = {"closed_loop": "tab:blue", "open_loop": "tab:red"}


def _common_grid(runs, samples: int = 400):
    """The runs' (t, y) resampled on one time grid up to the shortest run's end."""
    end = min(t[-1] for t, _ in runs if len(t))
    grid = np.linspace(0.0, end, samples)
    return grid, np.array([np.interp(grid, t, y) for t, y in runs])


def SaveExperimentAngleFigure(filename, runs_by_loop: dict, *, title: str | None = None) -> Path:
    """Fig 5.12: the object's world angle relative to its reference over time, the mean +- 2
    standard deviations over trials, open and closed loop.

    Args:
        filename: the PNG to write.
        runs_by_loop: {"closed_loop": [(t, angle), ...], "open_loop": [...]} [s, rad].
        title: the figure title.
    """
    fig = Figure(figsize=(8.0, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for loop, runs in runs_by_loop.items():
        runs = [(t, y) for t, y in runs if len(t) > 1]
        if not runs:
            continue
        grid, values = _common_grid(runs)
        mean, std = values.mean(axis=0), values.std(axis=0)
        color = LOOP_COLORS.get(loop, "tab:gray")
        label = loop.replace("_", " ")
        ax.plot(grid, mean, color=color, label=f"{label} (mean of {len(runs)})")
        ax.fill_between(grid, mean - 2 * std, mean + 2 * std, color=color, alpha=0.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("object angle from reference [rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path


def _arm_points(lengths, q) -> np.ndarray:
    """Shoulder, elbow, wrist and hand H in T (4, 2) for joint angles q."""
    angles = np.cumsum(q)
    steps = np.column_stack([np.cos(angles), np.sin(angles)]) * np.asarray(lengths)[:, None]
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


def SaveStationFilmstrip(filename, scenario, t, arm_state, object_state, period: float) -> Path:
    """Fig 5.13: the arm, its plate and the ellipse in the table frame every `period` seconds,
    later frames darker.

    Args:
        filename: the PNG to write.
        scenario: the station scenario (link lengths, plate width, the ellipse).
        t: (N,) [s]; arm_state: (N, 6) joint angles and velocities; object_state: (N, 10) the
            planar states in {s}.
        period: the time between frames [s].
    """
    from rolling_drake.scenarios.builders import make_planar_model

    arm = scenario.station.arm
    model = make_planar_model(scenario)
    home = _arm_points(arm.link_lengths, arm.home_positions)[-1]
    frames = np.arange(0.0, t[-1] + 1e-9, period) if len(t) else np.zeros(0)
    fig = Figure(figsize=(8.0, 6.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    s = np.linspace(0.0, 2 * np.pi, 100)
    a, c = model.curve.a, model.curve.c
    for k, ft in enumerate(frames):
        i = int(np.clip(np.searchsorted(t, ft), 0, len(t) - 1))
        shade = 0.25 + 0.75 * (k + 1) / len(frames)
        q = arm_state[i, :3]
        points = _arm_points(arm.link_lengths, q)
        ax.plot(points[:, 0], points[:, 1], "-o", color=(0.2, 0.2, 0.2, shade), markersize=3)
        phi = np.sum(q) - np.pi / 2  # the plate's x_H from x_T
        along = np.array([np.cos(phi), np.sin(phi)]) * arm.plate_width / 2
        plate = np.array([points[-1] - along, points[-1] + along])
        ax.plot(plate[:, 0], plate[:, 1], color=(0.84, 0.15, 0.16, shade), linewidth=3)
        cx, cz, theta = (float(v) for v in model.object_pose_planar(object_state[i]))
        xo, zo = a * np.sin(s), c * np.cos(s)
        xs = cx + np.cos(theta) * xo + np.sin(theta) * zo
        zs = cz - np.sin(theta) * xo + np.cos(theta) * zo
        ax.fill(xs + home[0], zs + home[1], color=(0.12, 0.47, 0.71, shade * 0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("$x_T$ [m]")
    ax.set_ylabel("$y_T$ [m] (up the slope)")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"every {period:g} s from t = 0 (later frames darker)", fontsize="medium")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=110)
    return path
