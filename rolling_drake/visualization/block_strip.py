"""A Fig 2.6-style strip of the block-to-ledge primitives: one panel per primitive (or, for a
trial, per run of the truth's contact mode), with the arm, the plate, the ledge and the block
drawn at a few instants, later ones darker, in the table frame T."""

from __future__ import annotations

import math
import textwrap

import numpy as np

from rolling_drake.visualization.block_animation import block_arm_angles, mode_description

BLOCK_RGB = (0.1, 0.3, 0.8)
LEDGE_COLOR = (0.55, 0.45, 0.35)
MARGIN = 0.05  # [m] around everything drawn
ZOOM = 0.06  # [m] the ledge insets' half width
HEIGHT = 3.9  # [in] the figure's


def _block_polygon(model, x):
    R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
    return x[3:5] + (R @ model.corner_offsets.T).T


def _plate_segment(model, x):
    d = model.half_plate * np.array([math.cos(x[2]), math.sin(x[2])])
    return np.array([x[0:2] - d, x[0:2] + d])


def _panels_of_plan(plan):
    out = []
    for seg in plan.segments:
        t0 = seg.start_time
        span = f"t = {t0:.2f}-{t0 + seg.duration:.2f} s"
        out.append((seg.primitive, seg.modes[0], span, seg.states))
    return out


def _panels_of_log(log):
    out, start = [], 0
    for k in range(1, len(log.modes) + 1):
        if k == len(log.modes) or log.modes[k] != log.modes[start]:
            span = f"t = {log.t[start]:.2f}-{log.t[k - 1]:.2f} s"
            out.append((log.modes[start], None, span, log.x[start:k]))
            start = k
    return out


