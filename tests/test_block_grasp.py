"""Dynamic grasp (a face fixed on the plate) as a per-mode plan (RD-8 item 4)."""

import math

import numpy as np
import pytest

from rolling_drake.hybrid.block import BlockError, BlockModel
from rolling_drake.planning.block_grasp import grasp_forces, plan_grasp

MODEL = BlockModel()


@pytest.mark.parametrize("face", [0, 1, 2, 3])
def test_closed_form_grasp_forces_equal_the_kkt(face):
    rng = np.random.default_rng(face)
    for _ in range(10):
        s = rng.uniform(-0.1, 0.05)
        x = MODEL.place(f"plate.face{face}.F", (0.6, 0.5, rng.uniform(-0.5, 0.5)),
                        rng.normal(size=3), s=s)  # fmt: skip
        u = rng.normal(size=3) * np.array([3.0, 3.0, 30.0])
        sol = MODEL.solve(f"plate.face{face}.F", x, u)
        n_a, n_b, f_t, f_n = grasp_forces(MODEL, face, s, np.r_[x[0:3], x[6:9]], u, math)
        a, b = face, (face + 1) % 4
        np.testing.assert_allclose([n_a, n_b, f_t], [sol.normal(a), sol.normal(b),
                                   sol.tangential(a)], atol=1e-12)  # fmt: skip
        assert f_n == pytest.approx(n_a + n_b)


def test_grasp_plan_to_a_release_keeps_the_face_fixed():
    # From rest at home (face 3 down, as after the thesis's regrasp) to a release throwing the
    # block up and right: at the release the hand falls with the block (every force zero).
    x0 = MODEL.place("plate.face3.F", MODEL.params.home_hand_pose(), s=-0.01)
    x1 = MODEL.place("plate.face3.F", (0.65, 0.45, 0.0), (1.0, 1.0, 0.0), s=-0.01)
    u1 = np.array([0.0, -MODEL.g, 0.0])
    np.testing.assert_allclose(MODEL.solve("plate.face3.F", x1, u1).multipliers, 0.0, atol=1e-12)
    plan = plan_grasp(MODEL, x0, x1, u1, face=3)
    margin = 0.1 * MODEL.mass * MODEL.g
    assert plan.success and plan.min_force_margin >= margin - 1e-7
    # The full model (KKT) at every interior knot: in FF's domain with the margin.
    for k in range(1, len(plan.times) - 1):
        hand, u = plan.hand[k], plan.inputs[k]
        x = MODEL.place("plate.face3.F", hand[:3], hand[3:], s=-0.01)
        w = MODEL.witnesses("plate.face3.F", x, u)
        assert min(w[n] for n in w if not n.startswith("off_edge")) >= margin - 1e-7
    np.testing.assert_allclose(plan.hand[-1], np.r_[x1[0:3], x1[6:9]], atol=1e-9)


def test_grasp_plan_rejects_a_moved_block():
    x0 = MODEL.place("plate.face3.F", MODEL.params.home_hand_pose(), s=-0.01)
    x1 = MODEL.place("plate.face3.F", (0.65, 0.45, 0.0), s=0.02)
    with pytest.raises(BlockError, match="x_end"):
        plan_grasp(MODEL, x0, x1, np.zeros(3), face=3)


