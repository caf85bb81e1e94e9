"""The Meshcat animation of a block-to-ledge trial (RD-8): RD-6's arm and plate, the block
coloured by its contact mode, the ledge and the table frame T, through
`station_animation.ExportStationAnimation`."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform

from rolling_drake.errors import OptionsError, RollingDrakeError

BLOCK_DEPTH = 0.04  # [m] the block's drawn depth along z_T (the model is planar)
LEDGE_DEPTH = 0.08  # [m]
LEDGE_RGBA = Rgba(0.55, 0.45, 0.35, 1.0)
VIEW_FOV = math.radians(75.0)  # Meshcat's default vertical field of view


def _camera_pose(points) -> tuple[np.ndarray, np.ndarray]:
    """(eye, target) in T: looking down z_T at the middle of the points from far enough to
    frame them (a 4:3 window), tilted slightly so that y_T is up on the screen."""
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    centre, size = 0.5 * (lo + hi), hi - lo
    distance = 0.55 * max(size[1], size[0] / (4 / 3)) / math.tan(0.5 * VIEW_FOV)
    target = np.array([centre[0], centre[1], 0.0])
    return target + [0.0, -0.05 * distance, distance], target


def block_arm_angles(arm, x, elbow_sign: float = -1.0) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (N, 3) [rad] putting the hand at the trial's hand poses, by the arm's
    closed-form inverse kinematics (`planar_arm.joint_positions_from_hand_pose`), and a mask of
    the samples out of reach. For those the wrist point (L3 behind H along -y_H) is moved
    along its direction onto the reachable annulus |L1 - L2| <= |p_W| <= L1 + L2: the arm
    stretched toward the hand, link 3 at the hand's angle.

    Args:
        arm: the PlanarArm (`build_planar_arm`).
        x: (N, 12) block-task states; x[:, 0:3] the hand pose (x_m, y_m, theta_m) in T.
        elbow_sign: the IK branch (home has -1).
    """
    from rolling_drake.dynamics.planar_arm import joint_positions_from_hand_pose

    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] < 3:
        raise OptionsError("x", f"must be (N, 12) states, got shape {x.shape}")
    L1, L2, L3 = (float(v) for v in arm.params.link_lengths)
    inner, outer = abs(L1 - L2) * (1.0 + 1e-9), (L1 + L2) * (1.0 - 1e-9)
    q = np.empty((x.shape[0], 3))
    out = np.zeros(x.shape[0], dtype=bool)
    for k, (x_m, y_m, theta_m) in enumerate(x[:, 0:3]):
        try:
            q[k] = joint_positions_from_hand_pose(arm, (theta_m, x_m, y_m), elbow_sign)
            continue
        except RollingDrakeError:
            out[k] = True
        y_h = np.array([-np.sin(theta_m), np.cos(theta_m)])
        wrist = np.array([x_m, y_m]) - L3 * y_h
        r = float(np.linalg.norm(wrist))
        direction = wrist / r if r > 0.0 else np.array([1.0, 0.0])  # at the shoulder: any
        hand = direction * np.clip(r, inner, outer) + L3 * y_h
        q[k] = joint_positions_from_hand_pose(arm, (theta_m, *hand), elbow_sign)
    return q, out


def mode_description(mode: str) -> str:
    """What a block mode's name means ('face 0 flat on the plate, fixed', 'free flight')."""
    from rolling_drake.hybrid.block import BlockModel, parse_mode

    contact = parse_mode(mode)
    return "free flight" if contact.surface is None else BlockModel.describe(contact)


def _mode_text(modes, t) -> dict:
    """mode -> 'name: what it is, t = first-last s' for the legend."""
    spans: dict = {}
    for mode, time in zip(modes, t, strict=True):
        first, _ = spans.get(mode, (time, time))
        spans[mode] = (first, time)
    out = {}
    for mode, (first, last) in spans.items():
        out[mode] = f"{mode}: {mode_description(mode)}, t = {first:.2f}-{last:.2f} s"
    return out


