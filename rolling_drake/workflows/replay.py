"""`replay`: re-run the station's estimator, or its whole controller, on the LCM log of a
hardware run (RD-9 item 6; the thesis's workflow: a time-stamped data log to plot and
re-simulate).

    from rolling_drake.workflows.replay import replay
    result = replay("hardware.lcmlog", design=lambda name, scenario: ...)
    result.write("out/")    # result.json, per trial world_angle.png, residual.png, truth.png, ...

The log (LCM's event-log format, as lcm-logger and hardware_sim.LcmLogWriter write it) is read
strictly: a file that is not an LCM log, or whose last event is cut short, is refused
(ReplayError), never half-read. Its first ROLLING_DRAKE_SCENARIO event is the run's scenario
(UTF-8 YAML), which gives the channels, the sensors' rates and the estimator's parameters.

Trials. Each accepted START_TRIAL (experiment_control_t) starts a trial; the trial's events
start at the driver's clock restart (the first valid arm status after the START_TRIAL whose
utime is below the one before it; a driver whose clock does not restart: at the START_TRIAL
event itself) and end where the next trial's start. Events before the first trial form the
`pre_trial` segment, replayed only when the log has no trial (a `hardware-sim --log` run).
Within a segment, arm statuses, mocap frames, arm commands and the truth (object_truth_t on
station.lcm.channels.truth: those of the trial's number logged from its START_TRIAL on; others
are counted `unusable`) are decoded with the receivers' checks
(hardware.messages: decode_checked, then a strictly increasing order key): corrupt, invalid and
out-of-sequence events are counted by reason and skipped, never raised; untracked frames are
counted `unusable`.

Estimator input. When the segment's trial names an experiment the `design` callable knows and
the segment holds arm commands, the whole controller side is re-run (`replayed_controller`):
MakePlanarController(scenario, design) fed by systems.ScheduledPlayback, on the logged
controller's own schedule: one tick per logged arm command (its utime), started at the first,
each tick holding the latest status and tracked frame logged before that command (the hardware
station's receivers decode what arrived before the controller's step; on one memq:// bus, as in
the lockstep tests, the log's order is that arrival order). The estimator then gets the same
hand-acceleration command the controller computed, and the replayed joint torques are compared
with the logged ones. Otherwise (`zero`) the station's ContactEstimator alone is fed by
systems.MeasurementPlayback on the simulated station's sampling schedule with a zero
hand-acceleration command; result.json says why.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses as dc
import math
import struct
import time
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError
from rolling_drake.workflows.common import ExportAnimation, Progress, WorkflowResult
from rolling_drake.workflows.hardware_sim import SCENARIO_CHANNEL

# LCM's event-log format: per event a big-endian header (sync word, event number, timestamp
# [us], channel length, data length), then the channel name and the data.
LOG_SYNC_WORD = 0xEDA1DA01
_EVENT_HEADER = struct.Struct(">Iqqii")
_MAX_CHANNEL_LENGTH = 255
# The per-stream counts in result.json, in this order.
STREAM_COUNT_NAMES = (
    "received",
    "accepted",
    "malformed",
    "bad_checksum",
    "invalid",
    "out_of_sequence",
    "unusable",
)
STREAMS = ("arm_status", "mocap_frame", "arm_command", "truth")
ZERO_INPUT, REPLAYED_CONTROLLER = "zero", "replayed_controller"
FILMSTRIP_PERIOD = 0.5  # [s] between filmstrip frames (as the experiments' Fig 5.13)
_CHUNK = 0.1  # [s] of replay between progress checks
_PROGRESS_PERIOD = 0.5  # [s] of replay between progress lines


class ReplayError(RollingDrakeError, ValueError):
    """A log that cannot be replayed; the message starts with `LOG <path>:`."""


@dc.dataclass(frozen=True)
class LogEvent:
    """One event of an LCM log: its number, the logger's timestamp [us], channel and data."""

    eventnum: int
    timestamp: int
    channel: str
    data: bytes


def read_lcm_log(path) -> list[LogEvent]:
    """Every event of the LCM log at `path`, in file order.

    Raises:
        ReplayError: no such file, not a regular file, not an LCM log (no sync word where an
            event must start, a negative or oversized length, a channel name that is not
            UTF-8), or truncated (the last event's header or data cut short); the message names
            the byte offset and the event.
    """
    path = Path(path)
    where = f"LOG {path}"
    if not path.exists():
        raise ReplayError(f"{where}: no such file")
    if not path.is_file():
        raise ReplayError(f"{where}: not a regular file")
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ReplayError(f"{where}: cannot read it: {e.strerror or e}") from None
    if not raw:
        raise ReplayError(f"{where}: empty file, not an LCM log")
    events, offset, size = [], 0, len(raw)
    while offset < size:
        index = len(events)
        if size - offset < _EVENT_HEADER.size:
            raise ReplayError(
                f"{where}: truncated: event {index} at byte {offset} has {size - offset} of "
                f"its {_EVENT_HEADER.size} header bytes"
            )
        sync, eventnum, timestamp, channel_length, data_length = _EVENT_HEADER.unpack_from(
            raw, offset
        )
        if sync != LOG_SYNC_WORD:
            what = "not an LCM log" if index == 0 else f"corrupt after event {index - 1}"
            raise ReplayError(f"{where}: {what}: no LCM event sync word at byte {offset}")
        if not 0 < channel_length <= _MAX_CHANNEL_LENGTH or data_length < 0:
            raise ReplayError(
                f"{where}: corrupt: event {index} at byte {offset} has channel length "
                f"{channel_length} and data length {data_length}"
            )
        start = offset + _EVENT_HEADER.size
        end = start + channel_length + data_length
        if end > size:
            raise ReplayError(
                f"{where}: truncated: event {index} at byte {offset} needs {end - offset} "
                f"bytes, {size - offset} remain"
            )
        try:
            channel = raw[start : start + channel_length].decode("utf-8")
        except UnicodeDecodeError:
            raise ReplayError(
                f"{where}: corrupt: event {index} at byte {offset}: channel name is not UTF-8"
            ) from None
        events.append(LogEvent(eventnum, timestamp, channel, raw[start + channel_length : end]))
        offset = end
    return events


