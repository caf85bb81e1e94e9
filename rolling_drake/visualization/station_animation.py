"""A Meshcat animation of the planar station (RD-6): the 3R arm, its plate and the ellipse in
the table frame T (Meshcat's world; z out of the table), exported as standalone HTML."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Ellipsoid, MeshcatAnimation, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from rolling_drake.visualization.meshcat_animation import MAX_FRAMES, StartMeshcat

ROOT = "/station"
LINK_RGBA = Rgba(0.35, 0.35, 0.38, 1.0)
PLATE_RGBA = Rgba(0.84, 0.15, 0.16, 0.9)
OBJECT_RGBA = Rgba(0.12, 0.47, 0.71, 0.95)
TABLE_RGBA = Rgba(0.85, 0.85, 0.8, 0.5)
LINK_WIDTH, DEPTH = 0.03, 0.02  # [m] the drawn links' width and the bodies' depth along z_T


def _pose(angle: float, x: float, y: float) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(angle), [x, y, 0.0])


def ExportStationAnimation(
    filename,
    scenario,
    t,
    arm_state,
    object_state=None,
    *,
    object_poses=None,
    fps: float = 30.0,
    meshcat=None,
) -> Path:
    """Animates a station run: the links as boxes from the joint angles, the plate across the
    end of link 3 and the ellipse at its pose; writes Meshcat's standalone HTML.

    Args:
        filename: the HTML file to write.
        scenario: the station scenario (link lengths, plate, the ellipse's semi-axes).
        t: (N,) [s]; arm_state: (N, 6) joint angles and velocities; object_state: (N, 10) the
            planar rolling states in {s}; or object_poses: (N, 3) the ellipse's pose
            (x_s, z_s, theta) in {s}, for runs whose object also flies (a hybrid truth).
        fps: frames per second (very long runs are shown faster, at most MAX_FRAMES frames).
        meshcat: a Meshcat to draw into (default StartMeshcat()).

    Raises:
        MeshcatUnavailableError: no Meshcat given and none could start.
    """
    from rolling_drake.scenarios.builders import make_planar_model

    if (object_state is None) == (object_poses is None):
        raise ValueError("ExportStationAnimation: give object_state or object_poses, not both")
    t = np.asarray(t, dtype=float)
    arm = scenario.station.arm
    lengths = np.asarray(arm.link_lengths, dtype=float)
    model = make_planar_model(scenario)
    a, c = model.curve.a, model.curve.c
    meshcat = StartMeshcat() if meshcat is None else meshcat
    meshcat.Delete(ROOT)
    meshcat.SetObject(f"{ROOT}/table", Box(1.6, 1.2, 0.002), TABLE_RGBA)
    meshcat.SetTransform(f"{ROOT}/table", RigidTransform([0.5, 0.3, -DEPTH]))
    for i, length in enumerate(lengths):
        meshcat.SetObject(f"{ROOT}/link{i + 1}", Box(length, LINK_WIDTH, DEPTH), LINK_RGBA)
    meshcat.SetObject(
        f"{ROOT}/plate", Box(arm.plate_width, arm.plate_thickness, DEPTH * 1.5), PLATE_RGBA
    )
    meshcat.SetObject(f"{ROOT}/object", Ellipsoid(a, c, DEPTH), OBJECT_RGBA)

    count = min(MAX_FRAMES, max(2, int(np.ceil((t[-1] - t[0]) * fps)) + 1))
    frame_t = np.linspace(t[0], t[-1], count)
    index = np.clip(np.searchsorted(t, frame_t, side="right") - 1, 0, len(t) - 1)
    q_home = np.asarray(arm.home_positions, dtype=float)
    home = np.sum(lengths[:, None] * _directions(q_home), axis=0)
    animation = MeshcatAnimation(frames_per_second=fps)
    for k, i in enumerate(index):
        q = np.asarray(arm_state[i, :3], dtype=float)
        angles = np.cumsum(q)
        ends = np.vstack([[0.0, 0.0], np.cumsum(lengths[:, None] * _directions(q), axis=0)])
        for j in range(len(lengths)):
            middle = 0.5 * (ends[j] + ends[j + 1])
            animation.SetTransform(k, f"{ROOT}/link{j + 1}", _pose(angles[j], *middle))
        # The plate's top surface is at H: its centre lies half a thickness back along y_H.
        phi = angles[-1] - np.pi / 2
        y_h = np.array([-np.sin(phi), np.cos(phi)])
        plate = ends[-1] - 0.5 * arm.plate_thickness * y_h
        animation.SetTransform(k, f"{ROOT}/plate", _pose(phi, *plate))
        # The object's pose in {s} (x_s = x_T, z_s = y_T, about y_s = -z_T) moved to T.
        pose = (
            model.object_pose_planar(object_state[i]) if object_poses is None else object_poses[i]
        )
        cx, cz, theta = (float(v) for v in pose)
        animation.SetTransform(k, f"{ROOT}/object", _pose(-theta, cx + home[0], cz + home[1]))
    meshcat.SetAnimation(animation)
    path = Path(filename)
    path.write_text(meshcat.StaticHtml())
    return path


def _directions(q) -> np.ndarray:
    """(3, 2) unit vectors of the links for joint angles q (angles accumulate)."""
    angles = np.cumsum(np.asarray(q, dtype=float))
    return np.column_stack([np.cos(angles), np.sin(angles)])
