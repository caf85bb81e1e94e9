"""DynamicRollingPlant: ports, AutoDiffXd conversion, witness events, reduced views."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import InitializeAutoDiff
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.dynamics import RollingDynamics
from rolling_drake.dynamics.guards import (
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
)
from rolling_drake.dynamics.reduced import BallOnPlateView, PlanarView
from rolling_drake.geometry import Ellipsoid, Plane, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import DynamicRollingPlant

PI = math.pi


def _ball_on_plate():
    model = RollingDynamics(RollingPair(object=Sphere(2.0), hand=Plane()), 1.0, [1.6] * 3)
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [PI / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    return model, s0


def _simulate(plant, x0, source, duration, accuracy=1e-8):
    builder = DiagramBuilder()
    builder.AddNamedSystem("plant", plant)
    builder.AddNamedSystem("source", source)
    builder.Connect(source.get_output_port(), plant.GetInputPort("hand_acceleration"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    status = simulator.AdvanceTo(duration)
    return status, plant.GetMyContextFromRoot(context)


def test_ports_outputs_and_scalar_conversion():
    model, s0 = _ball_on_plate()
    plant = DynamicRollingPlant(model)
    assert plant.GetInputPort("hand_acceleration").size() == 6
    for name, size in (("state", 22), ("contact_wrench", 6), ("friction_margin", 3)):
        assert plant.GetOutputPort(name).size() == size
    context = plant.CreateDefaultContext()
    context.SetContinuousState(s0)
    plant.GetInputPort("hand_acceleration").FixValue(context, np.zeros(6))
    np.testing.assert_allclose(
        plant.GetOutputPort("contact_wrench").Eval(context), [0, 0, 0, 4, 0, 9.81], atol=1e-12
    )
    fz, cone, spin = plant.GetOutputPort("friction_margin").Eval(context)
    assert fz == pytest.approx(9.81) and cone == pytest.approx(9.81**2 - 16)
    # The outputs are the dynamics layer's guard witnesses of the wrench.
    wrench = plant.GetOutputPort("contact_wrench").Eval(context)
    assert fz == contact_loss_witness(wrench).value
    assert cone == friction_cone_witness(wrench, model.mu_s).value
    assert spin == spin_friction_witness(wrench, model.mu_spin).value
    X_SO = plant.GetOutputPort("object_pose").Eval(context)
    np.testing.assert_allclose(X_SO.translation(), [0, 0, 2], atol=1e-14)
    assert plant.ToAutoDiffXdMaybe() is not None
    assert plant.ToSymbolicMaybe() is None  # the per-step solve has no symbolic form


def test_help_shows_the_constructor_arguments_and_the_ports():
    import pydoc

    text = pydoc.render_doc(DynamicRollingPlant, renderer=pydoc.plaintext)
    assert "(model, input_indices:" in text and "detect_events: 'bool' = True)" in text
    for words in ("Args:", "chart_margin:", "Input ports:", "hand_acceleration:",
                  "Output ports:", "state:", "contact_wrench:", "friction_margin:"):  # fmt: skip
        assert words in text


def test_autodiff_plant_linearization_matches_model_jacobian():
    model, s0 = _ball_on_plate()
    plant = DynamicRollingPlant(model).ToAutoDiffXd()
    context = plant.CreateDefaultContext()
    xu = InitializeAutoDiff(np.concatenate([s0, np.zeros(6)]))
    context.SetContinuousState(xu[:22])
    plant.GetInputPort("hand_acceleration").FixValue(context, xu[22:])
    J = np.array([e.derivatives() for e in plant.EvalTimeDerivatives(context).CopyToVector()])
    h = 1e-6
    col = (
        model.state_derivative(s0 + h * np.eye(22)[8], np.zeros(6))
        - model.state_derivative(s0 - h * np.eye(22)[8], np.zeros(6))
    ) / (2 * h)
    np.testing.assert_allclose(J[:, 8], col, atol=1e-6)
    np.testing.assert_allclose(J[11:17, 22:], np.eye(6), atol=1e-12)


def test_subset_input_holds_the_rest_fixed():
    model, s0 = _ball_on_plate()
    plant = DynamicRollingPlant(model, input_indices=[5], fixed_input=[0, 0, 0.5, 0, 0, 0])
    assert plant.GetInputPort("hand_acceleration").size() == 1
    context = plant.CreateDefaultContext()
    context.SetContinuousState(s0)
    plant.GetInputPort("hand_acceleration").FixValue(context, [1.0])
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(xdot[11:17], [0, 0, 0.5, 0, 0, 1.0])
    with pytest.raises(ValueError, match="input_indices"):
        DynamicRollingPlant(model, input_indices=[7])


def test_contact_lost_at_the_start_stops_with_a_named_reason():
    model, s0 = _ball_on_plate()
    plant = DynamicRollingPlant(model, input_indices=[5])
    status, _ = _simulate(plant, s0, ConstantVectorSource([-12.0]), 1.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "contact_lost" in status.FormatMessage()


def test_friction_cone_witness_stops_when_the_plate_drops_away():
    """The plate accelerates down at a_z = -20 t: f_z = m (g - 20 t) falls to the 4 N the orbit
    needs at t = (9.81 - 4) / 20 = 0.2905 s (mu_s = 1), before contact is lost at 0.49 s."""
    model, s0 = _ball_on_plate()
    plant = DynamicRollingPlant(model, input_indices=[5])
    ramp = TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, -20.0]]))
    status, context = _simulate(plant, s0, ramp, 1.0)
    assert "friction_cone_exceeded" in status.FormatMessage()
    assert context.get_time() == pytest.approx((9.81 - 4.0) / 20.0, abs=1e-4)


def test_chart_boundary_witness_stops_near_the_pole():
    """A ball rolled towards a pole of its chart stops at the margin, not in a NaN or a raise."""
    model = RollingDynamics(RollingPair(object=Sphere(1.0), hand=Plane()), 1.0, [0.4] * 3)
    s0 = model.initial_state([0, 0, 0], [0, 0, 0], [0.3, 0, 0, 0, 0], [0] * 6, [0, 3.0, 0])
    plant = DynamicRollingPlant(model, chart_margin=0.05)
    status, context = _simulate(plant, s0, ConstantVectorSource(np.zeros(6)), 2.0)
    assert "chart_boundary:u_o" in status.FormatMessage()
    u_o = context.get_continuous_state_vector()[6]
    assert min(u_o, PI - u_o) == pytest.approx(0.05, abs=1e-4)


def test_chart_boundary_witness_reads_the_coordinate_of_a_reduced_view():
    """The same roll towards the pole in the 16-state view: u_o is the view's state 3."""
    model = RollingDynamics(RollingPair(object=Sphere(1.0), hand=Plane()), 1.0, [0.4] * 3)
    s0 = model.initial_state([0, 0, 0], [0, 0, 0], [0.3, 0, 0, 0, 0], [0] * 6, [0, 3.0, 0])
    view = BallOnPlateView(model)
    plant = DynamicRollingPlant(view, chart_margin=0.05)
    status, context = _simulate(
        plant, view.reduce_state(s0), ConstantVectorSource(np.zeros(2)), 2.0
    )
    assert "chart_boundary:u_o" in status.FormatMessage()
    u_o = context.get_continuous_state_vector()[3]
    assert min(u_o, PI - u_o) == pytest.approx(0.05, abs=1e-4)