def decode_stream(events, message_type, *, usable=None) -> tuple[list, dict]:
    """The messages of one channel's events that a station receiver would accept, in order, and
    the counts STREAM_COUNT_NAMES.

    Each event is checked with hardware.messages.decode_checked (malformed, bad_checksum,
    invalid) and must have a strictly greater order key than the last accepted one
    (out_of_sequence); accepted messages for which `usable` is False are counted `unusable`
    and not returned. Nothing raises.
    """
    kept, counts = _decode_indexed(list(enumerate(events)), message_type, usable)
    return [m for _, m in kept], counts


def _decode_indexed(pairs, message_type, usable=None) -> tuple[list, dict]:
    """decode_stream of (log position, event) pairs: the kept (position, message) pairs."""
    from rolling_drake.hardware import messages

    counts = dict.fromkeys(STREAM_COUNT_NAMES, 0)
    kept, last_key = [], None
    for index, event in pairs:
        counts["received"] += 1
        try:
            message = messages.decode_checked(message_type, event.data)
            key = messages.order_key(message)
            if last_key is not None and key <= last_key:
                raise messages.MessageRejected(messages.OUT_OF_SEQUENCE, f"{key} <= {last_key}")
        except messages.MessageRejected as e:
            counts[e.reason] += 1
            continue
        counts["accepted"] += 1
        last_key = key
        if usable is None or usable(message):
            kept.append((index, message))
        else:
            counts["unusable"] += 1
    return kept, counts


@dc.dataclass
class LogSegment:
    """One trial of a log (or the events before the first trial), decoded (module docstring).

    Attributes:
        trial: the trial's number (None: no trial, the `pre_trial` segment). experiment, seed:
            its START_TRIAL's (None without). start, end: its log positions [start, end).
        clock_restart: the driver's clock restarted at its start.
        statuses, frames, commands, truths: the accepted arm_status_t, tracked mocap_frame_t
            (capture time increasing too), arm_command_t and object_truth_t (those of the
            trial's number), in order; *_at: their log positions.
        estops: log positions of the accepted ESTOP controls inside it.
        counts: per stream (STREAMS) the STREAM_COUNT_NAMES counts.
    """

    trial: int | None
    experiment: str | None
    seed: int | None
    start: int
    end: int
    clock_restart: bool
    statuses: list
    status_at: list
    frames: list
    frame_at: list
    commands: list
    command_at: list
    truths: list
    estops: list
    counts: dict

    @property
    def name(self) -> str:
        return "pre_trial" if self.trial is None else f"trial {self.trial}"

    @property
    def replayable(self) -> bool:
        return bool(self.statuses) and bool(self.frames)


@dc.dataclass
class ReplayLog:
    """A station log, read and decoded (load_replay_log).

    Attributes:
        path: the log file. scenario: the run's scenario (its first ROLLING_DRAKE_SCENARIO
            event). scenario_events: how many such events it holds.
        channels: events per channel. wall_span: the first and last event timestamps [us]
            (the logger's clock).
        controls: the accepted experiment_control_t (over the whole log), control_at their
            log positions. segments: the LogSegments in log order (the first the pre_trial
            one). counts: per stream (STREAMS and experiment_control), summed over the
            segments.
    """

    path: Path
    scenario: object
    scenario_events: int
    channels: dict
    wall_span: tuple
    controls: list
    control_at: list
    segments: list
    counts: dict

    @property
    def trials(self) -> list:
        """The segments to replay: the trials', or the pre_trial one when there is none."""
        trials = [s for s in self.segments if s.trial is not None]
        return trials or self.segments[:1]


def _trial_starts(controls, control_at, status_pairs) -> list[tuple]:
    """(start position, START_TRIAL message, clock restarted, the START_TRIAL's position) per
    trial (module docstring)."""
    from rolling_drake.hardware import messages
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_status_t, experiment_control_t

    utimes = []  # (position, utime) of the decodable, valid statuses
    for index, event in status_pairs:
        try:
            utimes.append((index, messages.decode_checked(arm_status_t, event.data).utime))
        except messages.MessageRejected:
            continue
    positions = [p for p, _ in utimes]
    starts = [
        (at, c)
        for at, c in zip(control_at, controls, strict=True)
        if c.command == experiment_control_t.START_TRIAL
    ]
    out = []
    for n, (at, control) in enumerate(starts):
        limit = starts[n + 1][0] if n + 1 < len(starts) else math.inf
        k = bisect.bisect_left(positions, at)
        start, restarted = at, False
        for j in range(k, len(utimes)):
            position, utime = utimes[j]
            if position >= limit:
                break
            if j > 0 and utime < utimes[j - 1][1]:
                start, restarted = position, True
                break
        out.append((start, control, restarted, at))
    return out


def _frames_in_time_order(kept, counts) -> list:
    """Frames are ordered by frame_number; one whose capture time does not increase as well
    cannot be played back in time: counted out of sequence."""
    frames, last = [], -1
    for index, frame in kept:
        if frame.capture_utime > last:
            frames.append((index, frame))
            last = frame.capture_utime
        else:
            counts["out_of_sequence"] += 1
            counts["accepted"] -= 1
    return frames


