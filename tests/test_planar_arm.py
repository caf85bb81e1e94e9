"""The planar 3R arm: its SDFormat model, hand kinematics, dynamics terms and conversions."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from rolling_drake.dynamics.planar_arm import (
    JOINT_NAMES,
    ArmInputError,
    DampingRule,
    PlanarArmParams,
    arm_terms,
    body_acceleration_from_table,
    body_twist_from_table_velocity,
    build_planar_arm,
    damped_solve,
    hand_bias_acceleration,
    hand_body_twist,
    hand_jacobian,
    hand_pose,
    integrate_hand_reference,
    inverse_dynamics_torque,
    joint_positions_from_hand_pose,
    joint_velocities_from_body_twist,
    kinetic_energy,
    planar_arm_sdf,
    plate_wrench_from_contact_wrench,
    s_pose_from_table,
    saturate,
    set_arm_state,
    shipped_sdf_path,
    table_acceleration_from_body,
    table_pose_from_s,
    table_velocity_from_body_twist,
    table_wrench_from_body,
)


@pytest.fixture
def rng():
    """A fresh generator per test: draws do not depend on which tests ran before."""
    return np.random.default_rng(20261217)


@pytest.fixture(scope="module")
def arm():
    return build_planar_arm()


def analytic_pose(q, lengths=(0.40, 0.35, 0.15)):
    """(phi, x, y) of H: the sum of the three link vectors; x_H is link 3 turned by -90 deg."""
    angles = np.cumsum(q)
    p = sum(L * np.array([math.cos(a), math.sin(a)]) for L, a in zip(lengths, angles, strict=True))
    return np.array([angles[2] - math.pi / 2, p[0], p[1]])


def wrapped(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_shipped_sdf_is_the_default_parameters_text():
    assert Path(shipped_sdf_path()).read_text() == planar_arm_sdf(PlanarArmParams())


def test_shipped_model_matches_the_parameters(arm):
    p = arm.params
    plant = arm.plant
    assert plant.time_step() == 0.0 and plant.is_finalized()
    assert plant.num_positions() == plant.num_velocities() == plant.num_actuators() == 3
    np.testing.assert_array_equal(arm.torque_limits, [20.0, 20.0, 20.0])
    np.testing.assert_array_equal(arm.velocity_limits, [6.0, 6.0, 6.0])
    for i, name in enumerate(JOINT_NAMES):  # q, v and tau share one order
        joint = plant.GetJointByName(name)
        assert joint.position_start() == joint.velocity_start() == i
        actuator = plant.get_joint_actuator(plant.GetJointActuatorIndices()[i])
        assert actuator.joint().name() == name and actuator.input_start() == i
    g = plant.gravity_field().gravity_vector()
    np.testing.assert_allclose(g, [0.0, -9.81 * math.sin(math.radians(24.0)), 0.0], rtol=1e-15)
    assert g[1] == pytest.approx(-3.99, abs=5e-3)
    for name, L, m in zip(("link1", "link2", "link3"), p.link_lengths, p.link_masses, strict=True):
        body = plant.GetBodyByName(name)
        M = body.default_spatial_inertia()
        assert M.get_mass() == m
        np.testing.assert_allclose(M.get_com(), [L / 2, 0, 0])
        # Unit inertia about the link origin; about the centre it is m L^2 / 12 (uniform rod).
        I_center = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        np.testing.assert_allclose(np.diag(I_center), [0.0, m * L**2 / 12, m * L**2 / 12])


def test_home_pose_puts_the_plate_horizontal_at_the_documented_point(arm):
    context = arm.plant.CreateDefaultContext()
    set_arm_state(arm, context, [math.pi / 3, -math.pi / 3, math.pi / 2])
    phi, x, y = hand_pose(arm, context)
    assert abs(phi) < 1e-15  # x_H = x_T: the plate is horizontal, its normal y_H = y_T
    R_TH = arm.hand_frame.CalcPoseInWorld(context).rotation().matrix()
    np.testing.assert_allclose(R_TH, np.eye(3), atol=1e-15)
    # L1 cos 60 + L2 = 0.55 exactly; L1 sin 60 + L3 = 0.49641, 3.59 mm below the 0.50.
    assert x == pytest.approx(0.55, abs=1e-15)
    assert y == pytest.approx(0.4 * math.sqrt(3) / 2 + 0.15, abs=1e-15)
    assert 0.50 - y == pytest.approx(3.5898e-3, abs=1e-7)
    np.testing.assert_array_equal(arm.home_hand_position, [x, y])


def test_forward_kinematics_matches_the_link_sum_with_overridden_lengths(rng):
    lengths = [0.5, 0.3, 0.2]
    arm = build_planar_arm(PlanarArmParams(link_lengths=lengths, plate_thickness=0.02))
    context = arm.plant.CreateDefaultContext()
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 3)
        set_arm_state(arm, context, q)
        expected = analytic_pose(q, lengths)
        got = hand_pose(arm, context)
        assert wrapped(got[0] - expected[0]) == pytest.approx(0.0, abs=1e-14)
        np.testing.assert_allclose(got[1:], expected[1:], atol=1e-14)


def test_overridden_parameters_reach_the_plant():
    p = PlanarArmParams(link_masses=[1.0, 1.0, 1.0], torque_limits=[5.0, 6.0, 7.0])
    p.table_incline_deg, p.velocity_limits = 10.0, [1.0, 2.0, 3.0]
    arm = build_planar_arm(p)
    np.testing.assert_array_equal(arm.torque_limits, [5.0, 6.0, 7.0])
    np.testing.assert_array_equal(arm.velocity_limits, [1.0, 2.0, 3.0])
    assert arm.plant.GetBodyByName("link2").default_mass() == 1.0
    g = arm.plant.gravity_field().gravity_vector()
    assert g[1] == pytest.approx(-9.81 * math.sin(math.radians(10.0)), rel=1e-15)


def test_parameters_round_trip_through_yaml():
    data = "link_lengths: [0.5, 0.3, 0.2]\ntable_incline_deg: 10.0\n"
    params = yaml_load_typed(schema=PlanarArmParams, data=data)
    assert params.link_lengths == [0.5, 0.3, 0.2] and params.link_masses == [2.0, 1.5, 0.5]
    assert yaml_load_typed(schema=PlanarArmParams, data=yaml_dump_typed(params)) == params


def test_inverse_kinematics_inverts_forward_kinematics(arm, rng):
    context = arm.plant.CreateDefaultContext()
    home_pose = np.array([0.0, *arm.home_hand_position])
    np.testing.assert_allclose(
        joint_positions_from_hand_pose(arm, home_pose), arm.home_positions, atol=1e-14
    )
    for elbow in (-1.0, 1.0):
        for _ in range(4):
            q = rng.uniform(-2.5, 2.5, 3)
            q[1] = elbow * rng.uniform(0.1, 2.8)  # the elbow's branch, away from straight
            set_arm_state(arm, context, q)
            q_ik = joint_positions_from_hand_pose(arm, hand_pose(arm, context), elbow)
            np.testing.assert_allclose([wrapped(a) for a in q_ik - q], 0.0, atol=1e-12)
    with pytest.raises(ArmInputError, match="^pose_T: .*out of reach"):
        joint_positions_from_hand_pose(arm, [0.0, 1.5, 0.0])


def test_jacobian_matches_finite_differences_of_forward_kinematics(arm, rng):
    context = arm.plant.CreateDefaultContext()
    h = 1e-6
    for q in [arm.home_positions, rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)]:
        set_arm_state(arm, context, q)
        J = hand_jacobian(arm, context)
        J_fd = np.zeros((3, 3))
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = h
            set_arm_state(arm, context, q + dq)
            plus = hand_pose(arm, context)
            set_arm_state(arm, context, q - dq)
            minus = hand_pose(arm, context)
            diff = plus - minus
            diff[0] = wrapped(diff[0])
            J_fd[:, j] = diff / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-9)


def test_bias_acceleration_is_the_jacobian_rate_times_v(arm, rng):
    context = arm.plant.CreateDefaultContext()
    q, v, h = rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 3), 1e-6
    set_arm_state(arm, context, q, v)
    Jdot_v = hand_bias_acceleration(arm, context)
    set_arm_state(arm, context, q + h * v)
    J_plus = hand_jacobian(arm, context)
    set_arm_state(arm, context, q - h * v)
    J_minus = hand_jacobian(arm, context)
    np.testing.assert_allclose(Jdot_v, (J_plus - J_minus) / (2 * h) @ v, atol=1e-7)


def test_terms_reproduce_the_plants_forward_dynamics(arm, rng):
    """M vdot + (C - tau_g) = tau + J^T w for the plant's own vdot under torque and wrench."""
    plant = arm.plant
    context = plant.CreateDefaultContext()
    q, v = np.array([0.7, -1.1, 0.9]), rng.uniform(-3, 3, 3)  # s_min(J) = 0.16: no damping
    tau, w = rng.uniform(-5, 5, 3), np.array([0.3, -1.0, 2.0])  # (tau_z, f_x, f_y) at H in T
    set_arm_state(arm, context, q, v)
    plant.get_actuation_input_port().FixValue(context, tau)
    force = _external_force(plant, arm, w)
    plant.get_applied_spatial_force_input_port().FixValue(context, [force])
    vdot = plant.EvalTimeDerivatives(context).CopyToVector()[3:]
    terms = arm_terms(arm, context)
    np.testing.assert_allclose(terms.M @ vdot + terms.bias, tau + terms.J.T @ w, atol=1e-12)
    # ... and the inverse dynamics recovers tau from that vdot's hand acceleration.
    tau_id, vdot_id = inverse_dynamics_torque(terms, terms.J @ vdot + terms.Jdot_v, w)
    np.testing.assert_allclose(vdot_id, vdot, atol=1e-10)
    np.testing.assert_allclose(tau_id, tau, atol=1e-10)


