"""The hardware simulator (RD-9 item 3): driver-side safety in-process on memq:// (one shared
DrakeLcm), and the `rolling-drake hardware-sim` process over loopback UDP multicast."""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
)
from rolling_drake.hardware.messages import seal
from rolling_drake.hardware.watchdog import STALE_ARM_STATUS, StreamWatchdog, wait_for_streams
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows.hardware_sim import (
    SCENARIO_CHANNEL,
    MakeHardwareSimulator,
    hardware_sim,
)


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


def _command(sequence, utime, torque, mode=arm_command_t.MODE_TORQUE):
    c = arm_command_t()
    c.utime, c.sequence, c.mode, c.joint_torque = utime, sequence, mode, list(torque)
    return seal(c)


class _Rig:
    """The hardware-sim diagram unpaced on a memq:// DrakeLcm, with a test-side listener."""

    def __init__(self, scenario):
        self.lcm = DrakeLcm("memq://")
        self.channels = scenario.station.lcm.channels
        self.statuses, self.frames = [], []
        self.lcm.Subscribe(
            self.channels.arm_status, lambda b: self.statuses.append(arm_status_t.decode(b))
        )
        self.lcm.Subscribe(
            self.channels.mocap_frame, lambda b: self.frames.append(mocap_frame_t.decode(b))
        )
        self.diagram, self.simulator = MakeHardwareSimulator(scenario, self.lcm, 0.0)
        self.context = self.simulator.get_mutable_context()
        self.driver = self.diagram.GetSubsystemByName("driver")
        self.station = self.diagram.GetSubsystemByName("station")
        self.sequence = 0

    def out(self, system, name):
        s = self.diagram.GetSubsystemByName(system)
        return s.GetOutputPort(name).Eval(s.GetMyContextFromRoot(self.context)).copy()

    def rejections(self):
        return dict(
            zip(
                ("before_start", "stale", "out_of_limits", "dropped"),
                self.out("driver", "rejections"),
                strict=True,
            )
        )

    def send(self, torque, *, utime=None, sequence=None, mode=arm_command_t.MODE_TORQUE):
        self.sequence = self.sequence + 1 if sequence is None else sequence
        t = self.context.get_time()
        utime = round(t * 1e6) if utime is None else utime
        self.lcm.Publish(self.channels.arm_command, _command(self.sequence, utime, torque, mode))

    def step(self, dt=0.001):
        self.simulator.AdvanceTo(self.context.get_time() + dt)
        self.lcm.HandleSubscriptions(0)