def _arm_points(model, arm, states) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 2) shoulder, elbow, wrist and link 3's end at the states (IK of the hand), and
    the mask of the states whose hand is out of reach (the arm stretched toward it)."""
    q, out = block_arm_angles(arm, states)
    lengths = np.asarray(model.params.arm.link_lengths, dtype=float)
    angles = np.cumsum(q, axis=1)
    steps = lengths[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=2)
    return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(steps, axis=1)], axis=1), out


def _ledge_zoom(ax, model, states) -> None:
    """An inset over the upper left of a panel: the block on the ledge, ZOOM m around it."""
    from matplotlib.patches import Rectangle

    ledge = model.params.ledge
    inset = ax.inset_axes([0.05, 0.46, 0.48, 0.44])
    inset.add_patch(
        Rectangle(
            (ledge.x_min, ledge.bottom),
            ledge.x_max - ledge.x_min,
            ledge.top - ledge.bottom,
            color=LEDGE_COLOR,
        )
    )
    for j, x in enumerate(states):
        poly = _block_polygon(model, x)
        shade = 0.25 + 0.75 * (j + 1) / len(states)
        inset.fill(poly[:, 0], poly[:, 1], color=(*BLOCK_RGB, shade), ec="k", lw=0.3)
    centre = np.mean(states[:, 3:5], axis=0)
    inset.set_xlim(centre[0] - ZOOM, centre[0] + ZOOM)
    inset.set_ylim(centre[1] - ZOOM, centre[1] + ZOOM)
    inset.set_aspect("equal")
    inset.tick_params(labelsize=5)
    inset.set_title(f"zoom ({100 * ZOOM:.0f} cm each side)", fontsize=6, pad=2)
    ax.indicate_inset_zoom(inset, edgecolor="0.3")


def SaveBlockStrip(path, model, plan, log=None, frames: int = 5) -> None:
    """Writes the strip (PNG) of `plan`'s primitives, or of a trial's modes if `log` is given.

    Each panel is titled by its primitive (or mode), what the mode is and its time span; the
    block is drawn at `frames` instants, later darker, with the plate and (lighter) the arm's
    links from the inverse kinematics of the hand (the stretched arm where out of reach).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rolling_drake.dynamics.planar_arm import build_planar_arm

    arm = build_planar_arm(model.params.arm)
    panels = _panels_of_log(log) if log is not None else _panels_of_plan(plan)
    ledge = model.params.ledge
    picks, points = [], []
    for _, _, _, states in panels:
        idx = np.unique(np.linspace(0, len(states) - 1, frames).round().astype(int))
        joints, out = _arm_points(model, arm, states[idx])
        picks.append((states[idx], joints, out))
        points += [states[idx, 0:2], states[idx, 3:5], joints.reshape(-1, 2)]
    points.append([[ledge.x_min, ledge.bottom], [ledge.x_max, ledge.top]])
    lo = np.min(np.vstack(points), axis=0) - MARGIN
    hi = np.max(np.vstack(points), axis=0) + MARGIN

    width = 2.9 * len(panels)
    fig, axes = plt.subplots(1, len(panels), figsize=(width, HEIGHT), squeeze=False,
                             sharex=True, sharey=True)  # fmt: skip
    for n, (ax, (name, mode, span, _), (states, arms, outs)) in enumerate(
        zip(axes[0], panels, picks, strict=True)
    ):
        ax.add_patch(plt.Rectangle((ledge.x_min, ledge.bottom), ledge.x_max - ledge.x_min,
                                   ledge.top - ledge.bottom, color=LEDGE_COLOR))  # fmt: skip
        ax.text(0.5 * (ledge.x_min + ledge.x_max), 0.5 * (ledge.top + ledge.bottom), "ledge",
                ha="center", va="center", rotation=90, fontsize=7, color="white")  # fmt: skip
        for j, (x, joints, out) in enumerate(zip(states, arms, outs, strict=True)):
            shade = 0.25 + 0.75 * (j + 1) / len(states)
            ax.plot(joints[:, 0], joints[:, 1], color=(0.6, 0.6, 0.6, 0.5 * shade), lw=1.5,
                    marker="o", ms=2, ls="--" if out else "-")  # fmt: skip
            plate = _plate_segment(model, x)
            ax.plot(plate[:, 0], plate[:, 1], color=(0.84, 0.15, 0.16, shade), lw=2.5)
            poly = _block_polygon(model, x)
            ax.fill(poly[:, 0], poly[:, 1], color=(*BLOCK_RGB, shade), lw=0.5)
        if (mode or name).startswith("ledge."):
            _ledge_zoom(ax, model, states)
        what = mode_description(mode if mode is not None else name)
        head = name if mode in (None, name) else f"{name} ({mode})"
        ax.set_title(f"{head}\n{textwrap.fill(what, 34)}\n{span}", fontsize=7)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x_T [m]", fontsize=7)
        if n == 0:
            ax.set_ylabel("y_T [m]", fontsize=7)
        ax.grid(alpha=0.2)
    what = (
        "a closed-loop trial's modes (the truth's)" if log is not None else "the plan's primitives"
    )
    names = " -> ".join(plan.sequence.fig23_names())
    fig.suptitle(f"block to ledge, {what}: {names}", fontsize=9)
    reach = ", dashed where the hand is out of reach" if any(p[2].any() for p in picks) else ""
    caption = textwrap.fill(
        f"block (blue) at {frames} instants per panel, later darker; plate red; arm links grey "
        f"(inverse kinematics of the hand{reach}); ledge top y_T = {ledge.top:.2f} m, "
        f"x_T {ledge.x_min:.2f}-{ledge.x_max:.2f} m",
        int(18 * width),
    )
    fig.text(0.5, 0.01, caption, ha="center", va="bottom", fontsize=7)
    # Fixed margins [in] (tight_layout measures every tick label: seconds per strip): the
    # title's lines above, the x label and the caption below, the y label on the left.
    bottom = 0.55 + 0.13 * (1 + caption.count("\n"))
    fig.subplots_adjust(left=0.55 / width, right=1 - 0.15 / width, top=1 - 0.95 / HEIGHT,
                        bottom=bottom / HEIGHT, wspace=0.12)  # fmt: skip
    fig.savefig(path, dpi=110)
    plt.close(fig)
