"""Rolling about a corner (FN): collocation with the domain as constraints, TVLQR, the
projection P_i and the balance's region of attraction (RD-8 item 4)."""

import math

import numpy as np
import pytest
from pydrake.symbolic import Evaluate, Variable

from rolling_drake.control.block_balance import (
    balance_equilibrium,
    balance_lqr,
    balance_region_of_attraction,
    full_state,
    plan_rolling,
    project,
    rolling_dynamics,
    rolling_hand_acceleration,
    simulate_rolling,
    tilt,
    tvlqr_gains,
)
from rolling_drake.hybrid.block import BlockError, BlockModel, parse_mode

MODEL = BlockModel()
ELL = math.hypot(0.03, 0.015)
THETA_L = math.atan2(0.015, 0.03)
LIMITS = {"accel_limit": 30.0, "thetaddot_limit": 100.0}


def _on_corner(x_eq, d_tilt, rate=0.0):
    corner = x_eq[:2] - ELL * np.array([math.cos(x_eq[2] + THETA_L), math.sin(x_eq[2] + THETA_L)])
    x = x_eq.copy()
    x[2] += d_tilt
    psi = x[2] + THETA_L
    x[:2] = corner + ELL * np.array([math.cos(psi), math.sin(psi)])
    x[6] = rate
    x[4:6] = rate * ELL * np.array([-math.sin(psi), math.cos(psi)])
    return x


def test_reduced_dynamics_agree_with_eq_2_3_the_kkt_and_symbolic():
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.concatenate([[0.5, 0.5], rng.uniform(0.2, 1.2, 1), rng.uniform(-0.4, 0.4, 1),
                            rng.normal(size=4)])  # fmt: skip
        u = np.array([rng.uniform(0, 1), rng.uniform(0, 1), rng.normal() * 10])
        xd = rolling_dynamics(MODEL, 0, x, u, math)
        psi = MODEL.centerline_angle(0, x[2])
        np.testing.assert_allclose(xd[4:7], MODEL.rolling_object_acceleration(x[3], psi, *u[:2]))
        # The full model in mode FN with the hand input Eq 2.1 implies: same accelerations.
        w_c = rng.uniform(-0.1, 0.1)
        x12 = full_state(MODEL, 0, w_c, x)
        np.testing.assert_allclose(MODEL.constraint_residual("FN", x12), 0.0, atol=1e-12)
        a = rolling_hand_acceleration(MODEL, 0, w_c, x, u, math)
        u_hand = np.array([a[0], a[1], u[2]])
        np.testing.assert_allclose(
            u_hand, MODEL.hand_acceleration_from_rolling(0, x12, u[0], u[1], u[2]), atol=1e-9
        )
        np.testing.assert_allclose(MODEL.derivative("FN", x12, u_hand)[9:], xd[4:7], atol=1e-8)
    # Scalar-generic: the symbolic form evaluates to the float one.
    xs = [Variable(f"x{i}") for i in range(8)]
    us = [Variable(f"u{i}") for i in range(3)]
    env = {**dict(zip(xs, x, strict=True)), **dict(zip(us, u, strict=True))}
    sym = rolling_dynamics(MODEL, 0, np.array(xs), np.array(us))
    np.testing.assert_allclose(
        [Evaluate(np.array([e]), env)[0, 0] for e in sym], rolling_dynamics(MODEL, 0, x, u, math)
    )