def test_ball_on_plate_view_has_16_states_and_no_world_z_spin_acceleration():
    model = RollingDynamics(
        RollingPair(object=Sphere(0.02), hand=Plane()), 0.05, [2 / 5 * 0.05 * 0.02**2] * 3
    )
    view = BallOnPlateView(model)
    assert view.num_states == 16 and view.num_inputs == 2
    assert view.state_names[:3] == ("theta_sh", "beta_sh", "gamma_sh")
    s = model.initial_state(
        [0.1, 0.2, 0], [0, 0, 0], [1.5, 0.1, 0.0, 0.0, 0.3], [0.1, 0.2, 0, 0, 0, 0], [0.5, 0.2, 0.1]
    )
    x = view.reduce_state(s)
    u = [1.0, 2.0]
    full_u = view.full_input(x, u)
    from rolling_drake.dynamics.lie import rpy_rotation

    R = rpy_rotation(0.1, 0.2, 0.0, math)
    assert (R @ np.array(full_u[:3]))[2] == pytest.approx(0.0, abs=1e-14)
    np.testing.assert_allclose(
        view.state_derivative(x, u),
        model.state_derivative(s, full_u)[list(view.state_indices)],
        atol=1e-12,
    )
    plant = DynamicRollingPlant(view)
    assert plant.num_continuous_states() == 16
    assert plant.GetInputPort("hand_acceleration").size() == 2


def test_planar_view_keeps_the_plane_invariant():
    model = RollingDynamics(
        RollingPair(object=Ellipsoid(0.05, 0.05, 0.1), hand=Plane()), 0.1, [1e-4, 1e-4, 5e-5]
    )
    view = PlanarView(model)
    assert view.num_states == 10 and view.input_names == ("alpha_y", "a_x", "a_z")
    s = model.initial_state(
        [0, 0.1, 0], [0, 0, 0], [1.4, 0, 0.02, 0, 0], [0, 0.3, 0, 0.1, 0, -0.2], [0, 1.0, 0]
    )
    x = view.reduce_state(s)
    assert view.invariance_residual(x, [0.5, 0.2, -0.1]) < 1e-12
