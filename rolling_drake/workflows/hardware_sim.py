"""The hardware simulator (RD-9): the simulated station behind the arm's and the camera's LCM
channels, a separate process that speaks only those channels (like Drake's
examples/hardware_sim), paced to the wall clock.

    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.hardware_sim import hardware_sim
    result = hardware_sim(LoadScenario("planar_station"), lcm_url="udpm://239.255.76.67:7667?ttl=0")

It runs RD-6's simulated station (plant, camera, encoders) with the ArmDriver (driver-side
safety, arm_status_t at the encoders' 1 kHz), the MocapPublisher (one mocap_frame_t per
delivered frame, 250 Hz) and the TruthPublisher (object_truth_t at 250 Hz on the TRUTH
channel: what a run against the simulator is judged by), subscribed to arm commands and
experiment control, until the duration ends, `stop` is set, SIGINT / SIGTERM arrives (clean
exit), or, outside a trial, the plant stops by a named event.

Trials (experiment_control_t): START_TRIAL N of experiment E with seed S rebuilds the station
at that trial's start, as RD-6's run_trial does: `trial_setup(E, N, S)` gives the TrialSetup
(the object's s_o, u_h and the disturbance, on the trial's clock) and the TrialDraw (the
truth's drawn parameters and the sensors' seed); the simulation, and so the driver's clock,
restarts at 0, and the driver restarts (sequence and start guard reset, holding until a
command answers its first status). STOP holds the arm (REASON_HOLD_REQUESTED) until the next
START_TRIAL. In a trial, a plant stop (a named event) freezes the plant: the driver publishes
STATE_FAULTED / REASON_PLANT_STOPPED statuses and the truth its stop_event until the next
START_TRIAL. After an ESTOP, START_TRIAL is refused until the process restarts. Time: the
simulation time is the driver's clock (docs/hardware.md).
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import itertools
import math
import re
import signal
import threading
import time
from collections import deque

import numpy as np

from rolling_drake.workflows.common import Progress

DEFAULT_CLI_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
SCENARIO_CHANNEL = "ROLLING_DRAKE_SCENARIO"  # the run's scenario as UTF-8 YAML (not an LCM type)
_CHUNK = 0.005  # [s] of simulation between checks of `stop` and of experiment control
# Lockstep (simulation only, for hosts too slow for two 1 kHz processes): the simulation runs
# at most LOCKSTEP_LEAD ahead of the latest arm command's utime, waiting for the controller at
# most LOCKSTEP_WAIT of wall time before running on without it (the driver's command timeout
# then applies as usual).
LOCKSTEP_LEAD = 0.002  # [s]
LOCKSTEP_WAIT = 1.0  # [s] of wall time


@dc.dataclass
class HardwareSimResult:
    """What a hardware-simulator run did.

    Attributes:
        status: "stopped" (signal or `stop`), "duration" (ran its duration), or
            "plant_stopped: <event>" (the plant ended the run).
        url: the LCM URL.
        sim_time: simulated seconds [s]. wall_time: [s]. realtime_rate: their ratio.
        statuses, frames: arm statuses and mocap frames published.
        commands_applied: the last applied command's sequence number.
        rejections: the driver's rejections by cause (hardware.driver.REJECTION_NAMES).
        command_counts, control_counts: the receivers' counts (hardware.interface.COUNT_NAMES).
        driver_state, reason: the driver's final state and reason codes (arm_status_t).
        lateness_median, lateness_p99: how late each 1 ms step finished against the wall
            clock's schedule [s] (the loop's jitter).
        log: the LCM log written (None: none), log_events: events in it, log_errors: events
            that could not be written.
        trials: per START_TRIAL accepted: `trial`, `experiment`, `seed`, `s_o`, `u_h`, `end`
            (`stop`, `plant_stopped: <event>`, `next_trial` or `running`).
        refused: START_TRIALs refused, by cause (`no_trial_definitions`,
            `unknown_experiment`, `estopped`).
    Statuses and frames count every trial; the rest is the last trial's driver.
    """

    status: str
    url: str
    sim_time: float
    wall_time: float
    realtime_rate: float
    statuses: int
    frames: int
    commands_applied: int
    rejections: dict
    command_counts: dict
    control_counts: dict
    driver_state: int
    reason: int
    lateness_median: float
    lateness_p99: float
    log: str | None = None
    log_events: int = 0
    log_errors: int = 0
    trials: list = dc.field(default_factory=list)
    refused: dict = dc.field(default_factory=dict)

    @property
    def success(self) -> bool:
        return not self.status.startswith("plant_stopped")

    def summary(self) -> str:
        return (
            f"hardware-sim {self.status} on {self.url}: {self.sim_time:.3f} s simulated in "
            f"{self.wall_time:.3f} s (realtime rate {self.realtime_rate:.3f}), "
            f"{self.statuses} statuses, {self.frames} frames, last command "
            f"{self.commands_applied}, rejected {self.rejections}, step lateness median "
            f"{1e3 * self.lateness_median:.3f} ms p99 {1e3 * self.lateness_p99:.3f} ms"
            + (f"; {len(self.trials)} trial(s)" if self.trials else "")
            + (f", refused {self.refused}" if any(self.refused.values()) else "")
            + (f"; log {self.log} ({self.log_events} events)" if self.log else "")
        )

    def to_json_dict(self) -> dict:
        return dc.asdict(self)


class LcmLogWriter:
    """Writes every message on the station's channels (scenario.station.lcm.channels) to an
    LCM log file (lcm.EventLog: readable by
    lcm-logplayer, lcm-spy and DrakeLcm("file://PATH?speed=0")), with wall-clock event times
    [us] like lcm-logger; the first event is the scenario on SCENARIO_CHANNEL, so the log is
    self-contained. Needs the `lcm` package (the `hardware` extra).

    Use as a context manager (the log is closed on exit, also on a signal or an error).
    """

    def __init__(self, path, lcm, scenario):
        from rolling_drake.errors import OptionsError
        from rolling_drake.scenarios import DumpScenario

        try:
            import lcm as lcm_package
        except ImportError:
            raise OptionsError(
                "log", "writing an LCM log needs the lcm package (pip install -e '.[hardware]')"
            ) from None
        self.path = str(path)
        self.events = self.errors = 0
        try:
            self._log = lcm_package.EventLog(self.path, "w", overwrite=True)
        except (OSError, ValueError) as e:
            raise OptionsError("log", f"cannot write {self.path!r}: {e}") from None
        self._open = True
        # One subscription per channel: LCM queues at most 30 messages per subscription between
        # handlings, and one subscription for every channel (~2500 messages/s) overflows.
        channels = scenario.station.lcm.channels
        for field in dc.fields(channels):
            name = getattr(channels, field.name)
            lcm.Subscribe(name, lambda data, n=name: self._write(n, data))
        self._write(SCENARIO_CHANNEL, DumpScenario(scenario).encode())

    def _write(self, channel: str, data: bytes) -> None:
        if not self._open:
            return
        try:
            self._log.write_event(int(time.time() * 1e6), channel, data)
            self.events += 1
        except (OSError, ValueError):
            self.errors += 1

    def close(self) -> None:
        if self._open:
            self._open = False
            self._log.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def MakeHardwareSimDiagram(
    scenario,
    lcm,
    *,
    truth=None,
    sensor_seed: int | None = None,
    disturbance=None,
    trial_number: int = -1,
    truth_sequence=None,
):
    """The simulated station wired to the driver-side LCM systems (subsystems `lcm`,
    `station`, `command_receiver`, `control_receiver`, `driver`, `mocap_publisher`,
    `truth_publisher`, and `disturbance` when one is given).

    Args:
        truth, sensor_seed: the station's truth and camera seed (MakePlanarStation's; default
            the scenario's).
        disturbance: (times (K,) [s], wrenches (K, 3)) of a zero-order-hold disturbance_wrench
            (a TrialSetup's), or None.
        trial_number: stamped on the truth (-1: no trial).
        truth_sequence: the truth's sequence numbers (an iterator; default a new one from 1).
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.diagrams import MakePlanarStation
    from rolling_drake.dynamics.planar_arm import build_planar_arm
    from rolling_drake.dynamics.station_truth import station_truth
    from rolling_drake.hardware.driver import ArmDriver, MocapPublisher, TruthPublisher
    from rolling_drake.hardware.interface import LcmMessageReceiver, is_estop
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
        arm_command_t,
        experiment_control_t,
    )

    params = scenario.station
    channels = params.lcm.channels
    period = 1.0 / params.encoders.rate
    truth = station_truth(scenario) if truth is None else truth
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    station = builder.AddNamedSystem(
        "station", MakePlanarStation(scenario, truth=truth, sensor_seed=sensor_seed)
    )
    commands = builder.AddNamedSystem(
        "command_receiver", LcmMessageReceiver(lcm, channels.arm_command, arm_command_t, period)
    )
    control = builder.AddNamedSystem(
        "control_receiver",
        LcmMessageReceiver(
            lcm, channels.experiment_control, experiment_control_t, period, latch=is_estop
        ),
    )
    driver = builder.AddNamedSystem(
        "driver",
        ArmDriver(
            lcm,
            channels.arm_status,
            params.arm,
            period,
            params.lcm.command_timeout,
            params.lcm.hold_frequency,
            params.lcm.hold_damping_ratio,
        ),
    )
    mocap = builder.AddNamedSystem(
        "mocap_publisher",
        MocapPublisher(lcm, channels.mocap_frame, params.camera.rate, period),
    )
    truth_publisher = builder.AddNamedSystem(
        "truth_publisher",
        TruthPublisher(
            lcm,
            channels.truth,
            truth.object_model(),
            build_planar_arm(truth.arm).home_hand_position,
            1.0 / params.camera.rate,
            trial_number,
            itertools.count(1) if truth_sequence is None else truth_sequence,
        ),
    )
    builder.Connect(commands.GetOutputPort("message"), driver.GetInputPort("command"))
    builder.Connect(commands.GetOutputPort("counts"), driver.GetInputPort("command_counts"))
    builder.Connect(control.GetOutputPort("latched"), driver.GetInputPort("estop"))
    for name in ("position_measured", "velocity_estimated", "status_time", "torque_measured"):
        builder.Connect(station.GetOutputPort(f"arm.{name}"), driver.GetInputPort(name))
    builder.Connect(driver.GetOutputPort("torque"), station.GetInputPort("arm.torque"))
    for name in ("object_pose", "capture_time"):
        builder.Connect(station.GetOutputPort(f"camera.{name}"), mocap.GetInputPort(name))
    for name in ("object_state", "arm_state", "contact_wrench"):
        builder.Connect(station.GetOutputPort(f"truth.{name}"), truth_publisher.GetInputPort(name))
    if disturbance is not None:
        times, wrenches = disturbance
        source = builder.AddNamedSystem(
            "disturbance",
            TrajectorySource(
                PiecewisePolynomial.ZeroOrderHold(np.asarray(times), np.asarray(wrenches).T)
            ),
        )
        builder.Connect(source.get_output_port(), station.GetInputPort("disturbance_wrench"))
    diagram = builder.Build()
    diagram.set_name("planar_hardware_sim")
    return diagram


