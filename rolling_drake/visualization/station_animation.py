"""A Meshcat animation of the planar station (RD-6): the 3R arm, its plate and the object in
the table frame T (Meshcat's world; z out of the table), exported as standalone HTML.

The object is the scenario's ellipse unless another shape is given (the block of RD-8); fixed
scenery (the ledge) can be added, and per-sample labels (contact modes) colour the object, with
a legend of the colours written into the page."""

from __future__ import annotations

import html as html_text
import re
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Ellipsoid, MeshcatAnimation, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from rolling_drake.errors import OptionsError
from rolling_drake.visualization.meshcat_animation import MAX_FRAMES, StartMeshcat

ROOT = "/station"
LINK_RGBA = Rgba(0.35, 0.35, 0.38, 1.0)
PLATE_RGBA = Rgba(0.84, 0.15, 0.16, 0.9)
OBJECT_RGBA = Rgba(0.12, 0.47, 0.71, 0.95)
TABLE_RGBA = Rgba(0.85, 0.85, 0.8, 0.5)
# One colour per label, in order of first appearance (matplotlib's tab10, less the plate's red).
LABEL_RGBA = tuple(
    Rgba(r, g, b, 0.95)
    for r, g, b in (
        (0.12, 0.47, 0.71),
        (1.00, 0.50, 0.05),
        (0.17, 0.63, 0.17),
        (0.58, 0.40, 0.74),
        (0.55, 0.34, 0.29),
        (0.89, 0.47, 0.76),
        (0.50, 0.50, 0.50),
        (0.74, 0.74, 0.13),
        (0.09, 0.75, 0.81),
    )
)
LINK_WIDTH, DEPTH = 0.03, 0.02  # [m] the drawn links' width and the bodies' depth along z_T
TRIAD_LENGTH, TRIAD_WIDTH = 0.1, 0.004  # [m] the axes of T drawn at its origin (the shoulder)
TABLE_EXTENT = ((-0.3, 1.3), (-0.3, 0.9))  # [m] the drawn table's x_T and y_T range at least


def _pose(angle: float, x: float, y: float) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(angle), [x, y, 0.0])


def _frame_indices(t: np.ndarray, fps: float | None) -> tuple[np.ndarray, float]:
    """The logged sample each frame shows (the last at or before its time) and the frame rate:
    frames every 1/fps, or with fps None at the log's rate (1 / its median step), so that a
    uniformly sampled log gives one frame per sample. Very long runs are shown faster (at most
    MAX_FRAMES frames)."""
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
        raise OptionsError("t", "must be a non-empty 1-D array of finite times")
    if t.size > 1 and np.any(np.diff(t) < 0.0):
        raise OptionsError("t", "must be non-decreasing")
    if fps is None:
        steps = np.diff(t)
        steps = steps[steps > 0.0]
        if steps.size == 0:
            raise OptionsError("fps", "None needs at least two distinct logged times")
        step = float(np.median(steps))
        fps = 1.0 / step
        count = int(round((t[-1] - t[0]) / step)) + 1
    else:
        if not (np.isfinite(fps) and fps > 0.0):
            raise OptionsError("fps", f"must be a positive frame rate or None, got {fps!r}")
        step = 1.0 / fps
        count = max(2, int(np.ceil((t[-1] - t[0]) * fps)) + 1)
    count = min(MAX_FRAMES, count)
    frame_t = t[0] + (t[-1] - t[0]) * np.linspace(0.0, 1.0, count) if count > 1 else t[:1]
    # A frame time within a millionth of a step after a sample's shows that sample.
    index = np.searchsorted(t, frame_t + 1e-6 * step, side="right") - 1
    return np.clip(index, 0, len(t) - 1), float(fps)


def _label_paths(labels) -> dict:
    """label -> its Meshcat path under the object (a path-safe name, unique)."""
    paths = {}
    for label in dict.fromkeys(labels):
        name = re.sub(r"[^A-Za-z0-9_-]", "_", str(label)) or "label"
        while f"{ROOT}/object/{name}" in paths.values():
            name += "_"
        paths[label] = f"{ROOT}/object/{name}"
    return paths


def _legend_html(title, entries) -> str:
    """A fixed box with a title line and (colour, text) rows, over the Meshcat pane."""
    lines = title.splitlines() if title else []
    head = "".join(f"<div><b>{html_text.escape(line)}</b></div>" for line in lines)
    rows = head + "".join(
        f'<div><span style="display:inline-block;width:0.9em;height:0.9em;margin-right:0.4em;'
        f'background:rgb({255 * c.r():.0f},{255 * c.g():.0f},{255 * c.b():.0f})"></span>'
        f"{html_text.escape(text)}</div>"
        for c, text in entries
    )
    return (
        '<div id="rolling-drake-legend" style="position:fixed;left:0.5em;bottom:0.5em;'
        "padding:0.4em 0.6em;background:rgba(255,255,255,0.85);font:12px sans-serif;"
        f'z-index:10">{rows}</div>'
    )


