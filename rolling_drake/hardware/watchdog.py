"""The controller side's start gate (RD-9): refuse to start a hardware run until the arm status
and the camera streams are both fresh, on the wall clock of the controller's process.

Fresh means: an accepted arm_status_t arrived at most `status_limit` ago (default the
station's status_stale_limit, 5 ms), and the last `frames` accepted, tracked mocap frames
(default 5) arrived with no gap and no age beyond `camera_limit` (default the station's
camera_stale_limit, 20 ms); an e-stop (experiment_control_t ESTOP) refuses for good. Messages
are checked like the hardware station's receivers (rolling_drake.hardware.messages): corrupt,
invalid or out-of-sequence ones are counted and ignored.

Once the gate opens, the controller's simulator starts on the driver's clock: `driver_time`,
the latest status's utime [s] (docs/hardware.md, "Clock").
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections import deque

from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
)

STALE_ARM_STATUS, STALE_CAMERA, ESTOP, READY = (
    "stale_arm_status",
    "stale_camera",
    "estop",
    "ready",
)


@dc.dataclass
class StreamCheck:
    """The gate's verdict.

    Attributes:
        reason: READY, or why not (STALE_ARM_STATUS, STALE_CAMERA, ESTOP).
        status_age: wall time since the latest accepted status [s] (inf: none).
        camera_age: wall time since the latest accepted tracked frame [s] (inf: none).
        driver_time: the latest status's utime / 1e6 [s] (None: none).
        dropped: messages ignored (corrupt, invalid, out of sequence), all streams.
    """

    reason: str
    status_age: float
    camera_age: float
    driver_time: float | None
    dropped: int

    @property
    def ready(self) -> bool:
        return self.reason == READY


class StreamWatchdog:
    """Tracks the arrival of arm statuses, camera frames and e-stops (the module docstring).

    Args:
        status_limit: [s]. camera_limit: [s]. frames: consecutive fresh frames required.
    """

    def __init__(self, status_limit: float = 0.005, camera_limit: float = 0.02, frames: int = 5):
        self.status_limit, self.camera_limit, self.frames = status_limit, camera_limit, frames
        self._status_arrival: float | None = None
        self._driver_time: float | None = None
        self._frame_arrivals: deque[float] = deque(maxlen=frames)
        self._keys: dict = {}
        self.estopped = False
        self.dropped = 0
        self.paused = False

    def pause(self) -> None:
        """Ignores arm statuses and camera frames until the next reset (while a trial runs, when
        the hardware station's receivers check them: one decode per message fewer); e-stops
        are still seen."""
        self.paused = True

    def reset(self) -> None:
        """Forgets the status and camera streams (a new trial: the driver's clock restarted) and
        ends a pause; an e-stop and the experiment-control sequence stay."""
        self.paused = False
        self._status_arrival = self._driver_time = None
        self._frame_arrivals.clear()
        self._keys.pop(arm_status_t, None)
        self._keys.pop(mocap_frame_t, None)

    def subscribe(self, lcm, channels, clock=time.monotonic) -> StreamWatchdog:
        """Feeds this watchdog from `lcm`'s channels (config.station.LcmChannels), arrival
        times from `clock` [s]; the subscriptions last as long as `lcm`. Returns self."""
        for channel, handler in (
            (channels.arm_status, self.on_status),
            (channels.mocap_frame, self.on_frame),
            (channels.experiment_control, self.on_control),
        ):
            lcm.Subscribe(channel, lambda data, h=handler: h(data, clock()))
        return self

    def _accept(self, message_type, data: bytes):
        try:
            message = messages.decode_checked(message_type, data)
        except messages.MessageRejected:
            self.dropped += 1
            return None
        key = messages.order_key(message)
        last = self._keys.get(message_type)
        if last is not None and key <= last:
            self.dropped += 1
            return None
        self._keys[message_type] = key
        return message

    def on_status(self, data: bytes, now: float) -> None:
        """An arm_status_t's bytes arrived at wall time `now` [s] (ignored while paused)."""
        if self.paused:
            return
        message = self._accept(arm_status_t, data)
        if message is not None:
            self._status_arrival, self._driver_time = now, message.utime / 1e6

    def on_frame(self, data: bytes, now: float) -> None:
        """A mocap_frame_t's bytes arrived at `now` [s] (untracked frames break the run;
        ignored while paused)."""
        if self.paused:
            return
        message = self._accept(mocap_frame_t, data)
        if message is None:
            return
        if message.tracking_valid:
            self._frame_arrivals.append(now)
        else:
            self._frame_arrivals.clear()

    def on_control(self, data: bytes, now: float) -> None:
        """An experiment_control_t's bytes arrived (an ESTOP refuses for good)."""
        del now
        message = self._accept(experiment_control_t, data)
        if message is not None and message.command == experiment_control_t.ESTOP:
            self.estopped = True

    def check(self, now: float) -> StreamCheck:
        """The verdict at wall time `now` [s]."""
        inf = float("inf")
        status_age = inf if self._status_arrival is None else now - self._status_arrival
        arrivals = list(self._frame_arrivals)
        camera_age = now - arrivals[-1] if arrivals else inf
        gaps = [b - a for a, b in zip(arrivals, arrivals[1:], strict=False)]
        camera_fresh = (
            len(arrivals) == self.frames
            and camera_age <= self.camera_limit
            and all(g <= self.camera_limit for g in gaps)
        )
        if self.estopped:
            reason = ESTOP
        elif status_age > self.status_limit:
            reason = STALE_ARM_STATUS
        elif not camera_fresh:
            reason = STALE_CAMERA
        else:
            reason = READY
        return StreamCheck(reason, status_age, camera_age, self._driver_time, self.dropped)


def wait_for_streams(
    lcm, watchdog: StreamWatchdog, *, timeout: float = 5.0, clock=time.monotonic
) -> StreamCheck:
    """Handles `lcm`'s subscriptions until the watchdog (subscribed with
    StreamWatchdog.subscribe on the same clock) is READY, an e-stop arrives, or `timeout` [s]
    passes; returns the last verdict (its reason says why the gate stayed shut)."""
    deadline = clock() + timeout
    while True:
        lcm.HandleSubscriptions(1)
        verdict = watchdog.check(clock())
        if verdict.ready or verdict.reason == ESTOP or clock() >= deadline:
            return verdict
