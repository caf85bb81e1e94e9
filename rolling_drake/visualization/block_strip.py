"""A Fig 2.6-style strip of the block-to-ledge primitives: one panel per primitive (or, for a
trial, per mode the truth passed), the plate, the ledge and the block drawn at a few instants,
later ones darker."""

from __future__ import annotations

import math

import numpy as np


def _block_polygon(model, x):
    R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
    return x[3:5] + (R @ model.corner_offsets.T).T


def _plate_segment(model, x):
    d = model.half_plate * np.array([math.cos(x[2]), math.sin(x[2])])
    return np.array([x[0:2] - d, x[0:2] + d])


def _panels_of_plan(plan):
    out = []
    for seg in plan.segments:
        title = f"{seg.primitive}\n{seg.modes[0]}"
        out.append((title, seg.states))
    return out


def _panels_of_log(log):
    out, start = [], 0
    for k in range(1, len(log.modes) + 1):
        if k == len(log.modes) or log.modes[k] != log.modes[start]:
            out.append((f"{log.modes[start]}\nt = {log.t[start]:.2f} s", log.x[start:k]))
            start = k
    return out


def SaveBlockStrip(path, model, plan, log=None, frames: int = 5) -> None:
    """Writes the strip (PNG) of `plan`'s primitives, or of a trial's modes if `log` is given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = _panels_of_log(log) if log is not None else _panels_of_plan(plan)
    fig, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 3.0), squeeze=False)
    ledge = model.params.ledge
    for ax, (title, states) in zip(axes[0], panels, strict=True):
        idx = np.unique(np.linspace(0, len(states) - 1, frames).round().astype(int))
        for j, k in enumerate(idx):
            shade = 0.25 + 0.75 * (j + 1) / len(idx)
            poly = _block_polygon(model, states[k])
            ax.fill(poly[:, 0], poly[:, 1], color=(0.1, 0.3, 0.8, shade), lw=0.5)
            plate = _plate_segment(model, states[k])
            ax.plot(plate[:, 0], plate[:, 1], color=(0.3, 0.3, 0.3, shade), lw=2)
        ax.fill([ledge.x_min, ledge.x_max, ledge.x_max, ledge.x_min],
                [ledge.top - 0.05, ledge.top - 0.05, ledge.top, ledge.top],
                color="0.6")  # fmt: skip
        ax.set_title(title, fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlim(0.3, 1.5)
        ax.set_ylim(-0.15, 0.9)
        ax.tick_params(labelsize=6)
    fig.suptitle("block to ledge: " + " -> ".join(plan.sequence.fig23_names()), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
