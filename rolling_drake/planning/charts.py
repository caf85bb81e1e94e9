"""Second charts: planning near a sphere's poles in the same sphere's chart turned away.

The thesis's planner works in one chart per body and loses tasks near the poles u -> 0, pi of
the sphere/ellipsoid chart (v' grows as 1/sin u). A sphere has other charts of the same form:
the standard chart turned by a rotation R1 in the body frame (`Sphere(radius, rotation_rpy=...)`).
We choose R1 so that the new poles lie on the axis p_start x p_goal: start and goal contact
points then lie on the new equator, and so does the great circle between them. States map
between charts through the body-frame contact points and contact frames (the object's pose
X_HO is preserved exactly); controls rotate with the hand's contact frame.

Ellipsoids of revolution have no turned chart of the same family (turning the chart turns the
body): for them the hook reports False and the planner keeps the chart margin instead.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.geometry import Sphere
from rolling_drake.geometry.codegen import numpy_namespace
from rolling_drake.geometry.surface import Surface
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.idc import plan_idc
from rolling_drake.planning.resimulation import resimulate

_NUMPY = numpy_namespace()


def sphere_radius(surface: Surface) -> float | None:
    """The radius if `surface` is the library's sphere chart (any rotation/orientation)."""
    if surface.u_range != (0.0, math.pi) or not surface.v_periodic:
        return None
    u = np.array([0.4, 1.1, 1.9, 2.6])
    v = np.array([-2.5, -0.7, 0.9, 2.2])
    p = np.asarray(surface.position(u, v), dtype=float)
    r = np.linalg.norm(p, axis=1)
    if not np.allclose(r, r[0], rtol=1e-12):
        return None
    ref = _sphere(float(r[0]), surface.inward, surface.rotation_rpy)
    if not np.allclose(np.asarray(ref.position(u, v), dtype=float), p, atol=1e-12 * r[0]):
        return None
    return float(r[0])


def sphere_chart_inverse(surface: Surface, p) -> tuple[float, float]:
    """(u, v) of the body-frame point p on a sphere chart (see sphere_radius)."""
    x, y, z = surface.rotation.T @ np.asarray(p, dtype=float)
    rho = math.sqrt(x * x + y * y + z * z)
    u = math.acos(max(-1.0, min(1.0, z / rho)))
    v = math.atan2(y, x)
    return u, (-v if surface.inward else v)


def _turned_sphere(surface: Surface, p_a, p_b) -> Surface:
    """The same sphere with its chart turned so that p_a and p_b lie on its equator."""
    a = np.asarray(p_a, dtype=float) / np.linalg.norm(p_a)
    n = np.cross(a, np.asarray(p_b, dtype=float))
    if np.linalg.norm(n) < 1e-9:
        n = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    n /= np.linalg.norm(n)
    R1 = np.column_stack([a, np.cross(n, a), n])
    rpy = RollPitchYaw(RotationMatrix(R1)).vector()
    return _sphere(sphere_radius(surface), surface.inward, tuple(float(a) for a in rpy))


@functools.lru_cache(maxsize=16)
def _sphere(radius: float, inward: bool, rpy: tuple) -> Surface:
    """Sphere(radius, ...), built once per argument: a plan's second chart is asked for twice
    (needs_second_chart, then plan_in_second_chart) and a Surface differentiates its chart."""
    return Sphere(radius, inward=inward, rotation_rpy=rpy)


def _psi_of(M: np.ndarray) -> float:
    # R_cc(psi) = [[c, -s, 0], [-s, -c, 0], [0, 0, -1]].
    return math.atan2(-M[0, 1], M[0, 0])


def _R_cc(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [-s, -c, 0.0], [0.0, 0.0, -1.0]])


def _surface_point(src: Surface, dst: Surface, u, v):
    if src is dst:
        return u, v
    p, _ = src.frame(u, v, check_range=False)
    return sphere_chart_inverse(dst, p)


def map_state(pair_from: RollingPair, pair_to: RollingPair, q) -> np.ndarray:
    """q in pair_from's charts -> the same contact state in pair_to's charts (same surfaces,
    different sphere charts): contact points by the chart inverse, psi by preserving the
    relative rotation R_HO = R_h R_cc(psi) R_o^T."""
    q = np.asarray(q, dtype=float)
    uo, vo = _surface_point(pair_from.object, pair_to.object, q[0], q[1])
    uh, vh = _surface_point(pair_from.hand, pair_to.hand, q[2], q[3])
    _, R_h = pair_from.hand.frame(q[2], q[3], check_range=False)
    _, R_o = pair_from.object.frame(q[0], q[1], check_range=False)
    _, R_h2 = pair_to.hand.frame(uh, vh, check_range=False)
    _, R_o2 = pair_to.object.frame(uo, vo, check_range=False)
    M = R_h2.T @ R_h @ _R_cc(q[4]) @ R_o.T @ R_o2
    return np.array([uo, vo, uh, vh, _psi_of(M)])