def test_arm_limited_grasp_is_within_the_arms_limits_at_every_knot():
    # From rest at home to a release low and to the right, throwing up at 2.2 m/s with the
    # block spinning at 3 rad/s: at the release every force is zero (the block in free fall),
    # then the grasp ends pressing 4 m/s^2 harder along the normal (as the block plan does).
    from rolling_drake.control.block_plan import hand_hold_inputs
    from rolling_drake.planning.block_arm_limits import ArmBudget, arm_trajectory_constraints
    from tests.test_block_arm_limits import ARM, plant_joint_motion

    s, budget = -0.03, ArmBudget()
    x0 = MODEL.place("plate.face0.F", MODEL.params.home_hand_pose(), s=s)
    x1 = MODEL.place("plate.face0.F", (0.651, 0.165, -0.479), (0.694, 2.086, 3.03), s=s)
    th, w = x1[2], x1[8]
    d = x1[3:5] - x1[0:2]  # the block's centre from H, in T
    u1 = np.array([w * w * d[0], w * w * d[1] - MODEL.g, 0.0])  # its free fall, with the plate
    np.testing.assert_allclose(MODEL.solve("plate.face0.F", x1, u1).multipliers, 0.0, atol=1e-12)
    u_end = u1 + 4.0 * np.array([-math.sin(th), math.cos(th), 0.0])
    plan = plan_grasp(MODEL, x0, x1, u_end, face=0, duration=1.2, knots=31,
                      trajectory_constraints=arm_trajectory_constraints(MODEL, budget, face=0, s=s),
                      optimality_tolerance=1e-3)  # fmt: skip
    assert plan.success
    held = hand_hold_inputs(plan.times, plan.hand, plan.inputs)
    limits_v, limits_t = ARM.velocity_limits, ARM.torque_limits
    worst_v = worst_t = 0.0
    for hand, u in zip(plan.hand, held, strict=True):
        # Through the MultibodyPlant: IK, J^-1 and inverse dynamics with the block's reaction
        # (Newton-Euler on the block, its acceleration from the full model's KKT).
        x = MODEL.place("plate.face0.F", hand[:3], hand[3:], s=s)
        _, v, tau = plant_joint_motion(MODEL, x, u, 0)
        worst_v = max(worst_v, float(np.max(np.abs(v) / limits_v)))
        worst_t = max(worst_t, float(np.max(np.abs(tau) / limits_t)))
    assert worst_v <= budget.velocity_use + 1e-6
    assert worst_t <= budget.torque_use + 1e-6


def test_held_force_margin_binds_the_executed_inputs_from_a_turning_plate():
    # The thesis's grasp after the slide: face 3 at s = -0.08 m, the plate turning at 3.9 rad/s,
    # to a release in free fall turning at 1.05 rad/s. The collocation's margin binds its
    # linear inputs; the inputs held over each knot interval (what the experiment executes)
    # keep less unless held_force_margin asks for it too.
    from rolling_drake.control.block_plan import grasp_forces_margin, hand_hold_inputs

    s, face, mg = -0.08, "plate.face3.F", MODEL.mass * MODEL.g
    x0 = MODEL.place(face, (0.583, 0.4609, 0.3288), (0.1019, -0.2179, 3.9119), s=s)
    x1 = MODEL.place(face, (0.608, 0.065, -0.245), (0.749, 2.384, 1.05), s=s)
    th, w = x1[2], x1[8]
    d = x1[3:5] - x1[0:2]
    u1 = np.array([w * w * d[0], w * w * d[1] - MODEL.g, 0.0])  # the block's free fall
    np.testing.assert_allclose(MODEL.solve(face, x1, u1).multipliers, 0.0, atol=1e-12)
    u_end = u1 + 4.0 * np.array([-math.sin(th), math.cos(th), 0.0])
    held_margins = {}
    for margin in (None, 0.2 * mg):
        plan = plan_grasp(MODEL, x0, x1, u_end, face=3, duration=1.6, knots=41,
                          held_force_margin=margin, optimality_tolerance=1e-3)  # fmt: skip
        assert plan.success and plan.min_force_margin >= 0.1 * mg - 1e-4
        held = hand_hold_inputs(plan.times, plan.hand, plan.inputs)
        knots = zip(plan.hand[:-1], held[:-1], strict=True)
        held_margins[margin] = min(grasp_forces_margin(MODEL, 3, s, h, u) for h, u in knots)
    assert held_margins[None] < 0.1 * mg
    assert held_margins[0.2 * mg] >= 0.2 * mg - 1e-4  # SNOPT meets constraints to ~1e-5
