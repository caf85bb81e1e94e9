"""RD-6's experiments against the LCM hardware (RD-9): the hardware simulator's trial starts
and the controller side's trial loop (`rolling-drake experiment NAME --hardware`).

    from rolling_drake.experiments.hardware import run_hardware_experiment
    result = run_hardware_experiment("damping", trials=1, lcm_url="udpm://239.255.76.67:7667?ttl=0")
    result.write("out/")

Per trial the controller side publishes START_TRIAL (experiment, trial number, seed), waits
for the driver's clock to restart (the hardware simulator rebuilds the station at the trial's
start, RD-6's TrialSetup with the trial's draws), passes the start gate (StreamWatchdog and
wait_for_streams), runs the unchanged RD-6 controller (MakePlanarController) through
MakePlanarStation(scenario, hardware=True) with MakePlanarClosedLoop, paced to the wall clock
and never ahead of the driver's clock while its statuses flow, for the experiment's duration,
then publishes STOP. Each trial is judged by RD-6's judge from the TRUTH channel when the
simulator publishes it, else from the camera's frames.
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np

from rolling_drake.errors import OptionsError, RollingDrakeError, ScenarioError
from rolling_drake.experiments.run import (
    DEFAULT_SCENARIO,
    ExperimentResult,
    experiment_spec,
    trial_draws,
)
from rolling_drake.experiments.trials import LOG_RATE, TrialLog
from rolling_drake.workflows.common import Progress

LOG_NAME = "hardware.lcmlog"  # the run's LCM log, next to result.json
GATE_FRAMES = 5  # consecutive fresh camera frames the start gate needs
# object_truth_t.stop_event -> the plant's event name (RD-6's EVENT_FAILURES keys).
_EVENT_NAMES = {
    1: "contact_lost",
    2: "friction_cone_exceeded",
    3: "off_plate_edge",
    4: "joint_velocity_limit",
    5: "termination",
}
_STATE_NAMES = {0: "running", 1: "holding", 2: "faulted"}
_REASON_NAMES = {
    0: "none",
    1: "no_command",
    2: "command_timeout",
    3: "hold_requested",
    4: "estop",
    5: "plant_stopped",
}


class HardwareRunError(RollingDrakeError, RuntimeError):
    """A hardware run that cannot go on: no simulator or rig answering, a station that did not
    start the trial, a start gate that stayed shut."""


def hardware_trial_setup(scenario, experiment: str, trial: int, seed: int) -> tuple:
    """The start of trial `trial` of `experiment` with `seed`, as RD-6's run_experiment makes
    it: (TrialSetup, TrialDraw), the draw trial_draws(scenario, seed, trial + 1)[trial] (a
    trial's draw depends only on the seed and its index).

    The setups read the design only for the trial's duration (flip_up: the plan's end), which
    the simulator does not need (the controller's side ends the trial with STOP): no plan is
    computed here, and the setup's duration is nan.

    Raises:
        ScenarioError: an unknown experiment, a negative trial or seed.
    """
    import dataclasses as dc
    import math

    from rolling_drake.errors import ScenarioError
    from rolling_drake.experiments.run import experiment_spec, trial_draws

    spec = experiment_spec(experiment)
    for name, value in (("trial", trial), ("seed", seed)):
        if not isinstance(value, int) or value < 0:
            raise ScenarioError(f"{name}: must be a non-negative integer, got {value!r}")
    draw = trial_draws(scenario, seed, trial + 1)[trial]
    setup = spec.setup(scenario, _UnplannedDesign(), draw)
    return dc.replace(setup, duration=math.nan), draw


class _UnplannedDesign:
    """Stands in for a design in a trial setup that needs only the trial's start: its end time
    is unknown (nan)."""

    end_time = float("nan")
    name = "unplanned"


@dc.dataclass
class HardwareOptions:
    """The limits of a hardware run (None: the scenario's). Two Python 1 kHz processes on two
    shared cores miss deadlines: CI relaxes these (and the driver's station.lcm.command_timeout
    in the simulator's scenario); the result states the limits used.

    Attributes:
        status_stale_limit: the controller's safe mode on a stale arm status, and the start
            gate's status limit [s] (station.status_stale_limit, 5 ms).
        camera_stale_limit: the estimator's and the start gate's camera limit [s]
            (station.camera_stale_limit, 20 ms).
        gate_timeout: how long to wait for the first status, the trial's clock restart and
            the start gate [s].
        truth_wait: after the trial's end, how long to wait for the truth to reach it [s].
        open_loop: also run every trial open loop (RD-6's contract; the CLI runs closed loop
            only).
    """

    status_stale_limit: float | None = None
    camera_stale_limit: float | None = None
    gate_timeout: float = 10.0
    truth_wait: float = 0.5
    open_loop: bool = False

    def validate(self) -> None:
        for name in ("status_stale_limit", "camera_stale_limit", "gate_timeout", "truth_wait"):
            value = getattr(self, name)
            if value is None and name.endswith("limit"):
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise OptionsError(name, f"must be a positive number, got {value!r}")


@dc.dataclass
class HardwareExperimentResult(ExperimentResult):
    """An experiment run through LCM (the module docstring): RD-6's result.json contract, each
    outcome with `judged_by` (truth / camera) and `safety` (the controller's safe-mode trips
    with time and reason, the driver states seen, commands sent and rejected, messages the
    station dropped), and a `hardware` block (URL, the limits used, latency and jitter, the
    LCM log). Without open-loop trials the target is the closed loop's alone."""

    url: str = ""
    limits: dict = dc.field(default_factory=dict)
    timing: dict = dc.field(default_factory=dict)
    lcm_log: str | None = None
    lcm_log_events: int = 0
    lcm_log_errors: int = 0

    @property
    def target_met(self) -> bool:
        if self.outcomes["open_loop"]:
            return super().target_met
        return bool(self.rate("closed_loop") >= self.spec.target_closed_loop)

    def to_json_dict(self) -> dict:
        data = super().to_json_dict()
        data["hardware"] = {
            "url": self.url,
            "limits": dict(self.limits),
            "timing": dict(self.timing),
            "open_loop_run": bool(self.outcomes["open_loop"]),
            "lcm_log": self.lcm_log,
            "lcm_log_events": self.lcm_log_events,
            "lcm_log_errors": self.lcm_log_errors,
        }
        return data

    def _write_files(self, writer, animation: bool) -> dict:
        from pathlib import Path

        extra = super()._write_files(writer, animation)
        if (
            self.lcm_log is not None
            and Path(self.lcm_log).parent.resolve() == Path(writer.path).resolve()
        ):
            writer.add_existing([Path(self.lcm_log).name])
        return extra

    def summary(self) -> str:
        timing = self.timing.get("command_to_status_s", {})
        latency = (
            f"; command-to-status median {1e3 * timing['median']:.2f} ms p99 "
            f"{1e3 * timing['p99']:.2f} ms"
            if timing.get("n")
            else ""
        )
        return f"{super().summary()} through LCM ({self.url}){latency}"


class _Streams:
    """What the controller side hears on the bus, besides its hardware station: arm statuses
    (for the trial's clock restart, the driver-clock cap, the driver states seen), mocap
    frames and the truth (for judging), each decoded and checked; wall-clock arrival times."""

    def __init__(self, lcm, channels, clock=time.monotonic):
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
            arm_status_t,
            mocap_frame_t,
            object_truth_t,
        )

        self.clock = clock
        self.latest_utime: int | None = None
        self.arrival = -math.inf
        self._armed: int | None = None
        self.restarted = False
        self.statuses: list = []  # this trial's: (arrival, status)
        self.frames: list = []  # this trial's tracked frames
        self.truths: list = []  # every truth message (all trials)
        self._truth_key = 0
        self._frame_key = -1
        for channel, handler, kind in (
            (channels.arm_status, self._on_status, arm_status_t),
            (channels.mocap_frame, self._on_frame, mocap_frame_t),
            (channels.truth, self._on_truth, object_truth_t),
        ):
            lcm.Subscribe(channel, lambda data, h=handler, k=kind: h(self._decode(k, data)))

    @staticmethod
    def _decode(kind, data):
        from rolling_drake.hardware import messages

        try:
            return messages.decode_checked(kind, data)
        except messages.MessageRejected:
            return None

    def arm_restart(self) -> None:
        """From now on, wait for the driver's clock to restart (a status older than the
        latest one); the trial's records start there."""
        self._armed, self.restarted = self.latest_utime, False

    def _on_status(self, status) -> None:
        if status is None:
            return
        now = self.clock()
        if self._armed is not None and not self.restarted and status.utime < self._armed:
            self.restarted = True
            self.statuses, self.frames = [], []
            self._frame_key = -1
        elif self.latest_utime is not None and status.utime <= self.latest_utime:
            return  # a duplicate or reordered status
        self.latest_utime, self.arrival = status.utime, now
        if self.restarted:
            self.statuses.append((now, status))

    def _on_frame(self, frame) -> None:
        if frame is None or not self.restarted or not frame.tracking_valid:
            return
        if frame.frame_number > self._frame_key:
            self._frame_key = frame.frame_number
            self.frames.append(frame)

    def _on_truth(self, truth) -> None:
        if truth is not None and truth.sequence > self._truth_key:
            self._truth_key = truth.sequence
            self.truths.append(truth)

    @property
    def latest_time(self) -> float:
        """The latest status's utime [s] (-inf: none)."""
        return -math.inf if self.latest_utime is None else self.latest_utime / 1e6


def _drain(lcm, limit: int = 100_000) -> None:
    """Handles every message already received (the backlog of a busy stretch)."""
    for _ in range(limit):
        if lcm.HandleSubscriptions(0) == 0:
            return


def _wait(lcm, condition, timeout: float, clock=time.monotonic) -> bool:
    deadline = clock() + timeout
    while not condition():
        if clock() >= deadline:
            return False
        lcm.HandleSubscriptions(5)
    return True


class _ClosedLoop:
    """A controller (closed or open loop) through one hardware station, with its logs."""

    def __init__(self, scenario, design, lcm, closed_loop: bool):
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import VectorLogSink

        from rolling_drake.diagrams import (
            MakePlanarClosedLoop,
            MakePlanarController,
            MakePlanarStation,
        )

        builder = DiagramBuilder()
        self.station = MakePlanarStation(scenario, hardware=True, lcm=lcm)
        loop = builder.AddNamedSystem(
            "loop",
            MakePlanarClosedLoop(
                self.station, MakePlanarController(scenario, design, closed_loop=closed_loop)
            ),
        )
        self.sinks = {}
        for name in (
            "controller.mode",
            "controller.state_estimate",
            "controller.saturation",
            "arm.status_time",
        ):
            port = loop.GetOutputPort(name)
            sink = builder.AddNamedSystem(f"log:{name}", VectorLogSink(port.size(), 1 / LOG_RATE))
            builder.Connect(port, sink.get_input_port())
            self.sinks[name] = sink
        self.diagram = builder.Build()
        self.sender = self.station.GetSubsystemByName("arm_command")

    def discard_pending(self) -> None:
        """Drops the status and camera messages of an earlier trial (not experiment control:
        an e-stop must not be lost)."""
        for name in ("arm_status_receiver", "mocap_receiver"):
            self.station.GetSubsystemByName(name).discard_pending()

    def log(self, context, name):
        log = self.sinks[name].FindLog(context)
        return log.sample_times().copy(), log.data().T.copy()

    def counts(self, context) -> dict:
        out = {}
        for name in ("arm_status_receiver", "mocap_receiver", "control_receiver"):
            system = self.station.GetSubsystemByName(name)
            counts = system.counts(system.GetMyContextFromRoot(context))
            out[name] = {k: v for k, v in counts.items() if v}
        return out


def _send_control(lcm, channel, sequence: int, command: int, trial=0, seed=0, name="") -> None:
    from rolling_drake.hardware import messages
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import experiment_control_t

    m = experiment_control_t()
    m.utime = round(time.time() * 1e6)
    m.sequence, m.command, m.trial_number, m.seed, m.experiment = (
        sequence,
        command,
        trial,
        seed,
        name,
    )
    lcm.Publish(channel, messages.seal(m))


def _send_hold(lcm, channel, sequence: int, t: float) -> None:
    """One MODE_HOLD arm command (the driver damps the arm to rest)."""
    from rolling_drake.hardware import messages
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_command_t

    c = arm_command_t()
    c.utime, c.sequence, c.mode, c.joint_torque = (
        max(0, round(t * 1e6)),
        sequence,
        arm_command_t.MODE_HOLD,
        [0.0, 0.0, 0.0],
    )
    lcm.Publish(channel, messages.seal(c))


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {"n": 0, "median": math.nan, "p99": math.nan}
    return {
        "n": int(values.size),
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
    }


def _with_limits(scenario, options: HardwareOptions):
    """The scenario with the options' controller-side limits."""
    changes = {
        name: getattr(options, name)
        for name in ("status_stale_limit", "camera_stale_limit")
        if getattr(options, name) is not None
    }
    if not changes:
        return scenario
    return dc.replace(scenario, station=dc.replace(scenario.station, **changes))


def run_hardware_experiment(
    name: str,
    scenario=None,
    *,
    trials: int = 1,
    seed: int | None = None,
    lcm=None,
    lcm_url: str | None = None,
    options: HardwareOptions | None = None,
    log=None,
    progress: Progress = None,
) -> HardwareExperimentResult:
    """Designs the experiment once and runs its trials through LCM against whatever speaks the
    station's channels (the hardware simulator or a rig; the module docstring).

    Args:
        name: `damping` or `flip_up`.
        scenario: a station scenario (default the built-in planar_station); its station.lcm
            gives the channels.
        trials: the number of trials (>= 1). seed: the draws' seed (default the scenario's).
        lcm: a DrakeLcm to use; else lcm_url, else the scenario's station.lcm.url, else loopback
            udpm (the hardware CLI's default).
        options: HardwareOptions (default: the scenario's limits).
        log: a path: every message on the bus is logged there (LcmLogWriter: the scenario
            first), closed at the end also on an error or Ctrl-C.
        progress: receives a line per trial.

    Ctrl-C stops commanding at once (a MODE_HOLD command and STOP) and keeps the finished
    trials (status `interrupted`).

    Raises:
        ScenarioError: an unknown experiment, a scenario without a station, trials < 1.
        OptionsError: bad options.
        HardwareRunError: nothing answering (no arm status within gate_timeout), a station
            that did not start a trial, a start gate that stayed shut.
    """
    import contextlib

    from rolling_drake.config.station import StationParams
    from rolling_drake.diagrams import station_lcm
    from rolling_drake.hardware.watchdog import StreamWatchdog
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.hardware_sim import DEFAULT_CLI_LCM_URL, LcmLogWriter

    spec = experiment_spec(name)
    scenario = LoadScenario(DEFAULT_SCENARIO) if scenario is None else scenario
    if not scenario.is_station:
        raise ScenarioError(f"station: scenario {scenario.name!r} has no station block")
    if not isinstance(trials, int) or trials < 1:
        raise ScenarioError(f"--trials: must be a positive integer, got {trials!r}")
    seed = scenario.station.random_seed if seed is None else int(seed)
    if seed < 0:
        raise ScenarioError(f"--seed: must be >= 0, got {seed}")
    options = HardwareOptions() if options is None else options
    options.validate()
    scenario = _with_limits(scenario, options)
    scenario.station.validate()
    lcm = station_lcm(scenario, lcm, lcm_url, default=DEFAULT_CLI_LCM_URL)
    station = scenario.station
    defaults = StationParams()
    say = progress or (lambda line: None)
    start = time.perf_counter()
    say(f"experiment {name} --hardware: designing")
    design = spec.design(scenario, progress)
    result = HardwareExperimentResult(
        name,
        scenario,
        seed,
        trials,
        design,
        trial_draws(scenario, seed, trials),
        url=lcm.get_lcm_url(),
        limits={
            "status_stale_limit_s": station.status_stale_limit,
            "camera_stale_limit_s": station.camera_stale_limit,
            "gate_frames": GATE_FRAMES,
            "driver_command_timeout_s": station.lcm.command_timeout,
            "relaxed": station.status_stale_limit > defaults.status_stale_limit
            or station.camera_stale_limit > defaults.camera_stale_limit
            or station.lcm.command_timeout > defaults.lcm.command_timeout,
        },
    )
    result.wall_time_s["design"] = time.perf_counter() - start
    kinds = [("closed_loop", True)] + ([("open_loop", False)] if options.open_loop else [])
    writer = LcmLogWriter(log, lcm, scenario) if log is not None else contextlib.nullcontext()
    with writer:
        run = _Run(scenario, spec, design, lcm, options, result)
        run.watchdog = StreamWatchdog(
            station.status_stale_limit, station.camera_stale_limit, GATE_FRAMES
        ).subscribe(lcm, station.lcm.channels)
        if not _wait(lcm, lambda: run.streams.latest_utime is not None, options.gate_timeout):
            raise HardwareRunError(
                f"no simulator or arm answering on {result.url}: no arm status on "
                f"{station.lcm.channels.arm_status} within {options.gate_timeout:g} s (start "
                "`rolling-drake hardware-sim`, or check --lcm-url and the multicast route)"
            )
        try:
            for i, draw in enumerate(result.draws):
                for loop, closed in kinds:
                    outcome, trial_log = run.trial(i, draw, loop, closed)
                    result.outcomes[loop].append(outcome)
                    result.logs[loop].append(trial_log)
                c = result.outcomes["closed_loop"][-1]
                say(
                    f"trial {i + 1}/{trials}: closed loop "
                    f"{'ok' if c['success'] else c['failure_reason']} (judged by "
                    f"{c['judged_by']})"
                )
        except KeyboardInterrupt:
            result.interrupted = True
            run.stop_commanding()
            if options.open_loop:  # whole trials only: both loops
                n = len(result.outcomes["open_loop"])
                for store in (result.outcomes, result.logs):
                    store["closed_loop"] = store["closed_loop"][:n]
        lcm.HandleSubscriptions(0)
    result.timing = run.timing()
    if log is not None:
        result.lcm_log = writer.path
        result.lcm_log_events, result.lcm_log_errors = writer.events, writer.errors
    result.wall_time_s["total"] = time.perf_counter() - start
    return result


class _Run:
    """The controller side's state across trials."""

    def __init__(self, scenario, spec, design, lcm, options, result):
        import itertools

        self.scenario, self.spec, self.design, self.lcm = scenario, spec, design, lcm
        self.options, self.result = options, result
        self.channels = scenario.station.lcm.channels
        self.streams = _Streams(lcm, self.channels)
        self.watchdog = None
        self.loops: dict = {}
        self.control = itertools.count(1)
        self.current = None  # (loop, simulator) while a trial runs
        self.latency, self.periods, self.lateness, self.lag = [], [], [], []
        self.rates: list[float] = []

    def _loop(self, closed: bool) -> _ClosedLoop:
        if closed not in self.loops:
            self.loops[closed] = _ClosedLoop(self.scenario, self.design, self.lcm, closed)
        return self.loops[closed]

    def stop_commanding(self) -> None:
        """A MODE_HOLD command after the last one sent, then STOP. (Its sequence skips one: a
        Ctrl-C inside a step can leave the sender's count behind the command it published.)"""
        if self.current is not None:
            loop, simulator = self.current
            context = loop.sender.GetMyContextFromRoot(simulator.get_context())
            sent = int(loop.sender.GetOutputPort("sent").Eval(context)[0])
            t = simulator.get_context().get_time()
            _send_hold(self.lcm, self.channels.arm_command, sent + 2, t)
        _send_control(self.lcm, self.channels.experiment_control, next(self.control), 2)
        self.current = None

    def trial(self, i: int, draw, loop_name: str, closed: bool) -> tuple[dict, TrialLog]:
        from pydrake.systems.analysis import Simulator

        from rolling_drake.hardware.watchdog import wait_for_streams

        options, streams, lcm = self.options, self.streams, self.lcm
        station = self.scenario.station
        setup = self.spec.setup(self.scenario, self.design, draw)
        loop = self._loop(closed)
        # The restart shows as a status older than the latest: wait for one after utime 0.
        _wait(lcm, lambda: (streams.latest_utime or 0) > 0, options.gate_timeout)
        _drain(lcm)  # a full socket buffer would drop our own START_TRIAL from the log
        streams.arm_restart()
        _send_control(
            lcm,
            self.channels.experiment_control,
            next(self.control),
            1,
            trial=i,
            seed=self.result.seed,
            name=self.result.experiment,
        )
        if not _wait(lcm, lambda: streams.restarted, options.gate_timeout):
            raise HardwareRunError(
                f"trial {i}: the station did not start it (its clock did not restart within "
                f"{options.gate_timeout:g} s of START_TRIAL)"
            )
        truth_start = len(streams.truths)
        self.watchdog.reset()
        loop.discard_pending()
        check = wait_for_streams(lcm, self.watchdog, timeout=options.gate_timeout)
        if not check.ready:
            raise HardwareRunError(
                f"trial {i}: the start gate stayed shut: {check.reason} (status age "
                f"{check.status_age:.3g} s, camera age {check.camera_age:.3g} s)"
            )
        self.watchdog.pause()  # the station's receivers check the streams from here on
        simulator = Simulator(loop.diagram)
        simulator.set_target_realtime_rate(1.0)
        context = simulator.get_mutable_context()
        t0 = check.driver_time
        context.SetTime(t0)
        simulator.Initialize()
        self.current = (loop, simulator)
        sender_context = loop.sender.GetMyContextFromRoot(context)
        period = 1.0 / station.controller_rate
        end = setup.duration
        stall = station.status_stale_limit
        sent: dict[int, float] = {}
        t, wall0 = t0, time.monotonic()
        steps = [wall0]
        while t < end - 1e-9:
            target = min(end, t + period)
            waiting = target > streams.latest_time + period + 1e-9
            if waiting and time.monotonic() - streams.arrival <= stall:
                lcm.HandleSubscriptions(1)  # on the driver's clock while its statuses flow
                continue
            simulator.AdvanceTo(target)
            t = target
            now = time.monotonic()
            steps.append(now)
            self.lateness.append(now - wall0 - (t - t0))
            self.lag.append(t - streams.latest_time)
            sent.setdefault(int(loop.sender.GetOutputPort("sent").Eval(sender_context)[0]), now)
        wall = time.monotonic() - wall0
        self.rates.append((t - t0) / wall if wall > 0 else math.inf)
        self.periods.extend(np.diff(steps))

        def truth_done():
            mine = [m for m in streams.truths[truth_start:] if m.trial_number == i]
            return not mine or mine[-1].utime >= round(end * 1e6) - 4000 or mine[-1].stop_event

        _wait(lcm, truth_done, options.truth_wait)
        self.stop_commanding()
        _drain(lcm)
        self._latencies(sent)
        truths = [
            m
            for m in streams.truths[truth_start:]
            if m.trial_number == i and m.utime <= round(end * 1e6)
        ]
        judged_by = "truth" if truths else "camera"
        trial_log = (
            self._truth_log(truths, loop, context, wall)
            if truths
            else self._camera_log(loop, context, end, wall)
        )
        success, failure, metrics = self.spec.judge(self.scenario, self.design, trial_log)
        safety = self._safety(loop, context, sent)
        if safety["safe_mode_trips"] and not trial_log.event:
            success, failure = False, f"safe_stop: {safety['safe_mode_trips'][0]['reason']}"
        outcome = {
            "success": bool(success),
            "failure_reason": failure,
            **metrics,
            "simulated_s": float(t),
            "started_at_s": float(t0),
            "wall_time_s": wall,
            "judged_by": judged_by,
            "safety": safety,
        }
        return outcome, trial_log

    def _latencies(self, sent: dict) -> None:
        """Command-to-status latency: from the end of the controller step that sent command k
        to the arrival of the first status reporting k as the last applied (commands the
        driver rejected or superseded unseen are not counted)."""
        first: dict[int, float] = {}
        for arrival, status in self.streams.statuses:
            first.setdefault(int(status.last_command_sequence), arrival)
        for k, t_sent in sent.items():
            if k in first and first[k] >= t_sent:
                self.latency.append(first[k] - t_sent)

    def _safety(self, loop, context, sent) -> dict:
        from rolling_drake.systems.rolling_controller import SAFE, SAFE_REASONS

        _, mode = loop.log(context, "controller.mode")
        trips = []
        safe = np.flatnonzero(mode[:, 0] == SAFE) if mode.size else []
        if len(safe):
            reason, since = mode[safe[0], 1], mode[safe[0], 2]
            t_status, status_time = loop.log(context, "arm.status_time")
            before = status_time[t_status <= since + 1e-9, 0]
            trips.append(
                {
                    "time_s": float(since),
                    "reason": SAFE_REASONS.get(reason, str(reason)),
                    "status_age_s": float(since - before[-1]) if before.size else math.nan,
                }
            )
        seen: dict = {}
        for _, s in self.streams.statuses:
            key = (
                _STATE_NAMES.get(s.driver_state, str(s.driver_state)),
                _REASON_NAMES.get(s.reason, str(s.reason)),
            )
            if key not in seen:
                seen[key] = {
                    "state": key[0],
                    "reason": key[1],
                    "first_s": s.utime / 1e6,
                    "statuses": 0,
                }
            seen[key]["statuses"] += 1
        last = self.streams.statuses[-1][1] if self.streams.statuses else None
        return {
            "safe_mode_trips": trips,
            "driver_states": list(seen.values()),
            "commands_sent": max(sent) if sent else 0,
            "commands_applied": int(last.last_command_sequence) if last else 0,
            "commands_rejected": int(last.commands_rejected) if last else 0,
            "station_drops": loop.counts(context),
        }

    def _controller_logs(self, loop, context) -> dict:
        return {
            name: loop.log(context, name)
            for name in ("controller.mode", "controller.state_estimate", "controller.saturation")
        }

    def _truth_log(self, truths, loop, context, wall) -> TrialLog:
        logs = self._controller_logs(loop, context)
        events = [m.stop_event for m in truths if m.stop_event]
        return TrialLog(
            t=np.array([m.utime / 1e6 for m in truths]),
            object_state=np.array([m.object_state for m in truths], dtype=float),
            arm_state=np.array([m.arm_state for m in truths], dtype=float),
            estimate=logs["controller.state_estimate"][1],
            contact_wrench=np.array([m.contact_wrench for m in truths], dtype=float),
            mode=logs["controller.mode"][1],
            saturation=logs["controller.saturation"][1],
            world_angle=np.array([-m.theta_T for m in truths]),
            event=_EVENT_NAMES.get(events[0], "termination") if events else "",
            wall_time=wall,
        )

    def _camera_log(self, loop, context, end, wall) -> TrialLog:
        """The trial judged from the camera (no truth: a real rig): the tracked frames' angle,
        the controller's estimate and the encoders at the frames' capture times."""
        logs = self._controller_logs(loop, context)
        frames = [f for f in self.streams.frames if f.capture_utime <= round(end * 1e6)]
        t = np.array([f.capture_utime / 1e6 for f in frames])
        t_est, estimate = logs["controller.state_estimate"]
        statuses = [s for _, s in self.streams.statuses]
        t_arm = np.array([s.utime / 1e6 for s in statuses])
        arm = np.array([[*s.joint_position, *s.joint_velocity] for s in statuses]).reshape(-1, 6)

        def at(times, values, n):
            if times.size == 0 or t.size == 0:
                return np.full((t.size, n), math.nan)
            return np.column_stack([np.interp(t, times, values[:, k]) for k in range(n)])

        return TrialLog(
            t=t,
            object_state=at(t_est, estimate, 10),
            arm_state=at(t_arm, arm, 6),
            estimate=estimate,
            contact_wrench=np.full((t.size, 3), math.nan),
            mode=logs["controller.mode"][1],
            saturation=logs["controller.saturation"][1],
            world_angle=np.array([-f.theta_T for f in frames]),
            event="",
            wall_time=wall,
        )

    def timing(self) -> dict:
        """Latency and jitter over the run (wall clock of the controller's process)."""
        return {
            "command_to_status_s": _stats(self.latency),
            "controller_step_period_s": _stats(self.periods),
            "controller_lateness_s": _stats(self.lateness),
            "controller_ahead_of_driver_s": _stats(self.lag),
            "controller_behind_driver_s": _stats(-np.asarray(self.lag)),
            "realtime_rate": [float(r) for r in self.rates],
        }
