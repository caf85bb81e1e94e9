"""RD-6's planar 3R arm carrying the block task's hand (RD-8): the joint motion, torques and ledge
clearance of a planned hand trajectory, and the arm's limits as constraints for the plans.

The block model's hand pose (x_m, y_m, theta_m) is H's (phi, x, y) in the table frame T
(docs/station.md), its input u = (x_m'', y_m'', theta_m''). Along a hand trajectory the arm's
joints are q = IK(hand) (the home elbow branch, q2 < 0), v = J^-1 (theta_m', x_m', y_m'),
v' = J^-1 (a_T - J' v) and the torques of inverse dynamics
    tau = M v' + (C - tau_g) - J^T w_obj,
with w_obj the block's reaction wrench on the plate while grasped (face `face` fixed at s):
the forces n_a, n_b, F_t of `block_grasp.grasp_forces` on the block, negated, act at the
face's corners (xi_a, 0), (xi_b, 0) on the plate, so about H in T
    w_obj = (-(xi_a n_a + xi_b n_b), R(theta_m) (-F_t, -F_n)).
The check reuses RD-7's `planning.throw.arm_joint_motion` (closed-form inverse dynamics of
`dynamics.planar_arm.closed_form_arm_terms`); the collocation's constraints
(`arm_trajectory_constraints`) evaluate the same closed form, with the IK, on the hand's knot
variables.

`ArmBudget` states the share of the joint limits a plan may use (as RD-7's ThrowBudget) and the
margin from the straight elbow (the workspace's boundary, where J is singular).
`ledge_clearance` is the least distance of each link (shoulder-elbow, elbow-wrist, wrist-H)
and of the plate (H +- W/2 along x_H, thickness below H) from the ledge's box.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from rolling_drake.dynamics import planar_arm
from rolling_drake.hybrid.block import BlockError, BlockModel
from rolling_drake.hybrid.block_arm import wrench_in_hand_frame
from rolling_drake.planning.block_grasp import face_geometry, grasp_forces
from rolling_drake.planning.throw import arm_joint_motion
from rolling_drake.planning.trapezoid import knot_constraints

BODIES = ("link1", "link2", "link3", "plate")


@dc.dataclass(frozen=True)
class ArmBudget:
    """The share of RD-6's joint limits a block plan may use.

    Attributes:
        velocity_use, torque_use: |v_j| <= velocity_use v_max, |tau_j| <= torque_use tau_max.
        elbow_margin: q2 <= -elbow_margin [rad] (the home branch, away from the straight arm).
        position_margin: the joints stay this far inside the arm's position limits [rad].
    """

    velocity_use: float = 0.85
    torque_use: float = 0.8
    elbow_margin: float = 0.1
    position_margin: float = 0.05

    def validate(self) -> None:
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise BlockError(f"ArmBudget.{field.name}: must be > 0, got {value!r}")
        for name in ("velocity_use", "torque_use"):
            if getattr(self, name) > 1.0:
                raise BlockError(f"ArmBudget.{name}: must be <= 1, got {getattr(self, name)!r}")


def block_wrench_on_plate(model: BlockModel, face: int, s: float, hand, u, m=math):
    """The grasped block's wrench on the plate (tau_z about H, f_x, f_y) in T (module doc), for
    the hand state (q_m, q_m') and input u (scalar-generic: m = math or pydrake.math)."""
    _, xa, xb = face_geometry(model, face, s)
    n_a, n_b, F_t, F_n = grasp_forces(model, face, s, hand, u, m)
    c, sn = m.cos(hand[2]), m.sin(hand[2])
    return np.array([-(xa * n_a + xb * n_b), -c * F_t + sn * F_n, -sn * F_t - c * F_n])


@dc.dataclass(frozen=True)
class ArmMotion:
    """The arm along a hand trajectory (`arm_motion`).

    Attributes:
        q, v, tau: joint angles [rad], velocities [rad/s], torques [N m] (N x 3).
        reachable: IK exists on the home branch at each sample (N).
        clearance: each body's distance from the ledge box (N x 4, BODIES) [m].
        velocity_use, torque_use: max |v_j| / v_max and |tau_j| / tau_max over the samples
            (inf if a sample is out of reach).
    """

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    reachable: np.ndarray
    clearance: np.ndarray
    velocity_use: float
    torque_use: float

    @property
    def min_clearance(self) -> float:
        return float(np.min(self.clearance))

    def within(self, budget: ArmBudget | None = None) -> bool:
        """Every sample reachable, inside the budget's limit shares (to 1e-6) and clear of
        the ledge."""
        b = budget or ArmBudget()
        return bool(
            np.all(self.reachable)
            and self.velocity_use <= b.velocity_use + 1e-6
            and self.torque_use <= b.torque_use + 1e-6
            and self.min_clearance > 0.0
        )

    def summary(self) -> dict:
        return {
            "arm_max_torque": [float(t) for t in np.max(np.abs(self.tau), axis=0)],
            "arm_max_speed": [float(t) for t in np.max(np.abs(self.v), axis=0)],
            "arm_torque_use": self.torque_use,
            "arm_velocity_use": self.velocity_use,
            "ledge_clearance": {
                n: float(c) for n, c in zip(BODIES, self.clearance.min(0), strict=True)
            },  # fmt: skip
        }


def arm_motion(model: BlockModel, hand, inputs, *, face: int | None = None, s: float = 0.0):
    """The arm's ArmMotion along hand states (N x 6: q_m, q_m') and inputs (N x 3), the block
    grasped on `face` at s (its reaction included) or, face None, not touching the plate."""
    hand = np.atleast_2d(np.asarray(hand, dtype=float))
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    if hand.shape[1] != 6 or inputs.shape != (hand.shape[0], 3):
        raise BlockError(f"hand, inputs: expected N x 6 and N x 3, got {hand.shape}, "
                         f"{inputs.shape}")  # fmt: skip
    arm = planar_arm.build_planar_arm(model.params.arm)
    home = arm.home_hand_position
    pose_s, twist, accel, wrench = [], [], [], []
    for h, u in zip(hand, inputs, strict=True):
        phi = h[2]
        pose_s.append(planar_arm.s_pose_from_table((phi, h[0], h[1]), home))
        tw = planar_arm.body_twist_from_table_velocity(phi, (h[5], h[3], h[4]))
        twist.append(tw)
        accel.append(planar_arm.body_acceleration_from_table(phi, tw, (u[2], u[0], u[1])))
        w = np.zeros(3) if face is None else block_wrench_on_plate(model, face, s, h, u)
        wrench.append(wrench_in_hand_frame(phi, w))
    q, v, tau, reach = arm_joint_motion(arm, pose_s, twist, accel, wrench)
    p = model.params.arm
    v_use = float(np.max(np.abs(v) / np.asarray(p.velocity_limits)))
    t_use = float(np.max(np.abs(tau) / np.asarray(p.torque_limits)))
    if not np.all(reach):
        v_use = t_use = math.inf
    clearance = np.array([ledge_clearance(model, qk) for qk in q])
    return ArmMotion(q, v, tau, reach, clearance, v_use, t_use)


# ---- the ledge clearance ---------------------------------------------------------------------
def arm_segments(model: BlockModel, q) -> list:
    """The arm's bodies as 2-D segments in T: the three links (joint to joint, the last to H)
    and the plate's top line (H +- W/2 along x_H)."""
    L = model.params.arm.link_lengths
    theta = np.cumsum(q)
    pts = [np.zeros(2)]
    for k in range(3):
        pts.append(pts[-1] + L[k] * np.array([math.cos(theta[k]), math.sin(theta[k])]))
    phi = theta[2] - math.pi / 2
    half = 0.5 * model.params.arm.plate_width * np.array([math.cos(phi), math.sin(phi)])
    return [(pts[0], pts[1]), (pts[1], pts[2]), (pts[2], pts[3]), (pts[3] - half, pts[3] + half)]


def _point_box(p, lo, hi) -> float:
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return float(np.hypot(*d))


def _point_segment(p, a, b) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-300), 0.0, 1.0))
    return float(np.hypot(*(a + t * ab - p)))


