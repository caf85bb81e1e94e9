"""The planner's optional controllability term (RD-4 item 5): exact second derivatives, the
knot Gramian against Eq 3.12, its gradient, and its effect on a near-degenerate task."""

import math

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.control import (
    TvlqrOptions,
    piecewise_controllability_gramian,
    simulate_nominal,
)
from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import PlannerOptions, plan_kinematic_problem
from rolling_drake.planning.controllability_cost import (
    first_order_hessian_batch,
    knot_gramian,
    trace_inverse_cost,
)
from rolling_drake.planning.forward_mode import first_order_jacobian_batch
from rolling_drake.systems import KinematicRollingPlant
from rolling_drake.workflows import closed_loop_recovery

PI = math.pi
START = np.array([PI / 2, 0.0, PI / 2, 0.0, 0.0])
PAIRS = {
    "ellipsoids": RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
    "spheres": RollingPair(object=Sphere(2.0), hand=Sphere(10.0)),
}


def random_states(rng, n):
    lo, hi = np.array([0.5, -3, 0.5, -3, -3]), np.array([2.6, 3, 2.6, 3, 3])
    return rng.uniform(lo, hi, size=(n, 5)), rng.normal(size=(n, 2))


@pytest.mark.parametrize("name", PAIRS)
def test_second_derivatives_match_differences_of_the_exact_jacobian(name):
    pair = PAIRS[name]
    Q, W = random_states(np.random.default_rng(1), 8)
    qdot, J, H = first_order_hessian_batch(pair, Q, W)
    qdot_ref, J_ref = first_order_jacobian_batch(pair, Q, W)
    np.testing.assert_allclose(qdot, qdot_ref, atol=1e-14)
    np.testing.assert_allclose(J, J_ref, atol=1e-13)
    step = 1e-6
    for col in range(7):
        dQ, dW = np.zeros_like(Q), np.zeros_like(W)
        (dQ if col < 5 else dW)[:, col % 5 if col < 5 else col - 5] = step
        _, Jp = first_order_jacobian_batch(pair, Q + dQ, W + dW)
        _, Jm = first_order_jacobian_batch(pair, Q - dQ, W - dW)
        np.testing.assert_allclose(H[..., col], (Jp - Jm) / (2 * step), atol=2e-8)
    np.testing.assert_allclose(H, H.transpose(0, 1, 3, 2), atol=1e-12)  # symmetric
    assert np.abs(H[:, :, 5:, 5:]).max() == 0.0  # q' is linear in Omega


def test_knot_gramian_converges_to_the_integrated_gramian_at_first_order():
    pair = PAIRS["ellipsoids"]
    tk = np.linspace(0.0, 1.0, 11)
    omega = np.column_stack([2 + np.sin(4 * tk), 1.5 * np.cos(3 * tk)])
    command = PiecewisePolynomial.FirstOrderHold(tk, omega.T)
    plant = KinematicRollingPlant(pair)
    nominal = simulate_nominal(plant, START, command, 1.0)
    exact = piecewise_controllability_gramian(plant, nominal).W
    errors = []
    for n in (100, 200):
        t = np.linspace(0.0, 1.0, n + 1)
        Q = np.array([nominal.state.value(x).ravel() for x in t])
        W = np.array([command.value(x).ravel() for x in t])
        _, J = first_order_jacobian_batch(pair, Q, W)
        errors.append(np.linalg.norm(knot_gramian(J, 1.0 / n) - exact) / np.linalg.norm(exact))
    assert errors[0] < 0.02
    assert 0.4 < errors[1] / errors[0] < 0.6  # first order in h


@pytest.mark.parametrize("name", PAIRS)
def test_trace_inverse_gradient_matches_central_differences(name):
    pair = PAIRS[name]
    K = 11
    t = np.linspace(0.0, 1.0, K)
    Q = np.linspace(START, START + [0.4, 1.0, -0.5, 0.5, 0.3], K)
    W = np.column_stack([np.sin(3 * t) + 1.0, np.cos(2 * t)])
    h = 1.0 / (K - 1)
    value, grad = trace_inverse_cost(pair, Q, W, h)
    assert value == pytest.approx(trace_inverse_cost(pair, Q, W, h, gradient=False)[0], rel=1e-12)
    step, fd = 1e-6, np.zeros_like(grad)
    for k in range(K):
        for col in range(7):
            Zp, Zm = np.hstack([Q, W]), np.hstack([Q, W])
            Zp[k, col] += step
            Zm[k, col] -= step
            vp = trace_inverse_cost(pair, Zp[:, :5], Zp[:, 5:], h, gradient=False)[0]
            vm = trace_inverse_cost(pair, Zm[:, :5], Zm[:, 5:], h, gradient=False)[0]
            fd[k, col] = (vp - vm) / (2 * step)
    np.testing.assert_allclose(grad, fd, atol=1e-5 * np.abs(grad).max())


def test_negative_weight_is_an_invalid_problem():
    result = plan_kinematic_problem(
        PAIRS["spheres"], START, START + 0.1, 1.0, PlannerOptions(controllability_weight=-1.0)
    )
    assert result.status == "invalid_problem" and "controllability_weight" in result.message


def test_the_term_steers_a_degenerate_plan_to_full_rank_and_better_recovery():
    # Goal: where the Fig 3.3 equator roll ends. Without the term the plan is that roll (rank 4).
    pair = RollingPair(object=Sphere(1.0), hand=Sphere(3.0))
    goal = [PI / 2, PI, PI / 2, -PI / 3, 0.0]
    fig_3_9 = np.array([0.1, 0.05, -0.05, -0.1, 0.0])
    eps = 0.25 * np.array([fig_3_9, [-0.08, 0.1, 0.06, 0.03, 0.05], [0.05, -0.1, -0.1, 0.0, 0.1]])
    table_3_2 = TvlqrOptions(Q=[100.0] * 5, R=[0.1] * 2, Qf=[1e5] * 5, command_limits=[30.0] * 2)
    reports = {}
    for weight in (0.0, 1e-3):
        plan = plan_kinematic_problem(
            pair, START, goal, 1.0, PlannerOptions(controllability_weight=weight)
        )
        assert plan.status == "converged", plan.message
        nominal = simulate_nominal(KinematicRollingPlant(pair), START, plan.omega_trajectory, 1.0)
        reports[weight] = closed_loop_recovery(
            lambda: KinematicRollingPlant(pair), nominal, eps, table_3_2
        )
    plain, steered = reports[0.0], reports[1e-3]
    assert plain.gramian["gramian_rank"] == 4 and plain.gramian["gramian_min_eigenvalue"] < 1e-10
    assert steered.gramian["gramian_rank"] == 5
    assert steered.gramian["gramian_min_eigenvalue"] > 1e-4
    assert not plain.failures and not steered.failures
    # The rank-4 plan keeps most of the error; the full-rank one removes it.
    assert np.all(plain.final_errors > 0.1 * plain.initial_errors)
    assert np.median(steered.final_errors) < 0.1 * np.median(plain.final_errors)