def load_replay_log(path) -> ReplayLog:
    """Reads and decodes a station log (the module docstring).

    Raises:
        ReplayError: the log cannot be read (read_lcm_log), has no ROLLING_DRAKE_SCENARIO
            event, its scenario does not load or is not a station scenario, or no segment
            holds both a valid arm status and a tracked mocap frame on the scenario's channels.
    """
    from rolling_drake.errors import ScenarioError
    from rolling_drake.hardware.interface import is_tracked
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
        arm_command_t,
        arm_status_t,
        experiment_control_t,
        mocap_frame_t,
        object_truth_t,
    )
    from rolling_drake.scenarios import LoadScenario

    path = Path(path)
    where = f"LOG {path}"
    events = read_lcm_log(path)
    by_channel = collections.defaultdict(list)
    for index, event in enumerate(events):
        by_channel[event.channel].append((index, event))
    scenario_events = by_channel.get(SCENARIO_CHANNEL, [])
    if not scenario_events:
        raise ReplayError(
            f"{where}: no {SCENARIO_CHANNEL} event (the run's scenario; logs of "
            "`rolling-drake hardware-sim --log` and hardware runs start with one)"
        )
    try:
        scenario = LoadScenario(data=scenario_events[0][1].data)
    except ScenarioError as e:
        raise ReplayError(f"{where}: its {SCENARIO_CHANNEL} event: {e}") from None
    if scenario.station is None:
        raise ReplayError(
            f"{where}: its scenario {scenario.name!r} is not a station scenario (replay re-runs "
            "the planar station's estimator)"
        )
    channels = scenario.station.lcm.channels
    control_kept, control_counts = _decode_indexed(
        by_channel.get(channels.experiment_control, []), experiment_control_t
    )
    control_at, controls = [p for p, _ in control_kept], [c for _, c in control_kept]
    status_pairs = by_channel.get(channels.arm_status, [])
    starts = _trial_starts(controls, control_at, status_pairs)
    bounds = [0] + [start for start, _, _, _ in starts] + [len(events)]
    streams = {
        "arm_status": (channels.arm_status, arm_status_t, None),
        "mocap_frame": (channels.mocap_frame, mocap_frame_t, is_tracked),
        "arm_command": (channels.arm_command, arm_command_t, None),
        "truth": (channels.truth, object_truth_t, None),
    }
    segments = []
    for n in range(len(bounds) - 1):
        lo, hi = bounds[n], bounds[n + 1]
        control = starts[n - 1][1] if n else None
        trial = int(control.trial_number) if control is not None else None
        decoded, counts = {}, {}
        for name, (channel, message_type, usable) in streams.items():
            first = lo
            if name == "truth" and trial is not None:
                # The truth names its trial: from the START_TRIAL on (a truth of the new trial
                # can precede the driver's first status), those of this trial's number.
                first = starts[n - 1][3]
                usable = lambda m, t=trial: m.trial_number == t  # noqa: E731
            pairs = [(i, e) for i, e in by_channel.get(channel, []) if first <= i < hi]
            decoded[name], counts[name] = _decode_indexed(pairs, message_type, usable)
        decoded["mocap_frame"] = _frames_in_time_order(
            decoded["mocap_frame"], counts["mocap_frame"]
        )
        segments.append(
            LogSegment(
                trial=trial,
                experiment=control.experiment if control is not None else None,
                seed=int(control.seed) if control is not None else None,
                start=lo,
                end=hi,
                clock_restart=bool(starts[n - 1][2]) if n else False,
                statuses=[m for _, m in decoded["arm_status"]],
                status_at=[i for i, _ in decoded["arm_status"]],
                frames=[m for _, m in decoded["mocap_frame"]],
                frame_at=[i for i, _ in decoded["mocap_frame"]],
                commands=[m for _, m in decoded["arm_command"]],
                command_at=[i for i, _ in decoded["arm_command"]],
                truths=[m for _, m in decoded["truth"]],
                estops=[
                    p
                    for p, c in zip(control_at, controls, strict=True)
                    if lo <= p < hi and c.command == experiment_control_t.ESTOP
                ],
                counts=counts,
            )
        )
    totals = {
        name: {k: sum(s.counts[name][k] for s in segments) for k in STREAM_COUNT_NAMES}
        for name in STREAMS
    }
    totals["experiment_control"] = control_counts
    log = ReplayLog(
        path=path,
        scenario=scenario,
        scenario_events=len(scenario_events),
        channels={name: len(v) for name, v in by_channel.items()},
        wall_span=(events[0].timestamp, events[-1].timestamp),
        controls=controls,
        control_at=control_at,
        segments=segments,
        counts=totals,
    )
    if not any(s.replayable for s in log.trials):
        for name, channel, what in (
            ("arm_status", channels.arm_status, "valid arm_status_t"),
            ("mocap_frame", channels.mocap_frame, "tracked, valid mocap_frame_t"),
        ):
            if not any(
                getattr(s, "statuses" if name == "arm_status" else "frames") for s in log.trials
            ):
                c = totals[name]
                dropped = ", ".join(f"{k} {v}" for k, v in c.items() if k != "received" and v)
                raise ReplayError(
                    f"{where}: no {what} on channel {channel} ({c['received']} event(s)"
                    + (f": {dropped}" if dropped else "")
                    + ")"
                )
        raise ReplayError(f"{where}: no trial holds both an arm status and a tracked frame")
    return log


def make_replay_estimator(scenario):
    """The station's ContactEstimator with the parameters MakePlanarController gives it (the
    scenario's nominal object model, the controller rate)."""
    from rolling_drake.scenarios.builders import make_planar_model
    from rolling_drake.systems.contact_estimator import ContactEstimator

    station = scenario.station
    return ContactEstimator(station, make_planar_model(scenario), rate=station.controller_rate)


def _origin_utime(segment) -> int:
    """The zero-input replay's time origin: the segment's first accepted status's utime [us]."""
    return int(segment.statuses[0].utime)


