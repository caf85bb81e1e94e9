"""The LCM fault injector (RD-9): a proxy between the driver's bus and the controller's bus
that drops, delays, duplicates, reorders and corrupts messages and blacks out the camera.

Arm status and mocap frames go from the driver's bus to the controller's; arm commands and
experiment control from the controller's to the driver's (the channels of the scenario's
station.lcm block). Each message draws its faults from one seeded generator, in this order:
camera blackout (mocap frames inside [start, start + length) of the proxy's clock are lost),
drop, corrupt (one byte after the LCM fingerprint flipped), delay (held for `delay` seconds),
duplicate (sent twice), reorder (held back until the next message on its channel has gone,
or at most REORDER_HOLD seconds beyond its delay).
"""

from __future__ import annotations

import dataclasses as dc
import heapq
import math
import threading
import time

import numpy as np

from rolling_drake.workflows.common import Progress

_FINGERPRINT = 8  # bytes of the LCM fingerprint, left intact by `corrupt`
REORDER_HOLD = 0.01  # [s] the longest a reordered message waits for a successor


@dc.dataclass
class ProxyFaults:
    """What the proxy does to each message (probabilities in [0, 1); times in seconds).

    Attributes:
        drop, corrupt, duplicate, reorder: per-message probabilities.
        delay: added to every message's transit [s].
        camera_blackout_start, camera_blackout_length: mocap frames are lost in that window of
            the proxy's clock [s from its start] (length 0: no blackout).
        seed: the generator's seed.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    camera_blackout_start: float = 0.0
    camera_blackout_length: float = 0.0
    seed: int = 0

    def validate(self) -> None:
        """Raises OptionsError naming the first bad field."""
        from rolling_drake.errors import OptionsError

        for name in ("drop", "corrupt", "duplicate", "reorder"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value < 1.0):
                raise OptionsError(name, f"must lie in [0, 1), got {value!r}")
        for name in ("delay", "camera_blackout_start", "camera_blackout_length"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise OptionsError(name, f"must be a finite number >= 0, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise OptionsError("seed", f"must be a non-negative integer, got {self.seed!r}")


COUNTER_NAMES = (
    "received",
    "sent",
    "dropped",
    "blacked_out",
    "corrupted",
    "delayed",
    "duplicated",
    "reordered",
)


class LcmProxy:
    """Forwards the station's channels between two DrakeLcm buses with faults (the module
    docstring). Call `pump(now)` often (or `run`); `counts` holds COUNTER_NAMES.

    Args:
        driver_lcm, controller_lcm: the two buses (distinct objects).
        channels: config.station.LcmChannels.
        faults: ProxyFaults.
        start: the proxy clock's zero (the camera blackout's origin) [s].
    """

    def __init__(self, driver_lcm, controller_lcm, channels, faults: ProxyFaults, start: float):
        faults.validate()
        self.faults, self.start = faults, float(start)
        self.mocap_channel = channels.mocap_frame
        self.counts = dict.fromkeys(COUNTER_NAMES, 0)
        self._rng = np.random.default_rng(faults.seed)
        self._queue: list = []  # (due time, order, bus, channel, bytes)
        self._order = 0
        self._held: dict[str, tuple] = {}  # channel -> a message held back (reorder)
        self._now = self.start
        for channel in (channels.arm_status, channels.mocap_frame):
            driver_lcm.Subscribe(channel, self._handler(controller_lcm, channel))
        for channel in (channels.arm_command, channels.experiment_control):
            controller_lcm.Subscribe(channel, self._handler(driver_lcm, channel))
        self._buses = (driver_lcm, controller_lcm)

    def _handler(self, bus, channel):
        def handle(data: bytes) -> None:  # from LCM: must never raise
            self._receive(bus, channel, bytes(data))

        return handle

    def _schedule(self, due: float, bus, channel: str, data: bytes) -> None:
        heapq.heappush(self._queue, (due, self._order, bus, channel, data))
        self._order += 1

    def _receive(self, bus, channel: str, data: bytes) -> None:
        f, c, now = self.faults, self.counts, self._now
        c["received"] += 1
        t = now - self.start
        if (
            channel == self.mocap_channel
            and f.camera_blackout_start <= t < f.camera_blackout_start + f.camera_blackout_length
        ):
            c["blacked_out"] += 1
            return
        draws = self._rng.uniform(size=4)
        if draws[0] < f.drop:
            c["dropped"] += 1
            return
        if draws[1] < f.corrupt and len(data) > _FINGERPRINT:
            index = int(self._rng.integers(_FINGERPRINT, len(data)))
            data = data[:index] + bytes([data[index] ^ 0xFF]) + data[index + 1 :]
            c["corrupted"] += 1
        due = now + f.delay
        if f.delay > 0.0:
            c["delayed"] += 1
        copies = 2 if draws[2] < f.duplicate else 1
        c["duplicated"] += copies - 1
        if channel in self._held:  # the held-back message goes after this one
            held = self._held.pop(channel)
            for _ in range(copies):
                self._schedule(due, bus, channel, data)
            self._schedule(due, *held[1:])
            return
        if draws[3] < f.reorder:
            c["reordered"] += 1
            self._held[channel] = (due + REORDER_HOLD, bus, channel, data)
            return
        for _ in range(copies):
            self._schedule(due, bus, channel, data)

    def pump(self, now: float, wait_ms: int = 0) -> None:
        """Receives what arrived on both buses (waiting up to wait_ms on each) and sends what is
        due at `now` [s]."""
        self._now = now
        for bus in self._buses:
            bus.HandleSubscriptions(wait_ms)
        for channel, held in list(self._held.items()):
            if held[0] <= now:  # no successor came: it goes alone
                del self._held[channel]
                self._schedule(*held)
        while self._queue and self._queue[0][0] <= now:
            _, _, bus, channel, data = heapq.heappop(self._queue)
            bus.Publish(channel, data)
            self.counts["sent"] += 1

    def run(
        self,
        duration: float | None = None,
        stop: threading.Event | None = None,
        clock=time.monotonic,
    ) -> None:
        """Pumps until `duration` [s] of the clock passes or `stop` is set."""
        end = math.inf if duration is None else clock() + duration
        while clock() < end and not (stop is not None and stop.is_set()):
            self.pump(clock(), wait_ms=1)


@dc.dataclass
class LcmProxyResult:
    """What a proxy run did: its URLs, faults, duration [s] and counts (COUNTER_NAMES)."""

    driver_url: str
    controller_url: str
    faults: dict
    duration: float
    counts: dict
    success: bool = True

    def summary(self) -> str:
        return (
            f"lcm-proxy {self.driver_url} <-> {self.controller_url} for {self.duration:.1f} s: "
            + ", ".join(f"{k} {v}" for k, v in self.counts.items())
        )


def lcm_proxy(
    scenario,
    driver_url: str,
    controller_url: str,
    faults: ProxyFaults,
    *,
    duration: float | None = None,
    stop: threading.Event | None = None,
    progress: Progress = None,
) -> LcmProxyResult:
    """Runs the proxy between two LCM URLs until `duration` [s], `stop`, SIGINT or SIGTERM.

    Raises:
        OptionsError: a bad fault, equal URLs, or a URL that is not an LCM URL.
        ScenarioError: not a station scenario, or a URL that cannot be opened.
    """
    from pydrake.lcm import DrakeLcm

    from rolling_drake.config.station import check_lcm_url
    from rolling_drake.errors import OptionsError, ScenarioError
    from rolling_drake.workflows.hardware_sim import StopOnSignals

    if scenario.station is None:
        raise ScenarioError("station: lcm-proxy needs a station scenario (its channels)")
    check_lcm_url(driver_url, "from")
    check_lcm_url(controller_url, "to")
    if driver_url == controller_url:
        raise OptionsError("to", f"must differ from --from (both {driver_url!r})")
    faults.validate()
    try:
        buses = DrakeLcm(driver_url), DrakeLcm(controller_url)
    except RuntimeError as e:
        raise ScenarioError(f"lcm-proxy: cannot open the buses: {e}") from None
    start = time.monotonic()
    proxy = LcmProxy(*buses, scenario.station.lcm.channels, faults, start)
    stop = threading.Event() if stop is None else stop
    if progress is not None:
        progress(f"lcm-proxy: {driver_url} <-> {controller_url}")
    with StopOnSignals(stop):
        proxy.run(duration, stop)
    return LcmProxyResult(
        driver_url, controller_url, dc.asdict(faults), time.monotonic() - start, proxy.counts
    )
