"""The throw planner (planning/throw.py, thesis 5.9.5): the thesis's example plans within its
budget and the arm's limits, and the hybrid plant's simulation of the plan (release, flight,
touch-down) agrees with the plan and with the analytic ballistic flight."""

import math

import numpy as np
import pytest

from rolling_drake.dynamics import planar_arm
from rolling_drake.dynamics.planar_arm import build_planar_arm
from rolling_drake.experiments.hand_level import simulate_hand_plan
from rolling_drake.hybrid.planar import FLIGHT, IMPACT, ROLLING, PlanarHybridModel
from rolling_drake.planning import throw
from rolling_drake.scenarios import LoadScenario
from rolling_drake.scenarios.builders import make_planar_model


@pytest.fixture(scope="module")
def setup():
    scenario = LoadScenario("planar_station")
    model = PlanarHybridModel(
        make_planar_model(scenario), plate_width=scenario.station.arm.plate_width
    )
    arm = build_planar_arm(scenario.station.arm)
    plan = throw.plan_throw(model, arm)
    run = simulate_hand_plan(model, plan.hand_acceleration, plan.start, plan.t_land + 0.2)
    return model, arm, plan, run


def test_the_plan_turns_the_object_by_pi_and_lands_at_the_start(setup):
    model, _, plan, _ = setup
    assert plan.info["status"] == "converged"
    theta0 = plan.start[8]
    turn = plan.landing[2] - theta0
    assert abs(abs(turn) - math.pi) < 1e-3
    np.testing.assert_allclose(plan.landing[0], plan.start[6], atol=4e-4)
    # Touching the flat hand at home lying on its side: the centre a above the plate.
    assert plan.landing[1] == pytest.approx(model.curve.a, abs=1e-9)
    np.testing.assert_allclose(plan.catch_pose, [0.0, 0.0, 0.0])
    assert plan.t_throw < plan.t_arrive < plan.t_land
    # Thesis target: the plan in <= 5 s (wall time, on a shared 2-core machine).
    assert plan.info["plan_time_s"] < 30.0


def test_the_hybrid_simulation_releases_flies_and_lands_as_planned(setup):
    model, _, plan, run = setup
    modes = [r.mode for r in run.history]
    assert modes[:4] == [ROLLING, FLIGHT, IMPACT, ROLLING]
    release, touchdown = run.history[1], run.history[2]
    assert release.guard == "contact_lost"
    assert release.time == pytest.approx(plan.t_throw, abs=1e-6)
    assert touchdown.time == pytest.approx(plan.t_land, abs=2e-4)
    # The impact on the planned landing pose: the centre and the world angle (within the
    # plan's 1e-3 rad: its RK4 rolling phase differs from the simulation's by ~2e-4 rad/s).
    np.testing.assert_allclose(touchdown.state[6:8], plan.landing[0:2], atol=2e-4)
    assert touchdown.state[8] == pytest.approx(plan.landing[2], abs=1e-3)


def test_the_simulated_flight_is_the_release_states_parabola_and_constant_spin(setup):
    model, _, plan, run = setup
    release = run.history[1]
    body0 = np.array(release.state[6:12])
    # The plan's release state is the simulation's: the planner's 100-step RK4 (the
    # trapezoids' corners inside steps) against the error-controlled RK3 differ by ~2e-4.
    np.testing.assert_allclose(body0, plan.release[6:12], atol=5e-4)
    flying = (run.mode == FLIGHT) & (run.t > release.time)
    assert flying.sum() > 100
    for t, body in zip(run.t[flying], run.body[flying], strict=True):
        expected = throw.ballistic_flight(body0, model.gravity, t - release.time)
        np.testing.assert_allclose(body, expected, atol=1e-7)
    # The analytic parabola's apex: v_z^2 / (2 g) above the release height.
    apex = np.max(run.body[flying, 1])
    g = -model.gravity[1]
    assert apex == pytest.approx(body0[1] + body0[4] ** 2 / (2 * g), abs=1e-5)


