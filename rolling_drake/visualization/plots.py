"""Matplotlib figures of a rolling run (Agg canvas: no display needed, no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rolling_drake.visualization.surface_mesh import SampleSurfaceMesh, SurfaceSampleRanges

COORDINATE_LABELS = ("$u_o$", "$v_o$", "$u_h$", "$v_h$", r"$\psi$")
COORDINATE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
OBJECT_COLOR, HAND_COLOR = "tab:blue", "tab:red"  # as in the thesis's figures


def PlotContactCoordinates(ax, t: np.ndarray, q: np.ndarray, *, q_goal=None) -> None:
    """Fig 3.3(b): the contact coordinates over time, goal values as stars at the end.

    Args:
        ax: a matplotlib Axes.
        t: times (N,) [s].
        q: contact coordinates (N, 5) = (u_o, v_o, u_h, v_h, psi).
        q_goal: optional goal (5,), drawn at t[-1].
    """
    for i, (label, color) in enumerate(zip(COORDINATE_LABELS, COORDINATE_COLORS, strict=True)):
        ax.plot(t, q[:, i], color=color, label=label, linestyle="-" if i % 2 == 0 else "--")
        if q_goal is not None:
            ax.plot([t[-1]], [q_goal[i]], marker="*", markersize=12, color=color, linestyle="")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("contact coordinates")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def _set_equal_3d(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))


def PlotBodiesAndPaths(ax, pair, q: np.ndarray, *, num_poses: int = 4) -> None:
    """Fig 3.3(a) / 3.6: both bodies in the hand frame with the contact paths on each.

    The hand is drawn fixed; the object at `num_poses` times (t = 0, T/3, 2T/3, T for 4), its
    contact path U_o(t) drawn on it at the final time, the hand's path U_h(t) on the hand.

    Args:
        ax: a 3D matplotlib Axes.
        pair: the RollingPair.
        q: contact coordinates (N, 5).
        num_poses: how many object poses to draw.
    """
    hand_ranges = SurfaceSampleRanges(pair.hand, q[:, 2:4])
    _, _, hand_grid = SampleSurfaceMesh(
        pair.hand, u_range=hand_ranges[0], v_range=hand_ranges[1], num_u=30, num_v=40
    )
    ax.plot_surface(*hand_grid.transpose(2, 0, 1), color=HAND_COLOR, alpha=0.25, linewidth=0)
    p_hand_path = np.array([pair.contact_point_hand(qi) for qi in q])
    ax.plot(*p_hand_path.T, color=HAND_COLOR, linewidth=2.5, label="$U_h(t)$")

    obj_ranges = SurfaceSampleRanges(pair.object, q[:, 0:2])
    _, _, obj_grid = SampleSurfaceMesh(
        pair.object, u_range=obj_ranges[0], v_range=obj_ranges[1], num_u=20, num_v=30
    )
    indices = np.unique(np.linspace(0, q.shape[0] - 1, max(num_poses, 1)).round().astype(int))
    points = [hand_grid.reshape(-1, 3)]
    for k, i in enumerate(indices):
        X_HO = pair.object_pose(q[i])
        grid_H = obj_grid.reshape(-1, 3) @ X_HO.rotation().matrix().T + X_HO.translation()
        points.append(grid_H)
        alpha = 0.15 + 0.35 * (k + 1) / len(indices)
        ax.plot_surface(
            *grid_H.reshape(obj_grid.shape).transpose(2, 0, 1),
            color=OBJECT_COLOR,
            alpha=alpha,
            linewidth=0,
        )
    # U_o(t): the object's contact points, drawn on the object at the final time.
    X_HO_final = pair.object_pose(q[-1])
    p_obj_path_O = np.asarray(pair.object.position(q[:, 0], q[:, 1]), dtype=float).reshape(-1, 3)
    p_obj_path_H = p_obj_path_O @ X_HO_final.rotation().matrix().T + X_HO_final.translation()
    ax.plot(*p_obj_path_H.T, color=OBJECT_COLOR, linewidth=2.5, label="$U_o(t)$ at $t = T$")
    ax.scatter(*p_hand_path[0], color="k", marker="o", label="start")
    ax.scatter(*p_hand_path[-1], color="k", marker="*", s=80, label="end")
    _set_equal_3d(ax, np.vstack(points))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize="small")


def SaveTrajectoryFigure(
    filename: str | Path,
    pair,
    t: np.ndarray,
    q: np.ndarray,
    *,
    q_goal=None,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Writes a PNG with the 3D view (left) and the contact coordinates over time (right).

    Args:
        filename: the PNG to write.
        pair: the RollingPair.
        t: times (N,) [s].
        q: contact coordinates (N, 5).
        q_goal: optional goal (5,).
        title: figure title.
        dpi: resolution.

    Returns:
        The path written.
    """
    fig = Figure(figsize=(11, 4.6))
    FigureCanvasAgg(fig)
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    PlotBodiesAndPaths(ax3d, pair, np.asarray(q))
    ax = fig.add_subplot(1, 2, 2)
    PlotContactCoordinates(ax, np.asarray(t), np.asarray(q), q_goal=q_goal)
    return _save(fig, filename, title, dpi)


