"""Pole approaches: tasks that start or end next to a pole of a chart without a second chart.

Near a pole of the sphere/ellipsoid chart (u -> 0, pi) a contact moving across the meridians
turns v at a rate ~ 1/sin u: collocation knots cannot follow it, and the fine re-simulation
amplifies every error of the approach by that factor (a goal 8e-4 rad from an ellipsoid's pole
turns a 1e-4 miss of psi into 0.05 of v_o). A sphere is re-charted (charts.py); an ellipsoid of
revolution has no turned orthogonal chart (f_u . f_v ~ c^2 - a^2). But along a meridian v is
constant: a contact moving on its meridian reaches the pole with v' = 0.

So such a task is planned in up to three legs of one trajectory (controls continuous):
  * start leg: the near-pole contact leaves the pole along its meridian (two-state control of
    that surface's rows, Eq 3.4) to `distance` from it, in APPROACH_FRACTION of T;
  * middle leg: the iDC between the legs, with its end controls fixed to the legs' and its goal
    tolerance divided by the goal leg's error gain;
  * goal leg: the same meridian motion, computed backwards from the goal (q' = F(q) Omega is
    linear in Omega, so the reversed, negated controls retrace it) and flown forwards.
The plan is judged like any other: the fine re-simulation of all its controls from q_start.
When both contacts lie near poles, the nearer one's meridian is followed.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.charts import error_gain, sphere_radius
from rolling_drake.planning.idc import goal_representative, plan_idc
from rolling_drake.planning.initial_guess import straight_line, two_state_control
from rolling_drake.planning.options import PlannerOptions, PlanResult
from rolling_drake.planning.resimulation import path_lengths, resimulate

# Start/goal contacts this close to a pole [rad] are planned with a pole approach at once; up to
# options.pole_distance only when the plan in one leg fails (measured on Table 3.3's ellipsoid
# goals: one leg plans contacts 0.0034 and 0.017 rad from a pole, and fails 8e-4 rad from one).
POLE_APPROACH_DIRECT = 0.01
# Each approach leg's share of the duration, and its segments.
APPROACH_FRACTION = 0.15
APPROACH_SEGMENTS = 20


def _pole_offset(u: float, lo: float, hi: float) -> float:
    """Signed distance from the nearer end of the chart's u range (positive inside)."""
    return min(u - lo, hi - u)


def near_pole(pair: RollingPair, q, distance: float) -> int | None:
    """The row (0 object, 2 hand) of the non-sphere surface whose contact in q lies nearest a
    pole of its chart within `distance`, or None (spheres are re-charted instead). Poles: the
    ends of a bounded u whose v is periodic (its circles shrink there, as on a surface of
    revolution)."""
    best, row = distance, None
    for i, surface in ((0, pair.object), (2, pair.hand)):
        poles = surface.v_periodic and not surface.u_periodic
        if not poles or sphere_radius(surface) is not None:
            continue
        lo, hi = surface.u_range
        if not (math.isfinite(lo) and math.isfinite(hi)):
            continue
        d = _pole_offset(float(q[i]), lo, hi)
        if d < best:
            best, row = d, i
    return row


def needs_pole_approach(pair, q_start, q_goal, distance: float) -> bool:
    return near_pole(pair, q_start, distance) is not None or (
        near_pole(pair, q_goal, distance) is not None
    )


def meridian_leg(pair: RollingPair, q_from, row: int, distance: float, duration: float):
    """(t, q, Omega) of the contact in `row` moving from q_from along its meridian to
    `distance` from the nearer pole (v constant), at APPROACH_SEGMENTS + 1 knots."""
    surface = pair.object if row == 0 else pair.hand
    lo, hi = surface.u_range
    q_from = np.asarray(q_from, dtype=float)
    target = q_from.copy()
    target[row] = lo + distance if q_from[row] - lo < hi - q_from[row] else hi - distance
    t = np.linspace(0.0, duration, APPROACH_SEGMENTS + 1)
    leg = two_state_control(pair, q_from, target, t, duration, slice(row, row + 2))
    return leg.t, leg.q, leg.omega


def _flow_gain(pair, q0, t, omega, rtol) -> float:
    """||d q(T) / d q0||_2 of the re-simulation."""
    return error_gain(pair, lambda x: resimulate(pair, x, t, omega, rtol=rtol)[0][-1], q0)


def _leg_cost(problem_q_des, t, q, omega, options: PlannerOptions) -> float:
    """Eq 3.7's running sum over one leg's knots (its own h), q_des the whole task's line."""
    h = (t[-1] - t[0]) / (len(t) - 1)
    Q, R = np.asarray(options.Q, dtype=float), np.asarray(options.R, dtype=float)
    return float(0.5 * h * (np.sum((q - problem_q_des(t)) ** 2 * Q) + np.sum(omega**2 * R)))


