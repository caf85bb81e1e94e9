"""RD-6's arm carrying the block task's hand (RD-8): inverse dynamics with the block's reaction
against the MultibodyPlant, the batched constraint's gradient, the ledge clearance."""

import math

import numpy as np
import pydrake.math as pm
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from rolling_drake.dynamics.planar_arm import (
    arm_terms,
    build_planar_arm,
    hand_jacobian,
    inverse_dynamics_torque,
    joint_positions_from_hand_pose,
    set_arm_state,
)
from rolling_drake.hybrid.block import BlockError, BlockModel
from rolling_drake.planning.block_arm_limits import (
    ArmBudget,
    arm_knot_values,
    arm_knot_values_batch,
    arm_motion,
    ledge_clearance,
    segment_box_distance,
)

MODEL = BlockModel()
ARM = build_planar_arm(MODEL.params.arm)


def reaction_on_plate(model, face, x, u):
    """The block's wrench on the plate (tau_z about H, f_x, f_y) in T, by Newton-Euler on the
    block with its acceleration from the full model (the KKT of the fixed face)."""
    a = model.derivative(f"plate.face{face}.F", x, u)[9:12]
    f = model.mass * (a[:2] - np.array([0.0, -model.g]))  # the plate's force on the block
    r = x[3:5] - x[0:2]
    tau = r[0] * f[1] - r[1] * f[0] + model.inertia * a[2]
    return np.array([-tau, -f[0], -f[1]])


def plant_joint_motion(model, x, u, face):
    """(q, v, tau) through the MultibodyPlant: IK, J^-1, task-space inverse dynamics."""
    q = joint_positions_from_hand_pose(ARM, (x[2], x[0], x[1]))
    context = ARM.plant.CreateDefaultContext()
    set_arm_state(ARM, context, q, np.zeros(3))
    v = np.linalg.solve(hand_jacobian(ARM, context), [x[8], x[6], x[7]])
    set_arm_state(ARM, context, q, v)
    w = None if face is None else reaction_on_plate(model, face, x, u)
    tau, _ = inverse_dynamics_torque(arm_terms(ARM, context), (u[2], u[0], u[1]), w)
    return q, v, tau


@pytest.mark.parametrize("face", [0, 3, None])
def test_arm_values_equal_the_multibody_plant_with_the_block_reaction(face):
    rng = np.random.default_rng(3)
    for _ in range(8):
        pose = (rng.uniform(0.35, 0.55), rng.uniform(0.25, 0.45), rng.uniform(-0.6, 0.6))
        x = MODEL.place(f"plate.face{face or 0}.F", pose, rng.normal(size=3), s=-0.03)
        u = rng.normal(size=3) * np.array([5.0, 5.0, 30.0])
        hand = np.r_[x[0:3], x[6:9]]
        vals = arm_knot_values(MODEL, hand, u, face=face, s=-0.03)
        q, v, tau = plant_joint_motion(MODEL, x, u, face)
        np.testing.assert_allclose(np.unwrap(vals[1:4] - q), 0.0, atol=1e-9)
        np.testing.assert_allclose(vals[4:7], v, atol=1e-8)
        np.testing.assert_allclose(vals[7:10], tau, atol=1e-7)
        assert vals[0] == pytest.approx(math.cos(q[1]))
        batch = arm_knot_values_batch(MODEL, np.r_[hand, u][None], face=face, s=-0.03)[0]
        np.testing.assert_allclose(batch, vals, atol=1e-10)
        # The block's reaction matters: without it the torques differ by J^T w.
        if face is not None:
            no_block = arm_knot_values(MODEL, hand, u, face=None)
            assert np.max(np.abs(no_block[7:10] - vals[7:10])) > 1e-3
        # The wrapped motion check (RD-7's arm_joint_motion) gives the same torques.
        motion = arm_motion(MODEL, hand[None], u[None], face=face, s=-0.03)
        np.testing.assert_allclose(motion.tau[0], tau, atol=1e-7)


def test_autodiff_gradient_matches_the_batched_differences():
    z = np.array([0.62, 0.25, -0.4, 0.7, 2.0, 3.0, 1.0, -2.0, 10.0])
    za = InitializeAutoDiff(z).ravel()
    G = ExtractGradient(arm_knot_values(MODEL, za[:6], za[6:], face=0, s=-0.03, m=pm))
    eps = 1e-6
    for j in range(9):
        dz = eps * np.eye(9)[j]
        hi = arm_knot_values_batch(MODEL, (z + dz)[None], face=0, s=-0.03)[0]
        lo = arm_knot_values_batch(MODEL, (z - dz)[None], face=0, s=-0.03)[0]
        fd = (hi - lo) / (2 * eps)
        np.testing.assert_allclose(G[:, j], fd, atol=1e-6)


def test_ledge_clearance_is_the_distance_to_the_box():
    lo, hi = np.array([1.2, 0.0]), np.array([1.45, 0.35])
    assert segment_box_distance((0.0, 0.5), (1.0, 0.5), lo, hi) == pytest.approx(
        math.hypot(0.2, 0.15)
    )
    assert segment_box_distance((1.3, 0.5), (1.3, 0.4), lo, hi) == pytest.approx(0.05)
    assert segment_box_distance((1.0, 0.1), (1.5, 0.1), lo, hi) == 0.0  # crosses the box
    # The arm straight along +x_T: H 0.9 m out, the plate across it (along -y_T), facing the
    # ledge's side 0.3 m away.
    c = ledge_clearance(MODEL, np.zeros(3))
    assert c[0] == pytest.approx(0.8)  # link 1 ends at 0.4 m
    assert c[2] == pytest.approx(1.2 - 0.9)
    assert c[3] == pytest.approx(1.2 - 0.9 - MODEL.params.arm.plate_thickness)


def test_budget_is_validated():
    with pytest.raises(BlockError, match="ArmBudget.torque_use"):
        ArmBudget(torque_use=1.5).validate()
    with pytest.raises(BlockError, match="ArmBudget.elbow_margin"):
        ArmBudget(elbow_margin=0.0).validate()
    with pytest.raises(BlockError, match="hand, inputs"):
        arm_motion(MODEL, np.zeros((2, 6)), np.zeros((3, 3)))