def ExportBlockAnimation(
    filename,
    scenario,
    model,
    t,
    x,
    modes=None,
    *,
    q=None,
    title: str | None = "block to ledge",
    fps: float | None = None,
    meshcat=None,
):
    """Writes the standalone Meshcat HTML of a block trial: the plate at the logged hand
    pose, the links from q (else from `block_arm_angles`, the IK of the hand poses), the block
    (the model's size, BLOCK_DEPTH deep) at its logged pose in T, one colour per contact mode
    in `modes` with a legend, the ledge (the model's box: top, x extent, bottom) and the axes
    of T.

    Args:
        filename: the HTML file.
        scenario: the station scenario (the arm).
        model: the trial's BlockModel (its block size and ledge).
        t: (N,) [s]; x: (N, 12) states (hand pose, block pose (x_o, y_o, theta_o) in T, rates).
        modes: (N,) the truth's mode names, or None (one colour).
        q: (N, 3) joint angles [rad] if the log has them (or (N, 6) with the velocities).
        title: the legend's first line (the block and ledge sizes follow it).
        fps: frames per second; None: the log's rate, one frame per sample.
        meshcat: a Meshcat (default StartMeshcat()).

    Returns:
        The path written.

    Raises:
        OptionsError: arrays of the wrong shape.
        MeshcatUnavailableError: no Meshcat given and none could start.
    """
    from rolling_drake.dynamics.planar_arm import build_planar_arm
    from rolling_drake.visualization.station_animation import ExportStationAnimation

    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 12:
        raise OptionsError("x", f"must be (N, 12) block-task states, got shape {x.shape}")
    arm = build_planar_arm(scenario.station.arm)
    out = np.zeros(x.shape[0], dtype=bool)
    if q is None:
        q, out = block_arm_angles(arm, x)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[0] != x.shape[0] or q.shape[1] < 3:
        raise OptionsError("q", f"must be ({x.shape[0]}, 3) joint angles, got shape {q.shape}")
    q = q[:, :3]
    # The block's pose in T as the exporter's {s} pose: x_s = x_T - x_home, z_s = y_T - y_home,
    # the angle about y_s = -z_T.
    home = arm.home_hand_position
    poses = np.column_stack([x[:, 3] - home[0], x[:, 4] - home[1], -x[:, 5]])
    block = model.params.block
    ledge = model.params.ledge
    ledge_box = Box(ledge.x_max - ledge.x_min, ledge.top - ledge.bottom, LEDGE_DEPTH)
    X_TL = RigidTransform(
        [0.5 * (ledge.x_min + ledge.x_max), 0.5 * (ledge.top + ledge.bottom), 0.0]
    )
    points = np.vstack([x[:, 0:2], x[:, 3:5], [[0.0, 0.0]],
                        [[ledge.x_min, ledge.bottom], [ledge.x_max, ledge.top]]])  # fmt: skip
    legend = None if modes is None else _mode_text(list(modes), np.asarray(t, dtype=float))
    if title is not None:
        title = (f"{title}\nblock {1000 * block.width:.1f} x {1000 * block.height:.1f} mm; "
                 f"ledge top y_T = {ledge.top:.2f} m, x_T {ledge.x_min:.2f}-{ledge.x_max:.2f} m; "
                 "axes of T at the shoulder (x red, y green)")  # fmt: skip
        if out.any():
            times = np.asarray(t, dtype=float)[out]
            title += (f"\nthe hand is out of the arm's reach at {int(out.sum())} of {out.size} "
                      f"samples (t = {times[0]:.2f}-{times[-1]:.2f} s): the plate is drawn at the "
                      "hand, the links stretched toward it")  # fmt: skip
    return ExportStationAnimation(
        filename,
        scenario,
        t,
        q,
        object_poses=poses,
        hand_poses=x[:, [2, 0, 1]],
        object_shape=Box(block.width, block.height, BLOCK_DEPTH),
        object_labels=None if modes is None else list(modes),
        label_text=legend,
        scenery=[("ledge", ledge_box, X_TL, LEDGE_RGBA)],
        title=title,
        camera_pose=_camera_pose(points),
        fps=fps,
        meshcat=meshcat,
    )


__all__ = ["BLOCK_DEPTH", "ExportBlockAnimation", "block_arm_angles", "mode_description"]
