"""The iterative direct collocation (iDC) loop of thesis 3.6.2 in a pair's own charts.

The kinematic planner (kinematic_planner.py), the second-chart planner (charts.py) and the pole
approach's middle leg (pole_approach.py) all run this loop; it imports none of them.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.collocation import (
    CollocationProblem,
    collocation_cost,
    kinematic_ipopt_defaults,
    make_solver,
    solve_collocation,
    solver_options,
)
from rolling_drake.planning.initial_guess import initial_guess
from rolling_drake.planning.options import PlannerOptions, PlanResult, TrajectoryArrays
from rolling_drake.planning.resimulation import path_lengths, resimulate
from rolling_drake.planning.shooting_correction import correct_controls

# The shooting correction refines the solutions of the second and later iDC iterations whose
# fine goal error is within this many eta: a larger error, or the first solve from the initial
# guess, is a collocation still too coarse to trust its optimum (corrected, 20 random sphere
# goals' N = 25 solutions cost up to 1.8x the iDC's final plans; at N >= 50 within 1 %).
CORRECTION_RANGE = 10.0

# A periodic coordinate whose goal lies this close to half a turn from the start is a tie.
_HALF_TURN_TIE = 1e-6


def chart_bounds(pair: RollingPair, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds on q = (u_o, v_o, u_h, v_h, psi): each bounded chart coordinate
    `margin` inside its open range, periodic ones (and psi) unbounded."""
    lower, upper = np.full(5, -np.inf), np.full(5, np.inf)
    for i, (surface, which) in enumerate(
        ((pair.object, "u"), (pair.object, "v"), (pair.hand, "u"), (pair.hand, "v"))
    ):
        periodic = surface.u_periodic if which == "u" else surface.v_periodic
        lo, hi = surface.u_range if which == "u" else surface.v_range
        if not periodic:
            lower[i], upper[i] = lo + margin, hi - margin
    return lower, upper


def _refine_guess(pair: RollingPair, sol_t, sol_q, sol_w, t_new) -> tuple[np.ndarray, np.ndarray]:
    """The previous solution at the new knots (cubic Hermite q, linear Omega)."""
    qdot = pair.first_order_batch(sol_q, sol_w)
    traj = PiecewisePolynomial.CubicHermite(sol_t, sol_q.T, qdot.T)
    q = np.array([traj.value(t).ravel() for t in t_new])
    w = np.column_stack([np.interp(t_new, sol_t, sol_w[:, i]) for i in range(2)])
    return q, w


def goal_representative(pair: RollingPair, q_start, q_goal) -> np.ndarray:
    """The goal's representative nearest to the start (periodic coordinates unwrapped), except
    that at a tie -- the goal half a turn away, as 3.8.1's v_o (pi/4 -> -3 pi/4) -- the goal
    as given wins: rounding of the inputs must not pick the direction of travel."""
    wrapped = pair.coordinate_error(q_goal, q_start)
    literal = np.asarray(q_goal, dtype=float) - q_start
    tie = (np.abs(np.abs(wrapped) - math.pi) < _HALF_TURN_TIE) & (
        np.abs(np.abs(literal) - math.pi) < _HALF_TURN_TIE
    )
    return q_start + np.where(tie, literal, wrapped)


