"""PlanarStationPlant: the arm and the rolling object coupled exactly (RD-6 item 3)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rolling_drake.dynamics.planar_arm import (
    body_acceleration_from_table,
    build_planar_arm,
    plate_wrench_from_contact_wrench,
    table_wrench_from_body,
)
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.errors import ArmInputError, OptionsError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_station_plant import PlanarStationPlant, conversion_maps


@pytest.fixture(scope="module")
def truth():
    return station_truth(LoadScenario("planar_station"))


def _simulate(plant, x0, torque, duration, accuracy=1e-10):
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x0)
    plant.GetInputPort("torque").FixValue(context, torque)
    simulator = Simulator(plant, context)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    simulator.AdvanceTo(duration)
    return context.get_continuous_state_vector().CopyToVector()


def test_conversion_maps_equal_planar_arm_conversions():
    phi, twist, u_h = 0.7, np.array([1.3, -0.4, 0.9]), 0.06
    P, c, K = conversion_maps(phi, twist, u_h)
    rng = np.random.default_rng(1)
    for _ in range(3):
        a_T, w_c = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(
            P @ a_T + c, body_acceleration_from_table(phi, twist, a_T), atol=1e-14
        )
        expected = table_wrench_from_body(phi, plate_wrench_from_contact_wrench(w_c, u_h))
        np.testing.assert_allclose(K @ w_c, expected, atol=1e-14)


def test_energy_conserved_without_gravity(truth):
    # Gravity off, zero torque, bilateral contact, a spinning start: arm + object conserve
    # their kinetic energy, and the contact keeps rolling (holonomic: equal arc lengths).
    lossless = dc.replace(truth, arm=dc.replace(truth.arm, gravity=0.0))
    plant = PlanarStationPlant(lossless, detect_events=False)
    x0 = plant.consistent_state(1.2, 0.02, v=[1.0, -1.5, 2.0], ds_o=4.0)
    e0 = plant.energy(x0)[0]
    x1 = _simulate(plant, x0, np.zeros(3), 1.0, accuracy=1e-11)
    assert np.linalg.norm(x1[:6] - x0[:6]) > 0.5  # it moved
    assert abs(plant.energy(x1)[0] - e0) <= 1e-8 * e0
    model = plant.object_model
    xo0, xo1 = plant.kinematics(x0).object_state, plant.kinematics(x1).object_state
    assert abs(model.arc_length_residual(xo1, xo0)) < 1e-9
    assert abs(float(model.rolling_constraint_residual(xo1))) < 1e-9


def test_effective_mass_matrix_is_the_object_seen_through_the_contact(truth):
    # d(vdot)/d(tau) = (M - J^T G J)^-1 must be symmetric positive definite, and larger than
    # the bare arm's M^-1 in no direction (the object only adds inertia).
    plant = PlanarStationPlant(truth, detect_events=False)
    x = plant.consistent_state(1.1, -0.03, v=[0.4, -0.8, 1.1], ds_o=2.0)
    base = plant.solve(x, np.zeros(3)).xdot[3:6]
    inverse = np.column_stack(
        [plant.solve(x, e).xdot[3:6] - base for e in np.eye(3)]
    )  # torques in the limits: no saturation
    np.testing.assert_allclose(inverse, inverse.T, atol=1e-10 * np.abs(inverse).max())
    M = plant.kinematics(x).terms.M
    gap = np.linalg.eigvalsh(np.linalg.inv(M) - 0.5 * (inverse + inverse.T))
    assert gap.min() > -1e-12 and gap.max() > 1e-6


def test_massless_object_tends_to_the_bare_arm(truth):
    # As the object's mass m -> 0 the coupled arm follows the MultibodyPlant alone, with a
    # difference proportional to m.
    torque = np.array([1.0, -0.5, 0.2])
    duration = 0.2
    arm = build_planar_arm(truth.arm)
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, arm.home_positions)
    arm.plant.get_actuation_input_port().FixValue(context, torque)
    simulator = Simulator(arm.plant, context)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10), simulator
    )
    simulator.AdvanceTo(duration)
    bare = arm.plant.GetPositionsAndVelocities(context)
    differences = []
    for scale in (1e-1, 1e-2, 1e-3):
        light = dc.replace(truth, mass=truth.mass * scale, inertia=truth.inertia * scale)
        plant = PlanarStationPlant(light, detect_events=False)
        x = _simulate(plant, plant.consistent_state(math.pi / 2, 0.02), torque, duration)
        differences.append(np.linalg.norm(x[:6] - bare))
    assert differences[0] > 1e-4
    for big, small in zip(differences, differences[1:], strict=False):
        assert 8.0 < big / small < 12.0


def test_torque_saturated_and_reported(truth):
    plant = PlanarStationPlant(truth)
    context = plant.CreateDefaultContext()
    x = plant.consistent_state(math.pi / 2, 0.0)
    context.SetContinuousState(x)
    plant.GetInputPort("torque").FixValue(context, [50.0, -30.0, 5.0])
    np.testing.assert_array_equal(
        plant.GetOutputPort("torque_applied").Eval(context), [20.0, -20.0, 5.0]
    )
    np.testing.assert_array_equal(plant.GetOutputPort("saturation").Eval(context), [1, 1, 0])
    clipped = plant.solve(x, [20.0, -20.0, 5.0]).xdot
    derivatives = plant.AllocateTimeDerivatives()
    plant.CalcTimeDerivatives(context, derivatives)
    np.testing.assert_array_equal(derivatives.CopyToVector(), clipped)
    plant.GetInputPort("torque").FixValue(context, [math.nan, 0.0, 0.0])
    with pytest.raises(ArmInputError, match="torque"):
        plant.CalcTimeDerivatives(context, derivatives)


def test_rest_at_home_with_gravity_holding_torque(truth):
    plant = PlanarStationPlant(truth)
    u_h = 0.05
    x0 = plant.consistent_state(math.pi / 2, u_h)
    tau = plant.holding_torque(x0)
    # Independently: -tau_g plus the object's weight on the plate through J^T (the plate is
    # horizontal at home; the weight m g acts at the contact, u_h along x_T from H).
    kin = plant.kinematics(x0)
    arm_context = arm_context_at(plant, x0)
    tau_g = plant.arm.plant.CalcGravityGeneralizedForces(arm_context)
    weight = truth.mass * truth.arm.gravity * math.sin(math.radians(truth.arm.table_incline_deg))
    w_T = np.array([-u_h * weight, 0.0, -weight])
    np.testing.assert_allclose(tau, -tau_g - kin.terms.J.T @ w_T, atol=1e-12)
    x1 = _simulate(plant, x0, tau, 0.5, accuracy=1e-8)
    np.testing.assert_allclose(x1, x0, atol=1e-9)


def arm_context_at(plant, x):
    context = plant.arm.plant.CreateDefaultContext()
    plant.arm.plant.SetPositionsAndVelocities(context, x[:6])
    return context


def test_disturbance_power_balance(truth):
    # d/dt (kinetic + potential) = tau . v + F . v_G + tau_d theta' (the disturbance's power).
    plant = PlanarStationPlant(truth, detect_events=False)
    x = plant.consistent_state(1.3, 0.01, v=[0.3, -0.2, 0.5], ds_o=1.5)
    torque, disturbance = np.array([2.0, -1.0, 0.3]), np.array([0.004, 0.3, -0.2])
    xdot = plant.solve(x, torque, disturbance).xdot
    h = 1e-6
    energy = [sum(plant.energy(x + s * h * xdot)) for s in (1.0, -1.0)]
    rate = (energy[0] - energy[1]) / (2 * h)
    v_x, v_z, theta_dot = plant.object_model.object_velocity(plant.kinematics(x).object_state)
    power = torque @ x[3:6] + disturbance[1] * v_x + disturbance[2] * v_z
    power += disturbance[0] * theta_dot
    assert rate == pytest.approx(power, rel=1e-6, abs=1e-9)
    without = plant.solve(x, torque).xdot
    assert np.linalg.norm(without - xdot) > 1e-3


def test_unconnected_disturbance_reads_zero_and_ports(truth):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PlanarStationPlant(truth))
    source = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(source.get_output_port(), plant.GetInputPort("torque"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    x = plant.consistent_state(math.pi / 2, 0.0)
    plant_context.SetContinuousState(x)
    wrench = plant.GetOutputPort("contact_wrench").Eval(plant_context)
    np.testing.assert_allclose(wrench, plant.solve(x, np.zeros(3)).contact_wrench)
    sizes = {plant.get_output_port(i).get_name(): plant.get_output_port(i).size()
             for i in range(plant.num_output_ports())}  # fmt: skip
    assert sizes == {"arm_state": 6, "object_state": 10, "contact_wrench": 3,
                     "torque_applied": 3, "saturation": 3, "object_pose_T": 3}  # fmt: skip
    pose = plant.GetOutputPort("object_pose_T").Eval(plant_context)
    # Lying on its side (s_o = pi/2) at the plate centre: the centre is a (the semi-axis along
    # x_o) above H and x_o points at the contact, straight down (theta_T = -pi/2).
    home = plant.arm.home_hand_position
    a = truth.semi_axes[0]
    np.testing.assert_allclose(pose[:2], [home[0], home[1] + a], atol=1e-12)
    np.testing.assert_allclose(pose[2], -math.pi / 2, atol=1e-12)


def test_named_terminations(truth):
    plant = PlanarStationPlant(truth)
    # Placed beyond the plate's edge: stops at initialization, named.
    context = plant.CreateDefaultContext()
    context.SetContinuousState(plant.consistent_state(math.pi / 2, 0.2))
    plant.GetInputPort("torque").FixValue(context, np.zeros(3))
    simulator = Simulator(plant, context)
    status = simulator.AdvanceTo(0.1)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "off_plate_edge" in status.FormatMessage()
    # A hard downward plate acceleration: the object separates, contact_lost.
    context = plant.CreateDefaultContext()
    x0 = plant.consistent_state(math.pi / 2, 0.0)
    context.SetContinuousState(x0)
    terms = plant.kinematics(x0).terms
    down = terms.M @ np.linalg.solve(terms.J, [0.0, 0.0, -8.0])  # plate down at 2 g_table
    plant.GetInputPort("torque").FixValue(context, plant.holding_torque(x0) + down)
    simulator = Simulator(plant, context)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8), simulator
    )
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "contact_lost" in status.FormatMessage()
    assert context.get_time() < 0.1


def test_bad_truth_named(truth):
    with pytest.raises(OptionsError, match="truth.mass"):
        PlanarStationPlant(dc.replace(truth, mass=-1.0))
    with pytest.raises(OptionsError, match="truth.semi_axes"):
        PlanarStationPlant(dc.replace(truth, semi_axes=(0.02, 0.0)))


def test_float_only(truth):
    # The arm's MultibodyPlant and the object's affine terms are float evaluations: the plant
    # declares no scalar conversion (the controllers are designed on the planar model).
    assert PlanarStationPlant(truth).ToAutoDiffXdMaybe() is None
