"""Kinematic motion planner (thesis Ch. 3.6, 3.8): the worked examples converge, as checked by
re-simulating the returned controls independently; constraints hold; bad input gets a status."""

import dataclasses as dc
import json
import math
import types

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from scipy.integrate import solve_ivp

from rolling_drake.errors import OptionsError
from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import (
    PlannerOptions,
    kinematic_planner,
    plan_kinematic,
    plan_kinematic_problem,
)
from rolling_drake.planning.forward_mode import first_order_jacobian_batch
from rolling_drake.planning.idc import goal_representative
from rolling_drake.planning.initial_guess import initial_guess
from rolling_drake.visualization import SavePlanFigure

PI = math.pi
SPHERES = (
    RollingPair(object=Sphere(2.0), hand=Sphere(10.0)),
    [1.5707963, 0.7853982, 1.5707963, 0.0, 0.0],
    [2.19, -2.3561945, 0.96, 0.7853982, 0.0],
)
ELLIPSOIDS = (
    RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
    [PI / 2, 0.0, PI / 2, 0.0, 0.0],
    [PI / 2, 0.0, PI / 4, -PI / 2, -PI / 4],
)


def _independent_final_error(pair, q_start, q_goal, t, omega):
    """Integrates q' = F(q) Omega(t) for the piecewise-linear Omega over [0, T] in one go
    (scipy RK45, tight tolerances, the kinks handled by max_step), wrapped Euclidean error."""

    def rhs(s, q):
        w = [np.interp(s, t, omega[:, 0]), np.interp(s, t, omega[:, 1])]
        return pair.F(q) @ w

    sol = solve_ivp(
        rhs, (t[0], t[-1]), q_start, method="RK45", rtol=1e-11, atol=1e-12, max_step=t[1] - t[0]
    )
    assert sol.status == 0
    return float(np.linalg.norm(pair.coordinate_error(sol.y[:, -1], q_goal)))


@pytest.mark.parametrize("case", [SPHERES, ELLIPSOIDS], ids=["sphere_on_sphere", "ellipsoids"])
def test_worked_examples_converge(case, tmp_path):
    pair, q_start, q_goal = case
    lines = []
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0, PlannerOptions(), lines.append)
    assert result.status == "converged", result.message
    assert result.success and result.final_error <= 0.01
    assert len(lines) == len(result.iterations) >= 1
    assert lines[0].startswith("iDC iteration 1: N =   25, solver ")
    assert result.iterations[0]["segments"] == 25
    # The returned controls, re-simulated without the planner's code, reach the goal.
    err = _independent_final_error(pair, np.array(q_start), q_goal, result.t, result.omega)
    assert err <= 0.01
    assert err == pytest.approx(result.final_error, abs=1e-4)
    # The hard goal constraint holds at the collocation solution; a plan the shooting
    # correction finished returns its fine trajectory's knots instead (within eta of the goal).
    corrected = (
        "correction_steps" in result.iterations[-1]
        and result.iterations[-1]["fine_error_before_correction"]
        > result.iterations[-1]["fine_final_error"]
    )
    goal_gap = np.linalg.norm(pair.coordinate_error(result.q[-1], q_goal))
    assert goal_gap == pytest.approx(result.final_error, abs=1e-8) if corrected else goal_gap < 1e-6
    assert np.abs(result.q[0] - q_start).max() < 1e-9
    assert np.abs(result.omega).max() <= 30.0 + 1e-6
    # Rolling without slip: equal contact-path lengths on both bodies.
    assert result.path_length_hand == pytest.approx(result.path_length_object, rel=1e-3)
    assert result.q_trajectory.value(1.0).ravel() == pytest.approx(result.q[-1])
    json_path, npz_path = result.save(tmp_path)
    assert json_path.exists() and npz_path.exists()
    assert SavePlanFigure(result, tmp_path / "plan.png").stat().st_size > 1000
    data = np.load(npz_path)
    assert data["q"].shape == (len(result.t), 5) and "guess_q" in data


def test_forward_mode_jacobian_matches_autodiff():
    pair = ELLIPSOIDS[0]
    rng = np.random.default_rng(3)
    Q = np.column_stack(
        [rng.uniform(0.4, 2.7, 6), rng.uniform(-3, 3, 6), rng.uniform(0.4, 2.7, 6)]
        + [rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6)]
    )
    W = rng.normal(size=(6, 2))
    f, J = first_order_jacobian_batch(pair, Q, W)
    for k in range(6):
        x = InitializeAutoDiff(np.r_[Q[k], W[k]]).ravel()
        y = pair.first_order(x[:5], x[5:])
        np.testing.assert_allclose(ExtractValue(y).ravel(), f[k], atol=1e-12)
        np.testing.assert_allclose(ExtractGradient(y), J[k], atol=1e-11)


