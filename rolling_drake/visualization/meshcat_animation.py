"""A Meshcat animation of the two bodies rolling, exported as standalone HTML."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatAnimation, MeshcatParams, Rgba
from pydrake.math import RigidTransform

from rolling_drake.visualization.surface_mesh import SampleSurfaceMesh, SurfaceSampleRanges

OBJECT_RGBA = Rgba(0.12, 0.47, 0.71, 0.9)
HAND_RGBA = Rgba(0.84, 0.15, 0.16, 0.6)
ROOT = "/rolling"
MAX_FRAMES = 3000


class MeshcatUnavailableError(RuntimeError):
    """Meshcat could not start (e.g. DRAKE_ALLOW_NETWORK forbids it)."""


def StartMeshcat() -> Meshcat:
    """Starts an in-process Meshcat server on loopback, on a free port.

    Raises:
        MeshcatUnavailableError: Meshcat refused to start; the message says why.
    """
    # The server is used only to export HTML: keep its "listening at http://..." line, an
    # invitation to open a page nobody needs, off the console.
    logger = logging.getLogger("drake")
    previous = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", port=0))
    except RuntimeError as e:
        raise MeshcatUnavailableError(f"Meshcat could not start: {e}") from e
    finally:
        logger.setLevel(previous)


def _resample(t: np.ndarray, q: np.ndarray, fps: float) -> np.ndarray:
    """q at frame times 0, 1/fps, ..., T (linear interpolation of the logged samples)."""
    # Very long runs are shown faster than real time rather than with millions of frames.
    count = min(MAX_FRAMES, max(2, int(np.ceil((t[-1] - t[0]) * fps)) + 1))
    frame_t = np.linspace(t[0], t[-1], count)
    return np.stack([np.interp(frame_t, t, q[:, i]) for i in range(q.shape[1])], axis=1)


def ExportMeshcatAnimation(
    filename: str | Path,
    pair,
    t: np.ndarray,
    q: np.ndarray,
    *,
    fps: float = 30.0,
    meshcat: Meshcat | None = None,
) -> Path:
    """Animates the object rolling on the fixed hand and writes Meshcat's standalone HTML.

    The hand is at the identity (the Meshcat world is the hand frame); the object at
    X_HO(q(t)) at `fps` frames per second. Each surface is a triangle mesh sampled from its
    chart; the contact paths U_h(t) (on the hand) and U_o(t) (on the object, moving with it)
    are drawn as lines.

    Args:
        filename: the HTML file to write.
        pair: the RollingPair.
        t: times (N,) [s].
        q: contact coordinates (N, 5).
        fps: animation frames per second.
        meshcat: a Meshcat to draw into (default: StartMeshcat()).

    Returns:
        The path written.

    Raises:
        MeshcatUnavailableError: no Meshcat given and none could start.
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    meshcat = StartMeshcat() if meshcat is None else meshcat
    _draw_bodies(meshcat, pair, q)

    meshcat.SetTransform(f"{ROOT}/hand", RigidTransform())
    frames = _resample(t, q, fps)
    meshcat.SetTransform(f"{ROOT}/object", pair.object_pose(frames[0]))
    animation = MeshcatAnimation(frames_per_second=fps)
    for k, qk in enumerate(frames):
        animation.SetTransform(k, f"{ROOT}/object", pair.object_pose(qk))
    meshcat.SetAnimation(animation)
    path = Path(filename)
    path.write_text(meshcat.StaticHtml())
    return path


def _resample_poses(t: np.ndarray, poses, fps: float) -> list[RigidTransform]:
    """Poses at frame times 0, 1/fps, ..., T: the logged pose nearest before each frame time
    (the logs are dense, at least 100 Hz, so no rotation interpolation is needed)."""
    # Very long runs are shown faster than real time rather than with millions of frames.
    count = min(MAX_FRAMES, max(2, int(np.ceil((t[-1] - t[0]) * fps)) + 1))
    frame_t = np.linspace(t[0], t[-1], count)
    index = np.clip(np.searchsorted(t, frame_t, side="right") - 1, 0, len(poses) - 1)
    return [poses[i] for i in index]


