"""Planar contact coordinates (s_o, u_h) from the object's and the plate's planar poses.

The inverse of dynamics.planar_curve.object_pose_from_contact for the native planar model: an
ellipse x = a sin s_o, z = c cos s_o in {o} on the plate z_h = 0 (poses in the xz-plane of {s},
angles about y_s; the object's frame is R_SO = R_y(theta) Rot_x(pi), as in the model).

Method (closed form, no iteration). The object's angle relative to the plate, phi = theta - beta,
is a strictly increasing function of the contact parameter (dphi/ds_o = a c / g^2 > 0), so
s_o = phi^-1(theta - beta) exactly (EllipseCurve.parameter_from_angle). The object's centre in
{h} is then (u_h, 0) + d(s_o): its x_h coordinate gives u_h, and its z_h coordinate minus d_z is
the gap between the curve and the plate along the plate's normal, the one contact condition that
the poses can violate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.errors import ContactEstimationError, NonFiniteError
from rolling_drake.estimation.contact import InterpenetrationError, SeparatedBodiesError


def planar_contact_coordinates(
    curve: EllipseCurve | PlanarRollingModel,
    object_pose: Sequence[float],
    hand_pose: Sequence[float],
    *,
    gap_tolerance: float = 1e-3,
) -> tuple[np.ndarray, float]:
    """(s_o, u_h) of the native planar model from the two planar poses.

    Args:
        curve: the object's curve (or a PlanarRollingModel, whose curve is used).
        object_pose: (x, z, theta) of the object in {s} [m, m, rad], theta about y_s.
        hand_pose: (beta_sh, x_sh, z_sh) of the plate in {s} [rad, m, m].
        gap_tolerance: largest accepted |gap| [m] between the curve and the plate (default 1 mm,
            as contact_coordinates).

    Returns:
        (np.array([s_o, u_h]), residual): s_o continuous in theta - beta (s_o - (theta - beta) is
        in (-pi/2, pi/2): pass unwrapped angles for an unwrapped s_o), u_h [m] along x_h, and the
        residual [m], the distance between the given object centre and the one (s_o, u_h) places
        in contact (= |gap|: the angle is matched exactly).

    Raises:
        SeparatedBodiesError: gap > gap_tolerance. InterpenetrationError: gap < -gap_tolerance.
        ContactEstimationError: malformed arguments. NonFiniteError: NaN/inf in a pose.
    """
    if isinstance(curve, PlanarRollingModel):
        curve = curve.curve
    if not isinstance(curve, EllipseCurve):
        raise ContactEstimationError(
            f"planar_contact_coordinates: curve must be an EllipseCurve or PlanarRollingModel, "
            f"got {curve!r}"
        )
    if not (math.isfinite(gap_tolerance) and gap_tolerance > 0):
        raise ContactEstimationError(
            "planar_contact_coordinates: gap_tolerance must be positive and finite, "
            f"got {gap_tolerance!r}"
        )
    x, z, theta = _triple(object_pose, "object_pose")
    beta, xh, zh = _triple(hand_pose, "hand_pose")
    s_o = curve.parameter_from_angle(theta - beta)
    t = curve.terms(s_o, math)
    cb, sb = math.cos(beta), math.sin(beta)
    dx, dz = x - xh, z - zh
    rx, rz = cb * dx - sb * dz, sb * dx + cb * dz  # the centre in {h}: R_y(beta)^T (p_O - p_H)
    u_h = rx - t.offset_x
    gap = rz - t.offset_z
    if gap > gap_tolerance:
        raise SeparatedBodiesError(
            f"planar_contact_coordinates: the object is {gap:.4g} m above the plate "
            f"(gap_tolerance {gap_tolerance:g} m)"
        )
    if gap < -gap_tolerance:
        raise InterpenetrationError(
            f"planar_contact_coordinates: the object is {-gap:.4g} m into the plate "
            f"(gap_tolerance {gap_tolerance:g} m)"
        )
    return np.array([s_o, u_h]), abs(gap)


def _triple(values, name: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError) as err:
        raise ContactEstimationError(
            f"planar_contact_coordinates: {name} must be 3 numbers, got {values!r}"
        ) from err
    if arr.size != 3:
        raise ContactEstimationError(
            f"planar_contact_coordinates: {name} must have 3 entries, got {arr.size}"
        )
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"planar_contact_coordinates: {name} is not finite: {arr.tolist()}")
    return float(arr[0]), float(arr[1]), float(arr[2])
