"""MakeClosedLoopDiagram / simulate_closed_loop: ports, swappable controller, Fig 3.9."""

import math

import numpy as np
import pytest
from test_control import equator_nominal, generic_ellipsoid_nominal

from rolling_drake.control import ComputeTvlqr, MakeTvlqrController, TvlqrOptions
from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop
from rolling_drake.systems import KinematicRollingPlant

PI = math.pi
EPS0 = np.array([0.1, 0.05, -0.05, -0.1, 0.0])  # Fig 3.9's eps(q(0))


def output_names(system):
    return {system.get_output_port(i).get_name() for i in range(system.num_output_ports())}


def input_names(system):
    return {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}


@pytest.fixture(scope="module")
def equator():
    plant, nominal = equator_nominal()
    return plant, nominal, ComputeTvlqr(plant, nominal)


@pytest.fixture(scope="module")
def ellipsoid():
    plant, nominal = generic_ellipsoid_nominal()
    return plant, nominal, ComputeTvlqr(plant, nominal)


def run(case, eps=EPS0, **options):
    plant, nominal, tvlqr = case
    diagram = MakeClosedLoopDiagram(
        KinematicRollingPlant(plant.pair), nominal, TvlqrOptions(**options), tvlqr=tvlqr
    )
    return diagram, simulate_closed_loop(diagram, nominal.state.value(0.0).ravel() + eps, 1.0)


def test_ports_and_named_subsystems(equator):
    plant, nominal, tvlqr = equator
    diagram = MakeClosedLoopDiagram(KinematicRollingPlant(plant.pair), nominal, tvlqr=tvlqr)
    assert diagram.get_name() == "closed_loop"
    assert output_names(diagram) == {"plant.state", "nominal_state.state", "controller.command"}
    assert diagram.num_input_ports() == 0
    names = {s.get_name() for s in diagram.GetSystems()}
    assert {"plant", "controller", "nominal_state", "state_log", "command_log"} <= names
    controller = diagram.GetSubsystemByName("controller")
    assert input_names(controller) == {"state"} and output_names(controller) == {"command"}
    assert controller.GetInputPort("state").size() == 5
    assert controller.GetOutputPort("command").size() == 2
    # Everything in the loop besides the plant is a Drake C++ system.
    inner = {type(s).__module__ for s in controller.GetSystems()}
    assert inner == {"pydrake.systems.primitives"}


def test_controller_stands_alone_for_a_hardware_plant(equator):
    """The controller reads only `state` and the time: u = u_nom on the nominal (Eq 3.15)."""
    plant, nominal, tvlqr = equator
    controller = MakeTvlqrController(plant, nominal, TvlqrOptions(), tvlqr=tvlqr)
    context = controller.CreateDefaultContext()
    for t in (0.0, 0.4, 0.9):
        context.SetTime(t)
        q = nominal.state.value(t).ravel()
        controller.GetInputPort("state").FixValue(context, q)
        command = controller.GetOutputPort("command").Eval(context)
        np.testing.assert_allclose(command, nominal.command.value(t).ravel(), atol=1e-9)
        # Omega = Omega_nom - K (q - q_nom), and a 2 pi shift of a periodic coordinate (v_o) or
        # of psi changes nothing: the errors are wrapped.
        dq = np.array([1e-3, -2e-3, 1e-3, 0.0, 2e-3])
        controller.GetInputPort("state").FixValue(context, q + dq)
        expected = nominal.command.value(t).ravel() - tvlqr.K.value(t) @ dq
        expected = np.clip(expected, -30.0, 30.0)
        np.testing.assert_allclose(controller.GetOutputPort("command").Eval(context), expected)
        controller.GetInputPort("state").FixValue(context, q + dq + [0, 2 * PI, 0, 0, -2 * PI])
        np.testing.assert_allclose(
            controller.GetOutputPort("command").Eval(context), expected, atol=1e-9
        )


def test_fig_3_9a_equator_roll_error_cannot_be_removed(equator):
    """Fig 3.9(a): ||eps(0)|| = 0.16 ends near 0.08: the linearization is uncontrollable."""
    _, closed = run(equator)
    _, opened = run(equator, feedback=False)
    assert closed.initial_error == pytest.approx(0.16, abs=0.005)
    assert closed.final_error == pytest.approx(0.08, abs=0.005)
    assert closed.final_error < opened.final_error
    assert closed.t[-1] == pytest.approx(1.0)
    # The residual error lies in the uncontrollable direction: v_o and v_h keep what remains.
    assert np.all(np.abs(closed.error[-1, [0, 2, 4]]) < 1e-3)


def test_tvlqr_recovers_a_controllable_ellipsoid_trajectory(ellipsoid):
    """Fig 3.9(b)-style: on a full-rank nominal the closed loop removes the error."""
    _, closed = run(ellipsoid)
    _, opened = run(ellipsoid, feedback=False)
    assert closed.initial_error == pytest.approx(0.158, abs=0.001)
    assert opened.final_error > 0.1
    assert closed.final_error < 0.01
    assert closed.final_error < 0.05 * opened.final_error


def test_command_limits_are_respected(equator):
    limit = 5.0
    diagram, log = run(equator, command_limits=[limit])
    assert diagram.HasSubsystemNamed("controller")
    assert np.abs(log.command).max() <= limit + 1e-12
    assert np.isclose(np.abs(log.command).max(), limit)  # it does saturate at this limit
    with pytest.raises(ValueError, match="command_limits"):
        run(equator, command_limits=[1.0, 2.0, 3.0])


def test_open_loop_has_the_same_ports(equator):
    diagram, log = run(equator, feedback=False)
    assert diagram.get_name() == "open_loop"
    assert output_names(diagram) == {"plant.state", "nominal_state.state", "controller.command"}
    np.testing.assert_allclose(log.command, log.nominal_command, atol=1e-12)