def test_balance_equilibrium_is_an_equilibrium_and_lqr_stabilizes_it():
    x_eq, u_eq = balance_equilibrium(MODEL)
    np.testing.assert_allclose(rolling_dynamics(MODEL, 0, x_eq, u_eq, math), 0.0, atol=1e-12)
    assert MODEL.centerline_angle(0, x_eq[2]) == pytest.approx(math.pi / 2)
    K, S, _, _ = balance_lqr(MODEL)
    eps = 1e-6
    A = np.column_stack([
        (rolling_dynamics(MODEL, 0, x_eq + eps * e, u_eq, math)
         - rolling_dynamics(MODEL, 0, x_eq - eps * e, u_eq, math)) / (2 * eps)
        for e in np.eye(8)
    ])  # fmt: skip
    B = np.column_stack([
        (rolling_dynamics(MODEL, 0, x_eq, u_eq + eps * e, math)
         - rolling_dynamics(MODEL, 0, x_eq, u_eq - eps * e, math)) / (2 * eps)
        for e in np.eye(3)
    ])  # fmt: skip
    assert np.max(np.linalg.eigvals(A).real) > 1.0  # balancing on a corner is unstable
    assert np.max(np.linalg.eigvals(A - B @ K).real) < 0.0


@pytest.fixture(scope="module")
def roll_up():
    x_eq, _ = balance_equilibrium(MODEL)
    x0 = _on_corner(x_eq, -(x_eq[2] - 0.1))  # tilt 0.1 rad about the same corner, at rest
    return x0, plan_rolling(MODEL, x0, x_eq, duration=1.0, knots=41, **LIMITS)


def test_collocation_plan_respects_dynamics_and_domain(roll_up):
    x0, plan = roll_up
    assert plan.success and plan.defect < 1e-6
    assert np.all(plan.inputs[:, :2] >= 0.01 - 1e-9)  # inside the friction cone, with margin
    assert np.all(np.abs(plan.inputs[:, 2]) <= 100.0 + 1e-9)
    for x, u in zip(plan.states, plan.inputs, strict=True):
        a = rolling_hand_acceleration(MODEL, 0, 0.0, x, u, math)
        assert np.all(np.abs(a) <= 30.0 + 1e-6)
        assert -1e-9 <= tilt(MODEL, 0, x) <= math.pi / 2
        # The full model agrees: in mode FN with the implied hand input the forces are the
        # plan's cone forces (so the domain is the model's friction cone).
        x12 = full_state(MODEL, 0, 0.0, x)
        f = MODEL.rolling_cone_forces(0, x12, np.array([a[0], a[1], u[2]]))
        np.testing.assert_allclose(f, u[:2], atol=1e-8)


def test_tvlqr_with_projection_balances_where_open_loop_falls(roll_up):
    x0, plan = roll_up
    K = tvlqr_gains(MODEL, plan)
    Kb, _, x_eq, u_eq = balance_lqr(MODEL)
    h = plan.times[1] - plan.times[0]

    def tvlqr(t, x):
        if t >= plan.times[-1]:
            return u_eq - Kb @ (x - x_eq), u_eq
        k = min(int(round(t / h)), len(plan.times) - 1)
        return plan.input_at(t) - K[k] @ (x - plan.state_at(t)), plan.input_at(t)

    def open_loop(t, x):
        u = plan.input_at(t) if t < plan.times[-1] else u_eq
        return u, u

    x_start = x0.copy()
    x_start[6] += 0.2  # a perturbed start
    closed = simulate_rolling(MODEL, x_start, tvlqr, 1.5, **LIMITS)
    opened = simulate_rolling(MODEL, x_start, open_loop, 1.5, **LIMITS)
    assert closed.success
    assert not opened.success


def test_roll_over_plan_ends_on_the_catch_guard():
    # Balance -> rolled over onto face 3, its corner 3 landing at 0.03 m/s: the thesis's
    # FN -> impact into FF (catch) transition, planned in the rolling mode.
    x_eq, _ = balance_equilibrium(MODEL)
    x_goal = _on_corner(x_eq, math.pi / 2 - x_eq[2], rate=1.0)
    plan = plan_rolling(MODEL, x_eq, x_goal, duration=0.8, knots=41, **LIMITS)
    assert plan.success and plan.defect < 1e-5
    assert np.all(plan.inputs[:, :2] >= 0.01 - 1e-9)
    x12 = full_state(MODEL, 0, 0.0, plan.states[-1])
    assert MODEL.touching("plate", x12) == (0, 3)
    face3 = parse_mode("plate.face3.F")
    assert MODEL.approach_speed(face3, x12) == pytest.approx(0.03)  # 1 rad/s x 0.03 m
    guard = MODEL.transition_map()["plate.impact"].select_guard(x12, None)
    assert guard.target == "plate.face3.F"


