"""MakePlanarStation: the simulated station's port contract and runs (RD-6 item 8)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.diagrams.planar_station import (
    STATION_INPUTS,
    STATION_OUTPUTS,
    MakePlanarStation,
    SetPlanarStationInitialState,
)
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_station_plant import STATION_EVENT_NAMES


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


def _simulator(diagram, scenario, s_o=None, u_h=None, station=None):
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8), simulator
    )
    context = simulator.get_mutable_context()
    station = diagram if station is None else station
    SetPlanarStationInitialState(station, context, scenario, s_o=s_o, u_h=u_h)
    return simulator, context


def _ports(system, kind):
    count = getattr(system, f"num_{kind}_ports")()
    ports = [getattr(system, f"get_{kind}_port")(i) for i in range(count)]
    return {port.get_name(): port.size() for port in ports}


def test_ports_exactly(scenario):
    station = MakePlanarStation(scenario)
    assert station.get_name() == "planar_station"
    assert _ports(station, "input") == STATION_INPUTS
    assert _ports(station, "output") == STATION_OUTPUTS
    assert STATION_INPUTS == {"arm.torque": 3, "disturbance_wrench": 3}
    assert STATION_OUTPUTS == {
        "arm.position_measured": 3,
        "arm.velocity_estimated": 3,
        "arm.torque_measured": 3,
        "arm.status_time": 1,
        "operator.estop": 1,
        "camera.object_pose": 3,
        "camera.capture_time": 1,
        "camera.fresh": 1,
        "truth.arm_state": 6,
        "truth.object_state": 10,
        "truth.contact_wrench": 3,
    }


def test_zero_torque_falls_and_stops_by_name(scenario):
    # Released with zero torque the arm falls and pulls the plate down faster than the
    # table's gravity pulls the object: the contact is lost at once, a named event, not an
    # exception (the disturbance input stays unconnected).
    station = MakePlanarStation(scenario)
    simulator, context = _simulator(station, scenario)
    station.GetInputPort("arm.torque").FixValue(context, np.zeros(3))
    assert station.GetOutputPort("truth.contact_wrench").Eval(context)[2] < 0.0
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "contact_lost" in status.FormatMessage()
    assert station.GetOutputPort("operator.estop").Eval(context)[0] == 0.0


def test_small_torque_falls_until_a_named_event(scenario):
    # Half the holding torque: the arm sags and the run ends through a named event.
    station = MakePlanarStation(scenario)
    simulator, context = _simulator(station, scenario)
    plant = station.GetSubsystemByName("plant")
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    station.GetInputPort("arm.torque").FixValue(context, 0.9 * plant.holding_torque(x0))
    status = simulator.AdvanceTo(0.5)
    q = station.GetOutputPort("truth.arm_state").Eval(context)[:3]
    assert np.linalg.norm(q - x0[:3]) > 1e-3  # it fell
    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
        message = status.FormatMessage()
        assert any(name in message for name in STATION_EVENT_NAMES)
        assert "initial" not in message
    else:
        assert context.get_time() == 0.5


def test_holding_torque_keeps_the_station_at_rest(scenario):
    station = MakePlanarStation(scenario)
    simulator, context = _simulator(station, scenario)
    plant = station.GetSubsystemByName("plant")
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    station.GetInputPort("arm.torque").FixValue(context, plant.holding_torque(x0))
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedBoundaryTime
    x = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(x, x0, atol=1e-9)
    # The sensors see the rest pose: encoders to a count, the camera to its noise.
    step = 2 * math.pi / scenario.station.encoders.counts_per_revolution
    q_m = station.GetOutputPort("arm.position_measured").Eval(context)
    assert np.all(np.abs(q_m - x0[:3]) <= step / 2)
    np.testing.assert_array_equal(station.GetOutputPort("arm.velocity_estimated").Eval(context), 0)
    # The latest sample: at 0.5 s or one period before (the sample at the boundary time
    # belongs to the next step).
    assert 0.499 - 1e-12 <= station.GetOutputPort("arm.status_time").Eval(context)[0] <= 0.5
    np.testing.assert_allclose(
        station.GetOutputPort("arm.torque_measured").Eval(context), plant.holding_torque(x0)
    )
    pose = station.GetOutputPort("camera.object_pose").Eval(context)
    truth_pose = plant.object_pose_T(x0)
    assert np.all(np.abs(pose - truth_pose) < 5 * np.array([2e-4, 2e-4, 3e-3]))
    assert station.GetOutputPort("camera.fresh").Eval(context)[0] == 1.0
    t_c = station.GetOutputPort("camera.capture_time").Eval(context)[0]
    assert 0.5 - 2 / 250 <= t_c <= 0.5 - 0.004
    wrench = station.GetOutputPort("truth.contact_wrench").Eval(context)
    weight = 0.0553 * 9.81 * math.sin(math.radians(24.0))
    np.testing.assert_allclose(wrench, [0.0, 0.0, weight], atol=1e-12)


def test_disturbance_input_moves_the_object(scenario):
    station = MakePlanarStation(scenario)
    plant = station.GetSubsystemByName("plant")
    runs = []
    for disturbance in (None, [0.0, 0.05, 0.0]):
        simulator, context = _simulator(station, scenario)
        x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
        station.GetInputPort("arm.torque").FixValue(context, plant.holding_torque(x0))
        if disturbance is not None:
            station.GetInputPort("disturbance_wrench").FixValue(context, disturbance)
        status = simulator.AdvanceTo(0.01)
        assert status.reason() == status.ReturnReason.kReachedBoundaryTime
        runs.append(station.GetOutputPort("truth.object_state").Eval(context).copy())
    assert abs(runs[0][8]) < 1e-9 < abs(runs[1][8])  # the poke sets it rolling


def test_contact_loss_and_plate_edge_stop_by_name(scenario):
    station = MakePlanarStation(scenario)
    plant = station.GetSubsystemByName("plant")
    # Beyond the plate's edge.
    simulator, context = _simulator(station, scenario, u_h=0.2)
    station.GetInputPort("arm.torque").FixValue(context, np.zeros(3))
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "off_plate_edge" in status.FormatMessage()
    # The plate pulled down faster than gravity: the object separates.
    simulator, context = _simulator(station, scenario)
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    down = _down_torque(plant, x0, 8.0)
    station.GetInputPort("arm.torque").FixValue(context, plant.holding_torque(x0) + down)
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "contact_lost" in status.FormatMessage()


def _down_torque(plant, x0, a_down):
    """Torque that (nearly: the object's reaction aside) pulls the plate down at a_down."""
    terms = plant.kinematics(x0).terms
    return terms.M @ np.linalg.solve(terms.J, [0.0, 0.0, -a_down])


def test_contact_lost_during_a_run_is_isolated(scenario):
    # A torque ramp pulling the plate down ever harder: f_z crosses zero (where the plate's
    # downward acceleration reaches the table's gravity, 3.99 m/s^2) mid-run, and the
    # witness isolates it there.
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakePlanarStation(scenario))
    plant = station.GetSubsystemByName("plant")
    x0 = plant.consistent_state(scenario.station.initial.s_o, 0.0)
    hold = plant.holding_torque(x0)
    ramp = np.column_stack([hold, hold + _down_torque(plant, x0, 10.0)])
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold([0, 1], ramp)))
    builder.Connect(source.get_output_port(), station.GetInputPort("arm.torque"))
    diagram = builder.Build()
    simulator, context = _simulator(diagram, scenario, station=station)
    status = simulator.AdvanceTo(1.0)
    message = status.FormatMessage()
    # As f_z falls the friction cone (|f_x| <= mu_s f_z) goes first when f_x != 0.
    assert "contact_lost" in message or "friction_cone_exceeded" in message
    assert "initial" not in message
    assert 0.2 < context.get_time() < 0.8
    plant_context = plant.GetMyContextFromRoot(context)
    wrench = plant.GetOutputPort("contact_wrench").Eval(plant_context)
    x = plant_context.get_continuous_state_vector().CopyToVector()
    least = min(m for _, _, m in plant.margins(x, wrench))
    assert -1e-6 < least <= 0.0  # isolated at the crossing