def _frames(surface: Surface, u, v) -> tuple[np.ndarray, np.ndarray]:
    """Surface.frame at N points at once: (p (N, 3), R (N, 3, 3)), body frame."""
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    vals = np.broadcast_arrays(*surface.chart_vectors(u, v, _NUMPY), u)[:-1]
    p, x, y, c = (np.stack(vals[i : i + 3], axis=-1) for i in (0, 3, 6, 9))
    R = np.stack([e / np.linalg.norm(e, axis=-1, keepdims=True) for e in (x, y, c)], axis=-1)
    if surface.R0 is not None:
        return p @ surface.R0.T, surface.R0 @ R
    return p, R


def _surface_points(src: Surface, dst: Surface, u, v):
    """_surface_point at N points (sphere_chart_inverse of the body-frame contact points)."""
    if src is dst:
        return np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    p = _frames(src, u, v)[0] @ dst.rotation  # rows R0^T p
    rho = np.linalg.norm(p, axis=-1)
    u2 = np.arccos(np.clip(p[:, 2] / rho, -1.0, 1.0))
    v2 = np.arctan2(p[:, 1], p[:, 0])
    return u2, (-v2 if dst.inward else v2)


def map_states(pair_from: RollingPair, pair_to: RollingPair, Q) -> np.ndarray:
    """map_state at N states at once: Q (N, 5) -> (N, 5)."""
    Q = np.asarray(Q, dtype=float).reshape(-1, 5)
    uo, vo = _surface_points(pair_from.object, pair_to.object, Q[:, 0], Q[:, 1])
    uh, vh = _surface_points(pair_from.hand, pair_to.hand, Q[:, 2], Q[:, 3])
    R_h = _frames(pair_from.hand, Q[:, 2], Q[:, 3])[1]
    R_o = _frames(pair_from.object, Q[:, 0], Q[:, 1])[1]
    R_h2 = _frames(pair_to.hand, uh, vh)[1]
    R_o2 = _frames(pair_to.object, uo, vo)[1]
    c, s = np.cos(Q[:, 4]), np.sin(Q[:, 4])
    R_cc = np.zeros((len(Q), 3, 3))
    R_cc[:, 0, 0], R_cc[:, 0, 1], R_cc[:, 1, 0], R_cc[:, 1, 1] = c, -s, -s, -c
    R_cc[:, 2, 2] = -1.0
    T = np.swapaxes
    M = T(R_h2, 1, 2) @ R_h @ R_cc @ T(R_o, 1, 2) @ R_o2
    return np.column_stack([uo, vo, uh, vh, np.arctan2(-M[:, 0, 1], M[:, 0, 0])])


def map_controls_batch(pair_from: RollingPair, pair_to: RollingPair, Q_from, W) -> np.ndarray:
    """map_controls at N states at once: Q_from (N, 5), W (N, 2) -> (N, 2)."""
    Q_from = np.asarray(Q_from, dtype=float).reshape(-1, 5)
    Q_to = map_states(pair_from, pair_to, Q_from)
    R_h = _frames(pair_from.hand, Q_from[:, 2], Q_from[:, 3])[1]
    R_h2 = _frames(pair_to.hand, Q_to[:, 2], Q_to[:, 3])[1]
    W = np.asarray(W, dtype=float).reshape(-1, 2)
    w3 = np.column_stack([W, np.zeros(len(W))])
    return np.einsum("nji,njk,nk->ni", R_h2, R_h, w3)[:, :2]


def map_controls(pair_from: RollingPair, pair_to: RollingPair, q_from, omega) -> np.ndarray:
    """Omega (in pair_from's {c_h} at q_from) expressed in pair_to's {c_h} at the same state."""
    q_to = map_state(pair_from, pair_to, q_from)
    _, R_h = pair_from.hand.frame(q_from[2], q_from[3], check_range=False)
    _, R_h2 = pair_to.hand.frame(q_to[2], q_to[3], check_range=False)
    w = R_h2.T @ R_h @ np.array([omega[0], omega[1], 0.0])
    return w[:2]


def _near_pole(surface: Surface, u_values, distance: float) -> bool:
    return any(min(u, math.pi - u) < distance for u in u_values)


def second_chart_pair(pair: RollingPair, q_start, q_goal, distance: float) -> RollingPair | None:
    """The pair with each sphere whose start or goal contact lies within `distance` of a pole
    re-charted (poles away from the motion); None when no sphere needs it."""
    surfaces = []
    changed = False
    for surface, i in ((pair.object, 0), (pair.hand, 2)):
        if sphere_radius(surface) is not None and _near_pole(
            surface, (q_start[i], q_goal[i]), distance
        ):
            p_a, _ = surface.frame(q_start[i], q_start[i + 1], check_range=False)
            p_b, _ = surface.frame(q_goal[i], q_goal[i + 1], check_range=False)
            surfaces.append(_turned_sphere(surface, p_a, p_b))
            changed = True
        else:
            surfaces.append(surface)
    return RollingPair(object=surfaces[0], hand=surfaces[1]) if changed else None


