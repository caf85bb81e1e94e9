"""The LCM hardware station (RD-9 item 2) on memq:// with one shared DrakeLcm: the simulated
station's ports minus truth, every message type through the interface, corrupt messages
counted and dropped, and the RD-6 controller connected unchanged."""

import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import (
    STATION_INPUTS,
    STATION_OUTPUTS,
    MakePlanarClosedLoop,
    MakePlanarController,
    MakePlanarStation,
)
from rolling_drake.errors import ScenarioError
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
)
from rolling_drake.hardware.messages import seal
from rolling_drake.scenarios import LoadScenario


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


def _ports(system, kind):
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    return {get(i).get_name(): get(i).size() for i in range(count)}


def _status(utime, q=(1.0, -1.0, 1.5), v=(0.1, 0.2, 0.3), tau=(4.0, 2.0, 0.5), seq=0):
    s = arm_status_t()
    s.utime, s.joint_position, s.joint_velocity, s.joint_torque = utime, list(q), list(v), list(tau)
    s.last_command_sequence = seq
    s.driver_state, s.reason = arm_status_t.STATE_RUNNING, arm_status_t.REASON_NONE
    return seal(s)


def _frame(utime, number, pose=(0.55, 0.52, 0.1), tracked=True):
    m = mocap_frame_t()
    m.capture_utime, m.frame_number = utime, number
    m.x_T, m.y_T, m.theta_T = pose
    m.tracking_valid = tracked
    return seal(m)


def _control(sequence, command, trial=0, seed=0):
    e = experiment_control_t()
    e.utime, e.sequence, e.command, e.trial_number, e.seed = 0, sequence, command, trial, seed
    e.experiment = "damping" if command == experiment_control_t.START_TRIAL else ""
    return seal(e)


def test_both_stations_from_the_same_call_have_the_same_ports(scenario):
    lcm = DrakeLcm("memq://")
    ports = {}
    for hardware in (False, True):
        station = MakePlanarStation(scenario, hardware, lcm=lcm)
        ports[hardware] = (_ports(station, "input"), _ports(station, "output"))
    untruthed = {k: v for k, v in ports[False][1].items() if not k.startswith("truth.")}
    assert ports[True][0] == ports[False][0] == STATION_INPUTS
    assert ports[True][1] == untruthed
    assert set(untruthed) == {k for k in STATION_OUTPUTS if not k.startswith("truth.")}
    with pytest.raises(ScenarioError, match="simulation only"):
        MakePlanarStation(scenario, True, lcm=lcm, sensor_seed=3)
    with pytest.raises(ScenarioError, match="station"):
        MakePlanarStation(LoadScenario("sphere_on_plane"), True, lcm=lcm)


def _hardware(scenario):
    lcm = DrakeLcm("memq://")
    station = MakePlanarStation(scenario, hardware=True, lcm=lcm)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("arm.torque").FixValue(context, np.zeros(3))
    simulator.Initialize()
    return lcm, station, simulator, context


def _out(station, context, name):
    return station.GetOutputPort(name).Eval(context).copy()


