"""The kinematic motion planner of thesis Ch. 3.6: an initial guess (two-state control by
default), then iterative direct collocation (iDC) with fine re-simulation of every solution."""

from __future__ import annotations

import dataclasses as dc
import math
import time
from collections.abc import Callable

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.errors import OptionsError, RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.collocation import (
    CollocationProblem,
    collocation_cost,
    kinematic_ipopt_defaults,
    make_solver,
    rejected_solver_options,
    solve_collocation,
    solver_options,
)
from rolling_drake.planning.initial_guess import initial_guess
from rolling_drake.planning.options import PlannerOptions, PlanResult, TrajectoryArrays
from rolling_drake.planning.resimulation import path_lengths, resimulate
from rolling_drake.planning.shooting_correction import correct_controls

ProgressCallback = Callable[[dict], object]


def _print_progress(record: dict) -> None:
    if "note" in record:
        print(record["note"], flush=True)
        return
    line = (
        f"iDC iteration {record['iteration']}: N = {record['segments']:4d}, "
        f"solver {record['solver_status']}, fine error "
        f"{record.get('fine_error_before_correction', record['fine_final_error']):.3g}, "
        f"{record['solve_time_s']:.2f} s"
    )
    if "correction_steps" in record:
        line += (
            f"; shooting correction: fine error {record['fine_final_error']:.3g} in "
            f"{record['correction_steps']} step(s), {record['correction_time_s']:.2f} s"
        )
    print(line, flush=True)


def _failure(status: str, message: str, start: float, **fields) -> PlanResult:
    return PlanResult(
        success=False,
        status=status,
        message=message,
        solve_time_s=time.perf_counter() - start,
        **fields,
    )


def equal_spheres(pair: RollingPair) -> float | None:
    """The common radius if both surfaces are convex spheres of the same radius (constant,
    isotropic and equal curvature at sample points), else None. Such a pair is not
    controllable by rolling: the relative rotation is tied to the contact path."""
    ks = []
    for surface in (pair.object, pair.hand):
        lo_u, hi_u = (max(x, -5.0) for x in surface.u_range), None
        u_lo, u_hi = max(surface.u_range[0], -5.0), min(surface.u_range[1], 5.0)
        v_lo, v_hi = max(surface.v_range[0], -5.0), min(surface.v_range[1], 5.0)
        del lo_u, hi_u
        us = u_lo + (u_hi - u_lo) * np.array([0.23, 0.41, 0.67, 0.8])
        vs = v_lo + (v_hi - v_lo) * np.array([0.1, 0.37, 0.55, 0.9])
        try:
            H = np.asarray(surface.local_geometry(us, vs).H, dtype=float)
        except RollingDrakeError:
            return None
        k = H[:, 0, 0]
        if not (np.allclose(H[:, 1, 1], k, rtol=1e-9, atol=1e-12) and np.allclose(H[:, 0, 1], 0)):
            return None
        if not np.allclose(k, k[0], rtol=1e-9) or k[0] >= 0:
            return None
        ks.append(k[0])
    if math.isclose(ks[0], ks[1], rel_tol=1e-9):
        return -1.0 / ks[0]
    return None


def _chart_bounds(pair: RollingPair, margin: float) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = np.full(5, -np.inf), np.full(5, np.inf)
    for i, (surface, which) in enumerate(
        ((pair.object, "u"), (pair.object, "v"), (pair.hand, "u"), (pair.hand, "v"))
    ):
        periodic = surface.u_periodic if which == "u" else surface.v_periodic
        lo, hi = surface.u_range if which == "u" else surface.v_range
        if not periodic:
            lower[i], upper[i] = lo + margin, hi - margin
    return lower, upper


def _refine(pair: RollingPair, sol_t, sol_q, sol_w, t_new) -> tuple[np.ndarray, np.ndarray]:
    """The previous solution at the new knots (cubic Hermite q, linear Omega)."""
    qdot = pair.first_order_batch(sol_q, sol_w)
    traj = PiecewisePolynomial.CubicHermite(sol_t, sol_q.T, qdot.T)
    q = np.array([traj.value(t).ravel() for t in t_new])
    w = np.column_stack([np.interp(t_new, sol_t, sol_w[:, i]) for i in range(2)])
    return q, w