@pytest.mark.parametrize("kind", ["tsc_hand", "tsc_object"])
def test_two_state_control_is_admissible_and_reaches_its_coordinates(kind):
    pair, q_start, q_goal = ELLIPSOIDS
    q_goal_rep = np.array(q_start) + pair.coordinate_error(q_goal, q_start)
    t = np.linspace(0.0, 1.0, 26)
    guess = initial_guess(kind, pair, q_start, q_goal_rep, t, 1.0)
    rows = slice(2, 4) if kind == "tsc_hand" else slice(0, 2)
    np.testing.assert_allclose(guess.q[-1, rows], q_goal_rep[rows], atol=1e-6)
    # Admissible: the guess's q is the integral of its own controls.
    qdot = pair.first_order_batch(guess.q, guess.omega)
    np.testing.assert_allclose(
        np.gradient(guess.q, t, axis=0)[5:-5], qdot[5:-5], rtol=0.05, atol=2e-2
    )


def test_plan_kinematic_reads_a_scenario():
    pair, q_start, q_goal = SPHERES
    scenario = types.SimpleNamespace(
        pair=pair, q_start=q_start, q_goal=q_goal, duration=1.0,
        planner=PlannerOptions(collocation="hermite_simpson"),
    )  # fmt: skip
    assert plan_kinematic(scenario).status == "converged"
    scenario.q_goal = None
    assert plan_kinematic(scenario).status == "invalid_problem"


@pytest.mark.parametrize(
    "q_goal, duration, options, status, words",
    [
        ([2.19, -2.36, 4.0, 0.78, 0.0], 1.0, None, "invalid_problem", "q_goal"),
        ([2.19, math.nan, 0.96, 0.78, 0.0], 1.0, None, "invalid_problem", "not finite"),
        ([2.19, -2.36, 0.96, 0.78, 0.0], 0.0, None, "invalid_problem", "duration"),
        ([2.19, -2.36, 0.96, 0.78, 0.0], -1.0, None, "invalid_problem", "duration"),
        ([2.19, -2.36, 0.96, 0.78, 0.0], math.inf, None, "invalid_problem", "duration"),
        ([2.19, -2.36], 1.0, None, "invalid_problem", "5 entries"),
        (
            [2.19, -2.36, 0.96, 0.78, 0.0],
            1.0,
            PlannerOptions(solver="fmincon"),
            "invalid_problem",
            "planner.solver",
        ),
        (  # rejected once, up front: not in every solve and retry
            [2.19, -2.36, 0.96, 0.78, 0.0],
            1.0,
            PlannerOptions(solver_options={"linear_solver": "mumps"}),
            "invalid_problem",
            "planner.solver_options: ipopt rejects: Error setting IPOPT string option "
            "linear_solver='mumps'",
        ),
    ],
)
def test_bad_input_gets_a_status(q_goal, duration, options, status, words):
    pair, q_start, _ = SPHERES
    result = plan_kinematic_problem(pair, q_start, q_goal, duration, options)
    assert result.status == status and not result.success
    assert words in result.message
    assert result.iterations == []
    assert result.to_json_dict()["status"] == status
    assert "status" in json.loads(json.dumps(result.to_json_dict()))


def test_equal_spheres_are_uncontrollable():
    pair = RollingPair(object=Sphere(3.0), hand=Sphere(3.0))
    result = plan_kinematic_problem(pair, SPHERES[1], SPHERES[2], 1.0)
    assert result.status == "uncontrollable"
    assert "equal radius" in result.message


def test_solver_unavailable(monkeypatch):
    class Unavailable:
        def available(self):
            return False

        def enabled(self):
            return False

    monkeypatch.setattr(kinematic_planner, "make_solver", lambda name: Unavailable())
    result = plan_kinematic_problem(*SPHERES, 1.0, PlannerOptions(solver="snopt"))
    assert result.status == "solver_unavailable" and "snopt" in result.message


def test_second_chart_mapping_preserves_the_contact_state():
    from rolling_drake.planning.charts import map_controls, map_state, second_chart_pair

    pair = SPHERES[0]
    q_start, q_goal = np.array([PI / 2, 0, PI / 2, 0, 0]), np.array([0.05, 1.0, 3.1, -2.0, 0.5])
    pair2 = second_chart_pair(pair, q_start, q_goal, 0.3)
    assert pair2 is not None and pair2.hand.rotation_rpy is not None
    for q in (q_start, q_goal, np.array([1.0, 0.3, 2.0, -1.0, 0.7])):
        q2 = map_state(pair, pair2, q)
        assert min(q2[0], PI - q2[0]) > 0.3 or q is not q_goal  # the goal is off the new poles
        np.testing.assert_allclose(
            pair.object_pose(q).GetAsMatrix4(), pair2.object_pose(q2).GetAsMatrix4(), atol=1e-12
        )
        np.testing.assert_allclose(
            pair.coordinate_error(map_state(pair2, pair, q2), q), 0, atol=1e-12
        )
        # The same motion: mapped controls give the mapped velocity (pushed forward exactly).
        w = np.array([0.3, -1.2])
        w2 = map_controls(pair, pair2, q, w)
        eps = 1e-7
        q2_next = map_state(pair, pair2, q + eps * pair.first_order(q, w))
        np.testing.assert_allclose((q2_next - q2) / eps, pair2.first_order(q2, w2), atol=1e-4)