def ExportStationAnimation(
    filename,
    scenario,
    t,
    arm_state,
    object_state=None,
    *,
    object_poses=None,
    hand_poses=None,
    object_shape=None,
    object_labels=None,
    label_text=None,
    scenery=(),
    title: str | None = None,
    camera_pose=None,
    fps: float | None = 30.0,
    meshcat=None,
) -> Path:
    """Animates a station run: the links as boxes from the joint angles, the plate across the
    end of link 3, the object at its pose and the axes of T (x red, y green, z blue) at the
    shoulder; writes Meshcat's standalone HTML.

    Args:
        filename: the HTML file to write.
        scenario: the station scenario (link lengths, plate, the ellipse's semi-axes).
        t: (N,) [s], non-decreasing; arm_state: (N, 3) joint angles [rad] (or (N, 6) with the
            velocities after them); object_state: (N, 10) the planar rolling states in {s}; or
            object_poses: (N, 3) the object's pose (x_s, z_s, theta) in {s}, for runs whose
            object also flies (a hybrid truth).
        hand_poses: (N, 3) the pose (phi, x, y) of H in T to draw the plate at (default: the
            joint angles' forward kinematics; given, for hand poses the arm cannot reach).
        object_shape: the object's Meshcat shape in its own frame (default the scenario's
            ellipse; a Box(w, h, depth) for a block).
        object_labels: (N,) per-sample labels (e.g. contact modes): one copy of the object per
            label, coloured from LABEL_RGBA, only the current sample's shown; a legend of the
            colours (label_text[label] if given, else the label) is written into the page.
        scenery: (name, shape, X_TS, Rgba) fixed bodies drawn in T (e.g. the ledge); the table
            is drawn large enough to hold them.
        title: the legend's first lines (newlines separate them).
        camera_pose: (eye, target) points in T for the viewer's camera (default Meshcat's).
        fps: frames per second, or None for the log's own rate (one frame per sample of a
            uniformly sampled log); each frame shows the last sample at or before its time.
            Very long runs are shown faster (at most MAX_FRAMES frames).
        meshcat: a Meshcat to draw into (default StartMeshcat()).

    Raises:
        ValueError: both or neither of object_state and object_poses.
        OptionsError: bad times, fps, or arrays of the wrong length.
        MeshcatUnavailableError: no Meshcat given and none could start.
    """
    if (object_state is None) == (object_poses is None):
        raise ValueError("ExportStationAnimation: give object_state or object_poses, not both")
    t = np.asarray(t, dtype=float)
    index, fps = _frame_indices(t, fps)
    arm_state = np.asarray(arm_state, dtype=float)
    if arm_state.ndim != 2 or arm_state.shape[0] != t.size or arm_state.shape[1] < 3:
        raise OptionsError("arm_state", f"must be ({t.size}, 3) or ({t.size}, 6)")
    objects = object_state if object_poses is None else object_poses
    if len(objects) != t.size:
        name = "object_state" if object_poses is None else "object_poses"
        raise OptionsError(name, f"must have {t.size} rows (one per time), got {len(objects)}")
    if hand_poses is not None:
        hand_poses = np.asarray(hand_poses, dtype=float)
        if hand_poses.shape != (t.size, 3):
            raise OptionsError("hand_poses", f"must be ({t.size}, 3), got shape {hand_poses.shape}")
    if object_labels is not None and len(object_labels) != t.size:
        raise OptionsError("object_labels", f"must have {t.size} entries, got {len(object_labels)}")
    arm = scenario.station.arm
    lengths = np.asarray(arm.link_lengths, dtype=float)
    model = None
    if object_shape is None or object_state is not None:
        from rolling_drake.scenarios.builders import make_planar_model

        model = make_planar_model(scenario)
    if object_shape is None:
        object_shape = Ellipsoid(model.curve.a, model.curve.c, DEPTH)

    meshcat = StartMeshcat() if meshcat is None else meshcat
    meshcat.Delete(ROOT)
    if camera_pose is not None:
        eye, target = (np.asarray(p, dtype=float) for p in camera_pose)
        meshcat.SetCameraPose(eye, target)
    _draw_table(meshcat, scenery)
    for i, length in enumerate(lengths):
        meshcat.SetObject(f"{ROOT}/link{i + 1}", Box(length, LINK_WIDTH, DEPTH), LINK_RGBA)
    meshcat.SetObject(
        f"{ROOT}/plate", Box(arm.plate_width, arm.plate_thickness, DEPTH * 1.5), PLATE_RGBA
    )
    for name, shape, X_TS, rgba in scenery:
        meshcat.SetObject(f"{ROOT}/scenery/{name}", shape, rgba)
        meshcat.SetTransform(f"{ROOT}/scenery/{name}", X_TS)
    paths = {}
    if object_labels is None:
        meshcat.SetObject(f"{ROOT}/object", object_shape, OBJECT_RGBA)
    else:
        paths = _label_paths(object_labels)
        for k, (label, path) in enumerate(paths.items()):
            meshcat.SetObject(path, object_shape, LABEL_RGBA[k % len(LABEL_RGBA)])
            meshcat.SetProperty(path, "visible", label == object_labels[0])

    q_home = np.asarray(arm.home_positions, dtype=float)
    home = np.sum(lengths[:, None] * _directions(q_home), axis=0)
    animation = MeshcatAnimation(frames_per_second=fps)
    shown = None
    for k, i in enumerate(index):
        q = arm_state[i, :3]
        angles = np.cumsum(q)
        ends = np.vstack([[0.0, 0.0], np.cumsum(lengths[:, None] * _directions(q), axis=0)])
        for j in range(len(lengths)):
            middle = 0.5 * (ends[j] + ends[j + 1])
            animation.SetTransform(k, f"{ROOT}/link{j + 1}", _pose(angles[j], *middle))
        # The plate's top surface is at H: its centre lies half a thickness back along y_H.
        phi, hand = angles[-1] - np.pi / 2, ends[-1]
        if hand_poses is not None:
            phi, hand = hand_poses[i, 0], hand_poses[i, 1:]
        y_h = np.array([-np.sin(phi), np.cos(phi)])
        plate = hand - 0.5 * arm.plate_thickness * y_h
        animation.SetTransform(k, f"{ROOT}/plate", _pose(phi, *plate))
        # The object's pose in {s} (x_s = x_T, z_s = y_T, about y_s = -z_T) moved to T.
        pose = model.object_pose_planar(objects[i]) if object_poses is None else objects[i]
        cx, cz, theta = (float(v) for v in pose)
        animation.SetTransform(k, f"{ROOT}/object", _pose(-theta, cx + home[0], cz + home[1]))
        if paths and object_labels[i] != shown:
            for label, path in paths.items():
                animation.SetProperty(k, path, "visible", label == object_labels[i])
            shown = object_labels[i]
    meshcat.SetAnimation(animation)
    page = meshcat.StaticHtml()
    entries = [(LABEL_RGBA[k % len(LABEL_RGBA)], (label_text or {}).get(label, str(label)))
               for k, label in enumerate(paths)]  # fmt: skip
    if (entries or title) and "</body>" in page:
        page = page.replace("</body>", _legend_html(title, entries) + "\n</body>", 1)
    path = Path(filename)
    path.write_text(page)
    return path


