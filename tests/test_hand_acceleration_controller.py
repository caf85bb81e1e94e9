"""HandAccelerationController closing the loop on the arm's MultibodyPlant."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from rolling_drake.dynamics.planar_arm import (
    ArmInputError,
    PlanarArmParams,
    arm_terms,
    body_acceleration_from_table,
    body_twist_from_table_velocity,
    build_planar_arm,
    set_arm_state,
)
from rolling_drake.systems import HandAccelerationController, HandControllerParams


def make_loop(
    command, q0, *, v0=None, load_T=None, feed_forward=False, model_params=None, params=None
):
    """Plant + controller (+ a constant load on the plate), ready to simulate.

    load_T is (tau_z, f_x, f_y) in T that something applies to the plate at H; with
    feed_forward the controller is told about it (in {h}, valid while the plate stays level).
    model_params builds the controller's own arm model from other parameters (model error);
    params are the controller's settings.
    """
    builder = DiagramBuilder()
    arm = build_planar_arm(builder=builder)
    model = arm if model_params is None else build_planar_arm(model_params)
    controller = builder.AddNamedSystem("controller", HandAccelerationController(model, params))
    source = builder.AddNamedSystem("command", ConstantVectorSource(np.asarray(command, float)))
    builder.Connect(arm.plant.get_state_output_port(), controller.GetInputPort("arm_state"))
    builder.Connect(source.get_output_port(), controller.GetInputPort("hand_acceleration"))
    builder.Connect(controller.GetOutputPort("torque"), arm.plant.get_actuation_input_port())
    if load_T is not None:
        force = ExternallyAppliedSpatialForce()
        force.body_index = arm.plant.GetBodyByName("link3").index()
        force.p_BoBq_B = arm.hand_frame.GetFixedPoseInBodyFrame().translation()
        force.F_Bq_W = SpatialForce(tau=[0, 0, load_T[0]], f=[load_T[1], load_T[2], 0])
        loads = builder.AddNamedSystem("load", ConstantValueSource(AbstractValue.Make([force])))
        builder.Connect(loads.get_output_port(), arm.plant.get_applied_spatial_force_input_port())
        if feed_forward:
            # At phi = 0 the {h} axes are (x_T, -z_T, y_T): (tau_y, f_x, f_z) = (-tau_z, f_x, f_y).
            wrench_h = np.array([-load_T[0], load_T[1], load_T[2]])
            ff = builder.AddNamedSystem("wrench", ConstantVectorSource(wrench_h))
            builder.Connect(ff.get_output_port(), controller.GetInputPort("contact_wrench"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = arm.plant.GetMyMutableContextFromRoot(context)
    set_arm_state(arm, plant_context, q0, np.zeros(3) if v0 is None else v0)
    simulator.Initialize()
    return simulator, arm, controller


def measured_hand(simulator, arm):
    """(pose in T, body twist in {h}, body-twist derivative in {h}) of the simulated hand, the
    last from the plant's own vdot under the torque it is currently receiving."""
    plant_context = arm.plant.GetMyContextFromRoot(simulator.get_context())
    vdot = arm.plant.EvalTimeDerivatives(plant_context).CopyToVector()[3:]
    terms = arm_terms(arm, plant_context)
    twist = body_twist_from_table_velocity(terms.pose[0], terms.velocity)
    accel_h = body_acceleration_from_table(terms.pose[0], twist, terms.J @ vdot + terms.Jdot_v)
    return terms.pose, twist, accel_h


def output(simulator, controller, name):
    context = controller.GetMyContextFromRoot(simulator.get_context())
    return controller.GetOutputPort(name).Eval(context)


def test_ports_and_no_direct_feedthrough():
    controller = HandAccelerationController(build_planar_arm())
    sizes = {
        controller.get_input_port(i).get_name(): controller.get_input_port(i).size()
        for i in range(controller.num_input_ports())
    }
    assert sizes == {"arm_state": 6, "hand_acceleration": 3, "contact_wrench": 3}
    outputs = {
        controller.get_output_port(i).get_name(): controller.get_output_port(i).size()
        for i in range(controller.num_output_ports())
    }
    assert outputs == {"torque": 3, "saturation": 3, "hand_reference": 6}
    assert not controller.HasAnyDirectFeedthrough()
    attribute = controller.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (attribute.period_sec(), attribute.offset_sec()) == (1e-3, 0.0)