def test_batch_chart_mapping_matches_the_single_state_mapping():
    from rolling_drake.planning.charts import (
        map_controls,
        map_controls_batch,
        map_state,
        map_states,
        second_chart_pair,
    )

    rng = np.random.default_rng(4)
    Q = np.column_stack([rng.uniform(0.2, 2.9, 20), rng.uniform(-PI, PI, 20),
                         rng.uniform(0.2, 2.9, 20), rng.uniform(-PI, PI, 20),
                         rng.uniform(-PI, PI, 20)])  # fmt: skip
    W = rng.normal(size=(20, 2))
    pair = RollingPair(
        object=Sphere(2.0, inward=True, rotation_rpy=(0.1, 0.2, 0.3)), hand=Sphere(1.0)
    )
    pair2 = second_chart_pair(pair, Q[0], np.array([0.05, 1.0, 3.1, -2.0, 0.5]), 0.3)
    for a, b in ((pair, pair2), (pair2, pair)):
        single = np.array([map_state(a, b, q) for q in Q])
        np.testing.assert_allclose(b.coordinate_error(map_states(a, b, Q), single), 0, atol=1e-13)
        controls = np.array([map_controls(a, b, q, w) for q, w in zip(Q, W, strict=True)])
        np.testing.assert_allclose(map_controls_batch(a, b, Q, W), controls, atol=1e-13)


def test_near_pole_goal_is_planned_in_a_second_chart():
    pair = SPHERES[0]
    q_start, q_goal = [PI / 2, 0, PI / 2, 0, 0], [0.05, 1.0, 3.1, -2.0, 0.5]
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert result.status == "converged", result.message
    assert result.chart.startswith("second chart")
    # The controls, mapped back (densely: the frame change is nonlinear), drive the original
    # chart's pair to the goal too.
    omega = result.omega_trajectory
    t = np.array(omega.get_segment_times())
    values = np.array([omega.value(x).ravel() for x in t])
    err = _independent_final_error(pair, np.array(q_start), q_goal, t, values)
    assert err <= 0.01
    assert err == pytest.approx(result.final_error, abs=1e-3)


def test_retry_rescues_a_goal_the_first_attempt_misses():
    """A Table 3.3 goal (seed 20240, #17) where the thesis's iDC (trapezoidal/tsc_hand, no
    shooting correction) ends above eta = 0.1; the default retry (hermite_simpson/tsc_hand)
    converges. With the shooting correction the first attempt converges already."""
    pair = SPHERES[0]
    goal = [0.046557309826216864, 0.33390568612111426, 2.009713035178143, -1.6375945009309922,
            1.8900764240034933]  # fmt: skip
    start = [PI / 2, 0.0, PI / 2, 0.0, 0.0]
    thesis = PlannerOptions(goal_tolerance=0.1, shooting_correction=False)
    first = plan_kinematic_problem(pair, start, goal, 1.0, dc.replace(thesis, retry=[]))
    assert first.status == "tolerance_not_met"
    corrected = plan_kinematic_problem(pair, start, goal, 1.0, PlannerOptions(goal_tolerance=0.1))
    assert corrected.status == "converged" and corrected.attempts == ["trapezoidal/tsc_hand"]
    result = plan_kinematic_problem(pair, start, goal, 1.0, thesis)
    assert result.status == "converged", result.message
    assert result.attempts == ["trapezoidal/tsc_hand", "hermite_simpson/tsc_hand"]
    assert "retry hermite_simpson/tsc_hand" in result.message
    assert result.final_error <= 0.1
    with pytest.raises(OptionsError, match=r"^planner\.retry: 'cubic/tsc_hand'"):
        PlannerOptions(retry=["cubic/tsc_hand"]).validate()


def test_a_goal_half_a_turn_away_is_reached_the_way_it_is_given():
    """3.8.1's v_o goes from pi/4 to -3 pi/4, half a turn: both directions are equally near,
    and the input's rounding must not choose. Planned as given (v_o decreasing), the cost
    matches the thesis's 5.3; the other way round costs 9.3."""
    pair, q_start, q_goal = SPHERES
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert result.status == "converged", result.message
    assert result.q[-1, 1] == pytest.approx(q_goal[1], abs=0.01)  # not q_goal[1] + 2 pi
    assert result.cost <= 5.3
    other_way = list(q_goal)
    other_way[1] += 2 * PI - 1e-5  # clearly nearer the other way
    detour = plan_kinematic_problem(pair, q_start, other_way, 1.0)
    assert detour.q[-1, 1] == pytest.approx(q_goal[1] + 2 * PI, abs=0.01)
    assert detour.cost > 1.5 * result.cost


