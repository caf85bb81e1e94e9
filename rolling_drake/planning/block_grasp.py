"""Dynamic grasp (FF, a face fixed on the plate) as a per-mode plan (thesis Ch. 2.4.4, RD-8
item 4): the hand's trajectory by trapezoidal direct collocation, with the mode's domain (both
normal forces and the friction cone, with a margin) as constraints, ending at a given state
and input (e.g. the throw's release, where every force is zero).

The block moves with the plate: with d its centre in the plate frame (constant),
p_o'' = p_m'' + R_m (theta_m'' S d - theta_m'^2 d), theta_o'' = theta_m''. The contact force
on the block in the plate frame is F_p = m (R_m^T p_m'' + theta_m'' S d - theta_m'^2 d)
+ m g (sin theta_m, cos theta_m), the torque about the centre j theta_m''; with the face's
corners at (xi_a, 0), (xi_b, 0), xi_a < xi_b, the torques (xi - d_x) n + d_y t balance it:
  n_a = (j theta_m'' - d_y F_t - (xi_b - d_x) F_n) / (xi_a - xi_b),  n_b = F_n - n_a,
and the domain is n_a, n_b >= 0, mu F_n -+ F_t >= 0 (the same as the KKT's, tested).

`plan_grasp(..., trajectory_constraints=f)` lets a caller add constraints on the hand's knots
(e.g. RD-6's arm through its inverse dynamics:
`planning.block_arm_limits.arm_trajectory_constraints`),
given the input held over each knot interval (`control.block_plan.hand_hold_inputs`):
u_k = (v_{k+1} - v_k) / h, the input the plan is executed with.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
import pydrake.math as pm
from pydrake.solvers import MathematicalProgram, SnoptSolver, Solve, SolverOptions

from rolling_drake.hybrid.block import BlockError, BlockModel, parse_mode
from rolling_drake.planning.trapezoid import knot_constraints


def face_geometry(model: BlockModel, face: int, s: float):
    """(d, xi_a, xi_b): the block centre in the plate frame and the face's corners' locations
    along the plate, for face `face` flat with its first corner at s."""
    block = model.params.block
    length = block.width if face % 2 == 0 else block.height
    c, sn = math.cos(-face * math.pi / 2), math.sin(-face * math.pi / 2)
    r = model.corner_offsets[face]
    d = np.array([s - (c * r[0] - sn * r[1]), -(sn * r[0] + c * r[1])])
    return d, s, s + length


def grasp_forces(model: BlockModel, face: int, s: float, hand, u, m=pm):
    """(n_a, n_b, F_t, F_n) on the block in the plate frame, for the hand state
    (x_m, y_m, theta_m, rates) and input u (scalar-generic)."""
    d, xa, xb = face_geometry(model, face, s)
    tm, tmd, tmdd = hand[2], hand[5], u[2]
    c, sn = m.cos(tm), m.sin(tm)
    # R_m^T p_m'' and the plate-frame terms.
    ax = c * u[0] + sn * u[1]
    ay = -sn * u[0] + c * u[1]
    mass, g = model.mass, model.g
    F_t = mass * (ax - tmdd * d[1] - tmd**2 * d[0]) + mass * g * sn
    F_n = mass * (ay + tmdd * d[0] - tmd**2 * d[1]) + mass * g * c
    tau = model.inertia * tmdd
    n_a = (tau - d[1] * F_t - (xb - d[0]) * F_n) / (xa - xb)
    return n_a, F_n - n_a, F_t, F_n


def domain_conditions(model: BlockModel, face: int, s: float, X, U, gradient: bool = False):
    """(n_a, n_b, mu F_n - F_t, mu F_n + F_t) (K x 4) at hand states X (K x 6) and inputs U
    (K x 3), vectorized; with `gradient` also their derivatives (K x 4 x 9, w.r.t. (X_k, U_k)),
    exact: the conditions are linear in u and, at fixed u, in (sin, cos) theta_m and
    theta_m', theta_m'^2 (computed by central differences of step 1e-6, exact to rounding for
    the quadratic terms)."""
    mu = model.params.block.mu

    def values(Z):
        n_a, n_b, F_t, F_n = grasp_forces(model, face, s, Z[:, :6].T, Z[:, 6:9].T, np)
        return np.column_stack([n_a, n_b, mu * F_n - F_t, mu * F_n + F_t])

    Z = np.concatenate([np.asarray(X, dtype=float), np.asarray(U, dtype=float)], axis=1)
    if not gradient:
        return values(Z)
    K, eps = Z.shape[0], 1e-6
    offsets = np.vstack([np.zeros(9), eps * np.eye(9), -eps * np.eye(9)])
    F = values((Z[None, :, :] + offsets[:, None, :]).reshape(-1, 9)).reshape(19, K, 4)
    return F[0], (F[1:10] - F[10:19]).transpose(1, 2, 0) / (2 * eps)


@dc.dataclass(frozen=True)
class GraspPlan:
    """A dynamic-grasp plan: knot times, hand states (N x 6: q_m, q_m'), inputs (N x 3)."""

    face: int
    s: float
    times: np.ndarray
    hand: np.ndarray
    inputs: np.ndarray
    success: bool
    min_force_margin: float  # the smallest domain condition over the interior knots


def plan_grasp(
    model: BlockModel,
    x_start,
    x_end,
    u_end,
    *,
    face: int,
    duration: float = 0.6,
    knots: int = 31,
    force_margin: float | None = None,
    plate_angle_limit: float = 1.0,
    trajectory_constraints: Callable | None = None,
    optimality_tolerance: float = 1e-6,
    held_force_margin: float | None = None,
) -> GraspPlan:
    """The hand from x_start's hand state to x_end's (12-states in mode face `face` F, the
    block at the same place on the plate) ending with input u_end, the face staying fixed:
    interior knots keep n_a, n_b, mu F_n -+ F_t >= force_margin (default 0.1 m g).
    Cost: the integral of |u|^2 (theta_m'' scaled by 1/10). With held_force_margin [N] the
    same forces with the inputs held over each knot interval (u_k = (v_{k+1} - v_k)/h, what
    `control.block_plan.hand_hold_inputs` executes) are >= it at every knot but the last too.

    trajectory_constraints(prog, X, H), if given, is called once with the hand variables X
    (knots x 6) and the held inputs H (knots x 3 variables; the last row U's final input) to
    add constraints (module doc)."""
    mode = parse_mode(f"plate.face{face}.F")
    x_start, x_end = model.check_state(x_start, "x_start"), model.check_state(x_end, "x_end")
    u_end = model.check_input(u_end, "u_end")
    s0 = float(model.corner_terms("plate", mode.corners[0], x_start)[0][0])
    s1 = float(model.corner_terms("plate", mode.corners[0], x_end)[0][0])
    if abs(s0 - s1) > 1e-6:
        raise BlockError(f"x_end: the block must sit where it does in x_start (s {s0} vs {s1})")
    if force_margin is None:
        force_margin = 0.1 * model.mass * model.g
    mu = model.params.block.mu
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(knots, 6, "hand")
    U = prog.NewContinuousVariables(knots, 3, "u")
    h = duration / (knots - 1)
    for k in range(knots - 1):
        for i in range(3):
            # Trapezoids on q_m' and on u (the hand is a double integrator).
            dq = X[k + 1, i] - X[k, i] - 0.5 * h * (X[k, 3 + i] + X[k + 1, 3 + i])
            dv = X[k + 1, 3 + i] - X[k, 3 + i] - 0.5 * h * (U[k, i] + U[k + 1, i])
            prog.AddLinearEqualityConstraint(dq == 0)
            prog.AddLinearEqualityConstraint(dv == 0)
    hand0 = np.concatenate([x_start[0:3], x_start[6:9]])
    hand1 = np.concatenate([x_end[0:3], x_end[6:9]])
    prog.AddBoundingBoxConstraint(hand0, hand0, X[0])
    prog.AddBoundingBoxConstraint(hand1, hand1, X[-1])
    prog.AddBoundingBoxConstraint(u_end, u_end, U[-1])
    for k in range(knots):
        prog.AddBoundingBoxConstraint(-plate_angle_limit, plate_angle_limit, X[k, 2])
        prog.AddQuadraticCost(h * (U[k, 0] ** 2 + U[k, 1] ** 2 + 0.01 * U[k, 2] ** 2))
    # The domain at every knot but the last (the start too; the release's forces are zero by
    # design): one block-diagonal constraint, evaluated for all knots at once.
    fn, pattern = knot_constraints(
        lambda Xk, Uk, gradient: domain_conditions(model, face, s0, Xk, Uk, gradient),
        6, 3, knots - 1, 4,
    )  # fmt: skip
    binding = prog.AddConstraint(fn, np.full(4 * (knots - 1), force_margin),
                                 np.full(4 * (knots - 1), np.inf),
                                 np.concatenate([X[:-1].ravel(), U[:-1].ravel()]))  # fmt: skip
    binding.evaluator().SetGradientSparsityPattern(pattern)
    s = np.linspace(0, 1, knots)[:, None]
    guess = (1 - s) * hand0 + s * hand1
    prog.SetInitialGuess(X, guess)
    if trajectory_constraints is not None or held_force_margin is not None:
        # The held inputs as variables (linear equalities), so callers see plain variables.
        H = prog.NewContinuousVariables(knots - 1, 3, "held")
        for k in range(knots - 1):
            for i in range(3):
                prog.AddLinearEqualityConstraint(h * H[k, i] - X[k + 1, 3 + i] + X[k, 3 + i] == 0)
        prog.SetInitialGuess(H, np.diff(guess[:, 3:6], axis=0) / h)
        if held_force_margin is not None:
            held = prog.AddConstraint(fn, np.full(4 * (knots - 1), held_force_margin),
                                      np.full(4 * (knots - 1), np.inf),
                                      np.concatenate([X[:-1].ravel(), H.ravel()]))  # fmt: skip
            held.evaluator().SetGradientSparsityPattern(pattern)
        if trajectory_constraints is not None:
            trajectory_constraints(prog, X, np.vstack([H, U[-1:]]))
    prog.SetInitialGuess(U, np.zeros((knots, 3)))
    options = SolverOptions()
    # The domain and the limits are the constraints; the cost only picks among feasible
    # motions, so a looser optimality tolerance saves iterations.
    options.SetOption(SnoptSolver.id(), "Major optimality tolerance", optimality_tolerance)
    result = Solve(prog, solver_options=options)
    Xs, Us = result.GetSolution(X), result.GetSolution(U)
    margin = min(
        (min(v[0], v[1], mu * v[3] - v[2], mu * v[3] + v[2]) for v in
         (grasp_forces(model, face, s0, Xs[k], Us[k], math) for k in range(knots - 1))),
        default=0.0,
    )  # fmt: skip
    return GraspPlan(face, s0, np.linspace(0, duration, knots), Xs, Us,
                     bool(result.is_success()), float(margin))  # fmt: skip