def test_below_the_cone_tilt_no_cone_force_turns_the_block_towards_the_balance():
    # Corner 0's cone edges make arctan(1/mu) with the plate, the centre is theta_l above it:
    # below a tilt of arctan(1/mu) - theta_l every cone force turns the block back (clockwise)
    # about its centre, for any plate angle; above it, the right edge turns it forwards.
    rng = np.random.default_rng(3)
    tilt_c = math.atan2(1.0, MODEL.params.block.mu) - THETA_L
    x_eq, _ = balance_equilibrium(MODEL)
    for _ in range(50):
        d = rng.uniform(0.0, tilt_c - 1e-3)
        x = _on_corner(x_eq, d - x_eq[2])
        x[3] = rng.uniform(-0.8, 0.8)
        x[2] += x[3]
        u = np.array([rng.uniform(0, 1), rng.uniform(0, 1), 0.0])
        assert rolling_dynamics(MODEL, 0, x, u, math)[6] <= 0.0
        x[2] += tilt_c + 1e-3 - d
        assert rolling_dynamics(MODEL, 0, x, np.array([0.0, 1.0, 0.0]), math)[6] > 0.0


@pytest.fixture(scope="module")
def lift():
    # The roll-up from the face (tilt 0, at rest relative to the plate) with the arm's bounds
    # and a normal-force margin: the start is free (the plate tilted and turning: a spin-up).
    x_eq, _ = balance_equilibrium(MODEL)
    x0 = _on_corner(x_eq, -x_eq[2])
    mg = MODEL.mass * MODEL.g
    bounds = {"theta_m_limit": 0.8, "thetadot_m_limit": 4.0, "hand_speed_limit": 1.5,
              "hand_box": 0.2, "wrist_reach": (0.15, 0.72), "normal_min": 0.1 * mg}  # fmt: skip
    plan = plan_rolling(MODEL, x0, x_eq, duration=1.0, knots=41, force_min=0.01, tilt_margin=0.02,
                        accel_limit=30.0, thetaddot_limit=60.0, free_start=True,
                        **bounds)  # fmt: skip
    return plan, bounds


def test_free_start_roll_up_keeps_the_margins_and_the_arm_bounds(lift):
    plan, b = lift
    assert plan.success and plan.defect < 1e-6
    x0 = plan.states[0]
    assert tilt(MODEL, 0, x0) == pytest.approx(0.0, abs=1e-9)
    assert x0[6] - x0[7] == pytest.approx(0.0, abs=1e-9)  # rigid on the plate at the lift
    assert x0[7] > 1.0  # spun up: below the cone tilt the block cannot be turned forwards
    s_c = math.sin(math.atan2(1.0, MODEL.params.block.mu))
    assert np.all(plan.inputs[:, :2].sum(1) * s_c >= b["normal_min"] - 1e-9)
    assert np.all(np.abs(plan.states[:, 3]) <= 0.8 + 1e-9)
    assert np.all(np.abs(plan.states[:, 7]) <= 4.0 + 1e-9)
    assert np.all(np.abs(plan.inputs[:, 2]) <= 60.0 + 1e-9)
    for x, u in zip(plan.states, plan.inputs, strict=True):
        x12 = full_state(MODEL, 0, 0.0, x)
        assert np.all(np.abs(x12[6:8]) <= 1.5 + 1e-6)
        wrist = x12[0:2] + 0.15 * np.array([math.sin(x12[2]), -math.cos(x12[2])])
        assert np.hypot(*wrist) <= 0.72 + 1e-6
        # The full model in FN with the plan's hand input: the cone forces are the plan's.
        a = rolling_hand_acceleration(MODEL, 0, 0.0, x, u, math)
        f = MODEL.rolling_cone_forces(0, x12, np.array([a[0], a[1], u[2]]))
        np.testing.assert_allclose(f, u[:2], atol=1e-8)