def _external_force(plant, arm, w):
    """An ExternallyAppliedSpatialForce on link 3 equal to the planar wrench w at H, in T."""
    force = ExternallyAppliedSpatialForce()
    force.body_index = plant.GetBodyByName("link3").index()
    X_L3H = arm.hand_frame.GetFixedPoseInBodyFrame()
    force.p_BoBq_B = X_L3H.translation()
    force.F_Bq_W = SpatialForce(tau=[0.0, 0.0, w[0]], f=[w[1], w[2], 0.0])
    return force


def test_gravity_forces_are_minus_the_potential_gradient(arm, rng):
    plant = arm.plant
    context = plant.CreateDefaultContext()
    q, h = rng.uniform(-2, 2, 3), 1e-6
    set_arm_state(arm, context, q)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    grad = np.zeros(3)
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        set_arm_state(arm, context, q + dq)
        plus = plant.CalcPotentialEnergy(context)
        set_arm_state(arm, context, q - dq)
        grad[j] = (plus - plant.CalcPotentialEnergy(context)) / (2 * h)
    np.testing.assert_allclose(tau_g, -grad, atol=1e-8)
    # The potential is m g sin(24 deg) y_com: at q = 0 (arm along x_T) the gradient is the
    # moment of the link weights about each joint.
    set_arm_state(arm, context, np.zeros(3))
    g = 9.81 * math.sin(math.radians(24.0))
    (L1, L2, L3), (m1, m2, m3) = (0.4, 0.35, 0.15), (2.0, 1.5, 0.5)
    wrist = m3 * L3 / 2
    elbow = m2 * L2 / 2 + m3 * (L2 + L3 / 2)
    shoulder = m1 * L1 / 2 + m2 * (L1 + L2 / 2) + m3 * (L1 + L2 + L3 / 2)
    np.testing.assert_allclose(
        plant.CalcGravityGeneralizedForces(context),
        -g * np.array([shoulder, elbow, wrist]),
        rtol=1e-14,
    )