def test_driver_safety(scenario):
    rig = _Rig(scenario)
    hold0 = rig.out("driver", "torque")
    rig.send(hold0)  # before the driver's first status: the start guard refuses it
    rig.simulator.Initialize()
    rig.step(0.0015)
    assert rig.rejections()["before_start"] == 1
    driver = rig.out("driver", "driver")
    assert tuple(driver[:3]) == (arm_status_t.STATE_HOLDING, arm_status_t.REASON_NO_COMMAND, 0)
    assert rig.statuses and rig.statuses[0].utime == 0
    # Valid commands: applied exactly (within limits), RUNNING, sequence reported.
    tau = hold0 + np.array([0.0, 0.0, 0.002])
    for _ in range(20):
        rig.send(tau)
        rig.step()
    driver = rig.out("driver", "driver")
    assert driver[0] == arm_status_t.STATE_RUNNING and driver[2] >= rig.sequence - 2
    np.testing.assert_allclose(rig.out("driver", "torque"), tau, rtol=0, atol=0)
    assert list(rig.statuses[-1].joint_torque) == pytest.approx(list(tau), abs=0)
    # Rejected: out of limits, stale (older than 10 ms), non-finite and out of sequence.
    rig.send([25.0, 0.0, 0.0])
    rig.step()
    rig.send(tau, utime=round((rig.context.get_time() - 0.02) * 1e6))
    rig.step()
    rig.send([math.nan, 0.0, 0.0])
    rig.step()
    rig.send(tau, sequence=3)
    rig.step()
    rejections = rig.rejections()
    assert (rejections["out_of_limits"], rejections["stale"], rejections["dropped"]) == (1, 1, 2)
    assert rig.out("driver", "driver")[3] == 5  # every rejection counted, start guard included
    np.testing.assert_allclose(rig.out("driver", "torque"), tau, atol=0)  # never applied
    # Commands stop: within 10 ms still running, then holding: command_timeout, and at rest.
    q_entry = rig.out("station", "truth.arm_state")[:3]
    rig.step(0.012)
    driver = rig.out("driver", "driver")
    assert tuple(driver[:2]) == (arm_status_t.STATE_HOLDING, arm_status_t.REASON_COMMAND_TIMEOUT)
    assert rig.statuses[-1].reason == arm_status_t.REASON_COMMAND_TIMEOUT
    rig.step(0.3)  # held where holding began (the object rocks on the plate: a little motion)
    x_arm = rig.out("station", "truth.arm_state")
    assert np.max(np.abs(x_arm[3:])) < 5e-3  # [rad/s]
    assert np.max(np.abs(x_arm[:3] - q_entry)) < 3e-3  # [rad]
    # Statuses at 1 kHz (one per encoder sample, utime increasing by 1000 us); frames at
    # 250 Hz less the camera's dropped ones, numbered by capture time.
    utimes = np.array([s.utime for s in rig.statuses])
    ticks = math.floor((rig.context.get_time() - 1e-4) * 1e3 + 1e-9) + 1  # at 0.1, 1.1, ... ms
    assert np.all(np.diff(utimes) == 1000) and len(utimes) == ticks
    numbers = np.array([f.frame_number for f in rig.frames])
    assert np.all(np.diff(numbers) >= 1)
    assert 0.9 * 250 * rig.context.get_time() < len(numbers) <= 250 * rig.context.get_time() + 1
    assert all(f.capture_utime == 4000 * f.frame_number for f in rig.frames)
    # E-stop: holding, estop, even with fresh commands.
    e = experiment_control_t()
    e.sequence, e.command = 1, experiment_control_t.ESTOP
    rig.lcm.Publish(rig.channels.experiment_control, seal(e))
    for _ in range(5):
        rig.send(tau)
        rig.step()
    assert tuple(rig.out("driver", "driver")[:2]) == (
        arm_status_t.STATE_HOLDING,
        arm_status_t.REASON_ESTOP,
    )


def test_workflow_runs_and_reports(scenario):
    result = hardware_sim(scenario, lcm=DrakeLcm("memq://"), duration=0.05, realtime_rate=1.0)
    assert result.status == "duration" and result.success
    assert result.statuses == 50 and 10 <= result.frames <= 13
    assert result.sim_time == pytest.approx(0.05)
    # Paced to the wall clock (Drake's pacing counts from Initialize(): allow a few ms).
    assert result.wall_time >= 0.05 * 0.95
    assert "50 statuses" in result.summary()


def test_the_run_is_logged_self_contained(scenario, tmp_path):
    lcm_package = pytest.importorskip("lcm", reason="the hardware extra (lcm) writes logs")
    path = tmp_path / "run.lcmlog"
    result = hardware_sim(scenario, lcm=DrakeLcm("memq://"), duration=0.03, log=path)
    assert result.log == str(path) and result.log_errors == 0
    events = list(lcm_package.EventLog(str(path), "r"))
    assert len(events) == result.log_events
    assert events[0].channel == SCENARIO_CHANNEL
    logged = LoadScenario(data=events[0].data.decode())
    assert logged.station == scenario.station
    channels = scenario.station.lcm.channels
    statuses = [arm_status_t.decode(e.data) for e in events if e.channel == channels.arm_status]
    frames = [e for e in events if e.channel == channels.mocap_frame]
    assert len(statuses) == result.statuses == 30 and len(frames) == result.frames
    assert [s.utime for s in statuses] == [1000 * k for k in range(30)]
    assert all(b.timestamp >= a.timestamp for a, b in zip(events, events[1:], strict=False))
    # Drake reads it back too.
    replay, seen = DrakeLcm(f"file://{path}?speed=0"), []
    replay.Subscribe(channels.arm_status, seen.append)
    while replay.HandleSubscriptions(10) > 0:
        pass
    assert len(seen) == 30


# --- Cross-process, loopback UDP multicast -------------------------------------------------

PORT = 20000 + os.getpid() % 10000
URL = f"udpm://239.255.76.67:{PORT}?ttl=0"


