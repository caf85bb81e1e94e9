"""Built-in surfaces. All charts are orthogonal with outward normals (n = f_u x f_v / |.|)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rolling_drake.errors import ChartError
from rolling_drake.geometry.surface import Surface

_PI = math.pi


def _positive(name: str, **values: float) -> None:
    for key, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ChartError(f"{name}: {key} must be a positive finite number, got {value!r}")


def Sphere(
    radius: float, *, inward: bool = False, rotation_rpy: Sequence[float] | None = None
) -> Surface:
    """Sphere of `radius` (Eq 3.1): f = rho (sin u cos v, sin u sin v, cos u).

    u in (0, pi) is the colatitude (poles u = 0, pi are singular); v goes around.
    """
    _positive("Sphere", radius=radius)
    r = float(radius)

    def f(u, v):
        return np.array([r * np.sin(u) * np.cos(v), r * np.sin(u) * np.sin(v), r * np.cos(u)])

    return Surface(
        f, (0.0, _PI), (-_PI, _PI), name=f"Sphere({r:g})", inward=inward, rotation_rpy=rotation_rpy
    )


def Ellipsoid(
    a: float,
    b: float,
    c: float,
    *,
    inward: bool = False,
    rotation_rpy: Sequence[float] | None = None,
) -> Surface:
    """Ellipsoid (Eq 3.16): f = (a sin u cos v, b sin u sin v, c cos u).

    This chart is orthogonal only for a == b (an ellipsoid of revolution about its z axis); other
    semi-axes raise NonOrthogonalChartError. Poles u = 0, pi are singular; v goes around.
    """
    _positive("Ellipsoid", a=a, b=b, c=c)
    a, b, c = float(a), float(b), float(c)

    def f(u, v):
        return np.array([a * np.sin(u) * np.cos(v), b * np.sin(u) * np.sin(v), c * np.cos(u)])

    return Surface(
        f,
        (0.0, _PI),
        (-_PI, _PI),
        name=f"Ellipsoid({a:g}, {b:g}, {c:g})",
        inward=inward,
        rotation_rpy=rotation_rpy,
    )


def Plane(*, inward: bool = False, rotation_rpy: Sequence[float] | None = None) -> Surface:
    """The plane f = (u, v, 0) with normal +z (unbounded coordinates)."""

    def f(u, v):
        return np.array([u, v, 0.0 * u])

    return Surface(
        f,
        (-math.inf, math.inf),
        (-math.inf, math.inf),
        name="Plane",
        inward=inward,
        rotation_rpy=rotation_rpy,
    )


def Torus(
    R: float, r: float, *, inward: bool = False, rotation_rpy: Sequence[float] | None = None
) -> Surface:
    """Torus f = ((R + r cos v) cos u, (R + r cos v) sin u, r sin v), R > r > 0.

    u goes around the central (z) axis, v around the tube; both are periodic.
    """
    _positive("Torus", R=R, r=r)
    if not R > r:
        raise ChartError(f"Torus: needs R > r for a regular (ring) torus, got R={R}, r={r}")
    R, r = float(R), float(r)

    def f(u, v):
        rho = R + r * np.cos(v)
        return np.array([rho * np.cos(u), rho * np.sin(u), r * np.sin(v)])

    return Surface(
        f,
        (-_PI, _PI),
        (-_PI, _PI),
        name=f"Torus({R:g}, {r:g})",
        inward=inward,
        rotation_rpy=rotation_rpy,
    )


def EllipticCylinder(
    a: float, c: float, *, inward: bool = False, rotation_rpy: Sequence[float] | None = None
) -> Surface:
    """Elliptic cylinder f = (a sin u, v, c cos u): axis along y, u around the cross-section.

    No poles: u is periodic, v unbounded.
    """
    _positive("EllipticCylinder", a=a, c=c)
    a, c = float(a), float(c)

    def f(u, v):
        return np.array([a * np.sin(u), v, c * np.cos(u)])

    return Surface(
        f,
        (-_PI, _PI),
        (-math.inf, math.inf),
        name=f"EllipticCylinder({a:g}, {c:g})",
        inward=inward,
        rotation_rpy=rotation_rpy,
    )