def test_constant_hand_acceleration_is_realized_from_home():
    """The commanded body-twist derivative (alpha_y, a_x, a_z) = (1.0, 0.3, -0.2) is what the
    simulated hand does, mid-step at every tick over 0.2 s, to 1e-3 (the ZOH's one-tick lag
    of the state-dependent terms; observed ~2e-4)."""
    command = np.array([1.0, 0.3, -0.2])
    arm0 = build_planar_arm()
    simulator, arm, controller = make_loop(command, arm0.home_positions)
    worst = 0.0
    for k in range(200):
        simulator.AdvanceTo(k * 1e-3 + 5e-4)
        _, twist, accel = measured_hand(simulator, arm)
        worst = max(worst, np.max(np.abs(accel - command)))
    assert worst < 1e-3
    simulator.AdvanceTo(0.2)
    pose, twist, _ = measured_hand(simulator, arm)
    # The twist is the integral of the command (it started at rest) ...
    np.testing.assert_allclose(twist, 0.2 * command, atol=5e-5)
    # ... and the hand sits on the controller's own integrated reference.
    reference = output(simulator, controller, "hand_reference")
    np.testing.assert_allclose(pose, reference[:3], atol=1e-5)
    np.testing.assert_allclose(twist, reference[3:], atol=5e-5)
    assert pose[0] == pytest.approx(-0.5 * 1.0 * 0.2**2, abs=1e-5)  # phi = -alpha_y t^2 / 2
    assert not np.any(output(simulator, controller, "saturation"))


def test_zero_command_holds_the_arm_still_against_gravity():
    for q0 in [build_planar_arm().home_positions, np.array([0.9, -1.2, 0.4])]:
        simulator, arm, controller = make_loop(np.zeros(3), q0)
        pose0, _, _ = measured_hand(simulator, arm)
        # Before the first tick the output is already the gravity compensation.
        plant_context = arm.plant.GetMyContextFromRoot(simulator.get_context())
        tau_g = arm.plant.CalcGravityGeneralizedForces(plant_context)
        np.testing.assert_allclose(output(simulator, controller, "torque"), -tau_g, atol=1e-12)
        assert np.linalg.norm(tau_g) > 1.0
        simulator.AdvanceTo(1.0)
        pose, _, _ = measured_hand(simulator, arm)
        assert np.linalg.norm(pose[1:] - pose0[1:]) < 1e-4
        assert abs(pose[0] - pose0[0]) < 1e-4


def test_initialization_restarts_the_reference_at_the_measured_hand():
    home = build_planar_arm().home_positions
    simulator, arm, controller = make_loop([0.0, 0.4, 0.0], home)
    simulator.AdvanceTo(0.1)
    q1 = np.array([0.9, -1.2, 0.4])
    plant_context = arm.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    set_arm_state(arm, plant_context, q1, np.zeros(3))
    simulator.Initialize()
    pose, twist, _ = measured_hand(simulator, arm)
    reference = output(simulator, controller, "hand_reference")
    np.testing.assert_allclose(reference, [*pose, *twist], atol=1e-15)


def test_contact_wrench_feed_forward_cancels_a_load_on_the_plate():
    q0 = build_planar_arm().home_positions
    load = np.array([0.1, 0.5, -3.0])  # (tau_z, f_x, f_y) in T at H: a push down on the plate
    drifts = {}
    for feed_forward in (True, False):
        simulator, arm, _ = make_loop(np.zeros(3), q0, load_T=load, feed_forward=feed_forward)
        pose0, _, _ = measured_hand(simulator, arm)
        simulator.AdvanceTo(0.5)
        pose, _, _ = measured_hand(simulator, arm)
        drifts[feed_forward] = np.linalg.norm(pose[1:] - pose0[1:])
    assert drifts[True] < 1e-6
    # Without it the PD alone holds the load with a steady error of about |f| / (m w^2).
    assert drifts[False] > 1e-3


