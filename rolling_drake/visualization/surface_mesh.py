"""Triangle meshes sampled from a surface chart, for plots and Meshcat."""

from __future__ import annotations

import math

import numpy as np

# Bounded coordinates (a sphere's u in (0, pi)) are sampled this fraction inside their range,
# away from the chart's singular boundary.
BOUNDARY_MARGIN = 1e-3


def _range_for(
    lo: float, hi: float, periodic: bool, path: np.ndarray | None, half_width: float
) -> tuple[float, float]:
    if periodic:
        return lo, hi
    if math.isfinite(lo) and math.isfinite(hi):
        inset = BOUNDARY_MARGIN * (hi - lo)
        return lo + inset, hi - inset
    # An unbounded coordinate (a plane, a cylinder's axis): a patch around the contact path.
    if path is None or path.size == 0:
        center_lo = center_hi = 0.0
    else:
        center_lo, center_hi = float(path.min()), float(path.max())
    pad = max(half_width, 0.5 * (center_hi - center_lo))
    lo_out = center_lo - pad if not math.isfinite(lo) else lo
    hi_out = center_hi + pad if not math.isfinite(hi) else hi
    return lo_out, hi_out


def SurfaceSampleRanges(
    surface, uv_path: np.ndarray | None = None, *, half_width: float = 1.5
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Finite (u, v) ranges to draw a surface over.

    Bounded ranges are kept (slightly inset from singular boundaries); an unbounded coordinate
    gets a patch around the contact path `uv_path` (N, 2), at least `half_width` each side.
    """
    u_path = None if uv_path is None else np.asarray(uv_path)[:, 0]
    v_path = None if uv_path is None else np.asarray(uv_path)[:, 1]
    return (
        _range_for(*surface.u_range, surface.u_periodic, u_path, half_width),
        _range_for(*surface.v_range, surface.v_periodic, v_path, half_width),
    )


def SampleSurfaceMesh(
    surface,
    *,
    u_range: tuple[float, float] | None = None,
    v_range: tuple[float, float] | None = None,
    num_u: int = 40,
    num_v: int = 60,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples `surface.position` on a num_u x num_v grid and triangulates it.

    Args:
        surface: a rolling_drake.geometry Surface.
        u_range, v_range: finite ranges (default: SurfaceSampleRanges(surface)).
        num_u, num_v: grid size.

    Returns:
        (vertices (N, 3) in the body frame, faces (M, 3) int32 vertex indices,
        grid (num_u, num_v, 3) of the same points for surface plots).
    """
    default_u, default_v = SurfaceSampleRanges(surface)
    u_range = default_u if u_range is None else u_range
    v_range = default_v if v_range is None else v_range
    u = np.linspace(u_range[0], u_range[1], num_u)
    v = np.linspace(v_range[0], v_range[1], num_v)
    U, V = np.meshgrid(u, v, indexing="ij")
    grid = np.asarray(surface.position(U, V), dtype=float).reshape(num_u, num_v, 3)
    vertices = grid.reshape(-1, 3)
    index = np.arange(num_u * num_v).reshape(num_u, num_v)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    faces = np.vstack([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)]).astype(np.int32)
    return vertices, faces, grid