@pytest.mark.parametrize("r_object, r_hand", [(1e-6, 1.0), (1e6, 1.0)])
def test_sizes_out_of_scale_with_the_control_limit_are_invalid_at_once(r_object, r_hand):
    """A radius ratio of 1e6 needs |Omega| ~ 1e6 rad/s (contact speed / (1/r_o + 1/r_h)):
    rejected before any guess is integrated (it used to hang there), naming the cause."""
    pair = RollingPair(object=Sphere(r_object), hand=Sphere(r_hand))
    _, q_start, q_goal = SPHERES
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert result.status == "invalid_problem" and not result.success
    assert "planner.control_limit" in result.message and "control_limit 30" in result.message
    assert result.iterations == [] and result.solve_time_s < 5.0
    # The bound: the longer contact chord over T, times the relative curvature 1/r_o + 1/r_h.
    chords = [
        np.linalg.norm(
            np.asarray(s.position(*np.array(q_goal)[rows]), float)
            - np.asarray(s.position(*np.array(q_start)[rows]), float)
        )
        for s, rows in ((pair.object, slice(0, 2)), (pair.hand, slice(2, 4)))
    ]
    bound = max(chords) * (1.0 / r_object + 1.0 / r_hand)
    rep = goal_representative(pair, np.array(q_start), np.array(q_goal))
    assert kinematic_planner.control_lower_bound(pair, q_start, rep, 1.0) == pytest.approx(
        bound, rel=1e-9
    )
    assert f"needs |omega| >= {bound:.3g} rad/s" in result.message


def test_control_lower_bound_holds_for_a_converged_plan():
    pair, q_start, q_goal = SPHERES
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert result.status == "converged"
    rep = goal_representative(pair, np.array(q_start), np.array(q_goal))
    bound = kinematic_planner.control_lower_bound(pair, q_start, rep, 1.0)
    assert 1.0 < bound <= np.linalg.norm(result.omega, axis=1).max()


def test_a_two_state_guess_out_of_scale_is_invalid_at_once():
    """A tiny ellipsoid (no sphere bound): the TSC guess's start control names the cause."""
    pair = RollingPair(object=Ellipsoid(1e-6, 1e-6, 1.5e-6), hand=Ellipsoid(3, 3, 5))
    _, q_start, q_goal = ELLIPSOIDS
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert result.status == "invalid_problem"
    assert "two-state-control guess (tsc_hand) needs |omega| = " in result.message
    assert "100 x control_limit 30" in result.message and result.solve_time_s < 5.0


def _one_iteration_plan():
    pair, q_start, q_goal = SPHERES
    options = PlannerOptions(max_iterations=1, retry=[])
    return plan_kinematic_problem(pair, q_start, q_goal, 1.0, options)


def _assert_holds_iteration_1(result):
    reference = _one_iteration_plan()
    assert result.status == "interrupted" and not result.success
    assert len(result.iterations) == 1 and result.iterations[0]["segments"] == 25
    assert "kept iteration 1 (N = 25" in result.message
    np.testing.assert_allclose(result.t, reference.t)
    np.testing.assert_allclose(result.q, reference.q, atol=1e-9)
    np.testing.assert_allclose(result.omega, reference.omega, atol=1e-9)
    assert result.final_error == pytest.approx(result.iterations[0]["fine_final_error"])
    assert result.final_error == pytest.approx(reference.final_error, rel=1e-6)
    assert json.loads(json.dumps(result.to_json_dict()))["status"] == "interrupted"


def test_ctrl_c_during_iteration_2_keeps_iteration_1(monkeypatch):
    from rolling_drake.planning import idc

    calls, solve = [], idc.solve_collocation

    def interrupted_second_solve(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return solve(*args, **kwargs)

    monkeypatch.setattr(idc, "solve_collocation", interrupted_second_solve)
    pair, q_start, q_goal = SPHERES
    result = plan_kinematic_problem(pair, q_start, q_goal, 1.0)
    assert len(calls) == 2 and result.attempts == ["trapezoidal/tsc_hand"]
    _assert_holds_iteration_1(result)


def test_ctrl_c_from_the_progress_callback_keeps_the_finished_iteration():
    def interrupt(line):
        assert line.startswith("iDC iteration 1:")
        raise KeyboardInterrupt

    pair, q_start, q_goal = SPHERES
    _assert_holds_iteration_1(plan_kinematic_problem(pair, q_start, q_goal, 1.0, None, interrupt))