def test_kinetic_energy_is_conserved_without_gravity_or_torque():
    arm = build_planar_arm(PlanarArmParams(gravity=0.0))
    simulator = Simulator(arm.plant)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-12), simulator
    )
    context = simulator.get_mutable_context()
    arm.plant.get_actuation_input_port().FixValue(context, np.zeros(3))
    set_arm_state(arm, context, arm.home_positions, [2.0, -3.0, 4.0])
    e0 = kinetic_energy(arm, context)
    q0 = arm.plant.GetPositions(context).copy()
    simulator.AdvanceTo(1.0)
    assert np.linalg.norm(arm.plant.GetPositions(context) - q0) > 1.0  # it really moved
    assert abs(kinetic_energy(arm, context) - e0) <= 1e-8 * e0


def test_s_frame_and_table_poses_round_trip(arm):
    home = arm.home_hand_position
    np.testing.assert_array_equal(s_pose_from_table([0.0, *home], home), [0.0, 0.0, 0.0])
    pose_s = np.array([0.2, 0.03, -0.01])
    pose_T = table_pose_from_s(pose_s, home)
    # beta about y_s = -z_T is -phi; x_s = x_T, z_s = y_T.
    np.testing.assert_allclose(pose_T, [-0.2, home[0] + 0.03, home[1] - 0.01])
    np.testing.assert_allclose(s_pose_from_table(pose_T, home), pose_s, atol=1e-16)


