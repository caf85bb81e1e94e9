"""The kinematic motion planner of thesis Ch. 3.6: an initial guess (two-state control by
default), then iterative direct collocation (iDC) with fine re-simulation of every solution."""

from __future__ import annotations

import dataclasses as dc
import math
import time
from collections.abc import Callable

import numpy as np

from rolling_drake.errors import OptionsError, RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.charts import needs_second_chart, plan_in_second_chart, sphere_radius
from rolling_drake.planning.collocation import make_solver, rejected_solver_options
from rolling_drake.planning.idc import format_progress, goal_representative, plan_idc
from rolling_drake.planning.initial_guess import GUESS_CONTROL_RATIO, two_state_start_control
from rolling_drake.planning.options import PlannerOptions, PlanResult
from rolling_drake.planning.pole_approach import (
    POLE_APPROACH_DIRECT,
    needs_pole_approach,
    plan_with_pole_approach,
)

# Receives one line of text per iDC iteration and per change of strategy.
ProgressCallback = Callable[[str], object]


def _failure(status: str, message: str, start: float, **fields) -> PlanResult:
    return PlanResult(
        success=False,
        status=status,
        message=message,
        solve_time_s=time.perf_counter() - start,
        **fields,
    )


def _keep_after_interrupt(first: PlanResult, retry: PlanResult, entry: str) -> PlanResult:
    """The better of a finished attempt and an interrupted retry, with status interrupted."""
    if len(retry.t) and retry.final_error < first.final_error:
        retry.message += f" (in retry {entry}; first attempt {first.status})"
        return retry
    first.message = (
        f"interrupted by the user in retry {entry}; kept the first attempt ({first.status}: "
        f"{first.message})"
    )
    first.status, first.success = "interrupted", False
    return first


def equal_spheres(pair: RollingPair) -> float | None:
    """The common radius if both surfaces are convex spheres of the same radius (constant,
    isotropic and equal curvature at sample points), else None. Such a pair is not
    controllable by rolling: the relative rotation is tied to the contact path."""
    ks = []
    for surface in (pair.object, pair.hand):
        u_lo, u_hi = max(surface.u_range[0], -5.0), min(surface.u_range[1], 5.0)
        v_lo, v_hi = max(surface.v_range[0], -5.0), min(surface.v_range[1], 5.0)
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


def control_lower_bound(pair: RollingPair, q_start, q_goal, duration: float) -> float | None:
    """A lower bound on max_t |Omega(t)|_2 [rad/s] of any rolling motion from q_start to q_goal
    in `duration` when both bodies are spheres (else None).

    In pure rolling the contact moves at one speed s on both surfaces, with s = g |Omega| for a
    gain g that on two spheres is the same at every contact state (g = 1 / (1/r_o +- 1/r_h)).
    Each contact path is at least the chord between its end points, so some instant needs
    |Omega| >= max(chord_o, chord_h) / (g T).
    """
    if sphere_radius(pair.object) is None or sphere_radius(pair.hand) is None:
        return None
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    F = np.asarray(pair.F(q_start), dtype=float)
    need = 0.0
    for surface, rows in ((pair.object, slice(0, 2)), (pair.hand, slice(2, 4))):
        u, v = q_start[rows]
        sqrt_G = np.asarray(surface.local_geometry(np.array([u]), np.array([v])).sqrt_G)
        gain = np.linalg.norm(sqrt_G.reshape(2, 2) @ F[rows], ord=2)
        p0 = np.asarray(surface.position(*q_start[rows]), dtype=float)
        p1 = np.asarray(surface.position(*q_goal[rows]), dtype=float)
        need = max(need, float(np.linalg.norm(p1 - p0)) / (gain * duration))
    return need