def ExportDynamicMeshcatAnimation(
    filename: str | Path,
    pair,
    t: np.ndarray,
    q: np.ndarray,
    X_SO,
    X_SH,
    *,
    contact_point_space: np.ndarray | None = None,
    fps: float = 30.0,
    meshcat: Meshcat | None = None,
) -> Path:
    """Animates a dynamic run in the space frame (object and hand both moving) and writes
    Meshcat's standalone HTML.

    The hand surface is sampled around its contact path (an unbounded hand such as a plane is
    drawn as a finite patch around it); the object surface from its chart. The contact path on
    the hand moves with the hand; the contact point's path in space is drawn fixed.

    Args:
        filename: the HTML file to write.
        pair: the RollingPair.
        t: times (N,) [s].
        q: contact coordinates (N, 5).
        X_SO, X_SH: the object's and the hand's poses (N RigidTransforms each).
        contact_point_space: optional (N, 3) contact point in space [m].
        fps: animation frames per second.
        meshcat: a Meshcat to draw into (default: StartMeshcat()).

    Returns:
        The path written.

    Raises:
        MeshcatUnavailableError: no Meshcat given and none could start.
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    meshcat = StartMeshcat() if meshcat is None else meshcat
    _draw_bodies(meshcat, pair, q)
    if contact_point_space is not None:
        p = np.asarray(contact_point_space, dtype=float)
        meshcat.SetLine(f"{ROOT}/space_contact_path", p.T, 2.0, Rgba(0.1, 0.1, 0.1, 1.0))

    object_frames = _resample_poses(t, list(X_SO), fps)
    hand_frames = _resample_poses(t, list(X_SH), fps)
    meshcat.SetTransform(f"{ROOT}/object", object_frames[0])
    meshcat.SetTransform(f"{ROOT}/hand", hand_frames[0])
    animation = MeshcatAnimation(frames_per_second=fps)
    for k, (X_o, X_h) in enumerate(zip(object_frames, hand_frames, strict=True)):
        animation.SetTransform(k, f"{ROOT}/object", X_o)
        animation.SetTransform(k, f"{ROOT}/hand", X_h)
    meshcat.SetAnimation(animation)
    path = Path(filename)
    path.write_text(meshcat.StaticHtml())
    return path


def _draw_bodies(meshcat, pair, q: np.ndarray) -> None:
    """Both surfaces as meshes (sampled around the contact paths) with the paths on each."""
    meshcat.Delete(ROOT)
    hand_u, hand_v = SurfaceSampleRanges(pair.hand, q[:, 2:4])
    vertices, faces, _ = SampleSurfaceMesh(pair.hand, u_range=hand_u, v_range=hand_v)
    meshcat.SetTriangleMesh(f"{ROOT}/hand/surface", vertices.T, faces.T, HAND_RGBA)
    p_hand_path = np.array([pair.contact_point_hand(qi) for qi in q])
    meshcat.SetLine(f"{ROOT}/hand/contact_path", p_hand_path.T, 3.0, Rgba(0.5, 0.0, 0.0, 1.0))
    obj_u, obj_v = SurfaceSampleRanges(pair.object, q[:, 0:2])
    vertices, faces, _ = SampleSurfaceMesh(pair.object, u_range=obj_u, v_range=obj_v)
    meshcat.SetTriangleMesh(f"{ROOT}/object/surface", vertices.T, faces.T, OBJECT_RGBA)
    p_obj_path = np.asarray(pair.object.position(q[:, 0], q[:, 1]), dtype=float).reshape(-1, 3)
    meshcat.SetLine(f"{ROOT}/object/contact_path", p_obj_path.T, 3.0, Rgba(0.0, 0.0, 0.4, 1.0))
