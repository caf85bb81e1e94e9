"""The Fig 3.8-style figure of a kinematic plan: guess, first iteration and solution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rolling_drake.planning.options import TrajectoryArrays

_LABELS = ("u_o", "v_o", "u_h", "v_h", "psi")


def _guess_title(result) -> str:
    """ "initial guess" with the planner's guess (e.g. "tsc_object") when the result says."""
    first = result.attempts[0] if getattr(result, "attempts", None) else ""
    guess = first.partition("/")[2]
    return f"initial guess ({guess})" if guess else "initial guess"


def SavePlanFigure(result, path) -> Path:
    """Fig 3.8 of a kinematic PlanResult: contact coordinates (top) and controls (bottom) of
    the initial guess, the first iDC iteration and the solution; the goal as stars. A guess that
    stays at q_start (zero controls: start and goal share the guessed body's contact, as in
    Sec 3.8.2's tsc_object guess) says so in its panel."""
    stages = [
        (_guess_title(result), result.initial_guess),
        ("first iDC iteration", result.first_iteration),
    ]
    if len(result.t):
        stages.append(("solution", TrajectoryArrays(result.t, result.q, result.omega)))
    stages = [(name, s) for name, s in stages if s is not None]
    columns = max(1, len(stages))
    fig = Figure(figsize=(4.2 * columns, 6.0))
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(2, columns)).reshape(2, -1)
    goal = np.asarray(result.q_goal, dtype=float)
    for col, (name, s) in enumerate(stages):
        ax = axes[0, col]
        for i in range(5):
            (line,) = ax.plot(s.t, s.q[:, i], label=_LABELS[i])
            if goal.size == 5:
                ax.plot(s.t[-1], goal[i], "*", color=line.get_color(), markersize=10)
        ax.set_title(name)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("contact coordinates [rad]")
        if col == 0 and np.ptp(s.q, axis=0).max() < 1e-12 and not np.any(s.omega):
            ax.text(
                0.6,
                0.72,
                "the guess stays at q_start:\nstart and goal share the guessed\n"
                "body's contact (zero controls)",
                transform=ax.transAxes,
                ha="center",
                va="center",
                fontsize=9,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "0.7"},
            )
        ax = axes[1, col]
        ax.plot(s.t, s.omega[:, 0], label="w_x")
        ax.plot(s.t, s.omega[:, 1], label="w_y")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("controls [rad/s]")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle(f"{result.status}: final error {result.final_error:.3g}, cost {result.cost:.3g}")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