def _control_infeasibility(pair, q_start, q_goal, duration, options) -> str | None:
    """Why no plan (or no two-state-control guess) fits options.control_limit, or None.

    Checked before any integration: a guess whose controls exceed the limit by orders of
    magnitude turns the state that much faster, and integrating it would not end in time."""
    limit = float(options.control_limit)
    q_goal_rep = goal_representative(pair, q_start, q_goal)
    bound = control_lower_bound(pair, q_start, q_goal_rep, duration)
    if bound is not None and bound > math.sqrt(2.0) * limit:
        return (
            f"planner.control_limit: rolling {pair} from q_start to q_goal in {duration:g} s "
            f"needs |omega| >= {bound:.3g} rad/s somewhere (the contact path's chord over the "
            f"duration, at this pair's ratio of contact speed to |omega|), more than "
            f"|w_x|, |w_y| <= control_limit {limit:g} allows"
        )
    rows = {"tsc_hand": slice(2, 4), "tsc_object": slice(0, 2)}.get(options.initial_guess)
    if rows is not None:
        omega = two_state_start_control(pair, q_start, q_goal_rep, duration, rows)
        if np.abs(omega).max() > GUESS_CONTROL_RATIO * limit:
            return (
                f"planner.control_limit: the two-state-control guess ({options.initial_guess}) "
                f"needs |omega| = {np.abs(omega).max():.3g} rad/s at the start, more than "
                f"{GUESS_CONTROL_RATIO:g} x control_limit {limit:g} (the bodies' sizes or the "
                "task are out of scale with the control limit)"
            )
    return None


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
    try:
        infeasible = _control_infeasibility(pair, q_start, q_goal, duration, options)
    except (RollingDrakeError, np.linalg.LinAlgError) as err:
        return "invalid_problem", f"q_start is not a valid contact state: {err}"
    if infeasible is not None:
        return "invalid_problem", infeasible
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
    progress: ProgressCallback | None = None,
) -> PlanResult:
    """Plans a pure-rolling motion from q_start to q_goal in `duration` (thesis Ch. 3.6).

    Never raises for bad input: the result's status says what went wrong.

    Args:
        pair: the rolling pair.
        q_start, q_goal: (u_o, v_o, u_h, v_h, psi); periodic coordinates may be given in any
            representative (the goal's nearest representative to the start is used).
        duration: T [s].
        options: PlannerOptions (Table 3.1 defaults when None).
        progress: called with one line of text per iDC iteration and when the planner
            changes strategy (a pole approach), e.g. `print`; None: silent. The iterations'
            records are in the result's `iterations` either way.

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
    report = None if progress is None else (lambda record: progress(format_progress(record)))
    try:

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
            return plan_idc(pair, q_start, q_goal, float(duration), opts, report)

        result = attempt(options)
        tried = [f"{options.collocation}/{options.initial_guess}"]
        if result.status in ("tolerance_not_met", "solver_failed") and result.chart == "original":
            # Near a pole the one-leg plan may fail where meridian legs succeed.
            retry = approach(options) if options.pole_approach else None
            if retry is not None:
                tried.append("pole_approach")
                if retry.status == "interrupted":
                    result = _keep_after_interrupt(result, retry, "pole_approach")
                elif retry.status == "converged" or retry.final_error < result.final_error:
                    retry.message += f" (retry pole_approach: first attempt {result.status})"
                    result = retry
        for entry in options.retry:
            if result.status in ("converged", "interrupted"):
                break
            if entry in tried or result.status not in ("tolerance_not_met", "solver_failed"):
                continue
            tried.append(entry)
            scheme, _, guess = entry.partition("/")
            retry = attempt(dc.replace(options, collocation=scheme, initial_guess=guess))
            if retry.status == "interrupted":
                result = _keep_after_interrupt(result, retry, entry)
            elif retry.status == "converged" or retry.final_error < result.final_error:
                retry.message = f"{retry.message} (retry {entry}: first attempt {result.status})"
                result = retry
        result.attempts = tried
    except KeyboardInterrupt:
        return _failure("interrupted", "interrupted by the user", start, **common)
    result.solve_time_s = time.perf_counter() - start
    return result


def plan_kinematic(scenario, progress: ProgressCallback | None = None) -> PlanResult:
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
