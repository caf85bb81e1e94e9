"""Contact coordinates q = (u_o, v_o, u_h, v_h, psi) from the poses of the two bodies.

The inverse of RollingPair.object_pose: given the object's and the hand's chart frames in a common
frame S, find the q with X_SH^-1 X_SO = X_HO(q) (CONVENTIONS.md: X_HO = X_{H C_h}(u_h)
X_{C_h C_o}(psi) X_{O C_o}(u_o)^-1).

Method. In {h}, with the measured X_HO = (R, p), the object's point and normal at (u_o, v_o) are
P_o = p + R f_o and N_o = R n_o. The four contact conditions on w = (u_o, v_o, u_h, v_h) are
    (P_o - f_h) . t1_h = 0, (P_o - f_h) . t2_h = 0     (the points coincide along the hand's plane)
    N_o . t1_h = 0,         N_o . t2_h = 0             (the normals are parallel)
with (t1_h, t2_h, n_h) the hand's Gauss frame at (u_h, v_h). They are solved by Newton's method
with forward-mode (AutoDiffXd) Jacobians of both charts and a backtracking line search. Then
  * N_o . n_h < 0 (opposed, not equal, normals) is checked,
  * psi follows in closed form from the tangent frames: R_{c_h c_o} = R_h^T R R_o has upper block
    [[cos psi, -sin psi], [-sin psi, -cos psi]] once the normals are opposed,
  * the gap (P_o - f_h) . n_h [m] is the one condition the poses may violate: > 0 the bodies are
    apart, < 0 they interpenetrate.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform

from rolling_drake.errors import ContactEstimationError, NonFiniteError, RollingDrakeError
from rolling_drake.kinematics import RollingPair

# Samples per coordinate of each chart for the default guess (q_guess=None).
GRID_SAMPLES = 24


class SeparatedBodiesError(ContactEstimationError):
    """The poses put the bodies apart by more than the gap tolerance."""


class InterpenetrationError(ContactEstimationError):
    """The poses put the bodies into each other by more than the gap tolerance."""


class ContactSolveError(ContactEstimationError):
    """Newton's method on the contact conditions did not converge (or found no opposed normals)."""