def error_gain(pair_to: RollingPair, fn, q, step: float = 1e-6) -> float:
    """||d fn / dq||_2 at q, fn mapping a state to a state of pair_to: how much a small error of
    q grows through fn (a tolerance scale, by central differences; not a solver input)."""
    q = np.asarray(q, dtype=float)
    J = np.empty((5, 5))
    for i in range(5):
        dq = np.zeros(5)
        dq[i] = step
        J[:, i] = pair_to.coordinate_error(fn(q + dq), fn(q - dq)) / (2.0 * step)
    return float(np.linalg.norm(J, 2))


def chart_error_gain(pair_from: RollingPair, pair_to: RollingPair, q, step: float = 1e-6) -> float:
    """||d map_state / dq||_2 at q: how much a small error of q in pair_from's charts grows in
    pair_to's."""
    return error_gain(pair_to, lambda x: map_state(pair_from, pair_to, x), q, step)


def needs_second_chart(pair, q_start, q_goal, options) -> bool:
    """Whether plan_kinematic_problem should plan in a second chart."""
    return second_chart_pair(pair, q_start, q_goal, options.pole_distance) is not None


# Control samples per segment of a second-chart plan's omega_trajectory in the original chart.
DENSE_CONTROL_SAMPLES = 8


def _dense_controls(pair2, pair, q0, plan, options):
    """(t, Omega) in pair's {c_h}, DENSE_CONTROL_SAMPLES per segment: the controls are linear in
    the second chart's frame, and the frame change near the pole turns fast, so mapping only the
    knots would not reproduce the motion in the original chart."""
    n = DENSE_CONTROL_SAMPLES + 1
    _, (t_dense, q_dense) = resimulate(
        pair2, q0, plan.t, plan.omega, rtol=options.fine_rtol, samples=n
    )
    keep = np.ones(len(t_dense), dtype=bool)
    keep[n::n] = False  # each segment's first sample repeats the previous segment's last
    t_dense, q_dense = t_dense[keep], q_dense[keep]
    w2 = np.column_stack([np.interp(t_dense, plan.t, plan.omega[:, i]) for i in range(2)])
    return t_dense, map_controls_batch(pair2, pair, q_dense, w2)


def plan_in_second_chart(pair, q_start, q_goal, duration, options, report):
    """Plans in the second chart and maps the trajectory back to the pair's charts."""
    pair2 = second_chart_pair(pair, q_start, q_goal, options.pole_distance)
    qs2, qg2 = map_state(pair, pair2, q_start), map_state(pair, pair2, q_goal)
    # The goal error is judged in the original chart, where a goal near a pole amplifies it
    # (v' ~ 1/sin u): plan to the tolerance that maps back within eta.
    gain = chart_error_gain(pair2, pair, qg2)
    inner = dc.replace(options, goal_tolerance=options.goal_tolerance / max(1.0, gain))
    result = plan_idc(pair2, qs2, qg2, duration, inner, report, eta=options.goal_tolerance)
    back = lambda Q: pair.wrap(map_states(pair2, pair, Q))  # noqa: E731
    if len(result.t):
        t_dense, omega_dense = _dense_controls(pair2, pair, qs2, result, options)
        result.omega = map_controls_batch(pair2, pair, result.q, result.omega)
        result.q = back(result.q)
        if len(result.q_fine):
            result.q_fine = back(result.q_fine)
            # The goal error in the original chart's coordinates.
            result.final_error = float(
                np.linalg.norm(pair.coordinate_error(result.q_fine[-1], q_goal))
            )
            result.success = result.final_error <= options.goal_tolerance
            if result.status in ("converged", "tolerance_not_met"):
                # Judged in the original chart (the second chart's tolerance is only a means).
                result.status = "converged" if result.success else "tolerance_not_met"
            else:
                result.success = False
            result.message += (
                f"; planned in a second chart to {inner.goal_tolerance:.3g} (error gain "
                f"{gain:.3g} near the pole), goal error in the original chart "
                f"{result.final_error:.3g} {'<=' if result.success else '>'} "
                f"{options.goal_tolerance:g}"
            )
        result.q_trajectory = PiecewisePolynomial.FirstOrderHold(result.t, result.q.T)
        result.omega_trajectory = PiecewisePolynomial.FirstOrderHold(t_dense, omega_dense.T)
    for stage in (result.initial_guess, result.first_iteration):
        if stage is not None:
            stage.omega = map_controls_batch(pair2, pair, stage.q, stage.omega)
            stage.q = back(stage.q)
    result.chart = (
        f"second chart: object {pair2.object!r}, hand {pair2.hand!r} (planned there, mapped back)"
    )
    result.q_start, result.q_goal = list(map(float, q_start)), list(map(float, q_goal))
    return result