def MakeHardwareSimulator(
    scenario, lcm, realtime_rate: float = 1.0, *, s_o=None, u_h=None, **diagram_options
):
    """The hardware-sim diagram (MakeHardwareSimDiagram; diagram_options are its keyword
    arguments) in a Simulator (the scenario's integrator, paced at realtime_rate), in the
    station's initial state (SetPlanarStationInitialState: s_o, u_h default the scenario's)
    with the driver holding it (its initial torque the station's holding torque); not yet
    initialized. Returns (diagram, simulator).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from rolling_drake.diagrams import SetPlanarStationInitialState

    diagram = MakeHardwareSimDiagram(scenario, lcm, **diagram_options)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    station = diagram.GetSubsystemByName("station")
    SetPlanarStationInitialState(station, context, scenario, s_o=s_o, u_h=u_h)
    plant = station.GetSubsystemByName("plant")
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    driver = diagram.GetSubsystemByName("driver")
    driver.SetInitialTorque(driver.GetMyMutableContextFromRoot(context), plant.holding_torque(x0))
    return diagram, simulator


@dc.dataclass
class TrialStart:
    """A START_TRIAL the simulator acted on.

    Attributes:
        experiment, trial, seed: from the message.
        setup: the TrialSetup (experiments.TrialSetup: s_o, u_h, disturbance).
        draw: the TrialDraw (the truth's draws and the sensors' seed).
    """

    experiment: str
    trial: int
    seed: int
    setup: object
    draw: object


class HardwareSimLoop:
    """The hardware simulator's run, one call of `advance` at a time (the module docstring):
    the station and the driver, rebuilt at each accepted START_TRIAL.

    Args:
        scenario, lcm, realtime_rate: as hardware_sim's.
        trial_setup: callable(experiment, trial, seed) -> (TrialSetup, TrialDraw), raising a
            RollingDrakeError for an unknown experiment
            (rolling_drake.experiments.hardware.hardware_trial_setup); None refuses trials.
        progress: gets a line per trial.

    Attributes:
        diagram, simulator: the current ones. trial: the current TrialStart (None: none yet).
        frozen: the plant's stop event while the plant is stopped in a trial, else None.
        trials, refused: as HardwareSimResult's.
    """

    def __init__(
        self,
        scenario,
        lcm,
        realtime_rate=1.0,
        trial_setup=None,
        progress=None,
        *,
        lockstep: bool = False,
    ):
        self.scenario, self.lcm, self.realtime_rate = scenario, lcm, realtime_rate
        self.lockstep = bool(lockstep)
        self._last_command: tuple[float, float] | None = None  # (utime [s], wall arrival [s])
        self.lockstep_waits = 0  # times the simulation waited for a command
        self.trial_setup, self.progress = trial_setup, progress or (lambda line: None)
        self.truth_sequence = itertools.count(1)
        self.trial: TrialStart | None = None
        self.trials: list[dict] = []
        self.refused = {"no_trial_definitions": 0, "unknown_experiment": 0, "estopped": 0}
        self.estopped = False
        self.frozen: str | None = None
        self.lateness: list[float] = []
        self.simulated = 0.0  # [s] simulated by retired diagrams (and frozen)
        self.published = {"statuses": 0, "frames": 0}
        self._control: deque[bytes] = deque()
        self._control_key = None
        self._retired: list = []
        lcm.Subscribe(scenario.station.lcm.channels.experiment_control, self._control.append)
        if self.lockstep:
            lcm.Subscribe(scenario.station.lcm.channels.arm_command, self._on_command)
        self._build(None)

    def _on_command(self, data: bytes) -> None:  # from LCM: must never raise
        from rolling_drake.hardware import messages
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_command_t

        try:
            command = messages.decode_checked(arm_command_t, data)
        except messages.MessageRejected:
            return
        if self._last_command is None or command.utime / 1e6 > self._last_command[0]:
            self._last_command = (command.utime / 1e6, time.monotonic())

    # ---- the current diagram ------------------------------------------------------------------
    def _build(self, start: TrialStart | None) -> None:
        options = {"truth_sequence": self.truth_sequence}
        if start is not None:
            from rolling_drake.dynamics.station_truth import station_truth

            setup, draw = start.setup, start.draw
            options.update(
                truth=station_truth(self.scenario).with_draw(draw),
                sensor_seed=draw.seed,
                disturbance=setup.disturbance,
                trial_number=start.trial,
                s_o=setup.s_o,
                u_h=setup.u_h,
            )
        self.diagram, self.simulator = MakeHardwareSimulator(
            self.scenario, self.lcm, self.realtime_rate, **options
        )
        self.context = self.simulator.get_mutable_context()
        outcome = self.simulator.Initialize()
        self._schedule = (self.context.get_time(), time.perf_counter(), [0.0])
        self.simulator.set_monitor(self._monitor)
        if outcome.reason() == outcome.ReturnReason.kReachedTerminationCondition:
            self._plant_stopped(outcome.FormatMessage())  # e.g. a start off the plate

    def _monitor(self, root_context):
        t = root_context.get_time()
        t0, wall0, next_check = self._schedule
        if t >= next_check[0] and self.realtime_rate > 0:
            wall = time.perf_counter() - wall0
            self.lateness.append(wall - (t - t0) / self.realtime_rate)
            next_check[0] = t + 0.5e-3

    def subsystem(self, name: str):
        """(the current diagram's subsystem, its context)."""
        system = self.diagram.GetSubsystemByName(name)
        return system, system.GetMyMutableContextFromRoot(self.context)

    def _retire(self) -> None:
        """Detaches the current diagram's receivers (they stay subscribed) and counts it."""
        driver, driver_context = self.subsystem("driver")
        self.published["statuses"] += driver.statuses_published(driver_context)
        mocap, mocap_context = self.subsystem("mocap_publisher")
        self.published["frames"] += int(mocap.GetOutputPort("published").Eval(mocap_context)[0])
        self.simulated += self.context.get_time()
        self.simulator.clear_monitor()
        for name in ("command_receiver", "control_receiver"):
            self.diagram.GetSubsystemByName(name).detach()
        self._retired.append((self.diagram, self.simulator))  # outlives its subscriptions

    # ---- experiment control -------------------------------------------------------------------
    def _handle_control(self) -> None:
        from rolling_drake.hardware import messages
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import experiment_control_t

        while self._control:
            data = self._control.popleft()
            try:
                message = messages.decode_checked(experiment_control_t, data)
            except messages.MessageRejected:
                continue  # the diagram's control receiver counts it
            key = messages.order_key(message)
            if self._control_key is not None and key <= self._control_key:
                continue
            self._control_key = key
            if message.command == experiment_control_t.ESTOP:
                self.estopped = True
            elif message.command == experiment_control_t.STOP:
                self._stop_trial()
            elif message.command == experiment_control_t.START_TRIAL:
                self._start_trial(message)

    def _end(self, how: str) -> None:
        if self.trials and self.trials[-1]["end"] == "running":
            self.trials[-1]["end"] = how

    def _stop_trial(self) -> None:
        self._end("stop")
        self._last_command = None  # lockstep: no controller to wait for
        if self.frozen is None:
            driver, context = self.subsystem("driver")
            driver.RequestHold(context)

    def _start_trial(self, message) -> None:
        from rolling_drake.errors import RollingDrakeError

        name, trial, seed = message.experiment, int(message.trial_number), int(message.seed)
        if self.estopped:
            self.refused["estopped"] += 1
            self.progress(f"hardware-sim: trial {trial} refused: e-stopped")
            return
        if self.trial_setup is None:
            self.refused["no_trial_definitions"] += 1
            self.progress(f"hardware-sim: trial {trial} refused: no trial definitions")
            return
        try:
            setup, draw = self.trial_setup(name, trial, seed)
        except RollingDrakeError as e:
            self.refused["unknown_experiment"] += 1
            self.progress(f"hardware-sim: trial {trial} refused: {e}")
            return
        self._end("next_trial")
        self._retire()
        self._last_command = None  # the clock restarts
        self.trial, self.frozen = TrialStart(name, trial, seed, setup, draw), None
        self.trials.append(
            {
                "trial": trial,
                "experiment": name,
                "seed": seed,
                "s_o": float(setup.s_o),
                "u_h": float(setup.u_h),
                "end": "running",
            }
        )
        self._build(self.trial)
        self.progress(f"hardware-sim: {name} trial {trial} (seed {seed}) started")

    # ---- running ------------------------------------------------------------------------------
    def advance(self, dt: float) -> str | None:
        """Acts on the experiment control received so far, then simulates dt [s] (while the
        plant is stopped in a trial: publishes the faulted status and the truth for dt, paced).
        Returns the plant's stop message when it stopped outside a trial (the run ends), else
        None."""
        self._handle_control()
        if self.frozen is not None:
            self._advance_frozen(dt)
            return None
        outcome = self._advance_to(self.context.get_time() + dt)
        if outcome.reason() != outcome.ReturnReason.kReachedTerminationCondition:
            return None
        message = outcome.FormatMessage()
        if self.trial is None:
            return message
        self._plant_stopped(message)
        return None

    def _advance_to(self, target: float):
        """AdvanceTo(target), in lockstep with the controller's commands when asked."""
        if not self.lockstep:
            return self.simulator.AdvanceTo(target)
        period = 1.0 / self.scenario.station.encoders.rate
        while True:
            t = self.context.get_time()
            last = self._last_command
            if last is None or time.monotonic() - last[1] > LOCKSTEP_WAIT:
                return self.simulator.AdvanceTo(target)  # no controller to wait for
            allowed = last[0] + LOCKSTEP_LEAD
            if t + period > allowed + 1e-9:
                self.lockstep_waits += 1
                self.lcm.HandleSubscriptions(1)
                continue
            outcome = self.simulator.AdvanceTo(min(target, allowed))
            if (
                outcome.reason() == outcome.ReturnReason.kReachedTerminationCondition
                or self.context.get_time() >= target - 1e-12
            ):
                return outcome

    def _plant_stopped(self, message: str) -> None:
        """Freezes the plant of the current trial at its stop (named by `message`)."""
        names = re.findall("|".join(_STOP_EVENT_NAMES), message)
        self.frozen = names[0] if names else "termination"
        self._end(f"plant_stopped: {self.frozen}")
        trial = self.trial.trial if self.trial is not None else -1
        self.progress(f"hardware-sim: trial {trial} plant stopped: {self.frozen}")
        self._frozen_clock = (self.context.get_time(), time.perf_counter(), [0])

    def _advance_frozen(self, dt: float) -> None:
        from rolling_drake.hardware.driver import STOP_EVENTS
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import object_truth_t

        t_stop, wall0, published = self._frozen_clock
        period = 1.0 / self.scenario.station.encoders.rate
        per_truth = max(
            1, round(self.scenario.station.encoders.rate / self.scenario.station.camera.rate)
        )
        driver, driver_context = self.subsystem("driver")
        truth, truth_context = self.subsystem("truth_publisher")
        event = STOP_EVENTS.get(self.frozen, object_truth_t.EVENT_OTHER)
        for _ in range(max(1, round(dt / period))):
            published[0] += 1
            t = t_stop + published[0] * period
            if self.realtime_rate > 0:
                delay = wall0 + (t - t_stop) / self.realtime_rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            driver.PublishStopped(driver_context, t)
            if published[0] % per_truth == 1 or per_truth == 1:
                truth.publish_at(truth_context, t, event)
            self.lcm.HandleSubscriptions(0)

    @property
    def time(self) -> float:
        """Simulated seconds over the whole run [s] (frozen time included)."""
        frozen = 0.0
        if self.frozen is not None:
            frozen = self._frozen_clock[2][0] / self.scenario.station.encoders.rate
        return self.simulated + self.context.get_time() + frozen


_STOP_EVENT_NAMES = (
    "contact_lost",
    "friction_cone_exceeded",
    "off_plate_edge",
    "joint_velocity_limit",
)


class StopOnSignals:
    """SIGINT / SIGTERM set `stop` while active (main thread only; elsewhere a no-op)."""

    def __init__(self, stop: threading.Event):
        self.stop, self.saved = stop, {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.saved[sig] = signal.signal(sig, lambda *_: self.stop.set())
        return self

    def __exit__(self, *exc):
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)


def hardware_sim(
    scenario,
    *,
    lcm=None,
    lcm_url: str | None = None,
    duration: float | None = None,
    realtime_rate: float = 1.0,
    stop: threading.Event | None = None,
    log=None,
    trial_setup=None,
    lockstep: bool = False,
    progress: Progress = None,
) -> HardwareSimResult:
    """Runs the hardware simulator (the module docstring) and returns what it did.

    Args:
        scenario: a station scenario (its station.lcm gives the channels and the driver's
            limits).
        lcm: a DrakeLcm to use (e.g. a memq:// one shared with an in-process controller).
        lcm_url: else this URL, else the scenario's station.lcm.url, else
            DEFAULT_CLI_LCM_URL (loopback udpm, ttl=0).
        duration: simulated seconds to run (None: until stopped).
        realtime_rate: the pacing (1: the wall clock; what any real peer needs).
        stop: set it to end the run (SIGINT and SIGTERM set it too, from the main thread).
        log: a path: write every message on the bus there (LcmLogWriter), closed at the end.
        trial_setup: callable(experiment, trial, seed) -> (TrialSetup, TrialDraw) for
            START_TRIAL (HardwareSimLoop; the CLI passes
            rolling_drake.experiments.hardware.hardware_trial_setup); None refuses trials.
        lockstep: simulation only: never run more than LOCKSTEP_LEAD ahead of the latest arm
            command (waiting up to LOCKSTEP_WAIT of wall time for it), for hosts that cannot
            run the simulator and a 1 kHz controller in real time side by side (CI).
        progress: gets a line once a second of simulated time and one per trial.
    Raises:
        ScenarioError: not a station scenario, or an LCM URL that cannot be opened.
        OptionsError: a duration or realtime_rate that is not positive.
    """
    from rolling_drake.diagrams import station_lcm
    from rolling_drake.errors import OptionsError, ScenarioError

    if scenario.station is None:
        raise ScenarioError("station: hardware-sim needs a station scenario")
    for name, value in (("duration", duration), ("realtime_rate", realtime_rate)):
        if value is not None and not (isinstance(value, int | float) and value > 0):
            raise OptionsError(name, f"must be a positive number, got {value!r}")
    scenario.station.validate()
    lcm = station_lcm(scenario, lcm, lcm_url, default=DEFAULT_CLI_LCM_URL)
    url = lcm.get_lcm_url()
    stop = threading.Event() if stop is None else stop
    status = "duration"
    writer = LcmLogWriter(log, lcm, scenario) if log is not None else contextlib.nullcontext()
    with writer, StopOnSignals(stop):
        run = HardwareSimLoop(
            scenario, lcm, realtime_rate, trial_setup, progress, lockstep=lockstep
        )
        wall0 = time.perf_counter()
        end = math.inf if duration is None else duration
        next_progress = 1.0
        while run.time < end - 1e-9:
            if stop.is_set():
                status = "stopped"
                break
            stopped = run.advance(min(_CHUNK, end - run.time))
            if stopped is not None:
                status = f"plant_stopped: {stopped}"
                break
            if progress is not None and run.time >= next_progress:
                progress(f"hardware-sim: t = {run.time:.1f} s")
                next_progress += 1.0
        wall = time.perf_counter() - wall0
        lcm.HandleSubscriptions(0)  # the last messages into the log
    run.simulator.clear_monitor()
    result = _result(run, status, url, wall)
    if log is not None:
        result = dc.replace(
            result, log=writer.path, log_events=writer.events, log_errors=writer.errors
        )
    return result


def _result(run: HardwareSimLoop, status, url, wall) -> HardwareSimResult:
    from rolling_drake.hardware.driver import REJECTION_NAMES

    def port(system, name):
        s, context = run.subsystem(system)
        return s.GetOutputPort(name).Eval(context)

    def counts(system):
        s, context = run.subsystem(system)
        return s.counts(context)

    driver = port("driver", "driver")
    sim_time = run.time
    arm_driver, driver_context = run.subsystem("driver")
    statuses = run.published["statuses"] + arm_driver.statuses_published(driver_context)
    frames = run.published["frames"] + int(port("mocap_publisher", "published")[0])
    lateness = np.asarray(run.lateness) if run.lateness else np.zeros(1)
    return HardwareSimResult(
        status=status,
        url=url,
        sim_time=sim_time,
        wall_time=wall,
        realtime_rate=sim_time / wall if wall > 0 else math.inf,
        statuses=statuses,
        frames=frames,
        commands_applied=int(driver[2]),
        rejections=dict(zip(REJECTION_NAMES, map(int, port("driver", "rejections")), strict=True)),
        command_counts=counts("command_receiver"),
        control_counts=counts("control_receiver"),
        driver_state=int(driver[0]),
        reason=int(driver[1]),
        lateness_median=float(np.median(lateness)),
        lateness_p99=float(np.percentile(lateness, 99)),
        trials=[dict(t) for t in run.trials],
        refused=dict(run.refused),
    )
