"""The hardware simulator (RD-9): the simulated station behind the arm's and the camera's LCM
channels, a separate process that speaks only those channels (like Drake's
examples/hardware_sim), paced to the wall clock.

    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.hardware_sim import hardware_sim
    result = hardware_sim(LoadScenario("planar_station"), lcm_url="udpm://239.255.76.67:7667?ttl=0")

It runs RD-6's simulated station (plant, camera, encoders) with the ArmDriver (driver-side
safety, arm_status_t at the encoders' 1 kHz) and the MocapPublisher (one mocap_frame_t per
delivered frame, 250 Hz), subscribed to arm commands and experiment control, until the
duration ends, `stop` is set, SIGINT / SIGTERM arrives (clean exit), or the plant stops by a
named event. Time: the simulation time is the driver's clock (docs/hardware.md).
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import math
import signal
import threading
import time

import numpy as np

from rolling_drake.workflows.common import Progress

DEFAULT_CLI_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
SCENARIO_CHANNEL = "ROLLING_DRAKE_SCENARIO"  # the run's scenario as UTF-8 YAML (not an LCM type)
_CHUNK = 0.05  # [s] of simulation between checks of `stop`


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
            + (f"; log {self.log} ({self.log_events} events)" if self.log else "")
        )

    def to_json_dict(self) -> dict:
        return dc.asdict(self)


class LcmLogWriter:
    """Writes every message on an LCM bus to an LCM log file (lcm.EventLog: readable by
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
        lcm.SubscribeAllChannels(self._on_message)
        self._write(SCENARIO_CHANNEL, DumpScenario(scenario).encode())

    def _write(self, channel: str, data: bytes) -> None:
        if not self._open:
            return
        try:
            self._log.write_event(int(time.time() * 1e6), channel, data)
            self.events += 1
        except (OSError, ValueError):
            self.errors += 1

    def _on_message(self, channel: str, data: bytes) -> None:  # from LCM: must never raise
        self._write(channel, data)

    def close(self) -> None:
        if self._open:
            self._open = False
            self._log.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def MakeHardwareSimDiagram(scenario, lcm):
    """The simulated station wired to the driver-side LCM systems (subsystems `lcm`,
    `station`, `command_receiver`, `control_receiver`, `driver`, `mocap_publisher`)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from rolling_drake.diagrams import MakePlanarStation
    from rolling_drake.hardware.driver import ArmDriver, MocapPublisher
    from rolling_drake.hardware.interface import LcmMessageReceiver, is_estop
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
        arm_command_t,
        experiment_control_t,
    )

    params = scenario.station
    channels = params.lcm.channels
    period = 1.0 / params.encoders.rate
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    station = builder.AddNamedSystem("station", MakePlanarStation(scenario))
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
    builder.Connect(commands.GetOutputPort("message"), driver.GetInputPort("command"))
    builder.Connect(commands.GetOutputPort("counts"), driver.GetInputPort("command_counts"))
    builder.Connect(control.GetOutputPort("latched"), driver.GetInputPort("estop"))
    for name in ("position_measured", "velocity_estimated", "status_time", "torque_measured"):
        builder.Connect(station.GetOutputPort(f"arm.{name}"), driver.GetInputPort(name))
    builder.Connect(driver.GetOutputPort("torque"), station.GetInputPort("arm.torque"))
    for name in ("object_pose", "capture_time"):
        builder.Connect(station.GetOutputPort(f"camera.{name}"), mocap.GetInputPort(name))
    diagram = builder.Build()
    diagram.set_name("planar_hardware_sim")
    return diagram


def MakeHardwareSimulator(scenario, lcm, realtime_rate: float = 1.0, *, s_o=None, u_h=None):
    """The hardware-sim diagram in a Simulator (the scenario's integrator, paced at
    realtime_rate), in the station's initial state (SetPlanarStationInitialState: s_o, u_h
    default the scenario's) with the driver holding it (its initial torque the station's
    holding torque); not yet initialized. Returns (diagram, simulator).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from rolling_drake.diagrams import SetPlanarStationInitialState

    diagram = MakeHardwareSimDiagram(scenario, lcm)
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
        progress: gets a line once a second of simulated time.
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
    diagram, simulator = MakeHardwareSimulator(scenario, lcm, realtime_rate)
    context = simulator.get_mutable_context()
    stop = threading.Event() if stop is None else stop
    lateness: list[float] = []
    schedule = {"t0": 0.0, "wall0": 0.0, "next": 0.0}

    def monitor(root_context):
        t = root_context.get_time()
        if t >= schedule["next"]:
            wall = time.perf_counter() - schedule["wall0"]
            lateness.append(wall - (t - schedule["t0"]) / realtime_rate)
            schedule["next"] = t + 0.5e-3
        return None

    status = "duration"
    writer = LcmLogWriter(log, lcm, scenario) if log is not None else contextlib.nullcontext()
    with writer, StopOnSignals(stop):
        simulator.Initialize()
        schedule["t0"], schedule["wall0"] = context.get_time(), time.perf_counter()
        simulator.set_monitor(monitor)
        end = math.inf if duration is None else context.get_time() + duration
        next_progress = 1.0
        while context.get_time() < end:
            if stop.is_set():
                status = "stopped"
                break
            outcome = simulator.AdvanceTo(min(end, context.get_time() + _CHUNK))
            if outcome.reason() == outcome.ReturnReason.kReachedTerminationCondition:
                status = f"plant_stopped: {outcome.FormatMessage()}"
                break
            if progress is not None and context.get_time() >= next_progress:
                progress(f"hardware-sim: t = {context.get_time():.1f} s")
                next_progress += 1.0
        wall = time.perf_counter() - schedule["wall0"]
        lcm.HandleSubscriptions(0)  # the last messages into the log
    simulator.clear_monitor()
    result = _result(diagram, context, status, url, wall, np.asarray(lateness))
    if log is not None:
        result = dc.replace(
            result, log=writer.path, log_events=writer.events, log_errors=writer.errors
        )
    return result


def _result(diagram, context, status, url, wall, lateness) -> HardwareSimResult:
    from rolling_drake.hardware.driver import REJECTION_NAMES

    def port(system, name):
        s = diagram.GetSubsystemByName(system)
        return s.GetOutputPort(name).Eval(s.GetMyContextFromRoot(context))

    def counts(system):
        s = diagram.GetSubsystemByName(system)
        return s.counts(s.GetMyContextFromRoot(context))

    driver = port("driver", "driver")
    sim_time = context.get_time()
    arm_driver = diagram.GetSubsystemByName("driver")
    published_statuses = arm_driver.statuses_published(arm_driver.GetMyContextFromRoot(context))
    late = lateness if lateness.size else np.zeros(1)
    return HardwareSimResult(
        status=status,
        url=url,
        sim_time=sim_time,
        wall_time=wall,
        realtime_rate=sim_time / wall if wall > 0 else math.inf,
        statuses=published_statuses,
        frames=int(port("mocap_publisher", "published")[0]),
        commands_applied=int(driver[2]),
        rejections=dict(zip(REJECTION_NAMES, map(int, port("driver", "rejections")), strict=True)),
        command_counts=counts("command_receiver"),
        control_counts=counts("control_receiver"),
        driver_state=int(driver[0]),
        reason=int(driver[1]),
        lateness_median=float(np.median(late)),
        lateness_p99=float(np.percentile(late, 99)),
    )
