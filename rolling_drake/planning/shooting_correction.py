"""Shooting correction of a collocation plan's controls (beyond the thesis's iDC).

The iDC of thesis Ch. 3.6 doubles N until the fine re-simulation of the solved piecewise-linear
controls meets eta: it waits out the collocation's discretization error, and most of its time
goes into the solves at large N. A plan at moderate N already steers close to the goal; here
its knot controls are refined on the fine re-simulation itself, by Gauss-Newton SQP steps on

    min  J(Omega) = Eq 3.7 at the fine trajectory's knots   s.t.   e(Omega) = q(T) - q_goal = 0

(single shooting over the same knot controls): each step solves the equality-constrained QP of
J's Gauss-Newton model with the linearized goal constraint, is capped at TRUST_RADIUS per knot
control, and is accepted by an l1 merit (J + nu |e|_1, nu above the QP's multipliers) with step
halving. Near the goal, where J's decrease is within the sensitivities' error, a step on e alone
(the smallest change of sum_k Omega_k^T R Omega_k that cancels e to first order) is tried. Controls
at their limit that a step would push beyond are held (a small active set).

The sensitivities Z_k = d q_k / d Omega are exact for a trapezoidal recursion run on the fine
re-simulation's dense samples (SUBSTEPS in all, Omega linear between knots): they approximate
the fine simulation's own to O((T / SUBSTEPS)^2). Every accepted step is judged by a new fine
re-simulation (error and cost), so that approximation only affects how fast the steps converge,
never what is accepted. Z_N W Z_N^T is the plan's discrete controllability Gramian: the
correction exists exactly where the plan is controllable (3.7).
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.collocation import CollocationProblem, collocation_cost
from rolling_drake.planning.forward_mode import first_order_jacobian_batch
from rolling_drake.planning.resimulation import resimulate

# Substeps of the whole plan at which the sensitivities are linearized (h / substep small
# enough for ~2 % accuracy on 3.8.1, see tests/test_shooting_correction.py).
SUBSTEPS = 800


def dense_samples(segments: int) -> int:
    """Re-simulation samples per segment (end points included) for SUBSTEPS in all."""
    return 1 + max(4, -(-SUBSTEPS // segments))


# Step lengths tried in turn (the acceptance test is the caller's).
STEP_LENGTHS = tuple(0.5**i for i in range(7))
# Largest change of a knot control per step [rad/s].
TRUST_RADIUS = 2.0
# The steps stop once the goal is met and a step changed the cost by less than this (relative).
COST_SETTLED = 1e-4


@dc.dataclass
class ShootingCorrection:
    """The outcome of correct_controls.

    Attributes:
        omega: the corrected knot controls (K, 2) (the input controls when no step was accepted).
        q_fine: their fine re-simulation at the knots (K, 5).
        error_before, error_after: the fine goal error of the input and the returned controls.
        steps: accepted Gauss-Newton steps.
        converged: error_after <= the requested tolerance.
        seconds: wall time.
        reason: why the correction stopped short of the tolerance ("" when it converged).
    """

    omega: np.ndarray
    q_fine: np.ndarray
    error_before: float
    error_after: float
    steps: int
    converged: bool
    seconds: float
    reason: str = ""


def _jacobians(pair: RollingPair, Q: np.ndarray, W: np.ndarray) -> np.ndarray:
    """d q'/d (q, Omega) (M, 5, 7) at the states Q with controls W."""
    compiled = compiled_first_order(pair)
    if compiled is not None:
        return compiled.jacobian_batch(Q, W)[1]
    return first_order_jacobian_batch(pair, Q, W)[1]


