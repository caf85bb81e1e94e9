"""`replay`: re-run the station's contact estimator on the LCM log of a hardware run (RD-9 item
6; the thesis's workflow: a time-stamped data log to plot and re-simulate).

    from rolling_drake.workflows.replay import replay
    result = replay("run.lcmlog")          # written by `rolling-drake hardware-sim --log`
    result.write("out/")                   # result.json, world_angle.png, residual.png, ...

The log (LCM's event-log format, as lcm-logger and hardware_sim.LcmLogWriter write it) is read
strictly: a file that is not an LCM log, or whose last event is cut short, is refused
(ReplayError), never half-read. Its first ROLLING_DRAKE_SCENARIO event is the run's scenario
(UTF-8 YAML), which gives the channels, the sensors' rates and the estimator's parameters. Arm
statuses and mocap frames are decoded with the receivers' checks (hardware.messages:
decode_checked, then a strictly increasing order key): corrupt, invalid and out-of-sequence
events are counted by reason and skipped, never raised; untracked frames are counted
`unusable`.

The estimator is the station's own (systems.ContactEstimator with MakePlanarController's
parameters), fed by systems.MeasurementPlayback: the logged statuses and frames at their logged
driver times, on the simulated station's sampling schedule, from the first status to the last.
Its hand_acceleration_command input is zero (the log holds joint torques, not the controller's
hand acceleration): on a log of a controlled run the replayed estimate predicts without the
command, and so differs from the estimate the controller used.
"""

from __future__ import annotations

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
TRUTH_CHANNEL = "TRUTH"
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
    from rolling_drake.hardware import messages

    counts = dict.fromkeys(STREAM_COUNT_NAMES, 0)
    kept, last_key = [], None
    for event in events:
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
            kept.append(message)
        else:
            counts["unusable"] += 1
    return kept, counts


@dc.dataclass
class ReplayLog:
    """A station log, read and decoded (load_replay_log).

    Attributes:
        path: the log file. scenario: the run's scenario (its first ROLLING_DRAKE_SCENARIO
            event). scenario_events: how many such events it holds.
        channels: events per channel. wall_span: the first and last event timestamps [us]
            (the logger's clock).
        statuses: the accepted arm_status_t, in order. frames: the accepted, tracked
            mocap_frame_t, in order (a frame whose capture_utime does not increase is counted
            out_of_sequence). controls: the accepted experiment_control_t.
        counts: per stream (arm_status, mocap_frame, arm_command, experiment_control) the
            STREAM_COUNT_NAMES counts.
    """

    path: Path
    scenario: object
    scenario_events: int
    channels: dict
    wall_span: tuple
    statuses: list
    frames: list
    controls: list
    counts: dict

    @property
    def origin_utime(self) -> int:
        """The replay's time origin: the first accepted status's utime [us]."""
        return int(self.statuses[0].utime)


def load_replay_log(path) -> ReplayLog:
    """Reads and decodes a station log (the module docstring).

    Raises:
        ReplayError: the log cannot be read (read_lcm_log), has no ROLLING_DRAKE_SCENARIO
            event, its scenario does not load or is not a station scenario, or it holds no
            valid arm status or no tracked mocap frame on the scenario's channels.
    """
    from rolling_drake.errors import ScenarioError
    from rolling_drake.hardware.interface import is_tracked
    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
        arm_command_t,
        arm_status_t,
        experiment_control_t,
        mocap_frame_t,
    )
    from rolling_drake.scenarios import LoadScenario

    path = Path(path)
    where = f"LOG {path}"
    events = read_lcm_log(path)
    by_channel = collections.defaultdict(list)
    for event in events:
        by_channel[event.channel].append(event)
    scenario_events = by_channel.get(SCENARIO_CHANNEL, [])
    if not scenario_events:
        raise ReplayError(
            f"{where}: no {SCENARIO_CHANNEL} event (the run's scenario; logs of "
            "`rolling-drake hardware-sim --log` and hardware runs start with one)"
        )
    try:
        scenario = LoadScenario(data=scenario_events[0].data)
    except ScenarioError as e:
        raise ReplayError(f"{where}: its {SCENARIO_CHANNEL} event: {e}") from None
    if scenario.station is None:
        raise ReplayError(
            f"{where}: its scenario {scenario.name!r} is not a station scenario (replay re-runs "
            "the planar station's estimator)"
        )
    channels = scenario.station.lcm.channels
    streams = {
        "arm_status": (channels.arm_status, arm_status_t, None),
        "mocap_frame": (channels.mocap_frame, mocap_frame_t, is_tracked),
        "arm_command": (channels.arm_command, arm_command_t, None),
        "experiment_control": (channels.experiment_control, experiment_control_t, None),
    }
    decoded, counts = {}, {}
    for name, (channel, message_type, usable) in streams.items():
        decoded[name], counts[name] = decode_stream(
            by_channel.get(channel, []), message_type, usable=usable
        )
    # Frames are ordered by frame_number; one whose capture time does not increase as well
    # cannot be played back in time: counted out of sequence.
    frames, last = [], -1
    for frame in decoded["mocap_frame"]:
        if frame.capture_utime > last:
            frames.append(frame)
            last = frame.capture_utime
        else:
            counts["mocap_frame"]["out_of_sequence"] += 1
            counts["mocap_frame"]["accepted"] -= 1
    decoded["mocap_frame"] = frames
    for name, channel, what in (
        ("arm_status", channels.arm_status, "valid arm_status_t"),
        ("mocap_frame", channels.mocap_frame, "tracked, valid mocap_frame_t"),
    ):
        if not decoded[name]:
            c = counts[name]
            dropped = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("received",) and v)
            raise ReplayError(
                f"{where}: no {what} on channel {channel} ({c['received']} event(s)"
                + (f": {dropped}" if dropped else "")
                + ")"
            )
    return ReplayLog(
        path=path,
        scenario=scenario,
        scenario_events=len(scenario_events),
        channels={name: len(v) for name, v in by_channel.items()},
        wall_span=(events[0].timestamp, events[-1].timestamp),
        statuses=decoded["arm_status"],
        frames=decoded["mocap_frame"],
        controls=decoded["experiment_control"],
        counts=counts,
    )


