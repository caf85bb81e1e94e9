"""Trial control in the hardware simulator (RD-9): START_TRIAL rebuilds the station at RD-6's
trial start with the trial's draws (in-process, memq://), STOP holds, the TRUTH channel reports
the simulated truth, a plant stop inside a trial freezes the plant and is named."""

import functools
import math

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from rolling_drake.diagrams import MakePlanarStation, SetPlanarStationInitialState
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.experiments import TrialSetup, experiment_spec, trial_draws
from rolling_drake.experiments.definitions import POKE_TIME, ROCK_AMPLITUDE, rest_angle
from rolling_drake.experiments.hardware import hardware_trial_setup
from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    object_truth_t,
)
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows.hardware_sim import HardwareSimLoop


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


class _Bus:
    """A memq:// bus with the test's listeners and its own control sequence."""

    def __init__(self, scenario):
        self.lcm = DrakeLcm("memq://")
        self.channels = scenario.station.lcm.channels
        self.statuses, self.truths = [], []
        self.lcm.Subscribe(
            self.channels.arm_status, lambda b: self.statuses.append(arm_status_t.decode(b))
        )
        self.lcm.Subscribe(
            self.channels.truth,
            lambda b: self.truths.append(messages.decode_checked(object_truth_t, b)),
        )
        self.sequence = 0

    def control(self, command, trial=0, seed=0, experiment=""):
        self.sequence += 1
        m = experiment_control_t()
        m.sequence, m.command, m.trial_number, m.seed = self.sequence, command, trial, seed
        m.experiment = experiment
        self.lcm.Publish(self.channels.experiment_control, messages.seal(m))
        self.lcm.HandleSubscriptions(0)

    def command(self, sequence, utime, torque):
        c = arm_command_t()
        c.utime, c.sequence, c.mode, c.joint_torque = utime, sequence, 1, list(torque)
        self.lcm.Publish(self.channels.arm_command, messages.seal(c))


def _out(run, system, name):
    s, context = run.subsystem(system)
    return s.GetOutputPort(name).Eval(context).copy()


def test_start_trial_is_rd6s_trial_start(scenario):
    bus = _Bus(scenario)
    run = HardwareSimLoop(
        scenario, bus.lcm, 0.0, trial_setup=functools.partial(hardware_trial_setup, scenario)
    )
    run.advance(0.02)  # free running, the driver holding: a command moves its sequence on
    tau = _out(run, "driver", "torque")
    for k in range(1, 6):
        bus.command(100 + k, round(run.context.get_time() * 1e6), tau)
        run.advance(0.001)
    assert _out(run, "driver", "driver")[2] >= 101
    assert all(t.trial_number == -1 for t in bus.truths)
    bus.control(experiment_control_t.START_TRIAL, trial=3, seed=7, experiment="damping")
    run.advance(0.0)
    # RD-6's draw of trial 3 of seed 7, whatever the number of trials.
    setup, draw = hardware_trial_setup(scenario, "damping", 3, 7)
    assert draw == trial_draws(scenario, 7, 10)[3]
    assert run.trial.draw == draw and run.trial.experiment == "damping"
    assert run.context.get_time() == 0.0  # the driver's clock restarted
    station = run.diagram.GetSubsystemByName("station")
    plant = station.GetSubsystemByName("plant")
    assert plant.truth == station_truth(scenario).with_draw(draw)
    x = plant.GetMyContextFromRoot(run.context).get_continuous_state_vector().CopyToVector()
    # The state RD-6's run_trial starts from (its station with the same truth and start).
    rd6 = MakePlanarStation(scenario, truth=plant.truth, sensor_seed=draw.seed)
    rd6_context = rd6.CreateDefaultContext()
    SetPlanarStationInitialState(rd6, rd6_context, scenario, s_o=setup.s_o, u_h=setup.u_h)
    x_rd6 = rd6.GetSubsystemByName("plant").GetMyContextFromRoot(rd6_context)
    np.testing.assert_array_equal(x, x_rd6.get_continuous_state_vector().CopyToVector())
    model = plant.truth.object_model()
    xo = _out(run, "station", "truth.object_state")
    angle = float(model.object_pose_planar(xo)[2])
    assert angle - rest_angle(scenario) == pytest.approx(ROCK_AMPLITUDE, abs=0.03)
    # The poke is on the trial's clock, as in RD-6.
    poke = run.diagram.GetSubsystemByName("disturbance")
    poke_context = poke.GetMyContextFromRoot(run.context)
    assert np.all(poke.get_output_port().Eval(poke_context) == 0.0)
    times, wrenches = experiment_spec("damping").setup(scenario, None, draw).disturbance
    assert times[1] == POKE_TIME and setup.disturbance[0] == times
    # The driver restarted: holding, no command yet; the sequence starts again from 1.
    run.advance(0.002)
    assert tuple(_out(run, "driver", "driver")[:3]) == (
        arm_status_t.STATE_HOLDING,
        arm_status_t.REASON_NO_COMMAND,
        0,
    )
    assert bus.statuses[-1].utime == 1000  # the restarted clock (samples at 0 and 1 ms)
    tau = _out(run, "driver", "torque")
    for k in range(1, 4):
        bus.command(k, round(run.context.get_time() * 1e6), tau)
        run.advance(0.001)
    driver = _out(run, "driver", "driver")
    assert driver[0] == arm_status_t.STATE_RUNNING and driver[2] >= 2 and driver[3] == 0
    # TRUTH: the trial's number, its clock, the plant's pose in T and contact, no event.
    run.advance(0.01)
    truth = [t for t in bus.truths if t.trial_number == 3]
    assert truth and truth[0].utime == 0 and truth[0].stop_event == object_truth_t.EVENT_NONE
    assert np.all(np.diff([t.utime for t in truth]) == 4000)  # 250 Hz
    assert np.all(np.diff([t.sequence for t in bus.truths]) == 1)  # across the reset too
    last = truth[-1]
    xo = np.array(last.object_state)
    x_plant = np.r_[last.arm_state, xo[[3, 4, 8, 9]]]  # the plant's own pose of that state
    np.testing.assert_allclose(
        [last.x_T, last.y_T, last.theta_T], plant.object_pose_T(x_plant), atol=1e-9
    )
    assert (last.s_o, last.u_h, last.ds_o, last.du_h) == tuple(xo[[3, 4, 8, 9]])
    assert -last.theta_T == pytest.approx(float(model.object_pose_planar(xo)[2]), abs=1e-12)
    # STOP: the driver holds (hold_requested) whatever the commands.
    bus.control(experiment_control_t.STOP)
    for k in range(4, 8):
        bus.command(k, round(run.context.get_time() * 1e6), tau)
        run.advance(0.001)
    assert tuple(_out(run, "driver", "driver")[:2]) == (
        arm_status_t.STATE_HOLDING,
        arm_status_t.REASON_HOLD_REQUESTED,
    )
    assert run.trials[-1]["end"] == "stop"
    # An unknown experiment is refused and counted; the trial is unchanged.
    bus.control(experiment_control_t.START_TRIAL, trial=4, seed=7, experiment="juggling")
    run.advance(0.001)
    assert run.refused["unknown_experiment"] == 1 and run.trial.trial == 3