def _add_sinks(builder, period, ports) -> None:
    from pydrake.systems.primitives import VectorLogSink

    for name, port in ports:
        sink = builder.AddNamedSystem(f"log:{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, sink.get_input_port())


def MakeReplayDiagram(scenario, segment):
    """The zero-input replay diagram: `playback` (systems.MeasurementPlayback of the segment's
    statuses and tracked frames, their times counted from its first status, so the replay
    starts at 0 on any driver clock) -> `estimator` (make_replay_estimator; its
    hand_acceleration_command unconnected: zero), with VectorLogSinks at the controller rate:
    `log:state` (the estimate, 10), `log:quality` (3), `log:arm_state` (the played-back joint
    angles and velocities, 6)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Multiplexer

    from rolling_drake.systems.measurement_playback import MeasurementPlayback

    station = scenario.station
    origin = _origin_utime(segment)
    builder = DiagramBuilder()
    playback = builder.AddNamedSystem(
        "playback",
        MeasurementPlayback(
            [s.utime - origin for s in segment.statuses],
            [s.joint_position for s in segment.statuses],
            [s.joint_velocity for s in segment.statuses],
            [f.capture_utime - origin for f in segment.frames],
            [(f.x_T, f.y_T, f.theta_T) for f in segment.frames],
            encoder_rate=station.encoders.rate,
            camera_rate=station.camera.rate,
            latency=station.camera.latency,
        ),
    )
    estimator = builder.AddNamedSystem("estimator", make_replay_estimator(scenario))
    for source, target in (
        ("position_measured", "position_measured"),
        ("velocity_estimated", "velocity_estimated"),
        ("object_pose", "object_pose"),
        ("capture_time", "capture_time"),
        ("fresh", "camera_fresh"),
    ):
        builder.Connect(playback.GetOutputPort(source), estimator.GetInputPort(target))
    arm_state = builder.AddNamedSystem("arm_state", Multiplexer([3, 3]))
    builder.Connect(playback.GetOutputPort("position_measured"), arm_state.get_input_port(0))
    builder.Connect(playback.GetOutputPort("velocity_estimated"), arm_state.get_input_port(1))
    _add_sinks(
        builder,
        1.0 / station.controller_rate,
        (
            ("state", estimator.GetOutputPort("state")),
            ("quality", estimator.GetOutputPort("quality")),
            ("arm_state", arm_state.get_output_port()),
        ),
    )
    return builder.Build()


def controller_schedule(segment) -> dict:
    """The logged controller's schedule (module docstring): tick utimes [us] (the accepted
    commands whose utime increases), and per tick the index of the latest status and tracked
    frame logged before that command (-1: none) and whether an e-stop was."""
    ticks, status_index, frame_index, estop, commands = [], [], [], [], []
    for at, command in zip(segment.command_at, segment.commands, strict=True):
        if ticks and command.utime <= ticks[-1]:
            continue
        ticks.append(int(command.utime))
        commands.append(command)
        status_index.append(bisect.bisect_left(segment.status_at, at) - 1)
        frame_index.append(bisect.bisect_left(segment.frame_at, at) - 1)
        estop.append(bool(segment.estops) and segment.estops[0] < at)
    return {
        "tick_utime": ticks,
        "status_index": status_index,
        "frame_index": frame_index,
        "estop": estop,
        "commands": commands,
    }


def MakeControllerReplayDiagram(scenario, segment, design):
    """The controller replay diagram: `playback` (systems.ScheduledPlayback on
    controller_schedule(segment), on the driver's clock) -> `controller`
    (MakePlanarController(scenario, design), closed loop), with `torque` (a ZeroOrderHold of
    the controller's arm.torque at the controller period: the command the hardware station's
    sender publishes at a tick) and VectorLogSinks at the controller rate: `log:state`,
    `log:quality`, `log:arm_state`, `log:torque` (3), `log:mode` (3)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Multiplexer, ZeroOrderHold

    from rolling_drake.diagrams import MakePlanarController
    from rolling_drake.systems.measurement_playback import ScheduledPlayback

    station = scenario.station
    period = 1.0 / station.controller_rate
    schedule = controller_schedule(segment)
    builder = DiagramBuilder()
    playback = builder.AddNamedSystem(
        "playback",
        ScheduledPlayback(
            schedule["tick_utime"],
            schedule["status_index"],
            schedule["frame_index"],
            schedule["estop"],
            [s.utime for s in segment.statuses],
            [s.joint_position for s in segment.statuses],
            [s.joint_velocity for s in segment.statuses],
            [s.joint_torque for s in segment.statuses],
            [f.capture_utime for f in segment.frames],
            [(f.x_T, f.y_T, f.theta_T) for f in segment.frames],
            period=period,
            camera_rate=station.camera.rate,
        ),
    )
    controller = builder.AddNamedSystem("controller", MakePlanarController(scenario, design))
    for source, target in (
        ("position_measured", "arm.position_measured"),
        ("velocity_estimated", "arm.velocity_estimated"),
        ("torque_measured", "arm.torque_measured"),
        ("status_time", "arm.status_time"),
        ("estop", "operator.estop"),
        ("object_pose", "camera.object_pose"),
        ("capture_time", "camera.capture_time"),
        ("fresh", "camera.fresh"),
    ):
        builder.Connect(playback.GetOutputPort(source), controller.GetInputPort(target))
    torque = builder.AddNamedSystem("torque", ZeroOrderHold(period, 3))
    builder.Connect(controller.GetOutputPort("arm.torque"), torque.get_input_port())
    arm_state = builder.AddNamedSystem("arm_state", Multiplexer([3, 3]))
    builder.Connect(playback.GetOutputPort("position_measured"), arm_state.get_input_port(0))
    builder.Connect(playback.GetOutputPort("velocity_estimated"), arm_state.get_input_port(1))
    _add_sinks(
        builder,
        period,
        (
            ("state", controller.GetOutputPort("controller.state_estimate")),
            ("quality", controller.GetOutputPort("controller.estimate_quality")),
            ("arm_state", arm_state.get_output_port()),
            ("torque", torque.get_output_port()),
            ("mode", controller.GetOutputPort("controller.mode")),
        ),
    )
    return builder.Build(), schedule


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"mean": math.nan, "std": math.nan, "rms": math.nan, "max_abs": math.nan}
    return {
        "mean": float(np.mean(v)),
        "std": float(np.std(v)),
        "rms": float(np.sqrt(np.mean(v * v))),
        "max_abs": float(np.max(np.abs(v))),
    }


def _code_names(message_type, prefix: str) -> dict:
    """{code: name} of a message type's constants PREFIX_NAME (e.g. STATE_RUNNING -> running)."""
    return {
        getattr(message_type, k): k[len(prefix) :].lower()
        for k in vars(message_type)
        if k.startswith(prefix)
    }


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


# The estimate-vs-truth errors: (name, the estimate's state index or None for the world
# angle, the truth's field).
TRUTH_ERRORS = (
    ("s_o_rad", 3, "s_o"),
    ("u_h_m", 4, "u_h"),
    ("ds_o_rad_s", 8, "ds_o"),
    ("du_h_m_s", 9, "du_h"),
    ("world_angle_rad", None, "theta_T"),
)


def truth_errors(t, estimate, estimate_angle, valid, truth_t, truths) -> tuple:
    """Estimate minus truth at the truth's times inside [t[0], t[-1]] where the estimator's
    sample at or before is valid (quality[1] == 1): (compared (M,) bool over the truths,
    errors (K, 5) in TRUTH_ERRORS order: s_o [rad], u_h [m], their rates, the world angle
    [rad] (-theta_T), wrapped). The estimate is interpolated linearly between its samples (on
    a sample time: that sample)."""
    truth_t = np.asarray(truth_t, dtype=float)
    compared = np.zeros(truth_t.size, dtype=bool)
    if t.size:
        before = np.searchsorted(t, truth_t + 1e-9, side="right") - 1
        inside = (before >= 0) & (truth_t <= t[-1] + 1e-9) & (truth_t >= t[0] - 1e-9)
        compared[inside] = np.asarray(valid)[before[inside]] == 1.0
    at = truth_t[compared]
    kept = [m for m, c in zip(truths, compared, strict=True) if c]
    columns = []
    for _, index, field in TRUTH_ERRORS:
        mine = estimate_angle if index is None else estimate[:, index]
        theirs = np.array([getattr(m, field) for m in kept], dtype=float)
        if index is None:
            theirs = -theirs
        error = (np.interp(at, t, mine) if t.size else np.zeros(0)) - theirs
        columns.append(_wrap(error) if index is None else error)
    return compared, np.column_stack(columns).reshape(-1, len(TRUTH_ERRORS))