def make_replay_estimator(scenario):
    """The station's ContactEstimator with the parameters MakePlanarController gives it (the
    scenario's nominal object model, the controller rate)."""
    from rolling_drake.scenarios.builders import make_planar_model
    from rolling_drake.systems.contact_estimator import ContactEstimator

    station = scenario.station
    return ContactEstimator(station, make_planar_model(scenario), rate=station.controller_rate)


def MakeReplayDiagram(log: ReplayLog):
    """The replay diagram: `playback` (systems.MeasurementPlayback of the log's statuses and
    tracked frames, their times counted from log.origin_utime, so the replay starts at 0 on any
    driver clock) -> `estimator` (make_replay_estimator), with VectorLogSinks at the
    controller rate: `log:state` (the estimate, 10), `log:quality` (3), `log:arm_state` (the
    played-back joint angles and velocities, 6)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Multiplexer, VectorLogSink

    from rolling_drake.systems.measurement_playback import MeasurementPlayback

    station = log.scenario.station
    origin = log.origin_utime
    builder = DiagramBuilder()
    playback = builder.AddNamedSystem(
        "playback",
        MeasurementPlayback(
            [s.utime - origin for s in log.statuses],
            [s.joint_position for s in log.statuses],
            [s.joint_velocity for s in log.statuses],
            [f.capture_utime - origin for f in log.frames],
            [(f.x_T, f.y_T, f.theta_T) for f in log.frames],
            encoder_rate=station.encoders.rate,
            camera_rate=station.camera.rate,
            latency=station.camera.latency,
        ),
    )
    estimator = builder.AddNamedSystem("estimator", make_replay_estimator(log.scenario))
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
    period = 1.0 / station.controller_rate
    for name, port in (
        ("state", estimator.GetOutputPort("state")),
        ("quality", estimator.GetOutputPort("quality")),
        ("arm_state", arm_state.get_output_port()),
    ):
        sink = builder.AddNamedSystem(f"log:{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, sink.get_input_port())
    diagram = builder.Build()
    diagram.set_name("planar_replay")
    return diagram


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


@dc.dataclass
class ReplayResult(WorkflowResult):
    """A replayed log: the estimate over time, its residuals against the camera, the counts.

    Attributes:
        log: the ReplayLog. interrupted: Ctrl-C stopped the replay (what ran is kept).
        t: (N,) sample times [s] (driver clock, from log.origin_utime); estimate: (N, 10)
            the estimated planar state in {s}; quality: (N, 3) the estimator's quality
            output; arm_state: (N, 6) the played-back joint angles and velocities.
        estimate_pose_T: (N, 3) the estimated object pose (x_T, y_T, theta_T);
            estimate_angle: (N,) the estimated world angle about y_s [rad].
        frame_t: (M,) capture times of the tracked frames [s] (from log.origin_utime);
            frame_pose: (M, 3) their poses.
        compared: (M,) bool, the frames inside the replayed span with a valid estimate at
            their capture time; residual: (K, 3) estimate (interpolated between samples)
            minus camera (x_T, y_T [m], theta_T [rad], wrapped) at those K frames.
        wall_time_s: the replay's wall time [s].
    """

    log: ReplayLog
    interrupted: bool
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

    @property
    def frames_fused(self) -> int:
        """Frames the estimator fused (distinct capture times behind its quality output)."""
        age = self.quality[:, 0] if self.quality.size else np.zeros(0)
        finite = np.isfinite(age)
        return int(np.unique(np.round((self.t[finite] - age[finite]) * 1e6)).size)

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

    def truth(self) -> dict:
        n = self.log.channels.get(TRUTH_CHANNEL, 0)
        reason = (
            f"the log has {n} {TRUTH_CHANNEL} event(s), but this version defines no truth "
            "message to decode them"
            if n
            else f"no {TRUTH_CHANNEL} channel in the log (real hardware has no truth)"
        )
        return {"available": False, "reason": reason}

    def driver(self) -> dict:
        """What the driver reported: statuses per driver_state and per reason, and the time
        [s] of the first status in each state (arm_status_t's codes, by name)."""
        from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_status_t

        states, reasons = _code_names(arm_status_t, "STATE_"), _code_names(arm_status_t, "REASON_")
        by_state, by_reason, first = collections.Counter(), collections.Counter(), {}
        for s in self.log.statuses:
            state = states[s.driver_state]
            by_state[state] += 1
            by_reason[reasons[s.reason]] += 1
            first.setdefault(state, s.utime / 1e6)
        last = self.log.statuses[-1]
        return {
            "statuses_by_state": dict(by_state),
            "statuses_by_reason": dict(by_reason),
            "first_status_s_by_state": first,
            "final": {"state": states[last.driver_state], "reason": reasons[last.reason]},
            "last_command_sequence": int(last.last_command_sequence),
            "commands_rejected": int(last.commands_rejected),
        }

    def controls(self) -> list[dict]:
        """The accepted experiment_control_t messages: utime [s] (sender's clock), command by
        name, trial number and seed."""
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
            }
            for c in self.log.controls
        ]

    def to_json_dict(self) -> dict:
        log, statuses, frames = self.log, self.log.statuses, self.log.frames
        known = {SCENARIO_CHANNEL, *dc.asdict(self.scenario.station.lcm.channels).values()}
        span = {
            "status_first_s": statuses[0].utime / 1e6,
            "status_last_s": statuses[-1].utime / 1e6,
            "frame_first_s": frames[0].capture_utime / 1e6,
            "frame_last_s": frames[-1].capture_utime / 1e6,
            "driver_duration_s": (statuses[-1].utime - statuses[0].utime) / 1e6,
            "log_wall_duration_s": (log.wall_span[1] - log.wall_span[0]) / 1e6,
        }
        valid = self.quality[:, 1] if self.quality.size else np.zeros(0)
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
            "time_span": span,
            "replayed": {
                "clock_origin_s": log.origin_utime / 1e6,
                "start_s": float(self.t[0]) if self.t.size else math.nan,
                "end_s": float(self.t[-1]) if self.t.size else math.nan,
                "samples": int(self.t.size),
                "frames_fused": self.frames_fused,
                "valid_fraction": float(np.mean(valid)) if valid.size else math.nan,
            },
            "estimator": {
                "system": "ContactEstimator (MakePlanarController's parameters)",
                "rate_hz": self.scenario.station.controller_rate,
                "hand_acceleration_command": "zero (not in the log)",
            },
            "residual_estimate_minus_camera": {
                **self.residual_stats(),
                "frames_not_compared": int(self.compared.size - np.count_nonzero(self.compared)),
                "definition": "the estimate as output at the frame's capture time "
                "(interpolated between samples) minus the camera's pose, at every tracked frame "
                "inside the replayed span with a valid estimate",
            },
            "driver": self.driver(),
            "experiment_control": self.controls(),
            "truth": self.truth(),
            "wall_time_s": self.wall_time_s,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization.replay_plots import (
            SaveReplayAngleFigure,
            SaveReplayResidualFigure,
        )
        from rolling_drake.visualization.station_plots import SaveStationFilmstrip

        name = self.log.path.name
        writer.add("scenario.yaml", lambda p: DumpScenario(self.scenario, p))
        writer.add(
            "replay.npz",
            lambda p: np.savez(
                p,
                t=self.t,
                estimate=self.estimate,
                quality=self.quality,
                arm_state=self.arm_state,
                estimate_pose_T=self.estimate_pose_T,
                frame_t=self.frame_t,
                frame_pose=self.frame_pose,
                compared=self.compared,
                residual=self.residual,
            ),
        )
        if self.t.size < 2:
            return {"animation": {"written": False, "reason": "fewer than two samples replayed"}}
        writer.add(
            "world_angle.png",
            lambda p: SaveReplayAngleFigure(
                p,
                (self.t, self._fused_only(self.estimate_angle)),
                (self.frame_t, self._camera_angle()),
                title=f"replay of {name}: object world angle",
            ),
        )
        writer.add(
            "residual.png",
            lambda p: SaveReplayResidualFigure(
                p,
                self.frame_t[self.compared],
                self.residual,
                title=f"replay of {name}: estimate - camera",
            ),
        )
        writer.add(
            "filmstrip.png",
            lambda p: SaveStationFilmstrip(
                p,
                self.scenario,
                self.t,
                self.arm_state,
                self.estimate,
                FILMSTRIP_PERIOD,
            ),
        )
        from rolling_drake.visualization.station_animation import ExportStationAnimation

        status = ExportAnimation(
            writer,
            animation,
            lambda p: ExportStationAnimation(
                p, self.scenario, self.t, self.arm_state, self.estimate
            ),
        )
        return {"animation": status}

    def _fused_only(self, values) -> np.ndarray:
        """values with NaN before the estimator fused its first frame (the prior)."""
        values = np.array(values, dtype=float)
        values[~np.isfinite(self.quality[:, 0])] = np.nan
        return values

    def _camera_angle(self) -> np.ndarray:
        """The camera's world angle (-theta_T), unwrapped and on the estimate's branch."""
        angle = np.unwrap(-self.frame_pose[:, 2])
        if self.t.size:
            i = np.clip(np.searchsorted(self.t, self.frame_t[0]), 0, self.t.size - 1)
            angle += 2 * np.pi * np.round((self.estimate_angle[i] - angle[0]) / (2 * np.pi))
        return angle

    def summary(self) -> str:
        c = self.log.counts
        dropped = {
            k: sum(v for n, v in c[k].items() if n not in ("received", "accepted", "unusable"))
            for k in ("arm_status", "mocap_frame")
        }
        r = self.residual_stats()
        span = f"{self.t[-1] - self.t[0]:.3f} s" if self.t.size else "nothing"
        return (
            f"replay {self.log.path.name}: {self.status}: {span} replayed from "
            f"{len(self.log.statuses)} statuses and {len(self.log.frames)} tracked frames "
            f"(dropped {dropped['arm_status']} statuses, {dropped['mocap_frame']} frames as "
            f"corrupt, invalid or out of sequence); estimate - camera over {r['frames']} "
            f"frames: position rms {1e3 * r['position_rms_m']:.3f} mm, angle rms "
            f"{1e3 * r['theta_T_rad']['rms']:.3f} mrad"
        )