def _udp_lcm_or_skip():
    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and "lcm" not in allowed.split(":"):
        pytest.skip(f"DRAKE_ALLOW_NETWORK={allowed!r} forbids LCM (use lcm:meshcat)")
    try:
        lcm = DrakeLcm(URL)
    except RuntimeError as e:
        pytest.skip(f"cannot open {URL}: {e}")
    got = []
    lcm.Subscribe("PROBE", got.append)
    lcm.Publish("PROBE", b"x")
    deadline = time.monotonic() + 0.5
    while not got and time.monotonic() < deadline:
        lcm.HandleSubscriptions(10)
    if not got:
        pytest.skip(
            "no multicast route on loopback (ip link set lo multicast on; "
            "ip route add 224.0.0.0/4 dev lo)"
        )
    return lcm


@pytest.mark.lcm_udp
def test_hardware_sim_process_over_udp(scenario):
    lcm = _udp_lcm_or_skip()
    channels = scenario.station.lcm.channels
    statuses, frames = [], []
    lcm.Subscribe(
        channels.arm_status,
        lambda b: statuses.append((time.perf_counter(), arm_status_t.decode(b))),
    )
    lcm.Subscribe(channels.mocap_frame, lambda b: frames.append(mocap_frame_t.decode(b)))
    process = subprocess.Popen(  # the same environment (DRAKE_ALLOW_NETWORK allows lcm)
        [sys.executable, "-m", "rolling_drake.cli", "hardware-sim", "--lcm-url", URL],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # The start gate, with CI's relaxed limits (two Python processes on 2 shared cores; the
    # real limits are 5 ms and 20 ms): refuses until both streams are fresh.
    watchdog = StreamWatchdog(status_limit=0.05, camera_limit=0.1).subscribe(lcm, channels)
    signaled = False
    try:
        assert watchdog.check(time.monotonic()).reason == STALE_ARM_STATUS
        check = wait_for_streams(lcm, watchdog, timeout=60)
        assert check.ready, f"{check}: {process.poll()}"
        assert statuses and check.driver_time == statuses[-1][1].utime / 1e6
        # Command the wrist 0.2 mN m above the held torque, one command per status received
        # (small: the simulator keeps real time, and a larger push tilts the plate until the
        # object's friction cone is left within the second, a named stop that ends the run).
        tau = np.array(statuses[-1][1].joint_torque) + [0.0, 0.0, 0.0002]
        sent = {}
        sequence = 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            seen = len(statuses)
            lcm.HandleSubscriptions(5)
            if len(statuses) > seen:
                sequence += 1
                lcm.Publish(channels.arm_command, _command(sequence, statuses[-1][1].utime, tau))
                sent[sequence] = time.perf_counter()
        # Stop the simulator at once: 10 ms without commands, and its driver holds the arm.
        process.send_signal(signal.SIGTERM)
        signaled = True
        applied = [s for _, s in statuses if s.last_command_sequence > 0]
        assert applied, "no command was applied"
        last = applied[-1]
        assert last.driver_state == arm_status_t.STATE_RUNNING
        assert list(last.joint_torque) == pytest.approx(list(tau), abs=1e-12)
        assert len(frames) > 0 and all(f.tracking_valid for f in frames)
        # Command-to-status latency: from sending sequence k to the first status applying it.
        latency = []
        for k, t_sent in sent.items():
            t_back = next((t for t, s in statuses if s.last_command_sequence >= k), None)
            if t_back is not None and t_back >= t_sent:
                latency.append(t_back - t_sent)
        latency = np.array(latency)
        print(
            f"\ncommand-to-status latency over {URL}: n={latency.size} median "
            f"{1e3 * np.median(latency):.2f} ms p99 {1e3 * np.percentile(latency, 99):.2f} ms; "
            f"{len(statuses)} statuses, {len(frames)} frames"
        )
    finally:
        if not signaled:  # one SIGTERM: a second one could land while the process exits
            process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30)
    # Stopped by the signal; or, should the driver's hold after the last command be first, by a
    # named stop of the plant (the run's result, exit 1), never killed.
    stopped = process.returncode == 0 and "hardware-sim stopped" in out
    named = process.returncode == 1 and "hardware-sim plant_stopped" in out
    assert stopped or named, repr((process.returncode, out, err))
    assert wait_for_streams(lcm, watchdog, timeout=0.2).reason == STALE_ARM_STATUS
    print(out.strip().splitlines()[-1])