def _validate(pair, q_start, q_goal, duration, options) -> tuple[str, str] | None:
    """(status, message) if the problem cannot be planned, else None."""
    if not isinstance(pair, RollingPair):
        return "invalid_problem", f"pair must be a RollingPair, got {type(pair).__name__}"
    if not isinstance(options, PlannerOptions):
        return "invalid_problem", f"options must be PlannerOptions, got {type(options).__name__}"
    try:
        options.validate()
    except OptionsError as err:
        return "invalid_problem", str(err)
    for name, q in (("q_start", q_start), ("q_goal", q_goal)):
        if q.shape != (5,):
            return "invalid_problem", f"{name} must have 5 entries, got shape {q.shape}"
        if not np.all(np.isfinite(q)):
            return "invalid_problem", f"{name} is not finite: {q.tolist()}"
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        return "invalid_problem", f"duration must be positive and finite, got {duration!r}"
    for name, q in (("q_start", q_start), ("q_goal", q_goal)):
        try:
            pair.check_state(pair.wrap(q))
            pair.F(pair.wrap(q))
        except RollingDrakeError as err:
            return "invalid_problem", f"{name} is not a valid contact state: {err}"
    radius = equal_spheres(pair)
    if radius is not None:
        return "uncontrollable", (
            f"{pair}: two spheres of equal radius {radius:g} are not controllable by rolling "
            "(the object's orientation is determined by the contact path, so a general goal "
            "(u_o, v_o, u_h, v_h, psi) cannot be reached); use different radii"
        )
    solver = make_solver(options.solver)
    if not (solver.available() and solver.enabled()):
        return "solver_unavailable", (
            f"solver {options.solver!r} is not available/enabled in this Drake build"
        )
    rejected = rejected_solver_options(options.solver, options.solver_options)
    if rejected is not None:
        return "invalid_problem", f"planner.solver_options: {options.solver} rejects: {rejected}"
    return None


def plan_kinematic_problem(
    pair: RollingPair,
    q_start,
    q_goal,
    duration: float,
    options: PlannerOptions | None = None,
    progress: ProgressCallback | bool | None = None,
) -> PlanResult:
    """Plans a pure-rolling motion from q_start to q_goal in `duration` (thesis Ch. 3.6).

    Never raises for bad input: the result's status says what went wrong.

    Args:
        pair: the rolling pair.
        q_start, q_goal: (u_o, v_o, u_h, v_h, psi); periodic coordinates may be given in any
            representative (the goal's nearest representative to the start is used).
        duration: T [s].
        options: PlannerOptions (Table 3.1 defaults when None).
        progress: called with each iDC iteration's record (a dict), and with {"note": text}
            when the planner changes strategy (a pole approach); True prints them.

    Returns:
        PlanResult.
    """
    start = time.perf_counter()
    options = PlannerOptions() if options is None else options
    try:
        q_start = np.asarray(q_start, dtype=float).ravel()
        q_goal = np.asarray(q_goal, dtype=float).ravel()
    except (TypeError, ValueError) as err:
        return _failure("invalid_problem", f"q_start/q_goal must be numbers: {err}", start)
    problem = _validate(pair, q_start, q_goal, duration, options)
    common = dict(q_start=q_start.tolist(), q_goal=q_goal.tolist(), duration=float(duration))
    if problem is not None:
        return _failure(*problem, start, **common)
    report = _print_progress if progress is True else (progress or None)
    try:
        from rolling_drake.planning.charts import needs_second_chart, plan_in_second_chart
        from rolling_drake.planning.pole_approach import (
            POLE_APPROACH_DIRECT,
            needs_pole_approach,
            plan_with_pole_approach,
        )

        def approach(opts, within=None):
            return plan_with_pole_approach(
                pair, q_start, q_goal, float(duration), opts, report, within
            )

        def attempt(opts):
            if opts.second_chart and needs_second_chart(pair, q_start, q_goal, opts):
                return plan_in_second_chart(pair, q_start, q_goal, float(duration), opts, report)
            direct = min(opts.pole_distance, POLE_APPROACH_DIRECT)
            if opts.pole_approach and needs_pole_approach(pair, q_start, q_goal, direct):
                result = approach(opts, direct)
                if result is not None:
                    return result
            return _plan_idc(pair, q_start, q_goal, float(duration), opts, report)

        result = attempt(options)
        tried = [f"{options.collocation}/{options.initial_guess}"]
        if result.status in ("tolerance_not_met", "solver_failed") and result.chart == "original":
            # Near a pole the one-leg plan may fail where meridian legs succeed.
            retry = approach(options) if options.pole_approach else None
            if retry is not None:
                tried.append("pole_approach")
                if retry.status == "converged" or retry.final_error < result.final_error:
                    retry.message += f" (retry pole_approach: first attempt {result.status})"
                    result = retry
        for entry in options.retry:
            if result.status == "converged":
                break
            if entry in tried or result.status not in ("tolerance_not_met", "solver_failed"):
                continue
            tried.append(entry)
            scheme, _, guess = entry.partition("/")
            retry = attempt(dc.replace(options, collocation=scheme, initial_guess=guess))
            if retry.status == "converged" or retry.final_error < result.final_error:
                retry.message = f"{retry.message} (retry {entry}: first attempt {result.status})"
                result = retry
        result.attempts = tried
    except KeyboardInterrupt:
        return _failure("interrupted", "interrupted by the user", start, **common)
    result.solve_time_s = time.perf_counter() - start
    return result