def test_body_twist_and_joint_velocities_round_trip(arm, rng):
    context = arm.plant.CreateDefaultContext()
    q = arm.home_positions + rng.uniform(-0.3, 0.3, 3)
    twist = np.array([0.4, -0.2, 0.1])
    set_arm_state(arm, context, q)
    v = joint_velocities_from_body_twist(arm, context, twist)
    set_arm_state(arm, context, q, v)
    np.testing.assert_allclose(hand_body_twist(arm, context), twist, atol=1e-14)
    phi = hand_pose(arm, context)[0]
    velocity_T = table_velocity_from_body_twist(phi, twist)
    np.testing.assert_allclose(body_twist_from_table_velocity(phi, velocity_T), twist, atol=1e-16)


def test_body_acceleration_is_the_derivative_of_the_body_twist(arm):
    """Along q(t) = q0 + v0 t + a0 t^2 / 2, d/dt of the body twist's components in {h} equals
    body_acceleration_from_table(J vdot + Jdot v), and table_acceleration_from_body inverts it."""
    context = arm.plant.CreateDefaultContext()
    q0, v0, a0, h = arm.home_positions, np.array([0.5, -1.0, 2.0]), np.array([3.0, 1.0, -2.0]), 1e-5

    def twist_at(t):
        set_arm_state(arm, context, q0 + v0 * t + a0 * t * t / 2, v0 + a0 * t)
        return hand_body_twist(arm, context)

    t = 0.1
    rate_fd = (twist_at(t + h) - twist_at(t - h)) / (2 * h)
    twist = twist_at(t)
    terms = arm_terms(arm, context)
    accel_T = terms.J @ (a0) + terms.Jdot_v
    accel_h = body_acceleration_from_table(terms.pose[0], twist, accel_T)
    np.testing.assert_allclose(accel_h, rate_fd, atol=1e-8)
    np.testing.assert_allclose(
        table_acceleration_from_body(terms.pose[0], twist, accel_h), accel_T, atol=1e-14
    )


def test_wrench_conversions_preserve_power_and_shift_by_the_contact_point():
    phi, twist = 0.3, np.array([0.7, -0.4, 0.2])
    wrench_h = np.array([0.05, 0.3, -1.2])
    power_h = wrench_h @ twist
    power_T = table_wrench_from_body(phi, wrench_h) @ table_velocity_from_body_twist(phi, twist)
    assert power_T == pytest.approx(power_h, rel=1e-14)
    # The hand pushes the object with (tau_y, f_x, f_z) at C = (u_h, 0, 0) in {h}; the object
    # pushes the plate with the opposite, whose moment about H is p_HC x (-f) (3D, {h} axes).
    contact, u_h = np.array([0.01, 0.2, 0.55]), 0.07
    on_plate = plate_wrench_from_contact_wrench(contact, u_h)
    f3 = -np.array([contact[1], 0.0, contact[2]])
    moment = np.cross([u_h, 0.0, 0.0], f3) + np.array([0.0, -contact[0], 0.0])
    np.testing.assert_allclose(on_plate, [moment[1], f3[0], f3[2]], atol=1e-16)


def test_reference_integration_matches_a_fine_integration():
    pose, twist, dt = np.array([0.1, 0.5, 0.4]), np.array([2.0, 0.3, -0.1]), 1e-3
    accel = np.array([5.0, 1.0, 2.0])

    def rhs(x, t):
        w = twist + accel * t
        return np.array([-w[0], *(_rot(x[0]) @ w[1:])])

    x, n = pose.copy(), 2000
    for k in range(n):  # RK4, fine steps
        t, s = k * dt / n, dt / n
        k1 = rhs(x, t)
        k2 = rhs(x + s / 2 * k1, t + s / 2)
        k3 = rhs(x + s / 2 * k2, t + s / 2)
        k4 = rhs(x + s * k3, t + s)
        x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    got_pose, got_twist = integrate_hand_reference(pose, twist, accel, dt)
    np.testing.assert_allclose(got_twist, twist + accel * dt, atol=1e-16)
    # Second order: the error is O(|accel| |twist| dt^3).
    np.testing.assert_allclose(got_pose, x, atol=1e-10)
    # Exact for a constant twist (a circular arc).
    got_pose, _ = integrate_hand_reference(pose, twist, np.zeros(3), 0.5)
    assert got_pose[0] == pytest.approx(pose[0] - twist[0] * 0.5, abs=1e-15)
    np.testing.assert_allclose(got_pose[1:], _arc_end(pose, twist, 0.5), atol=1e-14)