def contact_coordinates(
    pair: RollingPair,
    X_SO: RigidTransform,
    X_SH: RigidTransform,
    q_guess=None,
    *,
    gap_tolerance: float = 1e-3,
    tolerance: float = 1e-12,
    max_iterations: int = 50,
) -> tuple[np.ndarray, float]:
    """The contact coordinates q of two bodies from their chart frames' poses.

    Args:
        pair: the object and hand surfaces (any RollingPair).
        X_SO: pose of the object's chart frame {o} in a frame S.
        X_SH: pose of the hand's chart frame {h} in the same frame S.
        q_guess: a guess of q (5,); only its first four entries are used (psi is found in closed
            form). None: the closest points of two grids of GRID_SAMPLES^2 chart points, refined by
            the object's support point along the hand's normal (bounded coordinates are sampled
            over their range, unbounded ones over +-(|p_HO| + the object's radius), which covers
            the contact for charts in metres such as planes and cylinders).
        gap_tolerance: largest accepted |gap| [m] between the surfaces along the hand's normal
            (default 1 mm, about five standard deviations of the default 0.2 mm camera noise).
        tolerance: convergence threshold on the scaled contact conditions (points' tangential
            offset divided by the object's size, and the sines of the normals' misalignment).
        max_iterations: Newton iterations allowed.

    Returns:
        (q, residual): q (5,) with the periodic coordinates wrapped as pair.wrap wraps them, and
        residual [m], the distance between the measured object origin and the one that q places
        in contact (|gap| up to round-off; the orientations agree to round-off by construction).

    Raises:
        SeparatedBodiesError: gap > gap_tolerance. InterpenetrationError: gap < -gap_tolerance.
        ContactSolveError: no convergence in max_iterations, a step that cannot reduce the
            conditions, or parallel instead of opposed normals.
        ContactEstimationError: malformed arguments. NonFiniteError: NaN/inf in the poses or guess.
    """
    if not isinstance(pair, RollingPair):
        raise ContactEstimationError(
            f"contact_coordinates: pair must be a RollingPair, got {pair!r}"
        )
    for label, X in (("X_SO", X_SO), ("X_SH", X_SH)):
        if not isinstance(X, RigidTransform):
            raise ContactEstimationError(
                f"contact_coordinates: {label} must be a pydrake RigidTransform, "
                f"got {type(X).__name__}"
            )
    if not (math.isfinite(gap_tolerance) and gap_tolerance > 0):
        raise ContactEstimationError(
            f"contact_coordinates: gap_tolerance must be positive and finite, got {gap_tolerance!r}"
        )
    X_HO = X_SH.inverse() @ X_SO
    R, p = X_HO.rotation().matrix(), X_HO.translation()
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
        raise NonFiniteError("contact_coordinates: X_SO or X_SH is not finite")
    if q_guess is None:
        w0 = _grid_guess(pair, R, p)
    else:
        guess = np.asarray(q_guess, dtype=float).ravel()
        if guess.size != 5:
            raise ContactEstimationError(
                f"contact_coordinates: q_guess must have 5 entries, got {guess.size}"
            )
        if not np.all(np.isfinite(guess)):
            raise NonFiniteError(f"contact_coordinates: q_guess is not finite: {guess}")
        w0 = guess[:4]
    w = _newton(pair, R, p, w0, tolerance, max_iterations)
    p_o, R_o = pair.object.frame(w[0], w[1])
    p_h, R_h = pair.hand.frame(w[2], w[3])
    alignment = float((R @ R_o[:, 2]) @ R_h[:, 2])
    if not alignment < 0.0:
        raise ContactSolveError(
            f"contact_coordinates: the solve reached points whose normals are parallel, not "
            f"opposed (n_o . n_h = {alignment:.3g}); give a q_guess near the contact"
        )
    R_cc = R_h.T @ R @ R_o
    psi = math.atan2(-R_cc[1, 0], R_cc[0, 0])
    gap = float((p + R @ p_o - p_h) @ R_h[:, 2])
    if gap > gap_tolerance:
        raise SeparatedBodiesError(
            f"contact_coordinates: {pair} are apart by {gap:.4g} m along the hand's normal "
            f"(gap_tolerance {gap_tolerance:g} m)"
        )
    if gap < -gap_tolerance:
        raise InterpenetrationError(
            f"contact_coordinates: {pair} interpenetrate by {-gap:.4g} m along the hand's normal "
            f"(gap_tolerance {gap_tolerance:g} m)"
        )
    q = pair.wrap([*w, psi])
    residual = float(np.linalg.norm(pair.object_pose(q).translation() - p))
    return q, residual


def _conditions(pair: RollingPair, R: np.ndarray, p: np.ndarray, w) -> list:
    """The four contact conditions at w (scalar-generic: float or AutoDiffXd entries)."""
    p_o, R_o = pair.object.frame(w[0], w[1])
    p_h, R_h = pair.hand.frame(w[2], w[3])
    d = p + R @ p_o - p_h
    n_o = R @ R_o[:, 2]
    t1, t2 = R_h[:, 0], R_h[:, 1]
    return [d @ t1, d @ t2, n_o @ t1, n_o @ t2]


def _with_jacobian(pair, R, p, w) -> tuple[np.ndarray, np.ndarray]:
    w_ad = [AutoDiffXd(float(w[i]), np.eye(4)[i]) for i in range(4)]
    e = _conditions(pair, R, p, w_ad)
    return np.array([x.value() for x in e]), np.array([x.derivatives() for x in e])