def plan_with_pole_approach(
    pair, q_start, q_goal, duration, options, report, within: float | None = None
) -> PlanResult | None:
    """Plans q_start -> q_goal with meridian legs at the ends within `within` (default
    options.pole_distance) of a pole (module docstring); the legs end at options.pole_distance
    from it, outside the chart margin. None when no end is near a pole or a leg cannot be
    flown (it leaves the chart or needs controls beyond the limit)."""
    within = options.pole_distance if within is None else within
    distance = max(options.pole_distance, 1.5 * options.chart_margin)
    start_row = near_pole(pair, q_start, within)
    goal_row = near_pole(pair, q_goal, within)
    if start_row is None and goal_row is None:
        return None
    tau = APPROACH_FRACTION * duration
    q_start = pair.wrap(np.asarray(q_start, dtype=float))
    q_goal_rep = goal_representative(pair, q_start, q_goal)
    start_leg = goal_leg = None  # (t, q, Omega) at the leg's knots, t from 0
    gain = 1.0
    try:
        if start_row is not None:
            t0, _, w0 = meridian_leg(pair, q_start, start_row, distance, tau)
            start_leg = (t0, resimulate(pair, q_start, t0, w0, rtol=options.fine_rtol)[0], w0)
        if goal_row is not None:
            tb, _, w_away = meridian_leg(pair, q_goal_rep, goal_row, distance, tau)
            wb = -w_away[::-1]
            q_pre = resimulate(pair, q_goal_rep, tb, w_away, rtol=options.fine_rtol)[0][-1]
            goal_leg = (tb, resimulate(pair, q_pre, tb, wb, rtol=options.fine_rtol)[0], wb)
            gain = max(1.0, _flow_gain(pair, q_pre, tb, wb, options.fine_rtol))
    except (RollingDrakeError, RuntimeError, np.linalg.LinAlgError):
        return None
    legs = [leg for leg in (start_leg, goal_leg) if leg is not None]
    if any(np.abs(leg[2]).max() > options.control_limit for leg in legs):
        return None
    inner = dc.replace(options, goal_tolerance=options.goal_tolerance / gain)
    middle = duration - tau * len(legs)
    if report is not None:
        legs_text = " and ".join(
            f"{name} leg ({'object' if row == 0 else 'hand'} meridian)"
            for name, row in (("start", start_row), ("goal", goal_row))
            if row is not None
        )
        report({"note": f"pole approach: {legs_text}, {tau:.3g} s; the iDC plans the middle "
                        f"{middle:.3g} s to {inner.goal_tolerance:.3g}"})  # fmt: skip
    mid = plan_idc(
        pair,
        start_leg[1][-1] if start_leg else q_start,
        goal_leg[1][0] if goal_leg else q_goal_rep,
        middle,
        inner,
        report,
        eta=options.goal_tolerance,
        omega_start=start_leg[2][-1] if start_leg else None,
        omega_end=goal_leg[2][0] if goal_leg else None,
    )
    offset = tau if start_leg else 0.0

    def with_legs(t_mid, q_mid, omega_mid):
        """The parts (t, q, Omega) start leg, middle, goal leg on the task's time axis, and
        their concatenation (each junction knot once)."""
        parts = [start_leg] if start_leg else []
        parts.append((offset + t_mid, q_mid, omega_mid))
        if goal_leg:
            parts.append((duration - tau + goal_leg[0], goal_leg[1], goal_leg[2]))
        joined = (
            np.concatenate([part[j] if i == 0 else part[j][1:] for i, part in enumerate(parts)])
            for j in range(3)
        )
        return parts, *joined

    mid.q_start, mid.q_goal, mid.duration = list(q_start), list(q_goal), duration
    mid.chart = "original (pole approach: meridian legs at the near-pole ends)"
    for stage in (mid.initial_guess, mid.first_iteration):
        if stage is not None:  # shown over the whole task, legs included
            _, stage.t, stage.q, stage.omega = with_legs(stage.t, stage.q, stage.omega)
    if not len(mid.t):
        mid.message += "; while planning the middle leg of a pole approach"
        return mid
    parts, t, q, omega = with_legs(mid.t, mid.q, mid.omega)
    result = mid
    result.t, result.q, result.omega = t, q, omega
    result.q_trajectory = PiecewisePolynomial.FirstOrderHold(t, q.T)
    result.omega_trajectory = PiecewisePolynomial.FirstOrderHold(t, omega.T)

    def q_des(times):
        return straight_line(q_start, q_goal_rep, times, duration)

    try:
        q_fine, (_, q_dense) = resimulate(
            pair, q_start, t, omega, rtol=options.fine_rtol, samples=8
        )
    except RollingDrakeError as err:
        result.success, result.status, result.final_error = False, "tolerance_not_met", math.inf
        result.message += f"; the pole approach's re-simulation failed: {err}"
        return result
    result.q_fine = q_fine
    result.final_error = float(np.linalg.norm(pair.coordinate_error(q_fine[-1], q_goal)))
    result.path_length_hand, result.path_length_object = path_lengths(pair, q_dense)
    terminal = np.sum(
        pair.coordinate_error(q_fine[-1], q_goal_rep) ** 2 * np.asarray(options.P1, dtype=float)
    )
    running = [_leg_cost(q_des, *part, options) for part in parts]
    result.cost = float(sum(running) + 0.5 * terminal)
    met = result.final_error <= options.goal_tolerance
    if result.status in ("converged", "tolerance_not_met"):
        result.status = "converged" if met else "tolerance_not_met"
    result.success = met and result.status == "converged"
    ends = " and ".join(
        f"{name} ({'object' if row == 0 else 'hand'} contact {_describe_pole(pair, q, row)})"
        for name, row, q in (("start", start_row, q_start), ("goal", goal_row, q_goal_rep))
        if row is not None
    )
    gain_note = f" (the goal leg's error gain {gain:.3g})"
    tolerance = f", middle leg planned to {inner.goal_tolerance:.3g}{gain_note}" if goal_leg else ""
    result.message += (
        f"; pole approach at the {ends}: meridian legs of {tau:.3g} s{tolerance}; the whole "
        f"plan's fine goal error {result.final_error:.3g} {'<=' if met else '>'} "
        f"{options.goal_tolerance:g}"
    )
    return result


def _describe_pole(pair, q, row) -> str:
    surface = pair.object if row == 0 else pair.hand
    lo, hi = surface.u_range
    return f"{_pole_offset(float(q[row]), lo, hi):.3g} rad from a pole"