# At most about this many samples of a run are drawn in SaveDynamicTrajectoryFigure.
MAX_PLOTTED_SAMPLES = 4000
WRENCH_LABELS = (r"$\tau_x$", r"$\tau_y$", r"$\tau_z$", "$f_x$", "$f_y$", "$f_z$")


def _plot_surface_path(ax, surface, uv: np.ndarray, color: str, title: str) -> None:
    """One surface in its own body frame with the contact path (u(t), v(t)) drawn on it."""
    u_range, v_range = SurfaceSampleRanges(surface, uv)
    _, _, grid = SampleSurfaceMesh(surface, u_range=u_range, v_range=v_range, num_u=25, num_v=35)
    ax.plot_surface(*grid.transpose(2, 0, 1), color=color, alpha=0.2, linewidth=0)
    path = np.asarray(surface.position(uv[:, 0], uv[:, 1]), dtype=float).reshape(-1, 3)
    ax.plot(*path.T, color="k", linewidth=2.0)
    ax.scatter(*path[0], color="k", marker="o")
    ax.scatter(*path[-1], color="k", marker="*", s=80)
    _set_equal_3d(ax, np.vstack([grid.reshape(-1, 3), path]))
    ax.set_title(title, fontsize="medium")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def SaveDynamicTrajectoryFigure(
    filename: str | Path,
    pair,
    t: np.ndarray,
    q: np.ndarray,
    contact_point_space: np.ndarray,
    contact_wrench: np.ndarray | None = None,
    *,
    modes=None,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Writes a PNG of a dynamic run: the contact path on the object (in {o}), on the hand (in
    {h}) and in space (top view and height), and the contact wrench over time, the latter
    shaded by contact mode for a hybrid run.

    Args:
        filename: the PNG to write.
        pair: the RollingPair.
        t: times (N,) [s].
        q: contact coordinates (N, 5).
        contact_point_space: the contact point in the space frame (N, 3) [m].
        contact_wrench: optional (N, 6) wrench of the hand on the object in {c_h} [N m, N].
        modes: optional (N,) mode name per sample (a hybrid run): the paths are drawn where the
            object is in contact only, and the wrench panel is shaded by mode.
        title: figure title.
        dpi: resolution.

    Returns:
        The path written.
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    p = np.asarray(contact_point_space, dtype=float)
    # A long run logs tens of thousands of samples; a figure cannot show more than a few
    # thousand points (drawing 21768 cost 0.2 s more): every k-th sample and the last.
    keep = np.unique(np.r_[0 : len(t) : max(1, len(t) // MAX_PLOTTED_SAMPLES), len(t) - 1])
    t, q, p = t[keep], q[keep], p[keep]
    if contact_wrench is not None:
        contact_wrench = np.asarray(contact_wrench, dtype=float)[keep]
    if modes is not None:
        modes = np.asarray(modes, dtype=str)[keep]
    # In flight the contact coordinates are held, not a path: the paths show contact only.
    on_contact = np.ones(len(t), dtype=bool) if modes is None else modes != "flight"
    fig = Figure(figsize=(12, 8.5))
    FigureCanvasAgg(fig)
    _plot_surface_path(
        fig.add_subplot(2, 2, 1, projection="3d"),
        pair.object,
        q[on_contact, 0:2],
        OBJECT_COLOR,
        "contact path $U_o(t)$ on the object, in {o}",
    )
    _plot_surface_path(
        fig.add_subplot(2, 2, 2, projection="3d"),
        pair.hand,
        q[on_contact, 2:4],
        HAND_COLOR,
        "contact path $U_h(t)$ on the hand, in {h}",
    )
    ax = fig.add_subplot(2, 2, 3)
    scatter = ax.scatter(p[:, 0], p[:, 1], c=t, s=4, cmap="viridis")
    ax.plot(p[:, 0], p[:, 1], color="0.6", linewidth=0.6)
    ax.plot(*p[0, :2], "ko", label="start")
    ax.plot(*p[-1, :2], "k*", markersize=10, label="end")
    fig.colorbar(scatter, ax=ax, label="t [s]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("contact point in space (top view)", fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax = fig.add_subplot(2, 2, 4)
    if contact_wrench is not None:
        w = np.asarray(contact_wrench, dtype=float)
        for i, label in enumerate(WRENCH_LABELS):
            ax.plot(t, w[:, i], label=label, linestyle="--" if i < 3 else "-")
        ax.set_ylabel("contact wrench [N m, N] in {c_h}")
        ax.set_title("contact wrench of the hand on the object", fontsize="medium")
    else:
        ax.plot(t, p[:, 2], color="k", label="z")
        ax.set_ylabel("contact point height z [m]")
    if modes is not None:
        _shade_modes(ax, t, modes)
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", ncol=2)
    return _save(fig, filename, title, dpi)


def _shade_modes(ax, t: np.ndarray, modes: np.ndarray) -> None:
    """Shades ax by contact mode (one colour per mode name) and names each stretch."""
    names = list(dict.fromkeys(modes))
    colours = {name: f"C{i % 10}" for i, name in enumerate(names)}
    starts = np.r_[0, np.flatnonzero(modes[1:] != modes[:-1]) + 1]
    ends = np.r_[starts[1:], len(t) - 1]
    for a, b in zip(starts, ends, strict=True):
        ax.axvspan(t[a], t[b], color=colours[modes[a]], alpha=0.12, linewidth=0)
        ax.text(
            0.5 * (t[a] + t[b]),
            0.98,
            modes[a],
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize="x-small",
            rotation=90,
        )


def SaveStabilizationFigure(
    filename: str | Path,
    open_loop: tuple[np.ndarray, np.ndarray],
    closed_loop: tuple[np.ndarray, np.ndarray],
    *,
    labels=COORDINATE_LABELS,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Writes a Fig 3.9-style PNG: the error eps(q(t)) = q(t) - q_nom(t) per coordinate (left;
    closed loop solid, open loop dashed) and its norm (right, log scale), both runs.

    Args:
        filename: the PNG to write.
        open_loop, closed_loop: (t (N,) [s], error (N, n)) of each run (wrapped errors).
        labels: the n coordinate labels.
        title: figure title.
        dpi: resolution.

    Returns:
        The path written.
    """
    fig = Figure(figsize=(11, 4.4))
    FigureCanvasAgg(fig)
    ax_c, ax_n = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    colors = list(COORDINATE_COLORS) + [f"C{i}" for i in range(10)]
    for (t, e), style, run in ((closed_loop, "-", "closed"), (open_loop, "--", "open")):
        t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
        for i in range(e.shape[1]):
            label = f"{labels[i]} ({run})" if i < len(labels) else None
            ax_c.plot(t, e[:, i], style, color=colors[i % len(colors)], label=label)
        norm = np.linalg.norm(e, axis=1)
        ax_n.semilogy(t, np.maximum(norm, 1e-16), style, color="k" if run == "closed" else "0.5",
                      label=f"{run} loop: final {norm[-1]:.3g}")  # fmt: skip
    ax_c.set_xlabel("t [s]")
    ax_c.set_ylabel(r"$\epsilon(q(t))$ per coordinate [rad]")
    ax_c.set_title("per coordinate (solid: closed loop, dashed: open loop)", fontsize="medium")
    ax_c.grid(True, alpha=0.3)
    ax_c.legend(loc="best", fontsize="x-small", ncol=2)
    ax_n.set_xlabel("t [s]")
    ax_n.set_ylabel(r"$\|\epsilon(q(t))\|$")
    ax_n.set_title("total error", fontsize="medium")
    ax_n.grid(True, which="both", alpha=0.3)
    ax_n.legend(loc="best", fontsize="small")
    return _save(fig, filename, title, dpi)


def SaveDynamicPlanFigure(
    filename: str | Path,
    t: np.ndarray,
    states: np.ndarray,
    controls: np.ndarray,
    *,
    state_names=(),
    input_names=(),
    normal_force: np.ndarray | None = None,
    friction_ratio: np.ndarray | None = None,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Writes a PNG of a dynamic plan: the states over time (contact coordinates and the rest),
    the controls, and the wrench margins (normal force f_z, which must stay > 0, and the
    friction ratio |f_t| / (mu_s f_z), which must stay <= 1).

    Args:
        filename: the PNG to write.
        t: knot times (N,) [s].
        states: (N, n) the plan's states; state_names their names.
        controls: (N, m) the plan's controls; input_names their names.
        normal_force, friction_ratio: (N,) along the plan, if known.
        title: figure title.
        dpi: resolution.

    Returns:
        The path written.
    """
    t = np.asarray(t, dtype=float)
    x, u = np.asarray(states, dtype=float), np.asarray(controls, dtype=float)
    names = list(state_names) or [f"x{i}" for i in range(x.shape[1])]
    contact = [i for i, n in enumerate(names) if n in ("u_o", "v_o", "u_h", "v_h", "psi")]
    other = [i for i in range(x.shape[1]) if i not in contact]
    fig = Figure(figsize=(12, 8.0))
    FigureCanvasAgg(fig)
    for k, (indices, what) in enumerate(((contact, "contact coordinates q"), (other, "states"))):
        ax = fig.add_subplot(2, 2, k + 1)
        for i in indices:
            ax.plot(t, x[:, i], label=names[i])
        ax.set_xlabel("t [s]")
        ax.set_title(what, fontsize="medium")
        ax.grid(True, alpha=0.3)
        if indices:
            ax.legend(loc="best", fontsize="x-small", ncol=2)
    ax = fig.add_subplot(2, 2, 3)
    inputs = list(input_names) or [f"u{i}" for i in range(u.shape[1] if u.ndim == 2 else 0)]
    for i, name in enumerate(inputs[: u.shape[1] if u.ndim == 2 else 0]):
        ax.plot(t[: len(u)], u[:, i], label=name)
    ax.set_xlabel("t [s]")
    ax.set_title("controls (hand body acceleration)", fontsize="medium")
    ax.grid(True, alpha=0.3)
    if inputs:
        ax.legend(loc="best", fontsize="x-small", ncol=2)
    ax = fig.add_subplot(2, 2, 4)
    if normal_force is not None:
        ax.plot(t, np.asarray(normal_force, dtype=float), color="k", label="$f_z$ [N]")
        ax.axhline(0.0, color="k", linewidth=0.6)
        ax.set_ylabel("normal force $f_z$ [N]")
    if friction_ratio is not None:
        twin = ax.twinx()
        twin.plot(t, np.asarray(friction_ratio, dtype=float), color="tab:red",
                  label=r"$|f_t| / (\mu_s f_z)$")  # fmt: skip
        twin.axhline(1.0, color="tab:red", linewidth=0.6, linestyle="--")
        twin.set_ylabel(r"friction ratio $|f_t| / (\mu_s f_z)$", color="tab:red")
    ax.set_xlabel("t [s]")
    ax.set_title("wrench margins", fontsize="medium")
    ax.grid(True, alpha=0.3)
    return _save(fig, filename, title, dpi)


def _save(fig, filename: str | Path, title: str | None, dpi: int) -> Path:
    """Titles, lays out and writes a figure; returns the path."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(filename)
    fig.savefig(path, dpi=dpi)
    return path