def _rot(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _arc_end(pose, twist, t):
    """Closed-form end point for a constant planar body twist (phidot = -omega_y)."""
    w = -twist[0]
    v = np.array(twist[1:])
    local = (
        np.array(
            [[math.sin(w * t), -(1 - math.cos(w * t))], [1 - math.cos(w * t), math.sin(w * t)]]
        )
        @ v
        / w
    )
    return pose[1:] + _rot(pose[0]) @ local


def test_damped_solve_is_exact_when_well_conditioned_and_bounded_when_singular(rng):
    rule = DampingRule()
    r = np.array([0.3, -0.2, 0.5])
    # Singular: the arm straight along x_T (q = 0): rows (w_z, v_x, v_y) of a 0.4/0.35/0.15 arm.
    J_straight = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.9, 0.5, 0.15]])
    x, s_min, lam2 = damped_solve(J_straight, [0.0, 1.0, 0.0], rule)
    assert s_min < 1e-15 and lam2 == pytest.approx(rule.max_damping**2)
    np.testing.assert_array_equal(x, np.zeros(3))  # no motion along the unreachable direction
    for _ in range(50):
        U, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        V, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        s_small = rng.uniform(0.0, 2.0 * rule.threshold)
        J = U @ np.diag([1.8, rng.uniform(0.3, 0.6), s_small]) @ V.T
        x, _, lam2 = damped_solve(J, r, rule)
        assert np.linalg.norm(x) <= np.linalg.norm(r) / rule.threshold * (1 + 1e-12)
        if s_small >= rule.threshold:
            assert lam2 == 0.0
            np.testing.assert_allclose(J @ x, r, atol=1e-12)
        else:
            assert 0.0 < lam2 <= rule.max_damping**2
    # Continuous at the threshold: the damping starts from zero.
    J_edge = U @ np.diag([1.5, 0.5, rule.threshold * (1 - 1e-9)]) @ V.T
    _, _, lam2 = damped_solve(J_edge, r, rule)
    assert 0.0 < lam2 < 1e-11  # (1 - (1 - 1e-9)^2) max_damping^2 = 1.8e-12


def test_saturate_clips_and_flags():
    tau, flags = saturate(np.array([25.0, -3.0, -21.0]), np.array([20.0, 20.0, 20.0]))
    np.testing.assert_array_equal(tau, [20.0, -3.0, -20.0])
    np.testing.assert_array_equal(flags, [1.0, 0.0, 1.0])


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"link_lengths": [0.4, -0.35, 0.15]}, "arm.link_lengths"),
        ({"link_masses": [2.0, 1.5]}, "arm.link_masses"),
        ({"torque_limits": [20.0, float("nan"), 20.0]}, "arm.torque_limits"),
        ({"position_lower": [1.0, 0.0, 0.0], "position_upper": [0.5, 1.0, 1.0]}, "position_upper"),
        ({"plate_thickness": 0.2}, "arm.plate_thickness"),
        ({"gravity": -1.0}, "arm.gravity"),
        ({"table_incline_deg": float("inf")}, "arm.table_incline_deg"),
    ],
)
def test_bad_parameters_name_the_field(changes, field):
    with pytest.raises(ArmInputError, match=field.replace(".", r"\.")):
        build_planar_arm(PlanarArmParams(**changes))


def test_bad_arguments_name_the_argument(arm):
    context = arm.plant.CreateDefaultContext()
    with pytest.raises(ArmInputError, match="^q:"):
        set_arm_state(arm, context, [0.0, 0.0])
    with pytest.raises(ArmInputError, match="^twist_h:"):
        joint_velocities_from_body_twist(arm, context, [0.0, float("nan"), 0.0])