def test_tracking_absorbs_model_error():
    """The controller's model has 10 % heavier links; the PD on its own reference keeps the hand
    within 0.5 mm of the commanded motion over 0.5 s, where a (nearly) pure feed-forward drifts
    by 6 cm."""
    command = np.array([0.0, 0.5, 0.3])
    heavier = PlanarArmParams(link_masses=[2.2, 1.65, 0.55])
    home = build_planar_arm().home_positions
    errors = []
    for frequency in (30.0, 1e-6):
        simulator, arm, controller = make_loop(
            command,
            home,
            model_params=heavier,
            params=HandControllerParams(tracking_frequency=frequency),
        )
        simulator.AdvanceTo(0.5)
        pose, twist, _ = measured_hand(simulator, arm)
        reference = output(simulator, controller, "hand_reference")
        expected = arm.home_hand_position + 0.5 * command[1:] * 0.5**2  # phi stays 0
        np.testing.assert_allclose(reference[1:3], expected, atol=1e-12)
        errors.append((np.linalg.norm(pose[1:] - reference[1:3]), abs(pose[0])))
    assert errors[0][0] < 1e-3 and errors[0][1] < 2e-3
    assert errors[1][0] > 2e-2 and errors[1][1] > 5e-2


def test_torques_beyond_the_limits_are_clipped_and_flagged():
    home = build_planar_arm().home_positions
    simulator, arm, controller = make_loop([0.0, 50.0, 0.0], home)
    torque = output(simulator, controller, "torque")
    flags = output(simulator, controller, "saturation")
    assert np.max(np.abs(torque)) == pytest.approx(20.0)
    assert np.all(np.abs(torque) <= 20.0)
    np.testing.assert_array_equal(flags, (np.abs(torque) == 20.0).astype(float))
    assert flags.sum() >= 1
    simulator.AdvanceTo(0.01)
    plant_context = arm.plant.GetMyContextFromRoot(simulator.get_context())
    applied = arm.plant.get_actuation_input_port().Eval(plant_context)
    assert np.all(np.abs(applied) <= 20.0)


def test_singular_configuration_gives_finite_torques():
    arm = build_planar_arm()
    controller = HandAccelerationController(arm)
    context = controller.CreateDefaultContext()
    for q in ([0.0, 0.0, 0.0], [0.3, 1e-12, -0.2], [0.0, math.pi, 0.0]):
        controller.GetInputPort("arm_state").FixValue(context, [*q, 0.5, -0.5, 0.2])
        # Along the arm (x_T at q = 0): a direction the straight arm cannot accelerate in.
        controller.GetInputPort("hand_acceleration").FixValue(context, [0.0, 0.0, -2.0])
        xd = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector().value()
        assert np.all(np.isfinite(xd))
    # And in closed loop from the straight arm, the motion stays finite.
    simulator, arm, controller = make_loop([0.0, 0.0, 1.0], np.zeros(3))
    simulator.AdvanceTo(0.1)
    assert np.all(np.isfinite(output(simulator, controller, "torque")))
    x = arm.plant.GetPositionsAndVelocities(arm.plant.GetMyContextFromRoot(simulator.get_context()))
    assert np.all(np.isfinite(x))


def test_non_finite_inputs_raise_a_named_error():
    controller = HandAccelerationController(build_planar_arm())
    context = controller.CreateDefaultContext()
    controller.GetInputPort("arm_state").FixValue(context, [1.0, -1.0, 1.5, 0.0, 0.0, 0.0])
    controller.GetInputPort("hand_acceleration").FixValue(context, [0.0, float("nan"), 0.0])
    with pytest.raises(ArmInputError, match="^hand_acceleration:"):
        controller.EvalUniquePeriodicDiscreteUpdate(context)
    controller.GetInputPort("hand_acceleration").FixValue(context, [0.0, 0.0, 0.0])
    controller.GetInputPort("contact_wrench").FixValue(context, [0.0, 0.0, float("inf")])
    with pytest.raises(ArmInputError, match="^contact_wrench:"):
        controller.EvalUniquePeriodicDiscreteUpdate(context)
    controller.GetInputPort("arm_state").FixValue(context, [float("nan")] * 6)
    with pytest.raises(ArmInputError, match="^arm_state:"):
        controller.EvalUniquePeriodicDiscreteUpdate(context)


def test_controller_parameters_load_from_yaml():
    params = yaml_load_typed(
        schema=HandControllerParams, data="tracking_frequency: 20.0\ndamping: {threshold: 0.02}\n"
    )
    assert params.tracking_frequency == 20.0 and params.damping.threshold == 0.02
    assert params.damping.max_damping == 0.03 and params.period == 1e-3


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"period": 0.0}, "hand_controller.period"),
        ({"tracking_frequency": float("nan")}, "hand_controller.tracking_frequency"),
    ],
)
def test_bad_controller_parameters_name_the_field(changes, field):
    with pytest.raises(ArmInputError, match=field.replace(".", r"\.")):
        HandAccelerationController(build_planar_arm(), HandControllerParams(**changes))