def _merit(e: np.ndarray, length: float) -> float:
    return math.sqrt((e[0] / length) ** 2 + (e[1] / length) ** 2 + e[2] ** 2 + e[3] ** 2)


def _newton(pair, R, p, w0, tolerance: float, max_iterations: int) -> np.ndarray:
    w = np.array(w0, dtype=float)
    try:
        e, J = _with_jacobian(pair, R, p, w)
    except RollingDrakeError as err:
        raise ContactSolveError(
            f"contact_coordinates: the guess {list(w0)} is not usable: {err}"
        ) from err
    # Positions are compared in units of the object's size (its origin's distance to the contact).
    length = max(float(np.linalg.norm(pair.object.position(w[0], w[1]))), 1e-6)
    merit = _merit(e, length)
    for _ in range(max_iterations):
        if merit <= tolerance:
            return w
        step = np.linalg.lstsq(J, -e, rcond=None)[0]
        t = 1.0
        while t > 1e-6:
            trial = w + t * step
            try:
                e_new, J_new = _with_jacobian(pair, R, p, trial)
            except RollingDrakeError:  # a step past a bounded chart's edge or onto a pole
                t *= 0.5
                continue
            merit_new = _merit(e_new, length)
            if merit_new < (1.0 - 1e-4 * t) * merit:
                break
            t *= 0.5
        else:
            raise ContactSolveError(
                f"contact_coordinates: Newton's method on {pair} stalled at w = {w.tolist()} "
                f"(scaled contact conditions {merit:.3g}); give a q_guess near the contact"
            )
        w, e, J, merit = trial, e_new, J_new, merit_new
    if merit <= tolerance:
        return w
    raise ContactSolveError(
        f"contact_coordinates: Newton's method on {pair} did not converge in {max_iterations} "
        f"iterations (scaled contact conditions {merit:.3g} > tolerance {tolerance:g})"
    )


def _samples(surface, which: str, extent: float) -> np.ndarray:
    lo, hi = surface.u_range if which == "u" else surface.v_range
    periodic = surface.u_periodic if which == "u" else surface.v_periodic
    k = np.arange(GRID_SAMPLES)
    if periodic:
        return lo + 2.0 * math.pi * k / GRID_SAMPLES
    if math.isinf(lo) and math.isinf(hi):  # unbounded: +-extent about the chart's origin
        lo, hi = -extent, extent
    elif math.isinf(lo):
        lo = hi - 2.0 * extent
    elif math.isinf(hi):
        hi = lo + 2.0 * extent
    return lo + (hi - lo) * (k + 0.5) / GRID_SAMPLES


def _grid(surface, extent: float) -> tuple[np.ndarray, np.ndarray]:
    U, V = np.meshgrid(_samples(surface, "u", extent), _samples(surface, "v", extent))
    return U.ravel(), V.ravel()


def _grid_guess(pair: RollingPair, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Closest points of the two chart grids, then the object's support point along the hand's
    normal there and the hand's grid point nearest to it."""
    size = 1.0 + float(np.linalg.norm(p))
    uo, vo = _grid(pair.object, size)
    P_o = pair.object.position(uo, vo) @ R.T + p  # in {h}
    radius = float(np.max(np.linalg.norm(P_o - p, axis=1)))
    uh, vh = _grid(pair.hand, float(np.linalg.norm(p)) + radius)
    P_h = pair.hand.position(uh, vh)
    d2 = np.sum((P_o[:, None, :] - P_h[None, :, :]) ** 2, axis=-1)
    i, j = np.unravel_index(np.argmin(d2), d2.shape)
    n_h = pair.hand.local_geometry(uh[j], vh[j]).normal
    i = int(np.argmin(P_o @ n_h))  # the object's lowest point along the hand's normal
    j = int(np.argmin(np.sum((P_h - P_o[i]) ** 2, axis=-1)))
    return np.array([uo[i], vo[i], uh[j], vh[j]])
