"""The Fig 3.8-style figure of a kinematic plan: guess, first iteration and solution."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_LABELS = ("u_o", "v_o", "u_h", "v_h", "psi")


def SavePlanFigure(result, path) -> Path:
    """Fig 3.8 of a kinematic PlanResult: contact coordinates (top) and controls (bottom) of
    the initial guess, the first iDC iteration and the solution; the goal as stars. Uses
    matplotlib's Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = [
        ("initial guess", result.initial_guess),
        ("first iDC iteration", result.first_iteration),
    ]
    if len(result.t):
        stages.append(("solution", _Stage(result.t, result.q, result.omega)))
    stages = [(name, s) for name, s in stages if s is not None]
    fig, axes = plt.subplots(2, max(1, len(stages)), figsize=(4.2 * max(1, len(stages)), 6.0))
    axes = np.asarray(axes).reshape(2, -1)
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
    plt.close(fig)
    return path


class _Stage:
    def __init__(self, t, q, omega):
        self.t, self.q, self.omega = t, q, omega