def test_every_message_type_round_trips(scenario):
    lcm, station, simulator, context = _hardware(scenario)
    # Before any message: stale status (-inf), no frame, no e-stop.
    assert _out(station, context, "arm.status_time")[0] == -math.inf
    assert _out(station, context, "camera.capture_time")[0] == -math.inf
    assert _out(station, context, "camera.fresh")[0] == 0.0
    assert _out(station, context, "operator.estop")[0] == 0.0
    commands = []
    lcm.Subscribe(scenario.station.lcm.channels.arm_command, commands.append)
    channels = scenario.station.lcm.channels
    lcm.Publish(channels.arm_status, _status(2_000))
    lcm.Publish(channels.mocap_frame, _frame(1_000, 1))
    station.GetInputPort("arm.torque").FixValue(context, [1.25, -0.5, 0.125])
    simulator.AdvanceTo(0.003)
    np.testing.assert_array_equal(_out(station, context, "arm.position_measured"), [1, -1, 1.5])
    np.testing.assert_array_equal(_out(station, context, "arm.velocity_estimated"), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(_out(station, context, "arm.torque_measured"), [4, 2, 0.5])
    assert _out(station, context, "arm.status_time")[0] == 0.002
    np.testing.assert_array_equal(_out(station, context, "camera.object_pose"), [0.55, 0.52, 0.1])
    assert _out(station, context, "camera.capture_time")[0] == 0.001
    assert _out(station, context, "camera.fresh")[0] == 1.0  # 2 ms old <= 2 periods (8 ms)
    simulator.AdvanceTo(0.0095)
    assert _out(station, context, "camera.fresh")[0] == 0.0  # 8.5 ms old
    # The commands: one per 1 ms period, sequence 1, 2, ..., utime the context time.
    lcm.HandleSubscriptions(0)
    decoded = [arm_command_t.decode(c) for c in commands]
    assert [c.sequence for c in decoded] == list(range(1, len(decoded) + 1))
    assert len(decoded) == 10  # t = 0, 1, ..., 9 ms
    assert [c.utime for c in decoded] == [1000 * k for k in range(10)]
    assert {c.joint_torque for c in decoded} == {(1.25, -0.5, 0.125)}
    assert {c.mode for c in decoded} == {arm_command_t.MODE_TORQUE}
    # A non-finite torque is never sent: a hold command instead.
    station.GetInputPort("arm.torque").FixValue(context, [math.nan, 0.0, 0.0])
    simulator.AdvanceTo(0.0105)
    lcm.HandleSubscriptions(0)
    last = arm_command_t.decode(commands[-1])
    assert (last.sequence, last.mode, last.joint_torque) == (11, arm_command_t.MODE_HOLD, (0, 0, 0))
    # E-stop: latched, even when a start follows in the same period.
    lcm.Publish(channels.experiment_control, _control(1, experiment_control_t.ESTOP))
    lcm.Publish(channels.experiment_control, _control(2, experiment_control_t.START_TRIAL, 1, 5))
    simulator.AdvanceTo(0.012)
    assert _out(station, context, "operator.estop")[0] == 1.0
    counts = station.GetSubsystemByName("control_receiver").counts(
        station.GetSubsystemByName("control_receiver").GetMyContextFromRoot(context)
    )
    assert counts["received"] == counts["accepted"] == 2


def test_bad_messages_are_counted_and_dropped(scenario):
    lcm, station, simulator, context = _hardware(scenario)
    channels = scenario.station.lcm.channels
    good = _status(5_000)
    corrupt = bytearray(_status(6_000, q=(9.0, 9.0, 9.0)))
    corrupt[20] ^= 0x01
    nan_status = arm_status_t.decode(_status(7_000))
    nan_status.joint_velocity = [math.nan, 0.0, 0.0]
    for data in (
        good,
        bytes(corrupt),  # bad checksum
        good[:-5],  # truncated
        b"\x00" * 3,  # garbage
        _frame(1_000, 1),  # another type on this channel
        seal(nan_status),  # non-finite
        _status(4_000, q=(7.0, 7.0, 7.0)),  # older than the accepted one
        good,  # a duplicate
    ):
        lcm.Publish(channels.arm_status, data)
    lcm.Publish(channels.mocap_frame, _frame(2_000, 3))
    lcm.Publish(channels.mocap_frame, _frame(2_500, 2, pose=(9, 9, 9)))  # reordered
    lcm.Publish(channels.mocap_frame, _frame(3_000, 4, pose=(0, 0, 0), tracked=False))
    simulator.AdvanceTo(0.002)  # never raises
    receiver = station.GetSubsystemByName("arm_status_receiver")
    counts = receiver.counts(receiver.GetMyContextFromRoot(context))
    assert counts == {
        "received": 8,
        "accepted": 1,
        "malformed": 3,
        "bad_checksum": 1,
        "invalid": 1,
        "out_of_sequence": 2,
        "overflow": 0,
        "unusable": 0,
    }
    np.testing.assert_array_equal(_out(station, context, "arm.position_measured"), [1, -1, 1.5])
    assert _out(station, context, "arm.status_time")[0] == 0.005
    mocap = station.GetSubsystemByName("mocap_receiver")
    mocap_counts = mocap.counts(mocap.GetMyContextFromRoot(context))
    assert (mocap_counts["accepted"], mocap_counts["out_of_sequence"]) == (2, 1)
    assert mocap_counts["unusable"] == 1  # the untracked frame keeps the last tracked pose
    np.testing.assert_array_equal(_out(station, context, "camera.object_pose"), [0.55, 0.52, 0.1])
    assert _out(station, context, "camera.capture_time")[0] == 0.002


def test_the_rd6_controller_connects_unchanged(scenario):
    lcm = DrakeLcm("memq://")
    controller = MakePlanarController(scenario, design_damping(scenario))
    loop = MakePlanarClosedLoop(MakePlanarStation(scenario, hardware=True, lcm=lcm), controller)
    assert _ports(loop, "input") == {"disturbance_wrench": 3}
    outputs = _ports(loop, "output")
    assert "controller.mode" in outputs and not any(n.startswith("truth.") for n in outputs)
    # No arm status yet: the controller's first update enters its safe mode (stale status).
    simulator = Simulator(loop)
    simulator.AdvanceTo(0.002)
    mode = loop.GetOutputPort("controller.mode").Eval(simulator.get_context())
    assert tuple(mode[:2]) == (2.0, 1.0)  # SAFE, STALE_STATUS