# The shooting correction refines the solutions of the second and later iDC iterations whose
# fine goal error is within this many eta: a larger error, or the first solve from the initial
# guess, is a collocation still too coarse to trust its optimum (corrected, 20 random sphere
# goals' N = 25 solutions cost up to 1.8x the iDC's final plans; at N >= 50 within 1 %).
CORRECTION_RANGE = 10.0

# A periodic coordinate whose goal lies this close to half a turn from the start is a tie.
_HALF_TURN_TIE = 1e-6


def _goal_representative(pair: RollingPair, q_start, q_goal) -> np.ndarray:
    """The goal's representative nearest to the start (periodic coordinates unwrapped), except
    that at a tie -- the goal half a turn away, as 3.8.1's v_o (pi/4 -> -3 pi/4) -- the goal
    as given wins: rounding of the inputs must not pick the direction of travel."""
    wrapped = pair.coordinate_error(q_goal, q_start)
    literal = np.asarray(q_goal, dtype=float) - q_start
    tie = (np.abs(np.abs(wrapped) - math.pi) < _HALF_TURN_TIE) & (
        np.abs(np.abs(literal) - math.pi) < _HALF_TURN_TIE
    )
    return q_start + np.where(tie, literal, wrapped)


def _plan_idc(
    pair, q_start, q_goal, duration, options, report, eta=None, omega_start=None, omega_end=None
) -> PlanResult:
    """The iDC loop in the pair's own charts (inputs validated); eta: the user's goal
    tolerance when options.goal_tolerance is a second chart's or a pole approach's stricter one
    (it scales CORRECTION_RANGE: how far the collocation may miss and still be trusted);
    omega_start, omega_end: fixed first/last controls (None: free)."""
    eta = options.goal_tolerance if eta is None else eta
    q_start = pair.wrap(q_start)
    q_goal_rep = _goal_representative(pair, q_start, q_goal)
    lower, upper = _chart_bounds(pair, options.chart_margin)
    # Start and goal may lie inside the margin band: widen the interior bounds to include them.
    lower = np.minimum(lower, np.minimum(q_start, q_goal_rep))
    upper = np.maximum(upper, np.maximum(q_start, q_goal_rep))
    # A corrected plan's whole fine trajectory (not only its knots) keeps a quarter margin.
    lower_c, upper_c = _chart_bounds(pair, 0.25 * options.chart_margin)
    correction_bounds = (np.minimum(lower_c, lower), np.maximum(upper_c, upper))
    common = dict(q_start=q_start.tolist(), q_goal=np.asarray(q_goal).tolist(), duration=duration)
    solver = make_solver(options.solver)
    tuned = kinematic_ipopt_defaults(options.solver_options) if options.solver == "ipopt" else {}
    solver_opts = solver_options(options.solver, options.solver_options, tuned)
    N = options.segments
    t = np.linspace(0.0, duration, N + 1)
    try:
        guess = initial_guess(options.initial_guess, pair, q_start, q_goal_rep, t, duration)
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
        if report is not None:
            report(record)
        if best is None or fine_err <= best[1] or fine_err <= options.goal_tolerance:
            best = (sol, fine_err, q_fine)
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
            best = (sol, fine_err, q_fine)
            break
        if not sol.success:
            status = "solver_failed"
            message = f"iteration {it + 1} (N = {N}): the solver failed: {sol.solver_status}"
            break
        if it + 1 < options.max_iterations:
            t_new = np.linspace(0.0, duration, 2 * N + 1)
            guess_q, guess_w = _refine(pair, sol.t, sol.q, sol.omega, t_new)
            guess_q = np.clip(guess_q, lower, upper)
            N *= 2
    else:
        message = (
            f"goal tolerance {options.goal_tolerance:g} not met after {options.max_iterations} "
            f"iDC iterations (best fine error {best[1]:.3g})"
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
        _fill_trajectory(result, pair, sol, fine_err, q_fine, q_start, options)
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


def plan_kinematic(scenario, progress: ProgressCallback | bool | None = None) -> PlanResult:
    """Plans the scenario's task: reads `pair` (a RollingPair, or a spec with make_pair()),
    `q_start`, `q_goal`, `duration` and `planner` (PlannerOptions; defaults when missing)."""
    start = time.perf_counter()
    try:
        pair = scenario.pair
        if not isinstance(pair, RollingPair):
            pair = scenario.make_pair() if hasattr(scenario, "make_pair") else pair.make_pair()
    except (RollingDrakeError, AttributeError, ValueError) as err:
        return _failure("invalid_problem", f"scenario pair: {err}", start)
    q_goal = getattr(scenario, "q_goal", None)
    if q_goal is None:
        return _failure("invalid_problem", "the scenario has no q_goal to plan to", start)
    options = getattr(scenario, "planner", None) or PlannerOptions()
    return plan_kinematic_problem(
        pair, scenario.q_start, q_goal, scenario.duration, options, progress
    )