def test_tvlqr_takes_perturbed_lifts_to_the_balance(lift):
    plan, _ = lift
    K = tvlqr_gains(MODEL, plan)
    Kb, _, x_eq, u_eq = balance_lqr(MODEL)
    h = plan.times[1] - plan.times[0]

    def tvlqr(t, x):
        if t >= plan.times[-1]:
            return u_eq - Kb @ (x - x_eq), u_eq
        k = min(int(round(t / h)), len(plan.times) - 1)
        return plan.input_at(t) - K[k] @ (x - plan.state_at(t)), plan.input_at(t)

    # Lifted early or late (tilt), turning faster than the plate (a slower block stays flat).
    for d_tilt, d_rate in ((0.03, 0.0), (0.0, 0.3), (0.05, 0.5)):
        x0 = plan.states[0]
        corner = x0[:2] - ELL * np.array([math.cos(x0[2] + THETA_L), math.sin(x0[2] + THETA_L)])
        x_start = x0.copy()
        x_start[2] += d_tilt
        psi = x_start[2] + THETA_L
        x_start[:2] = corner + ELL * np.array([math.cos(psi), math.sin(psi)])
        x_start[6] += d_rate
        x_start[4:6] += d_rate * ELL * np.array([-math.sin(psi), math.cos(psi)])
        out = simulate_rolling(MODEL, x_start, tvlqr, 1.8, accel_limit=30.0, thetaddot_limit=100.0)
        assert out.success, (d_tilt, d_rate, out.left_mode)


def test_projection_clips_forces_and_saturates_the_hand():
    x_eq, u_eq = balance_equilibrium(MODEL)
    u = project(MODEL, 0, 0.0, x_eq, np.array([-0.3, 0.5, 10.0]), u_eq)
    assert u[0] == 0.0 and u[1] == 0.5 and u[2] == 10.0
    big = np.array([50.0, 0.1, 0.0])
    u = project(MODEL, 0, 0.0, x_eq, big, u_eq, accel_limit=20.0)
    a = rolling_hand_acceleration(MODEL, 0, 0.0, x_eq, u, math)
    assert np.max(np.abs(a)) == pytest.approx(20.0, rel=1e-6)
    # On the segment between the nominal and the command.
    s = (u[:2] - u_eq[:2]) / (big[:2] - u_eq[:2])
    assert 0.0 < s[0] < 1.0
    np.testing.assert_allclose(s, s[0], rtol=1e-9)


def test_region_of_attraction_is_larger_with_the_projection():
    kw = {"samples": 16, "seed": 1, "tilt_range": 0.3, "rate_range": 1.5, "duration": 1.0}
    with_p = balance_region_of_attraction(MODEL, projection=True, **kw)
    without = balance_region_of_attraction(MODEL, projection=False, **kw)
    assert with_p["fraction"] > without["fraction"]
    assert all(s[3] in ("", "negative_force", "accel", "fell") for s in without["samples"])
    # Every start the unprojected controller balances, the projected one balances too (it
    # never needed projecting there).
    for a, b in zip(with_p["samples"], without["samples"], strict=True):
        assert a[2] or not b[2]


def test_bad_plan_arguments_are_named():
    x_eq, _ = balance_equilibrium(MODEL)
    with pytest.raises(BlockError, match="x_start"):
        plan_rolling(MODEL, np.zeros(3), x_eq)
    with pytest.raises(BlockError, match="knots"):
        plan_rolling(MODEL, x_eq, x_eq, knots=2)
    with pytest.raises(BlockError, match="duration"):
        plan_rolling(MODEL, x_eq, x_eq, duration=-1.0)