def knot_sensitivities(pair: RollingPair, t_knots, omega, q_dense: np.ndarray) -> np.ndarray:
    """Z (K, 5, K, 2): Z[k, :, j, :] = d q_k / d Omega_j of the trapezoidal recursion on the
    dense samples (Omega linear between knots).

    Args:
        t_knots: (K,) knot times; omega: (K, 2) knot controls.
        q_dense: (K - 1, samples, 5) states at `samples` equally spaced points of each segment
            (end points included), as resimulate(..., samples=samples) returns them.
    """
    t_knots = np.asarray(t_knots, dtype=float)
    omega = np.asarray(omega, dtype=float)
    K = len(t_knots)
    sub = q_dense.shape[1] - 1
    # The dense points in time order without the repeated segment ends.
    points = np.concatenate([q_dense[:, :-1].reshape(-1, 5), q_dense[-1:, -1]])
    s = np.concatenate([np.tile(np.arange(sub) / sub, K - 1), [1.0]])
    seg = np.concatenate([np.repeat(np.arange(K - 1), sub), [K - 2]])
    W = (1.0 - s)[:, None] * omega[seg] + s[:, None] * omega[seg + 1]
    J = _jacobians(pair, points, W)
    A, B = J[:, :, :5], J[:, :, 5:]
    dt = np.repeat(np.diff(t_knots) / sub, sub)[:, None, None]
    eye = np.eye(5)
    M_inv = np.linalg.inv(eye - 0.5 * dt * A[1:])
    C = M_inv @ (eye + 0.5 * dt * A[:-1])  # dq_{i+1} = C_i dq_i + D_i (B_i dW_i + B_{i+1} dW_{i+1})
    DB0 = (0.5 * dt * M_inv) @ B[:-1]
    DB1 = (0.5 * dt * M_inv) @ B[1:]
    # Per segment k (batched over segments): the substeps' product Phi_k and the injections G0_k,
    # G1_k into the knots' controls Omega_k, Omega_{k+1} (weights 1 - s and s of each point).
    n_seg = K - 1
    C, DB0, DB1 = (X.reshape(n_seg, sub, 5, -1) for X in (C, DB0, DB1))
    weight = np.arange(sub + 1) / sub
    Phi = np.broadcast_to(eye, (n_seg, 5, 5))
    G0 = G1 = np.zeros((n_seg, 5, 2))
    for i in range(sub):
        Phi = C[:, i] @ Phi
        G0 = C[:, i] @ G0 + (1.0 - weight[i]) * DB0[:, i] + (1.0 - weight[i + 1]) * DB1[:, i]
        G1 = C[:, i] @ G1 + weight[i] * DB0[:, i] + weight[i + 1] * DB1[:, i]
    Z = np.zeros((K, 5, K, 2))
    for k in range(n_seg):
        Z[k + 1] = np.tensordot(Phi[k], Z[k], axes=1)
        Z[k + 1, :, k] += G0[k]
        Z[k + 1, :, k + 1] += G1[k]
    return Z


def bounded_step(hessian, gradient, Z_T, e, omega, limit, fixed, rounds: int = 4):
    """(d, multipliers) of min g^T d + d^T H d / 2 subject to Z_T d = -e, with the `fixed`
    controls (mask) held, and those at their limit held there when the step would push them
    beyond (a small active set).

    Args:
        hessian, gradient: H (2K, 2K) and g (2K) of the Gauss-Newton model of the cost in the
            knot controls (flattened (K, 2)).
        Z_T: d q(T) / d controls (5, 2K); e: the goal error q(T) - q_goal (5).
        omega: the current controls (2K) [rad/s]; limit: the control limit [rad/s].
        fixed: mask (2K) of controls that must not change.
        rounds: active-set rounds at most.

    Raises:
        numpy.linalg.LinAlgError: the KKT system is singular (Z_T rank-deficient on the free
            controls).
    """
    at_limit = np.abs(omega) >= limit * (1.0 - 1e-9)
    held = np.array(fixed, dtype=bool)
    for _ in range(rounds):
        free = ~held
        n = int(free.sum())
        kkt = np.zeros((n + 5, n + 5))
        kkt[:n, :n] = hessian[np.ix_(free, free)]
        kkt[:n, n:] = Z_T[:, free].T
        kkt[n:, :n] = Z_T[:, free]
        solution = np.linalg.solve(kkt, -np.concatenate([gradient[free], e]))
        d = np.zeros(len(omega))
        d[free] = solution[:n]
        outward = at_limit & free & (d * np.sign(omega) > 0)
        if not outward.any():
            break
        held |= outward
    return d, solution[n:]


def _gauss_newton_model(p: CollocationProblem, Z, r, omega, e, h):
    """(gradient, Gauss-Newton Hessian) of the Eq 3.7 cost over the knot controls, with Z
    (K, 5, 2K) the knot sensitivities, r (K, 5) the knots' deviation from q_des and e the goal
    error (the terminal term's residual)."""
    K = len(r)
    R_knots = np.tile(p.R, K)
    Z_flat = Z.reshape(5 * K, 2 * K)
    Z_T = Z[-1]
    gradient = h * (Z_flat.T @ (p.Q * r).ravel()) + h * R_knots * omega.ravel()
    gradient += Z_T.T @ (p.P1 * e)
    Z_Q = Z_flat * np.tile(np.sqrt(p.Q), K)[:, None]
    hessian = h * (Z_Q.T @ Z_Q) + np.diag(h * R_knots) + Z_T.T @ (p.P1[:, None] * Z_T)
    return gradient, hessian


def _line_search(simulate, omega, direction, limit, accept):
    """(controls, simulate's result) of the first step length accepted, or (omega, None)."""
    for alpha in STEP_LENGTHS:
        trial_omega = np.clip(omega + alpha * direction, -limit, limit)
        trial = simulate(trial_omega)
        if trial is not None and accept(trial):
            return trial_omega, trial
    return omega, None