def replay(log, *, progress: Progress = None) -> ReplayResult:
    """Re-runs the station's estimator on a log (the module docstring).

    Args:
        log: the log's path, or a ReplayLog from load_replay_log.
        progress: gets a line every half second of replayed time.

    Returns:
        The ReplayResult; status `replayed`, or `interrupted` when Ctrl-C stopped it (the
        replay up to then is kept).

    Raises:
        ReplayError: a log that cannot be replayed (load_replay_log).
    """
    from pydrake.systems.analysis import Simulator

    log = log if isinstance(log, ReplayLog) else load_replay_log(log)
    start = time.perf_counter()
    diagram = MakeReplayDiagram(log)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    end = (log.statuses[-1].utime - log.origin_utime) / 1e6
    interrupted = False
    try:
        simulator.Initialize()
        next_progress = _PROGRESS_PERIOD
        while context.get_time() < end:
            simulator.AdvanceTo(min(end, context.get_time() + _CHUNK))
            if progress is not None and context.get_time() >= next_progress - 1e-9:
                progress(f"replay: {context.get_time():.1f} of {end:.1f} s")
                next_progress += _PROGRESS_PERIOD
    except KeyboardInterrupt:
        interrupted = True
    return _result(log, diagram, context, interrupted, time.perf_counter() - start)


