"""The throw-and-catch filmstrip (thesis Figs 5.14 / 5.15 analogue): the arm, its plate and the
ellipse in the table frame at chosen times (the start, the release, mid-flight, the catch...)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _arm_points(lengths, q) -> np.ndarray:
    points = [np.zeros(2)]
    angle = 0.0
    for length, qi in zip(lengths, q, strict=True):
        angle += qi
        points.append(points[-1] + length * np.array([np.cos(angle), np.sin(angle)]))
    return np.array(points)


def SaveThrowFilmstrip(filename, scenario, t, arm_state, object_pose, times) -> Path:
    """One panel per time in `times`: the arm (joint angles arm_state[:, :3]), its plate and the
    ellipse at object_pose (x, z, theta) in {s} (drawn in T, {s}'s origin at the home hand).

    Args:
        filename: the PNG. scenario: the station scenario. t: (N,) [s]. arm_state: (N, >= 3).
        object_pose: (N, 3). times: the panels' times [s].
    """
    from rolling_drake.scenarios.builders import make_planar_model

    arm = scenario.station.arm
    curve = make_planar_model(scenario).curve
    home = _arm_points(arm.link_lengths, arm.home_positions)[-1]
    s = np.linspace(0.0, 2 * np.pi, 100)
    fig = Figure(figsize=(2.8 * len(times), 3.8))
    FigureCanvasAgg(fig)
    for k, ft in enumerate(times):
        ax = fig.add_subplot(1, len(times), k + 1)
        i = int(np.clip(np.searchsorted(t, ft), 0, len(t) - 1))
        q = arm_state[i, :3]
        if np.all(np.isfinite(q)):
            points = _arm_points(arm.link_lengths, q)
            ax.plot(points[:, 0], points[:, 1], "-o", color="0.3", markersize=3)
            phi = np.sum(q) - np.pi / 2
            along = np.array([np.cos(phi), np.sin(phi)]) * arm.plate_width / 2
            plate = np.array([points[-1] - along, points[-1] + along])
            ax.plot(plate[:, 0], plate[:, 1], color=(0.84, 0.15, 0.16), linewidth=3)
        cx, cz, theta = object_pose[i]
        xo, zo = curve.a * np.sin(s), curve.c * np.cos(s)
        xs = cx + np.cos(theta) * xo + np.sin(theta) * zo
        zs = cz - np.sin(theta) * xo + np.cos(theta) * zo
        ax.fill(xs + home[0], zs + home[1], color=(0.12, 0.47, 0.71, 0.8))
        # The object's major axis, to read its turn.
        ax.plot(
            [home[0] + cx - np.sin(theta) * curve.c, home[0] + cx + np.sin(theta) * curve.c],
            [home[1] + cz - np.cos(theta) * curve.c, home[1] + cz + np.cos(theta) * curve.c],
            color="k",
            linewidth=1,
        )
        ax.set_xlim(home[0] - 0.35, home[0] + 0.3)
        ax.set_ylim(home[1] - 0.2, home[1] + 0.45)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t[i]:.2f} s", fontsize="medium")
        ax.tick_params(labelsize="small")
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=100)
    return path
