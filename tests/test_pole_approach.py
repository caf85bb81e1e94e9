"""Pole approaches (planning/pole_approach.py): tasks that end or start next to a pole of an
ellipsoid of revolution's chart, which has no second chart. Checked by re-simulating the
returned controls independently, against the one-leg plan that fails on the same task."""

import dataclasses as dc
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_drake.errors import OptionsError
from rolling_drake.geometry import Ellipsoid
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import PlannerOptions, plan_kinematic_problem
from rolling_drake.planning.pole_approach import meridian_leg, near_pole
from rolling_drake.planning.resimulation import resimulate

PI = math.pi
PAIR = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
START = np.array([PI / 2, 0.0, PI / 2, 0.0, 0.0])
# Table 3.3's ellipsoid goal #3 (seed 20240): the object contact 7.1e-4 rad from its pole.
POLE_GOAL = np.array([3.14087836, -0.29627706, 2.07933269, 2.53502681, 0.5990405])
OPTIONS = PlannerOptions(goal_tolerance=0.1)


def _resimulated_error(q_start, q_goal, omega_trajectory):
    """q' = F(q) Omega(t) for the first-order-hold controls over [0, T] in one scipy call
    (not the planner's segment-wise DOP853), wrapped Euclidean goal error."""
    t = np.array(omega_trajectory.get_segment_times())
    omega = np.array([omega_trajectory.value(s).ravel() for s in t])

    def rhs(s, q):
        return PAIR.F(q) @ [np.interp(s, t, omega[:, 0]), np.interp(s, t, omega[:, 1])]

    sol = solve_ivp(rhs, (t[0], t[-1]), q_start, method="DOP853", rtol=1e-12, atol=1e-13,
                    max_step=float(np.min(np.diff(t))))  # fmt: skip
    assert sol.status == 0
    return float(np.linalg.norm(PAIR.coordinate_error(sol.y[:, -1], q_goal)))


def test_meridian_leg_keeps_v_and_its_reverse_retraces_it():
    t, q, omega = meridian_leg(PAIR, POLE_GOAL, 0, 0.3, 0.15)
    assert q[:, 1] == pytest.approx(POLE_GOAL[1], abs=1e-9)  # on the meridian
    assert PI - q[-1, 0] == pytest.approx(0.3, abs=1e-9)
    assert np.all(np.diff(q[:, 0]) < 0)  # away from the pole at u = pi
    # The piecewise-linear controls fly it with v_o within 1e-3; reversed and negated, they fly
    # the re-simulated end back to the goal (q' = F(q) Omega is linear in Omega).
    q_away = resimulate(PAIR, POLE_GOAL, t, omega, rtol=1e-12)[0]
    assert q_away[:, 1] == pytest.approx(POLE_GOAL[1], abs=1e-3)
    back = resimulate(PAIR, q_away[-1], t, -omega[::-1], rtol=1e-12)[0]
    assert PAIR.coordinate_error(back[-1], POLE_GOAL) == pytest.approx(np.zeros(5), abs=1e-6)
    assert near_pole(PAIR, POLE_GOAL, 0.01) == 0 and near_pole(PAIR, START, 0.3) is None


def test_near_pole_goal_converges_with_a_pole_approach_where_one_leg_fails():
    one_leg = dc.replace(OPTIONS, pole_approach=False, retry=[])
    failed = plan_kinematic_problem(PAIR, START, POLE_GOAL, 1.0, one_leg)
    assert failed.status == "tolerance_not_met" and failed.final_error > 0.5

    result = plan_kinematic_problem(PAIR, START, POLE_GOAL, 1.0, OPTIONS)
    assert result.status == "converged", result.message
    assert "pole approach" in result.chart and "pole approach at the goal" in result.message
    err = _resimulated_error(START, POLE_GOAL, result.omega_trajectory)
    assert err <= 0.1
    assert err == pytest.approx(result.final_error, abs=5e-3)
    # The last 0.15 s on the meridian: v_o' = 0 at each knot, including the junction, whose
    # control the middle leg's collocation had fixed (the controls are continuous there).
    assert np.abs(result.omega).max() <= OPTIONS.control_limit
    tail = np.flatnonzero(result.t >= 0.85 - 1e-12)
    assert len(tail) == 21 and result.t[tail[0]] == pytest.approx(0.85)
    v_rate = [(PAIR.F(result.q[k]) @ result.omega[k])[1] for k in tail]
    u_rate = [(PAIR.F(result.q[k]) @ result.omega[k])[0] for k in tail]
    assert v_rate == pytest.approx(np.zeros(len(tail)), abs=5e-3)
    assert u_rate == pytest.approx(np.full(len(tail), (0.3 - 7.1e-4) / 0.15), rel=1e-2)
    assert np.isfinite(result.cost) and result.cost > 0
    # The guess and the first iteration are shown over the whole task, legs included.
    for stage in (result.initial_guess, result.first_iteration):
        assert stage.t[0] == 0.0 and stage.t[-1] == pytest.approx(1.0)
        assert stage.q[-1] == pytest.approx(result.q[-1])


def test_near_pole_start_leaves_along_its_meridian():
    records = []
    result = plan_kinematic_problem(PAIR, POLE_GOAL, START, 1.0, OPTIONS, records.append)
    assert result.status == "converged", result.message
    assert "pole approach at the start" in result.message
    # The progress callback hears of the strategy before the middle leg's iterations.
    assert "start leg (object meridian)" in records[0]
    assert all(r.startswith("iDC iteration") for r in records[1:]) and len(records) > 1
    assert _resimulated_error(POLE_GOAL, START, result.omega_trajectory) <= 0.1
    head = result.t <= 0.15 + 1e-12
    assert result.q[head, 1] == pytest.approx(POLE_GOAL[1], abs=1e-3)


def test_pole_approach_must_be_a_boolean():
    with pytest.raises(OptionsError, match=r"^planner\.pole_approach: must be true or false"):
        PlannerOptions(pole_approach="yes").validate()