@dc.dataclass
class TrialReplay:
    """One segment replayed: the estimate over time, its residuals against the camera and its
    errors against the truth, and (replayed controller) the replayed commands.

    Attributes:
        segment: the LogSegment. estimator_input: ZERO_INPUT or REPLAYED_CONTROLLER;
            input_reason: why (for zero: why the controller was not re-run).
        origin_utime: the time origin [us] (zero input: the first status; replayed
            controller: 0, the driver's clock as the controller ran on it).
        t: (N,) sample times [s] (driver clock, from origin_utime); estimate: (N, 10) the
            estimated planar state in {s}; quality: (N, 3) the estimator's quality output;
            arm_state: (N, 6) the played-back joint angles and velocities.
        estimate_pose_T: (N, 3) the estimated object pose (x_T, y_T, theta_T);
            estimate_angle: (N,) the estimated world angle about y_s [rad].
        frame_t: (M,) capture times of the tracked frames [s]; frame_pose: (M, 3) their poses.
        compared: (M,) bool, the frames inside the replayed span with a valid estimate at
            their capture time; residual: (K, 3) estimate (interpolated between samples)
            minus camera (x_T, y_T [m], theta_T [rad], wrapped) at those K frames.
        truth_t: (L,) the truth's times [s]; truth_compared: (L,) bool; truth_error: (J, 5)
            truth_errors at the compared ones.
        command_t: (C,) the logged MODE_TORQUE commands' utimes [s]; command_logged,
            command_replayed: (C, 3) [N m] (replayed controller only, else empty).
        interrupted: Ctrl-C stopped this segment's replay. stopped: why a system of the
            replay raised (a RollingDrakeError, e.g. the controller refusing its input) and
            when, the replay up to there kept; None when it ran to the end.
    """

    segment: LogSegment
    estimator_input: str
    input_reason: str
    origin_utime: int
    t: np.ndarray
    estimate: np.ndarray
    quality: np.ndarray
    arm_state: np.ndarray
    estimate_pose_T: np.ndarray
    estimate_angle: np.ndarray
    frame_t: np.ndarray
    frame_pose: np.ndarray
    compared: np.ndarray
    residual: np.ndarray
    truth_t: np.ndarray
    truth_compared: np.ndarray
    truth_error: np.ndarray
    command_t: np.ndarray
    command_logged: np.ndarray
    command_replayed: np.ndarray
    hold_commands: int
    interrupted: bool
    stopped: str | None = None

    @property
    def frames_fused(self) -> int:
        """Frames the estimator fused (distinct capture times behind its quality output)."""
        age = self.quality[:, 0] if self.quality.size else np.zeros(0)
        finite = np.isfinite(age)
        return int(np.unique(np.round((self.t[finite] - age[finite]) * 1e6)).size)

    @property
    def suffix(self) -> str:
        """The file-name suffix of this trial's plots ("" without a trial number)."""
        return "" if self.segment.trial is None else f"_trial{self.segment.trial}"

    def residual_stats(self) -> dict:
        r = self.residual
        return {
            "frames": int(r.shape[0]),
            "x_T_m": _stats(r[:, 0]),
            "y_T_m": _stats(r[:, 1]),
            "theta_T_rad": _stats(r[:, 2]),
            "position_rms_m": float(np.sqrt(np.mean(r[:, 0] ** 2 + r[:, 1] ** 2)))
            if r.shape[0]
            else math.nan,
        }

    def truth(self, channel: str) -> dict:
        n = len(self.segment.truths)
        if not n:
            return {
                "available": False,
                "reason": f"no valid object_truth_t of this trial on {channel} (real hardware "
                "has no truth)",
            }
        e = self.truth_error
        return {
            "available": True,
            "messages": n,
            "compared": int(e.shape[0]),
            "definition": "the estimate (interpolated between samples) minus the truth at every "
            "truth message inside the replayed span with a valid estimate; world angle = "
            "-theta_T, wrapped",
            "errors": {name: _stats(e[:, k]) for k, (name, _, _) in enumerate(TRUTH_ERRORS)},
        }

    def command_comparison(self) -> dict:
        if self.estimator_input != REPLAYED_CONTROLLER:
            return {"compared": 0, "reason": self.input_reason}
        d = self.command_replayed - self.command_logged
        finite = np.all(np.isfinite(d), axis=1)
        return {
            "compared": int(self.command_t.size),
            "hold_commands_not_compared": self.hold_commands,
            "replayed_not_finite": int(np.count_nonzero(~finite)),
            "max_abs_difference_Nm": float(np.max(np.abs(d[finite]))) if finite.any() else math.nan,
            "rms_difference_Nm": float(np.sqrt(np.mean(d[finite] ** 2)))
            if finite.any()
            else math.nan,
            "max_abs_logged_Nm": float(np.max(np.abs(self.command_logged)))
            if self.command_t.size
            else math.nan,
            "schedule": "one tick per logged command (its utime); each tick holds the latest "
            "status and tracked frame logged before that command",
        }

    def driver(self) -> dict:
        """What the driver reported: statuses per driver_state and per reason, and the time
        [s] of the first status in each state (arm_status_t's codes, by name)."""
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_status_t

        states, reasons = _code_names(arm_status_t, "STATE_"), _code_names(arm_status_t, "REASON_")
        by_state, by_reason, first = collections.Counter(), collections.Counter(), {}
        for s in self.segment.statuses:
            state = states[s.driver_state]
            by_state[state] += 1
            by_reason[reasons[s.reason]] += 1
            first.setdefault(state, s.utime / 1e6)
        last = self.segment.statuses[-1]
        return {
            "statuses_by_state": dict(by_state),
            "statuses_by_reason": dict(by_reason),
            "first_status_s_by_state": first,
            "final": {"state": states[last.driver_state], "reason": reasons[last.reason]},
            "last_command_sequence": int(last.last_command_sequence),
            "commands_rejected": int(last.commands_rejected),
        }

    def to_json_dict(self, scenario) -> dict:
        seg, statuses, frames = self.segment, self.segment.statuses, self.segment.frames
        valid = self.quality[:, 1] if self.quality.size else np.zeros(0)
        return {
            "trial": seg.trial,
            "experiment": seg.experiment,
            "seed": seg.seed,
            "status": "interrupted"
            if self.interrupted
            else ("stopped" if self.stopped else "replayed"),
            "stopped": self.stopped,
            "log_positions": [seg.start, seg.end],
            "clock_restart": seg.clock_restart,
            "messages": seg.counts,
            "time_span": {
                "status_first_s": statuses[0].utime / 1e6,
                "status_last_s": statuses[-1].utime / 1e6,
                "frame_first_s": frames[0].capture_utime / 1e6,
                "frame_last_s": frames[-1].capture_utime / 1e6,
                "driver_duration_s": (statuses[-1].utime - statuses[0].utime) / 1e6,
            },
            "replayed": {
                "clock_origin_s": self.origin_utime / 1e6,
                "start_s": float(self.t[0]) if self.t.size else math.nan,
                "end_s": float(self.t[-1]) if self.t.size else math.nan,
                "samples": int(self.t.size),
                "frames_fused": self.frames_fused,
                "valid_fraction": float(np.mean(valid)) if valid.size else math.nan,
            },
            "estimator_input": self.estimator_input,
            "estimator": {
                "system": "MakePlanarController (estimator and controller)"
                if self.estimator_input == REPLAYED_CONTROLLER
                else "ContactEstimator (MakePlanarController's parameters)",
                "rate_hz": scenario.station.controller_rate,
                "hand_acceleration_command": "the replayed controller's"
                if self.estimator_input == REPLAYED_CONTROLLER
                else "zero",
                "reason": self.input_reason,
            },
            "residual_estimate_minus_camera": {
                **self.residual_stats(),
                "frames_not_compared": int(self.compared.size - np.count_nonzero(self.compared)),
                "definition": "the estimate as output at the frame's capture time "
                "(interpolated between samples) minus the camera's pose, at every tracked frame "
                "inside the replayed span with a valid estimate",
            },
            "truth": self.truth(scenario.station.lcm.channels.truth),
            "commands_replayed_minus_logged": self.command_comparison(),
            "driver": self.driver(),
        }

    def fused_only(self, values) -> np.ndarray:
        """values with NaN before the estimator fused its first frame (the prior)."""
        values = np.array(values, dtype=float)
        values[~np.isfinite(self.quality[:, 0])] = np.nan
        return values

    def camera_angle(self) -> np.ndarray:
        """The camera's world angle (-theta_T), unwrapped and on the estimate's branch."""
        angle = np.unwrap(-self.frame_pose[:, 2])
        if self.t.size and angle.size:
            i = np.clip(np.searchsorted(self.t, self.frame_t[0]), 0, self.t.size - 1)
            angle += 2 * np.pi * np.round((self.estimate_angle[i] - angle[0]) / (2 * np.pi))
        return angle

    def truth_angle(self) -> np.ndarray:
        """The truth's world angle (-theta_T), unwrapped and on the estimate's branch."""
        angle = np.unwrap([-m.theta_T for m in self.segment.truths])
        if self.t.size and angle.size:
            i = np.clip(np.searchsorted(self.t, self.truth_t[0]), 0, self.t.size - 1)
            angle += 2 * np.pi * np.round((self.estimate_angle[i] - angle[0]) / (2 * np.pi))
        return angle