def plan_idc(
    pair: RollingPair,
    q_start,
    q_goal,
    duration: float,
    options: PlannerOptions,
    report: Callable[[dict], object] | None,
    eta: float | None = None,
    omega_start=None,
    omega_end=None,
) -> PlanResult:
    """The iDC loop in the pair's own charts: solve, re-simulate, double N until the fine goal
    error meets options.goal_tolerance.

    A KeyboardInterrupt during an iteration ends the loop: the result (status `interrupted`)
    holds the best finished iteration's trajectory and the finished iterations' records.

    Args:
        pair: the rolling pair whose charts q lives in.
        q_start, q_goal: validated contact states (the goal in any periodic representative).
        duration: T [s].
        options: validated PlannerOptions.
        report: called with each iteration's record (a dict; see format_progress), or None.
        eta: the user's goal tolerance when options.goal_tolerance is a second chart's or a
            pole approach's stricter one (it scales CORRECTION_RANGE: how far the collocation
            may miss and still be trusted); None: options.goal_tolerance.
        omega_start, omega_end: fixed first/last controls [rad/s] (None: free).

    Returns:
        PlanResult (chart and attempts left for the caller to fill in).
    """
    eta = options.goal_tolerance if eta is None else eta
    q_start = pair.wrap(q_start)
    q_goal_rep = goal_representative(pair, q_start, q_goal)
    lower, upper = chart_bounds(pair, options.chart_margin)
    # Start and goal may lie inside the margin band: widen the interior bounds to include them.
    lower = np.minimum(lower, np.minimum(q_start, q_goal_rep))
    upper = np.maximum(upper, np.maximum(q_start, q_goal_rep))
    # A corrected plan's whole fine trajectory (not only its knots) keeps a quarter margin.
    lower_c, upper_c = chart_bounds(pair, 0.25 * options.chart_margin)
    correction_bounds = (np.minimum(lower_c, lower), np.maximum(upper_c, upper))
    common = dict(q_start=q_start.tolist(), q_goal=np.asarray(q_goal).tolist(), duration=duration)
    solver = make_solver(options.solver)
    tuned = kinematic_ipopt_defaults(options.solver_options) if options.solver == "ipopt" else {}
    solver_opts = solver_options(options.solver, options.solver_options, tuned)
    N = options.segments
    t = np.linspace(0.0, duration, N + 1)
    try:
        guess = initial_guess(
            options.initial_guess, pair, q_start, q_goal_rep, t, duration, options.control_limit
        )
    except (RollingDrakeError, RuntimeError, np.linalg.LinAlgError) as err:
        # The guess left the chart (e.g. TSC through a pole): fall back to the straight line.
        guess = initial_guess("linear", pair, q_start, q_goal_rep, t, duration)
        common["message_prefix"] = f"initial guess {options.initial_guess} failed ({err}); "
    guess.q = np.clip(guess.q, lower, upper)
    guess.q[0] = q_start
    for k, fixed in ((0, omega_start), (-1, omega_end)):
        if fixed is not None:
            guess.omega[k] = fixed
    prefix = common.pop("message_prefix", "")
    guess_q, guess_w = guess.q, guess.omega
    iterations, best, first = [], None, None
    status, message = "tolerance_not_met", ""
    best_iteration = 0
    try:
        for it in range(options.max_iterations):
            problem = CollocationProblem(
                pair=pair,
                q_start=q_start,
                q_goal=q_goal_rep,
                duration=duration,
                segments=N,
                P1=np.asarray(options.P1, dtype=float),
                Q=np.asarray(options.Q, dtype=float),
                R=np.asarray(options.R, dtype=float),
                control_limit=float(options.control_limit),
                q_lower=lower,
                q_upper=upper,
                hard_goal=options.goal_constraint == "hard",
                controllability_weight=float(options.controllability_weight),
                omega_start=omega_start,
                omega_end=omega_end,
            )
            try:
                sol = solve_collocation(
                    problem, guess_q, guess_w, solver, solver_opts, options.collocation
                )
            except (RuntimeError, RollingDrakeError, ValueError) as err:
                status, message = "solver_failed", f"iteration {it + 1} (N = {N}): {err}"
                break
            colloc_err = float(np.linalg.norm(pair.coordinate_error(sol.q[-1], q_goal)))
            try:
                q_fine, _ = resimulate(pair, q_start, sol.t, sol.omega, rtol=options.fine_rtol)
                fine_err = float(np.linalg.norm(pair.coordinate_error(q_fine[-1], q_goal)))
            except RollingDrakeError:
                q_fine, fine_err = None, math.inf
            record = {
                "iteration": it + 1,
                "segments": N,
                "solve_time_s": sol.solve_time_s,
                "solver_status": sol.solver_status,
                "solver_success": sol.success,
                "cost": sol.cost,
                "collocation_final_error": colloc_err,
                "fine_final_error": fine_err,
            }
            if first is None:
                first = TrajectoryArrays(t=sol.t, q=sol.q, omega=sol.omega)
            correction = None
            # The correction's cost model has no controllability term: plans asking for one keep
            # the collocation's solutions.
            correct = options.shooting_correction and options.controllability_weight == 0
            if correct and q_fine is not None and it > 0:
                if options.goal_tolerance < fine_err <= CORRECTION_RANGE * eta:
                    correction = correct_controls(
                        problem, sol.t, sol.omega, tolerance=options.goal_tolerance,
                        rtol=options.fine_rtol, state_bounds=correction_bounds,
                    )  # fmt: skip
                    record |= {
                        "fine_error_before_correction": fine_err,
                        "fine_error_after_correction": correction.error_after,
                        "correction_converged": correction.converged,
                        "correction_steps": correction.steps,
                        "correction_time_s": correction.seconds,
                        "correction_note": correction.reason,
                    }
                    if correction.converged:
                        q_fine, fine_err = correction.q_fine, correction.error_after
                        cost = collocation_cost(problem, q_fine, correction.omega)
                        sol = dc.replace(sol, q=q_fine, omega=correction.omega, cost=cost)
                        record |= {"fine_final_error": fine_err, "cost": cost}
            iterations.append(record)
            if best is None or fine_err <= best[1] or fine_err <= options.goal_tolerance:
                best = (sol, fine_err, q_fine)
                best_iteration = it + 1
            if report is not None:
                report(record)
            if fine_err <= options.goal_tolerance:
                status = "converged"
                corrected = (
                    f" and a shooting correction ({correction.steps} step(s) from "
                    f"{correction.error_before:.3g})"
                    if correction is not None
                    else ""
                )
                message = (
                    f"converged after {it + 1} iDC iteration(s){corrected}: fine goal error "
                    f"{fine_err:.3g} <= {options.goal_tolerance:g} (solver: {sol.solver_status})"
                )
                break
            if not sol.success:
                status = "solver_failed"
                message = f"iteration {it + 1} (N = {N}): the solver failed: {sol.solver_status}"
                break
            if it + 1 < options.max_iterations:
                t_new = np.linspace(0.0, duration, 2 * N + 1)
                guess_q, guess_w = _refine_guess(pair, sol.t, sol.q, sol.omega, t_new)
                guess_q = np.clip(guess_q, lower, upper)
                N *= 2
        else:
            message = (
                f"goal tolerance {options.goal_tolerance:g} not met after {options.max_iterations} "
                f"iDC iterations (best fine error {best[1]:.3g})"
            )
    except KeyboardInterrupt:
        status = "interrupted"
        if best is None:
            message = f"interrupted by the user during iteration {len(iterations) + 1}"
        else:
            message = (
                f"interrupted by the user after {len(iterations)} iDC iteration(s); kept "
                f"iteration {best_iteration} (N = {len(best[0].t) - 1}, fine goal error "
                f"{best[1]:.3g})"
            )
    if status == "tolerance_not_met" and not message:
        message = f"goal tolerance {options.goal_tolerance:g} not met"
    result = PlanResult(
        success=status == "converged",
        status=status,
        message=prefix + message,
        iterations=iterations,
        initial_guess=guess,
        first_iteration=first,
        **common,
    )
    if best is not None:
        sol, fine_err, q_fine = best
        try:
            _fill_trajectory(result, pair, sol, fine_err, q_fine, q_start, options)
        except KeyboardInterrupt:  # the trajectory is filled in first: keep it
            result.status, result.success = "interrupted", False
            result.message += "; interrupted by the user while measuring the path lengths"
    return result