def _result(log, diagram, context, interrupted, wall) -> ReplayResult:
    from rolling_drake.systems.contact_estimator import hand_state_from_joints

    def read(name):
        data = diagram.GetSubsystemByName(f"log:{name}").FindLog(context)
        return data.sample_times().copy(), data.data().T.copy()

    t, estimate = read("state")
    quality, arm_state = read("quality")[1], read("arm_state")[1]
    station = log.scenario.station
    estimator = diagram.GetSubsystemByName("estimator")
    model = estimator.model
    (_, home_x, home_y), _ = hand_state_from_joints(
        station.arm.link_lengths, (0.0, 0.0), station.arm.home_positions, (0.0, 0.0, 0.0)
    )
    planar = np.array([model.object_pose_planar(x) for x in estimate]).reshape(-1, 3)
    pose_T = np.column_stack([planar[:, 0] + home_x, planar[:, 1] + home_y, -planar[:, 2]])
    frame_t = np.array([(f.capture_utime - log.origin_utime) / 1e6 for f in log.frames])
    frame_pose = np.array([(f.x_T, f.y_T, f.theta_T) for f in log.frames]).reshape(-1, 3)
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
    return ReplayResult(
        log=log,
        interrupted=interrupted,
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
        wall_time_s=wall,
    )
