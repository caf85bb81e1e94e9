"""Surfaces with orthogonal charts and their exact local geometry."""

from rolling_drake.geometry.shapes import Ellipsoid, EllipticCylinder, Plane, Sphere, Torus
from rolling_drake.geometry.surface import LocalGeometry, Surface, wrap_angle

__all__ = [
    "Ellipsoid",
    "EllipticCylinder",
    "LocalGeometry",
    "Plane",
    "Sphere",
    "Surface",
    "Torus",
    "wrap_angle",
]