def _fill_trajectory(result, pair, sol, fine_err, q_fine, q_start, options) -> None:
    result.final_error = fine_err
    result.cost = sol.cost
    result.t, result.q, result.omega = sol.t, sol.q, sol.omega
    try:
        qdot = pair.first_order_batch(sol.q, sol.omega)
        result.q_trajectory = PiecewisePolynomial.CubicHermite(sol.t, sol.q.T, qdot.T)
    except RollingDrakeError:
        result.q_trajectory = PiecewisePolynomial.FirstOrderHold(sol.t, sol.q.T)
    result.omega_trajectory = PiecewisePolynomial.FirstOrderHold(sol.t, sol.omega.T)
    if q_fine is not None:
        result.q_fine = q_fine
        try:
            _, (_, q_dense) = resimulate(
                pair, q_start, sol.t, sol.omega, rtol=options.fine_rtol, samples=8
            )
            result.path_length_hand, result.path_length_object = path_lengths(pair, q_dense)
        except RollingDrakeError:
            pass


def format_progress(record: dict) -> str:
    """One progress line for an iDC record (as plan_idc reports it) or a {"note": text}.

    The shooting-correction part says "no improvement" when the correction did not reduce the
    fine goal error, and that the collocation's controls were kept when it did not meet eta.
    """
    if "note" in record:
        return str(record["note"])
    before = record.get("fine_error_before_correction", record["fine_final_error"])
    line = (
        f"iDC iteration {record['iteration']}: N = {record['segments']:4d}, "
        f"solver {record['solver_status']}, fine error {before:.3g}, "
        f"{record['solve_time_s']:.2f} s"
    )
    if "correction_steps" not in record:
        return line
    after = record.get("fine_error_after_correction", record["fine_final_error"])
    detail = (
        f"fine error {before:.3g} -> {after:.3g} in {record['correction_steps']} step(s), "
        f"{record['correction_time_s']:.2f} s"
    )
    note = record.get("correction_note", "")
    why = f": {note}" if note else ""
    if not after < before:
        return f"{line}; shooting correction: no improvement ({detail}{why})"
    line += f"; shooting correction: {detail}"
    if not record.get("correction_converged", True):
        line += f" (goal tolerance not met{why}; kept the collocation's controls)"
    return line