def correct_controls(
    problem: CollocationProblem,
    t_knots,
    omega,
    *,
    tolerance: float,
    rtol: float = 1e-10,
    max_steps: int = 8,
    state_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> ShootingCorrection:
    """Gauss-Newton SQP steps on the knot controls (see the module docstring) until the fine
    re-simulated goal error is within `tolerance` and the Eq 3.7 cost has settled.

    state_bounds: (lower, upper) (5,) that the whole fine trajectory of a step must keep (the
    collocation bounds only its knots); None: only the chart itself. Never raises for a
    trajectory that leaves the chart or these bounds: such a step is shortened, and the result
    says why the correction stopped."""
    start = time.perf_counter()
    p = problem
    pair = p.pair
    t_knots = np.asarray(t_knots, dtype=float)
    omega = np.array(omega, dtype=float)
    K = len(t_knots)
    samples = dense_samples(K - 1)
    h = p.duration / (K - 1)
    q_des = np.linspace(0.0, 1.0, K)[:, None] * (p.q_goal - p.q_start) + p.q_start
    R_knots = np.tile(p.R, K)
    limit = p.control_limit
    fixed = np.zeros((K, 2), dtype=bool)
    fixed[0], fixed[-1] = p.omega_start is not None, p.omega_end is not None
    fixed = fixed.ravel()

    def simulate(controls):
        """(q at the knots, dense samples, goal error vector, Eq 3.7 cost), or None outside
        the chart or the planner's bounds."""
        try:
            q_knots, (_, dense) = resimulate(
                pair, p.q_start, t_knots, controls, rtol=rtol, samples=samples
            )
        except RollingDrakeError:
            return None
        if np.any(dense < lower) or np.any(dense > upper):
            return None
        error = pair.coordinate_error(q_knots[-1], p.q_goal)
        dense = dense.reshape(K - 1, samples, 5)
        return q_knots, dense, error, collocation_cost(p, q_knots, controls)

    unbounded = (np.full(5, -np.inf), np.full(5, np.inf))
    lower, upper = unbounded if state_bounds is None else state_bounds
    current = simulate(omega)
    if current is None:
        return ShootingCorrection(
            omega, np.zeros((0, 5)), np.inf, np.inf, 0, False, time.perf_counter() - start,
            "the plan's re-simulation leaves the chart or the state bounds",
        )  # fmt: skip
    error_before = float(np.linalg.norm(current[2]))
    steps, reason = 0, ""
    while True:
        q_knots, dense, e, cost = current
        error = float(np.linalg.norm(e))
        if steps == max_steps:
            reason = "" if error <= tolerance else f"{max_steps} steps reached"
            break
        Z = knot_sensitivities(pair, t_knots, omega, dense).reshape(K, 5, 2 * K)
        gradient, hessian = _gauss_newton_model(p, Z, q_knots - q_des, omega, e, h)
        try:
            direction, multiplier = bounded_step(
                hessian, gradient, Z[-1], e, omega.ravel(), limit, fixed
            )
        except np.linalg.LinAlgError:
            reason = "the plan's goal sensitivity is singular (not controllable along it)"
            break
        direction = direction.reshape(K, 2)
        # A trust region: the Gauss-Newton model of the cost holds only for small changes.
        direction *= min(1.0, TRUST_RADIUS / max(np.abs(direction).max(), 1e-300))
        # An l1 merit: the cost plus a penalty on the goal error above the multipliers.
        penalty = 2.0 * np.max(np.abs(multiplier)) + 1.0
        merit = cost + penalty * np.sum(np.abs(e))

        def lower_merit(trial, penalty=penalty, merit=merit):
            return trial[3] + penalty * np.sum(np.abs(trial[2])) < merit

        trial_omega, trial = _line_search(simulate, omega, direction, limit, lower_merit)
        if trial is None and error > tolerance:
            # Near the goal the cost's decrease is within the sensitivities' error: a step on
            # the goal error alone (the smallest weighted control change cancelling it).
            control_only = np.diag(h * R_knots)
            direction, _ = bounded_step(
                control_only, np.zeros(2 * K), Z[-1], e, omega.ravel(), limit, fixed
            )

            def lower_error(trial, error=error):
                return np.linalg.norm(trial[2]) < error

            trial_omega, trial = _line_search(
                simulate, omega, direction.reshape(K, 2), limit, lower_error
            )
        if trial is None:
            reason = "" if error <= tolerance else "no step length reduced the goal error"
            break
        omega, current = trial_omega, trial
        steps += 1
        settled = abs(cost - trial[3]) <= COST_SETTLED * max(1.0, abs(cost))
        if np.linalg.norm(trial[2]) <= tolerance and settled:
            break
    q_knots, _, e, _ = current
    error = float(np.linalg.norm(e))
    return ShootingCorrection(
        omega=omega,
        q_fine=q_knots,
        error_before=error_before,
        error_after=error,
        steps=steps,
        converged=error <= tolerance,
        seconds=time.perf_counter() - start,
        reason=reason,
    )