def _segment_hits_box(a, b, lo, hi) -> bool:
    # Liang-Barsky: the segment's parameter interval inside the box's slabs.
    t0, t1 = 0.0, 1.0
    d = b - a
    for i in range(2):
        if abs(d[i]) < 1e-15:
            if a[i] < lo[i] or a[i] > hi[i]:
                return False
            continue
        ta, tb = (lo[i] - a[i]) / d[i], (hi[i] - a[i]) / d[i]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return t0 <= t1


def segment_box_distance(a, b, lo, hi) -> float:
    """The distance between the segment ab and the box [lo, hi] (0 if they meet): for disjoint
    convex polygons it is attained at a vertex of one against the other."""
    a, b, lo, hi = (np.asarray(v, dtype=float) for v in (a, b, lo, hi))
    if _segment_hits_box(a, b, lo, hi):
        return 0.0
    corners = [np.array([x, y]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
    return min(_point_box(a, lo, hi), _point_box(b, lo, hi),
               *(_point_segment(c, a, b) for c in corners))  # fmt: skip


def ledge_clearance(model: BlockModel, q) -> np.ndarray:
    """Each body's (BODIES) distance [m] from the ledge box at joint angles q; the plate's
    thickness (below its top line H) is subtracted."""
    ledge = model.params.ledge
    lo, hi = np.array([ledge.x_min, ledge.bottom]), np.array([ledge.x_max, ledge.top])
    out = np.array([segment_box_distance(a, b, lo, hi) for a, b in arm_segments(model, q)])
    out[3] -= model.params.arm.plate_thickness
    return out


# ---- the limits as constraints -----------------------------------------------------------------
def _clamp(x, lo: float, hi: float):
    # Scalar-generic (float or AutoDiffXd: the derivative is zero where clamped).
    if x < lo:
        return 0.0 * x + lo
    if x > hi:
        return 0.0 * x + hi
    return x


def _solve3(A, b):
    """A^-1 b for a 3x3 A (Cramer's rule: scalar-generic)."""
    A = np.asarray(A)
    det = A[0] @ np.cross(A[1], A[2])
    cols = []
    for i in range(3):
        Ai = A.copy()
        Ai[:, i] = b
        cols.append((Ai[0] @ np.cross(Ai[1], Ai[2])) / det)
    return np.array(cols)


def arm_knot_values(model: BlockModel, hand, accel, *, face: int | None, s: float = 0.0, m=math):
    """(c2, q (3), v (3), tau (3)) of the arm at a hand state (q_m, q_m') under the hand input
    `accel` (scalar-generic, m = math or pydrake.math): the home-branch IK (q2 = -acos c2, c2
    the elbow's cosine, clamped to [-1, 1]), v = J^-1 (theta_m', x_m', y_m'),
    v' = J^-1 (a_T - J'v), tau = M v' + bias - J^T w_obj with the block's reaction (face None:
    no block)."""
    p = model.params.arm
    L1, L2, L3 = (float(v) for v in p.link_lengths)
    x, y, phi = hand[0], hand[1], hand[2]
    wx, wy = x + L3 * m.sin(phi), y - L3 * m.cos(phi)
    c2 = (wx * wx + wy * wy - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    q2 = -m.acos(_clamp(c2, -1.0 + 1e-12, 1.0 - 1e-12))
    q1 = m.atan2(wy, wx) - m.atan2(L2 * m.sin(q2), L1 + L2 * m.cos(q2))
    q = [q1, q2, phi + math.pi / 2 - q1 - q2]
    J = planar_arm.closed_form_arm_terms(p, q, [0.0 * x] * 3, m).J
    v = _solve3(J, np.array([hand[5], hand[3], hand[4]]))
    terms = planar_arm.closed_form_arm_terms(p, q, list(v), m)
    vd = _solve3(terms.J, np.array([accel[2], accel[0], accel[1]]) - terms.Jdot_v)
    tau = terms.M @ vd + terms.bias
    if face is not None:
        tau = tau - terms.J.T @ block_wrench_on_plate(model, face, s, hand, accel, m)
    return np.array([c2, *q, *v, *tau])


def arm_value_bounds(model: BlockModel, budget: ArmBudget) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of `arm_knot_values` inside the budget: c2 <= cos(elbow_margin) (the wrist in
    the workspace, the elbow bent on the home branch), the joints inside their position limits
    less position_margin, |v_j| <= velocity_use v_max, |tau_j| <= torque_use tau_max."""
    p = model.params.arm
    lower = np.asarray(p.position_lower, dtype=float) + budget.position_margin
    upper = np.asarray(p.position_upper, dtype=float) - budget.position_margin
    vmax = budget.velocity_use * np.asarray(p.velocity_limits, dtype=float)
    tmax = budget.torque_use * np.asarray(p.torque_limits, dtype=float)
    lo = np.concatenate([[-1.0], lower, -vmax, -tmax])
    hi = np.concatenate([[math.cos(budget.elbow_margin)], upper, vmax, tmax])
    return lo, hi


def arm_knot_values_batch(model: BlockModel, Z, *, face: int | None, s: float = 0.0):
    """`arm_knot_values` (floats) of the rows (hand (6), input (3)) of Z (K x 9), vectorized:
    (K x 10)."""
    Z = np.asarray(Z, dtype=float)
    p = model.params.arm
    L1, L2, L3 = (float(v) for v in p.link_lengths)
    x, y, phi = Z[:, 0], Z[:, 1], Z[:, 2]
    wx, wy = x + L3 * np.sin(phi), y - L3 * np.cos(phi)
    c2 = (wx * wx + wy * wy - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    q2 = -np.arccos(np.clip(c2, -1.0 + 1e-12, 1.0 - 1e-12))
    q1 = np.arctan2(wy, wx) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    q = np.column_stack([q1, q2, phi + math.pi / 2 - q1 - q2])
    K = Z.shape[0]
    zero = np.zeros(K)
    J0 = planar_arm.closed_form_arm_terms(p, list(q.T), [zero] * 3, np).J
    J = planar_arm.stack_arm_terms(J0, (3, 3), K)
    v = np.linalg.solve(J, Z[:, [5, 3, 4], None])[:, :, 0]
    terms = planar_arm.closed_form_arm_terms(p, list(q.T), list(v.T), np)
    J = planar_arm.stack_arm_terms(terms.J, (3, 3), K)
    a = Z[:, [8, 6, 7]] - planar_arm.stack_arm_terms(terms.Jdot_v, (3,), K)
    vd = np.linalg.solve(J, a[:, :, None])[:, :, 0]
    tau = np.einsum("kij,kj->ki", planar_arm.stack_arm_terms(terms.M, (3, 3), K), vd)
    tau += planar_arm.stack_arm_terms(terms.bias, (3,), K)
    if face is not None:
        w = np.array(block_wrench_on_plate(model, face, s, Z[:, :6].T, Z[:, 6:9].T, np))
        tau -= np.einsum("kji,jk->ki", J, w)
    return np.column_stack([c2, q, v, tau])


ARM_CHUNK = 8  # knots per arm-constraint binding (its AutoDiffXd result is dense)
FD_STEP = 1e-6  # the central differences' step of the arm constraint's gradient


def arm_trajectory_constraints(model: BlockModel, budget: ArmBudget | None = None, *,
                               face: int, s: float):  # fmt: skip
    """A `block_grasp.plan_grasp` trajectory_constraints callable putting RD-6's arm into the
    grasp's collocation: at every knot `arm_knot_values` of the hand's state and held input
    (the IK on the home branch, the joint speeds and the inverse-dynamics torques with the
    block's reaction, face `face` at s) within `arm_value_bounds` of the budget. One
    block-diagonal constraint over all knots (`trapezoid.knot_constraints`), evaluated in
    floats in one batch (`arm_knot_values_batch`), the gradient by central differences
    (tested against AutoDiffXd through `arm_knot_values`)."""
    budget = budget or ArmBudget()
    budget.validate()
    lo1, hi1 = arm_value_bounds(model, budget)
    offsets = np.vstack([np.zeros(9), FD_STEP * np.eye(9), -FD_STEP * np.eye(9)])

    def evaluate(X, U, gradient):
        Z = np.concatenate([X, U], axis=1)
        n = Z.shape[0]
        if not gradient:
            return arm_knot_values_batch(model, Z, face=face, s=s)
        rows = (Z[None, :, :] + offsets[:, None, :]).reshape(-1, 9)
        F = arm_knot_values_batch(model, rows, face=face, s=s).reshape(19, n, 10)
        J = (F[1:10] - F[10:19]).transpose(1, 2, 0) / (2 * FD_STEP)  # (knots, values, vars)
        return F[0], J

    def add(prog, hand_vars, held_vars):
        # In chunks of ARM_CHUNK knots: each binding's AutoDiffXd result is dense.
        for a in range(0, len(hand_vars), ARM_CHUNK):
            X, U = (
                np.asarray(hand_vars[a : a + ARM_CHUNK]),
                np.asarray(held_vars[a : a + ARM_CHUNK]),
            )
            n = len(X)
            fn, pattern = knot_constraints(evaluate, 6, 3, n, 10)
            binding = prog.AddConstraint(fn, np.tile(lo1, n), np.tile(hi1, n),
                                         np.concatenate([X.ravel(), U.ravel()]),
                                         description="arm")  # fmt: skip
            binding.evaluator().SetGradientSparsityPattern(pattern)

    return add


def release_arm_margins(model: BlockModel, x, u, budget: ArmBudget, drop=None) -> np.ndarray:
    """Margins (>= 0 inside) of the arm at a release state x (12) with input u: the elbow's
    (cos(elbow_margin) - cos q2 >= 0 keeps the wrist inside the workspace), and per joint
    velocity_use v_max - |v_j| [rad/s] and (torque_use tau_max - |tau_j|) / 10 [N m / 10],
    the block's force zero (a release). Smooth outside the workspace (q2 clamped). With
    drop = (a, T), also the joint speeds after the hand drops away from the block for T [s]
    at a [m/s^2] along the plate's -normal on top of u (to first order: v + T v'), so the
    motion after the release has room under the limits."""
    p = model.params.arm
    L1, L2, L3 = p.link_lengths
    phi = x[2]
    wx, wy = x[0] + L3 * math.sin(phi), x[1] - L3 * math.cos(phi)
    c2 = (wx * wx + wy * wy - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    elbow = math.cos(budget.elbow_margin) - c2
    q2 = -math.acos(min(max(c2, -1.0), math.cos(budget.elbow_margin)))
    q1 = math.atan2(wy, wx) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    q = [q1, q2, phi + math.pi / 2 - q1 - q2]
    J = planar_arm.closed_form_arm_terms(p, q, [0.0] * 3).J
    v = np.linalg.solve(J, [x[8], x[6], x[7]])
    terms = planar_arm.closed_form_arm_terms(p, q, list(v))
    vd = np.linalg.solve(terms.J, np.array([u[2], u[0], u[1]]) - terms.Jdot_v)
    tau = terms.M @ vd + terms.bias
    vmax = budget.velocity_use * np.asarray(p.velocity_limits, dtype=float)
    tmax = budget.torque_use * np.asarray(p.torque_limits, dtype=float)
    out = [[elbow], vmax - np.abs(v), (tmax - np.abs(tau)) / 10.0]
    if drop is not None:
        a, T = drop
        u_drop = np.array([u[2], u[0] + a * math.sin(phi), u[1] - a * math.cos(phi)])
        vd_drop = np.linalg.solve(terms.J, u_drop - terms.Jdot_v)
        out.append(vmax - np.abs(v + T * vd_drop))
    return np.concatenate(out)


__all__ = [
    "BODIES",
    "ArmBudget",
    "ArmMotion",
    "arm_trajectory_constraints",
    "arm_knot_values",
    "arm_knot_values_batch",
    "arm_value_bounds",
    "arm_motion",
    "arm_segments",
    "block_wrench_on_plate",
    "ledge_clearance",
    "release_arm_margins",
    "segment_box_distance",
]