def test_the_arm_limits_hold_along_the_simulated_plan(setup):
    """An independent check through the MultibodyPlant: inverse kinematics, joint velocities and
    task-space inverse dynamics (with the object's wrench while it rolls) every 10 ms."""
    model, arm, plan, run = setup
    context = arm.plant.CreateDefaultContext()
    worst_v, worst_tau = 0.0, 0.0
    for k in range(0, len(run.t), 5):
        t, x, mode = run.t[k], run.x[k], run.mode[k]
        if t > plan.t_land:
            break
        u = plan.hand_acceleration(t)
        pose_T = planar_arm.table_pose_from_s(x[0:3], arm.home_hand_position)
        q = planar_arm.joint_positions_from_hand_pose(arm, pose_T)
        planar_arm.set_arm_state(arm, context, q, np.zeros(3))
        v = planar_arm.joint_velocities_from_body_twist(arm, context, x[3:6])
        planar_arm.set_arm_state(arm, context, q, v)
        terms = planar_arm.arm_terms(arm, context)
        wrench = None
        if mode == ROLLING:
            on_plate = planar_arm.plate_wrench_from_contact_wrench(
                model.contact_wrench(ROLLING, x, u), x[13]
            )
            wrench = planar_arm.table_wrench_from_body(pose_T[0], on_plate)
        a_T = planar_arm.table_acceleration_from_body(pose_T[0], x[3:6], u)
        tau, _ = planar_arm.inverse_dynamics_torque(terms, a_T, wrench)
        worst_v = max(worst_v, float(np.max(np.abs(v) / arm.velocity_limits)))
        worst_tau = max(worst_tau, float(np.max(np.abs(tau) / arm.torque_limits)))
    assert worst_v <= 1.0
    assert worst_tau <= 1.0
    # The planner's own bookkeeping agrees (its samples are a subset of the motion).
    assert plan.info["max_velocity_use"] <= plan.info["budget"]["velocity_use"] + 1e-4
    assert worst_v == pytest.approx(plan.info["max_velocity_use"], abs=0.05)


def test_the_contact_holds_with_margin_until_the_release(setup):
    model, _, plan, run = setup
    weight = model.mass * -model.gravity[1]
    rolling = (run.mode == ROLLING) & (run.t < plan.t_throw)
    for t, x in zip(run.t[rolling], run.x[rolling], strict=True):
        _, fx, fz = model.contact_wrench(ROLLING, x, plan.hand_acceleration(t))
        assert fz >= 0.2 * weight * 0.99
        assert abs(fx) <= 0.7 * model.mu_s * fz * 1.01


def test_trapezoids_and_the_return_quintic():
    p = np.array([0.4, 2.0, 0.25, 0.5, -1.0, 0.0, 1.0, 0.0, 0.0, 1.0])
    # alpha: on at 0.1 s, off at 0.1 + 0.5 * 0.3 = 0.25 s, 0.03 s ramps.
    t = np.array([0.05, 0.115, 0.2, 0.24, 0.3])
    np.testing.assert_allclose(throw.trapezoids(p, t, 0.03)[:, 0], [0, 1.0, 2.0, 2.0 / 3, 0])
    np.testing.assert_allclose(throw.trapezoids(p, t, 0.03)[:, 1], [-1, -1, -1, -1, -1])
    c = throw.quintic_hand_motion(
        [0.1, 0.2, 0.3], [1.0, -1.0, 0.5], [2.0, 0.0, -3.0], [0, 0, 0], 0.5
    )
    p0, v0, a0 = throw.quintic_samples(c, [0.0])
    p1, v1, a1 = throw.quintic_samples(c, [0.5])
    np.testing.assert_allclose(p0[0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(v0[0], [1.0, -1.0, 0.5])
    np.testing.assert_allclose(a0[0], [2.0, 0.0, -3.0])
    np.testing.assert_allclose(np.concatenate([p1[0], v1[0], a1[0]]), np.zeros(9), atol=1e-12)


def test_the_body_acceleration_reproduces_the_world_motion():
    """Integrating the hand's body twist under quintic_body_acceleration (the hybrid model's hand
    kinematics) follows the quintic in {s}."""
    from scipy.integrate import solve_ivp

    c = throw.quintic_hand_motion(
        [0.3, 0.1, 0.05], [-4.0, 0.5, 1.0], [20.0, 3.0, -10.0], [0, 0, 0], 0.4
    )
    pose0, vel0, _ = throw.quintic_samples(c, [0.0])
    twist0 = throw.body_twist_from_world(pose0[0], vel0[0])

    def rhs(t, y):
        beta, w, vx, vz = y[0], y[3], y[4], y[5]
        cb, sb = math.cos(beta), math.sin(beta)
        return [w, cb * vx + sb * vz, -sb * vx + cb * vz, *throw.quintic_body_acceleration(c, t)]

    sol = solve_ivp(rhs, (0, 0.4), [*pose0[0], *twist0], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(sol.y[:3, -1], [0, 0, 0], atol=1e-8)
    np.testing.assert_allclose(sol.y[3:, -1], [0, 0, 0], atol=1e-7)


def test_bad_goals_and_budgets_are_named(setup):
    model, arm, _, _ = setup
    with pytest.raises(throw.ThrowPlanningError, match="u_h"):
        throw.plan_throw(model, arm, throw.ThrowGoal(u_h=0.3))
    with pytest.raises(throw.ThrowPlanningError, match="max_alpha"):
        throw.plan_throw(model, arm, budget=throw.ThrowBudget(max_alpha=-1.0))
    with pytest.raises(throw.ThrowPlanningError, match="turn"):
        throw.plan_throw(model, arm, throw.ThrowGoal(turn=math.nan))
    with pytest.raises(throw.ThrowPlanningError, match="model"):
        throw.plan_throw("not a model", arm)