def _draw_table(meshcat, scenery) -> None:
    """The table (a thin slab under every body, holding the scenery) and the axes of T."""
    (x0, x1), (y0, y1) = TABLE_EXTENT
    for _, shape, X_TS, _ in scenery:
        if isinstance(shape, Box):
            half = np.abs(X_TS.rotation().matrix()[:2, :2]) @ (0.5 * shape.size()[:2])
            p = X_TS.translation()[:2]
            x0, x1 = min(x0, p[0] - half[0] - 0.05), max(x1, p[0] + half[0] + 0.05)
            y0, y1 = min(y0, p[1] - half[1] - 0.05), max(y1, p[1] + half[1] + 0.05)
    meshcat.SetObject(f"{ROOT}/table", Box(x1 - x0, y1 - y0, 0.002), TABLE_RGBA)
    meshcat.SetTransform(
        f"{ROOT}/table", RigidTransform([0.5 * (x0 + x1), 0.5 * (y0 + y1), -DEPTH])
    )
    for axis, rgba in enumerate(
        (Rgba(0.9, 0.1, 0.1, 1), Rgba(0.1, 0.7, 0.1, 1), Rgba(0.1, 0.1, 0.9, 1))
    ):
        size = np.full(3, TRIAD_WIDTH)
        size[axis] = TRIAD_LENGTH
        p = np.zeros(3)
        p[axis] = 0.5 * TRIAD_LENGTH
        name = f"{ROOT}/frame_T/{'xyz'[axis]}"
        meshcat.SetObject(name, Box(*size), rgba)
        meshcat.SetTransform(name, RigidTransform(p))


def _directions(q) -> np.ndarray:
    """(3, 2) unit vectors of the links for joint angles q (angles accumulate)."""
    angles = np.cumsum(np.asarray(q, dtype=float))
    return np.column_stack([np.cos(angles), np.sin(angles)])
