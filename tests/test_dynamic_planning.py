"""Dynamic planning (Ch. 5.7) and dynamic TVLQR (Ch. 5.8) on the ball-on-plate task."""

import dataclasses as dc

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_drake.compiled import CompiledRollingDynamics, find_c_compiler
from rolling_drake.control.dynamic_tvlqr import default_dynamic_tvlqr_options
from rolling_drake.planning.dynamic_planner import (
    DynamicPlannerOptions,
    plan_dynamic,
    plan_dynamic_problem,
    planning_model,
)
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows import stabilize_dynamic_plan

pytestmark = pytest.mark.skipif(
    find_c_compiler() is None,
    reason="Python path: minutes per plan (test_compiled_fallback.py plans on it)",
)


@pytest.fixture(scope="module")
def reorient():
    scenario = LoadScenario("ball_on_plate_reorient")
    return scenario, plan_dynamic(scenario)


def test_ball_on_plate_reorientation_converges(reorient):
    scenario, plan = reorient
    assert plan.status == "converged", plan.message
    assert plan.final_error <= 0.1
    assert len(plan.iterations) <= 4
    # Table 5.3 targets: hand path <= 0.24 m, open-loop fine error <= 0.07.
    assert plan.path_length_hand <= 0.24
    assert plan.final_error <= 0.07
    assert plan.s.shape[1] == 16 and plan.u.shape[1] == 2
    assert np.all(np.abs(plan.u) <= 50.0 + 1e-6)


def test_plan_replays_to_its_reported_error_in_the_python_model(reorient):
    """Re-simulate the plan's first-order-hold controls in the (uncompiled) Python model: the
    reported fine error is reproduced, independently of the planner's own re-simulation."""
    scenario, plan = reorient
    python = scenario.make_dynamics()
    python = getattr(python, "model", python)  # the default backend may be the compiled one
    view = planning_model(python, scenario.dynamic_planner)

    def rhs(t, x):
        u = [np.interp(t, plan.t, plan.u[:, i]) for i in range(2)]
        return view.state_derivative(x, u)

    sol = solve_ivp(
        rhs,
        (0.0, plan.t[-1]),
        plan.s[0],
        method="DOP853",
        rtol=1e-9,
        atol=1e-11,
        max_step=plan.t[1] - plan.t[0],
    )
    error = sol.y[:, -1] - np.asarray(plan.s_goal)
    error[[0, 1, 2, 7]] = (error[[0, 1, 2, 7]] + np.pi) % (2 * np.pi) - np.pi
    assert np.linalg.norm(error) == pytest.approx(plan.final_error, abs=2e-3)


def test_plan_respects_the_contact_wrench_limits(reorient):
    scenario, plan = reorient
    view = planning_model(scenario.make_dynamics(), scenario.dynamic_planner)
    for x, u in zip(plan.s, plan.u, strict=True):
        w = view.contact_wrench(x, u)
        assert w[5] > 0
        assert np.hypot(w[3], w[4]) <= scenario.friction.mu_s * w[5] + 1e-6
    assert plan.min_normal_force > 0 and plan.max_friction_ratio < 1.0


def test_dynamic_tvlqr_removes_the_collocation_error(reorient):
    """Thesis 5.8.1: open loop 0.07 -> closed loop 0.002 (deviation from the nominal at t_f)."""
    scenario, plan = reorient
    full = scenario.make_dynamics()  # compiled by default (dynamics_backend auto)
    assert isinstance(full, CompiledRollingDynamics)
    view = planning_model(full, scenario.dynamic_planner)
    metrics, _ = stabilize_dynamic_plan(
        view, plan, default_dynamic_tvlqr_options(scenario.dynamic_planner)
    )
    assert metrics["final_error_closed_loop"] <= 0.002
    assert metrics["final_error_closed_loop"] < 0.1 * metrics["final_error_open_loop"]
    assert metrics["tangent_space_dimension"] == 14  # 16 states less the 2 rolling constraints
    assert 1 <= metrics["gramian_rank"] <= 14
    assert not metrics["termination_closed_loop"]


def test_release_goal_that_rotation_alone_cannot_reach_is_infeasible_and_named():
    """Stationary-to-free-flight with only plate rotations: f_z = 0 at t_f cannot be met."""
    scenario = LoadScenario("ball_on_plate_reorient")
    scenario.dynamic_planner.goal_type = "free_flight"
    scenario.dynamic_planner.max_iterations = 1
    plan = plan_dynamic(scenario)
    assert plan.status == "infeasible"
    assert "release" in plan.violated_constraint
    assert "release" in plan.message