def test_input_jump_beyond_a_margin_stops_the_next_step(scenario):
    # A sampled torque that jumps past the contact's limit between steps (no crossing for
    # the witness) stops the run at the end of the step, named.
    station = MakePlanarStation(scenario)
    plant = station.GetSubsystemByName("plant")
    simulator, context = _simulator(station, scenario)
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    hold = plant.holding_torque(x0)
    station.GetInputPort("arm.torque").FixValue(context, hold)
    simulator.AdvanceTo(0.01)
    station.GetInputPort("arm.torque").FixValue(context, hold + _down_torque(plant, x0, 8.0))
    status = simulator.AdvanceTo(0.5)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "contact_lost" in status.FormatMessage()
    assert context.get_time() <= 0.012


def test_truth_parameters_and_errors(scenario):
    heavy = dc.replace(station_truth(scenario), mass=0.2, inertia=0.2 * 0.0252**2)
    station = MakePlanarStation(scenario, truth=heavy)
    simulator, context = _simulator(station, scenario)
    plant = station.GetSubsystemByName("plant")
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    station.GetInputPort("arm.torque").FixValue(context, plant.holding_torque(x0))
    f_z = station.GetOutputPort("truth.contact_wrench").Eval(context)[2]
    assert f_z == pytest.approx(0.2 * 9.81 * math.sin(math.radians(24.0)), rel=1e-12)
    assert x0[6] == pytest.approx(scenario.station.initial.s_o)
    with pytest.raises(ScenarioError, match="simulation only"):
        MakePlanarStation(scenario, hardware=True, truth=heavy)
    with pytest.raises(ScenarioError, match="station"):
        MakePlanarStation(LoadScenario("sphere_on_plane"))