@dc.dataclass
class ReplayResult(WorkflowResult):
    """A replayed log: per trial (log.trials, or the one asked for) a TrialReplay.

    Attributes:
        log: the ReplayLog. trials: the TrialReplays. skipped: [{trial, reason}] of the
            segments not replayed. interrupted: Ctrl-C stopped the replay (what ran is kept).
        wall_time_s: the replay's wall time [s].
    """

    log: ReplayLog
    trials: list
    skipped: list
    interrupted: bool
    wall_time_s: float
    command: str = "replay"

    @property
    def scenario(self):
        return self.log.scenario

    @property
    def status(self) -> str:
        return "interrupted" if self.interrupted else "replayed"

    @property
    def success(self) -> bool:
        return not self.interrupted

    def controls(self) -> list[dict]:
        """The accepted experiment_control_t messages: utime [s] (sender's clock), command by
        name, trial number, seed, experiment and log position."""
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import experiment_control_t

        names = {
            experiment_control_t.START_TRIAL: "start_trial",
            experiment_control_t.STOP: "stop",
            experiment_control_t.ESTOP: "estop",
        }
        return [
            {
                "utime_s": c.utime / 1e6,
                "command": names[c.command],
                "trial_number": int(c.trial_number),
                "seed": int(c.seed),
                "experiment": c.experiment,
                "log_position": int(at),
            }
            for at, c in zip(self.log.control_at, self.log.controls, strict=True)
        ]

    def to_json_dict(self) -> dict:
        log = self.log
        known = {SCENARIO_CHANNEL, *dc.asdict(self.scenario.station.lcm.channels).values()}
        pre = log.segments[0]
        return {
            "command": self.command,
            "log": str(log.path),
            "scenario": self.scenario.name,
            "status": self.status,
            "events": int(sum(log.channels.values())),
            "channels": dict(log.channels),
            "other_channels": {k: v for k, v in log.channels.items() if k not in known},
            "scenario_events": log.scenario_events,
            "messages": log.counts,
            "log_wall_duration_s": (log.wall_span[1] - log.wall_span[0]) / 1e6,
            "experiment_control": self.controls(),
            "pre_trial": {
                "replayed": pre.trial is None and any(r.segment is pre for r in self.trials),
                "log_positions": [pre.start, pre.end],
                "messages": pre.counts,
            },
            "trials": [r.to_json_dict(self.scenario) for r in self.trials],
            "skipped": list(self.skipped),
            "wall_time_s": self.wall_time_s,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization.replay_plots import (
            SaveReplayAngleFigure,
            SaveReplayCommandFigure,
            SaveReplayResidualFigure,
            SaveReplayTruthErrorFigure,
        )
        from rolling_drake.visualization.station_animation import ExportStationAnimation
        from rolling_drake.visualization.station_plots import SaveStationFilmstrip

        name = self.log.path.name
        writer.add("scenario.yaml", lambda p: DumpScenario(self.scenario, p))
        status = {"written": False, "reason": "fewer than two samples replayed"}
        for r in self.trials:
            sfx = r.suffix
            what = f"replay of {name}" + (f" {r.segment.name}" if sfx else "")
            writer.add(
                f"replay{sfx}.npz",
                lambda p, r=r: np.savez(
                    p,
                    t=r.t,
                    estimate=r.estimate,
                    quality=r.quality,
                    arm_state=r.arm_state,
                    estimate_pose_T=r.estimate_pose_T,
                    frame_t=r.frame_t,
                    frame_pose=r.frame_pose,
                    compared=r.compared,
                    residual=r.residual,
                    truth_t=r.truth_t,
                    truth_compared=r.truth_compared,
                    truth_error=r.truth_error,
                    command_t=r.command_t,
                    command_logged=r.command_logged,
                    command_replayed=r.command_replayed,
                ),
            )
            if r.t.size < 2:
                continue
            truth = (r.truth_t, r.truth_angle()) if r.segment.truths else None
            writer.add(
                f"world_angle{sfx}.png",
                lambda p, r=r, truth=truth, what=what: SaveReplayAngleFigure(
                    p,
                    (r.t, r.fused_only(r.estimate_angle)),
                    (r.frame_t, r.camera_angle()),
                    truth=truth,
                    title=f"{what}: object world angle ({r.estimator_input} input)",
                ),
            )
            writer.add(
                f"residual{sfx}.png",
                lambda p, r=r, what=what: SaveReplayResidualFigure(
                    p, r.frame_t[r.compared], r.residual, title=f"{what}: estimate - camera"
                ),
            )
            if r.truth_error.shape[0]:
                writer.add(
                    f"truth_error{sfx}.png",
                    lambda p, r=r, what=what: SaveReplayTruthErrorFigure(
                        p,
                        r.truth_t[r.truth_compared],
                        r.truth_error,
                        title=f"{what}: estimate - truth",
                    ),
                )
            if r.command_t.size:
                writer.add(
                    f"commands{sfx}.png",
                    lambda p, r=r, what=what: SaveReplayCommandFigure(
                        p,
                        r.command_t,
                        r.command_logged,
                        r.command_replayed,
                        title=f"{what}: joint torques, logged and replayed",
                    ),
                )
            writer.add(
                f"filmstrip{sfx}.png",
                lambda p, r=r: SaveStationFilmstrip(
                    p, self.scenario, r.t, r.arm_state, r.estimate, FILMSTRIP_PERIOD
                ),
            )
            if r is self.trials[0]:  # the animation of the first trial replayed
                status = ExportAnimation(
                    writer,
                    animation,
                    lambda p, r=r: ExportStationAnimation(
                        p, self.scenario, r.t, r.arm_state, r.estimate
                    ),
                )
        return {"animation": status}

    def summary(self) -> str:
        parts = []
        for r in self.trials:
            c = r.segment.counts
            dropped = {
                k: sum(v for n, v in c[k].items() if n not in ("received", "accepted", "unusable"))
                for k in ("arm_status", "mocap_frame")
            }
            res = r.residual_stats()
            span = f"{r.t[-1] - r.t[0]:.3f} s" if r.t.size else "nothing"
            line = (
                f"{r.segment.name}: {span} replayed ({r.estimator_input} input) from "
                f"{len(r.segment.statuses)} statuses and {len(r.segment.frames)} tracked frames "
                f"(dropped {dropped['arm_status']} statuses, {dropped['mocap_frame']} frames as "
                f"corrupt, invalid or out of sequence); estimate - camera over {res['frames']} "
                f"frames: position rms {1e3 * res['position_rms_m']:.3f} mm, angle rms "
                f"{1e3 * res['theta_T_rad']['rms']:.3f} mrad"
            )
            if r.truth_error.shape[0]:
                e = r.truth_error[:, -1]
                line += f"; vs truth angle rms {1e3 * _stats(e)['rms']:.3f} mrad"
            if r.command_t.size:
                line += (
                    "; commands replayed - logged max "
                    f"{r.command_comparison()['max_abs_difference_Nm']:.3g} N m"
                )
            parts.append(line)
        return f"replay {self.log.path.name}: {self.status}: " + "; ".join(parts)


def replay(
    log, *, design=None, trial: int | None = None, progress: Progress = None
) -> ReplayResult:
    """Re-runs the station's estimator, or its controller, on a log (the module docstring).

    Args:
        log: the log's path, or a ReplayLog from load_replay_log.
        design: callable(experiment name, scenario) -> the controller design the run used
            (e.g. rolling_drake.experiments.experiment_spec(name).design(scenario)), raising a
            RollingDrakeError for an unknown experiment; None: every trial gets zero input.
        trial: replay only the trial of this number (None: every trial).
        progress: gets a line every half second of replayed time.

    Returns:
        The ReplayResult; status `replayed`, or `interrupted` when Ctrl-C stopped it (the
        replay up to then is kept).

    Raises:
        ReplayError: a log that cannot be replayed (load_replay_log), or no trial `trial` in it.
    """
    log = log if isinstance(log, ReplayLog) else load_replay_log(log)
    start = time.perf_counter()
    chosen = select_trials(log, trial)
    designs: dict = {}
    results, skipped, interrupted = [], [], False
    for segment in chosen:
        if not segment.replayable:
            skipped.append(
                {
                    "trial": segment.trial,
                    "reason": f"{len(segment.statuses)} valid statuses, "
                    f"{len(segment.frames)} tracked frames",
                }
            )
            continue
        if interrupted:
            skipped.append({"trial": segment.trial, "reason": "interrupted"})
            continue
        chosen_design, reason = _design_for(log.scenario, segment, design, designs)
        r = _replay_segment(log.scenario, segment, chosen_design, reason, progress)
        results.append(r)
        interrupted = r.interrupted
    return ReplayResult(
        log=log,
        trials=results,
        skipped=skipped,
        interrupted=interrupted,
        wall_time_s=time.perf_counter() - start,
    )


def select_trials(log: ReplayLog, trial: int | None) -> list:
    """The segments replay replays: log.trials, or the one of number `trial`.

    Raises:
        ReplayError: the log has no trial `trial`.
    """
    if trial is None:
        return log.trials
    chosen = [s for s in log.trials if s.trial == trial]
    if not chosen:
        known = [str(s.trial) for s in log.trials if s.trial is not None]
        raise ReplayError(
            f"LOG {log.path}: --trial: no trial {trial} in it (trials: "
            f"{', '.join(known) or 'none'})"
        )
    return chosen


def _design_for(scenario, segment, design, cache) -> tuple:
    """(the design to re-run the controller with or None, why)."""
    if segment.trial is None:
        return None, "no START_TRIAL before these events: the experiment is unknown"
    if not segment.commands:
        return None, "no valid arm command logged in this trial"
    if design is None:
        return None, "no design given (replay's `design` argument)"
    name = segment.experiment
    if name not in cache:
        try:
            cache[name] = (design(name, scenario), None)
        except RollingDrakeError as e:
            cache[name] = (None, f"experiment {name!r}: {e}")
    made, error = cache[name]
    if made is None:
        return None, error
    return made, f"experiment {name!r} trial {segment.trial}: its design, re-run on the log"


def _replay_segment(scenario, segment, design, reason, progress) -> TrialReplay:
    from pydrake.systems.analysis import Simulator

    period = 1.0 / scenario.station.controller_rate
    if design is not None:
        diagram, schedule = MakeControllerReplayDiagram(scenario, segment, design)
        origin, t0 = 0, schedule["tick_utime"][0] / 1e6
        end = schedule["tick_utime"][-1] / 1e6 + 1.5 * period  # the last command's sample
    else:
        diagram, schedule = MakeReplayDiagram(scenario, segment), None
        origin, t0 = _origin_utime(segment), 0.0
        end = (segment.statuses[-1].utime - origin) / 1e6
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    context.SetTime(t0)
    interrupted, stopped = False, None
    try:
        simulator.Initialize()
        next_progress = t0 + _PROGRESS_PERIOD
        while context.get_time() < end:
            simulator.AdvanceTo(min(end, context.get_time() + _CHUNK))
            if progress is not None and context.get_time() >= next_progress - 1e-9:
                progress(f"replay {segment.name}: {context.get_time():.1f} of {end:.1f} s")
                next_progress += _PROGRESS_PERIOD
    except KeyboardInterrupt:
        interrupted = True
    except RollingDrakeError as e:  # e.g. the controller refusing a non-finite input
        stopped = f"at t = {context.get_time():.3f} s: {type(e).__name__}: {e}"
    result = _trial_result(
        scenario, segment, diagram, context, schedule, origin, reason, interrupted
    )
    result.stopped = stopped
    return result


def _trial_result(scenario, segment, diagram, context, schedule, origin, reason, interrupted):
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_command_t
    from rolling_drake.scenarios.builders import make_planar_model
    from rolling_drake.systems.contact_estimator import hand_state_from_joints

    def read(name):
        data = diagram.GetSubsystemByName(f"log:{name}").FindLog(context)
        return data.sample_times().copy(), data.data().T.copy()

    t, estimate = read("state")
    quality, arm_state = read("quality")[1], read("arm_state")[1]
    station = scenario.station
    model = make_planar_model(scenario)
    (_, home_x, home_y), _ = hand_state_from_joints(
        station.arm.link_lengths, (0.0, 0.0), station.arm.home_positions, (0.0, 0.0, 0.0)
    )
    planar = np.array([model.object_pose_planar(x) for x in estimate]).reshape(-1, 3)
    pose_T = np.column_stack([planar[:, 0] + home_x, planar[:, 1] + home_y, -planar[:, 2]])
    frame_t = np.array([(f.capture_utime - origin) / 1e6 for f in segment.frames])
    frame_pose = np.array([(f.x_T, f.y_T, f.theta_T) for f in segment.frames]).reshape(-1, 3)
    compared = np.zeros(frame_t.size, dtype=bool)
    if t.size:
        # The estimate at a capture time: interpolated between the samples around it, valid
        # when the estimator reported a valid estimate at the sample at or before it.
        before = np.searchsorted(t, frame_t, side="right") - 1
        inside = (before >= 0) & (frame_t <= t[-1])
        compared[inside] = quality[before[inside], 1] == 1.0
    at = frame_t[compared]
    residual = np.column_stack([np.interp(at, t, pose_T[:, j]) for j in range(3)]).reshape(-1, 3)
    residual -= frame_pose[compared]
    residual[:, 2] = _wrap(residual[:, 2])
    truth_t = np.array([(m.utime - origin) / 1e6 for m in segment.truths])
    valid = quality[:, 1] if quality.size else np.zeros(0)
    truth_compared, truth_error = truth_errors(
        t, estimate, planar[:, 2], valid, truth_t, segment.truths
    )
    command_t, logged, replayed, holds = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), 0
    if schedule is not None:
        t_torque, torque = read("torque")
        # A sink publishes at a tick before that tick's updates: the torque the hold sampled
        # at tick t (the command sent at t) is logged at the next tick.
        sample = {round(x * 1e6): k for k, x in enumerate(t_torque)}
        step = round(1e6 / scenario.station.controller_rate)
        rows = []
        for command in schedule["commands"]:
            k = sample.get(int(command.utime) + step)
            if command.mode != arm_command_t.MODE_TORQUE:
                holds += 1
            elif k is not None:
                rows.append((command.utime / 1e6, command.joint_torque, torque[k]))
        if rows:
            command_t = np.array([r[0] for r in rows])
            logged = np.array([r[1] for r in rows], dtype=float)
            replayed = np.array([r[2] for r in rows], dtype=float)
    return TrialReplay(
        segment=segment,
        estimator_input=REPLAYED_CONTROLLER if schedule is not None else ZERO_INPUT,
        input_reason=reason,
        origin_utime=origin,
        t=t,
        estimate=estimate,
        quality=quality,
        arm_state=arm_state,
        estimate_pose_T=pose_T,
        estimate_angle=planar[:, 2],
        frame_t=frame_t,
        frame_pose=frame_pose,
        compared=compared,
        residual=residual,
        truth_t=truth_t,
        truth_compared=truth_compared,
        truth_error=truth_error,
        command_t=command_t,
        command_logged=logged,
        command_replayed=replayed,
        hold_commands=holds,
        interrupted=interrupted,
    )