def test_bad_requests_get_a_status_not_a_traceback():
    scenario = LoadScenario("ball_on_plate_reorient")
    view = planning_model(scenario.make_dynamics(), scenario.dynamic_planner)
    x0 = view.reduce_state(scenario.initial_state())
    bad = DynamicPlannerOptions(goal_type="teleport")
    result = plan_dynamic_problem(view, x0, x0, 1.0, bad)
    assert result.status == "invalid_problem" and "goal_type" in result.message
    result = plan_dynamic_problem(view, x0[:5], x0, 1.0)
    assert result.status == "invalid_problem" and "16 states" in result.message
    result = plan_dynamic_problem(view, x0, x0, -1.0)
    assert result.status == "invalid_problem" and "duration" in result.message
    outside = x0.copy()
    outside[3] = 4.0  # u_o beyond the sphere chart's range (0, pi)
    result = plan_dynamic_problem(view, x0, outside, 1.0)
    assert result.status == "invalid_problem" and "valid rolling state" in result.message
    misspelled = dc.replace(scenario.dynamic_planner, solver_options={"major_iteration_limt": 5})
    result = plan_dynamic_problem(view, x0, x0, 1.0, misspelled)
    assert result.status == "invalid_problem" and result.iterations == []
    assert "dynamic_planner.solver_options" in result.message
    assert "major_iteration_limt" in result.message


@pytest.mark.parametrize("hermite_simpson", [False, True])
def test_collocation_defect_gradients_match_finite_differences(hermite_simpson):
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    from rolling_drake.compiled.batch import BatchDynamics
    from rolling_drake.planning.trapezoid import trapezoidal_defects

    scenario = LoadScenario("ball_on_plate_reorient")
    view = planning_model(scenario.make_dynamics(), scenario.dynamic_planner)
    batch = BatchDynamics(view)

    def evaluate(X, U, jacobians):
        out = batch.evaluate(X, U, jacobians)
        return (out[0], out[2]) if jacobians else out[0]

    rng = np.random.default_rng(3)
    x0 = view.reduce_state(scenario.initial_state())
    X = x0 + 0.01 * rng.normal(size=(4, 16))
    U = rng.normal(size=(4, 2))
    fn, pattern = trapezoidal_defects(evaluate, 16, 2, 4, 0.04, hermite_simpson)
    x = np.concatenate([X.ravel(), U.ravel()])
    G = ExtractGradient(fn(InitializeAutoDiff(x)))
    step = 1e-6
    G_fd = np.column_stack(
        [(fn(x + step * e) - fn(x - step * e)) / (2 * step) for e in np.eye(len(x))]
    )
    np.testing.assert_allclose(G, G_fd, atol=1e-5 * max(1.0, np.abs(G).max()))
    mask = np.zeros_like(G, dtype=bool)
    rows, cols = zip(*pattern, strict=True)
    mask[list(rows), list(cols)] = True
    assert np.all(G[~mask] == 0.0)  # the declared sparsity covers every nonzero


def test_hermite_simpson_plan_is_more_accurate_than_trapezoidal(reorient):
    _, trapezoidal = reorient
    scenario = LoadScenario("ball_on_plate_reorient")
    scenario.dynamic_planner.collocation = "hermite_simpson"
    plan = plan_dynamic(scenario)
    assert plan.status == "converged"
    assert plan.final_error < 0.5 * trapezoidal.final_error


def test_linear_control_subset_plans_on_the_full_model():
    """controls: linear -> 22 states, inputs (a_x, a_y, a_z); a stationary hold is trivially
    optimal (zero hand acceleration) and the plan keeps the ball at rest."""
    scenario = LoadScenario("ball_on_plate_reorient")
    options = DynamicPlannerOptions(
        model="full", controls="linear", segments=10, max_iterations=1, control_limit=[5.0]
    )
    view = planning_model(scenario.make_dynamics(), options)
    assert view.num_states == 22 and view.input_names == ("a_x", "a_y", "a_z")
    s0 = scenario.initial_state()
    plan = plan_dynamic_problem(view, s0, s0, 0.5, options)
    assert plan.status == "converged", plan.message
    assert plan.final_error < 1e-6
    np.testing.assert_allclose(plan.u, 0.0, atol=1e-6)
    assert plan.min_normal_force == pytest.approx(0.05 * 9.81, rel=1e-6)


def test_ctrl_c_keeps_the_finished_iteration_and_writes_nothing(tmp_path, monkeypatch):
    """A KeyboardInterrupt after iteration 1 (raised by the progress callback) returns
    iteration 1's trajectory, status interrupted; the planner writes no files."""
    monkeypatch.chdir(tmp_path)
    scenario = LoadScenario("ball_on_plate_reorient")
    options = DynamicPlannerOptions(
        model="full", controls="linear", segments=10, max_iterations=1, control_limit=[5.0]
    )
    view = planning_model(scenario.make_dynamics(), options)
    s0 = scenario.initial_state()
    reference = plan_dynamic_problem(view, s0, s0, 0.5, options)
    lines = []

    def interrupt(line):
        lines.append(line)
        raise KeyboardInterrupt

    more = dc.replace(options, max_iterations=3)
    plan = plan_dynamic_problem(view, s0, s0, 0.5, more, interrupt)
    assert lines[0].startswith("iDC iteration 1: N =   10,")
    assert plan.status == "interrupted" and not plan.success
    assert "kept iteration 1" in plan.message and len(plan.iterations) == 1
    np.testing.assert_allclose(plan.t, reference.t)
    np.testing.assert_allclose(plan.u, reference.u, atol=1e-9)
    np.testing.assert_allclose(plan.s, reference.s, atol=1e-9)
    assert plan.final_error == pytest.approx(reference.final_error, abs=1e-12)
    assert list(tmp_path.iterdir()) == []