def test_a_plant_stop_in_a_trial_freezes_and_is_named(scenario):
    bus = _Bus(scenario)
    half = scenario.station.arm.plate_width / 2
    draw = trial_draws(scenario, 0, 1)[0]

    def off_the_plate(experiment, trial, seed):  # a start beyond the plate's edge
        return TrialSetup(s_o=math.pi / 2, u_h=half + 0.01, duration=1.0), draw

    run = HardwareSimLoop(scenario, bus.lcm, 0.0, trial_setup=off_the_plate)
    bus.control(experiment_control_t.START_TRIAL, trial=0, seed=1, experiment="damping")
    run.advance(0.005)  # stopped at its initialization, then frozen for 5 ms
    assert run.frozen == "off_plate_edge"
    assert run.trials[-1]["end"] == "plant_stopped: off_plate_edge"
    run.advance(0.01)  # frozen: faulted statuses and the truth naming the event, 1 kHz / 250 Hz
    faulted = [s for s in bus.statuses if s.driver_state == arm_status_t.STATE_FAULTED]
    assert len(faulted) == 15 and all(
        s.reason == arm_status_t.REASON_PLANT_STOPPED and list(s.joint_torque) == [0.0] * 3
        for s in faulted
    )
    assert np.all(np.diff([s.utime for s in faulted]) == 1000)
    events = [t.stop_event for t in bus.truths if t.trial_number == 0]
    assert events and events[-1] == object_truth_t.EVENT_OFF_PLATE_EDGE
    # The next START_TRIAL starts afresh (here at the same bad start: frozen again).
    bus.control(experiment_control_t.START_TRIAL, trial=1, seed=1, experiment="damping")
    run.advance(0.001)
    assert run.trial.trial == 1 and run.trials[0]["end"] == "plant_stopped: off_plate_edge"
    # After an e-stop no trial starts.
    bus.control(experiment_control_t.ESTOP)
    bus.control(experiment_control_t.START_TRIAL, trial=2, seed=1, experiment="damping")
    run.advance(0.001)
    assert run.refused["estopped"] == 1 and run.trial.trial == 1


def test_a_hold_command_holds_bumplessly(scenario):
    bus = _Bus(scenario)
    run = HardwareSimLoop(scenario, bus.lcm, 0.0)
    run.advance(0.003)
    tau = _out(run, "driver", "torque") + np.array([0.0, 0.0, 0.001])
    for k in range(1, 6):
        bus.command(k, round(run.context.get_time() * 1e6), tau)
        run.advance(0.001)
    assert _out(run, "driver", "driver")[0] == arm_status_t.STATE_RUNNING
    c = arm_command_t()  # MODE_HOLD: its joint_torque (zeros) is not applied
    c.utime, c.sequence, c.mode = round(run.context.get_time() * 1e6), 6, arm_command_t.MODE_HOLD
    bus.lcm.Publish(bus.channels.arm_command, messages.seal(c))
    run.advance(0.0025)
    assert tuple(_out(run, "driver", "driver")[:2]) == (
        arm_status_t.STATE_HOLDING,
        arm_status_t.REASON_HOLD_REQUESTED,
    )
    # The hold starts from the torque applied (the arm barely moved in a millisecond).
    np.testing.assert_allclose(_out(run, "driver", "torque"), tau, atol=0.05)
