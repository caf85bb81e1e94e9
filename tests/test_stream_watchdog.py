"""The controller side's start gate (RD-9 item 4): refuses until the arm status and camera
streams are fresh, names why, ignores bad messages, and an e-stop shuts it for good."""

import math

from pydrake.lcm import DrakeLcm

from rolling_drake.config.station import LcmChannels
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
)
from rolling_drake.hardware.messages import seal
from rolling_drake.hardware.watchdog import (
    ESTOP,
    READY,
    STALE_ARM_STATUS,
    STALE_CAMERA,
    StreamWatchdog,
    wait_for_streams,
)


def _status(utime):
    s = arm_status_t()
    s.utime = utime
    return seal(s)


def _frame(number, tracked=True):
    m = mocap_frame_t()
    m.capture_utime, m.frame_number, m.tracking_valid = 4000 * number, number, tracked
    return seal(m)


def test_the_gate_needs_both_streams_fresh():
    w = StreamWatchdog(status_limit=0.005, camera_limit=0.02, frames=5)
    check = w.check(0.0)
    assert check.reason == STALE_ARM_STATUS and check.status_age == math.inf
    w.on_status(_status(1_000_000), 0.0)
    assert w.check(0.004).reason == STALE_CAMERA  # status fresh, no frames
    assert w.check(0.006).reason == STALE_ARM_STATUS  # 6 ms > 5 ms
    for k in range(4):
        w.on_frame(_frame(k + 1), 0.004 * k)
    w.on_status(_status(1_016_000), 0.015)
    assert w.check(0.016).reason == STALE_CAMERA  # four frames of five
    w.on_frame(_frame(5), 0.016)
    check = w.check(0.017)
    assert check.reason == READY and check.ready and check.driver_time == 1.016
    assert w.check(0.021).reason == STALE_ARM_STATUS  # 6 ms
    # A gap of more than 20 ms between frames, or an untracked frame, restarts the count.
    w.on_status(_status(1_100_000), 0.1)
    assert w.check(0.1).reason == STALE_CAMERA  # the last frame is 84 ms old
    for k, t in enumerate((0.1, 0.11, 0.121, 0.13)):
        w.on_frame(_frame(10 + k), t)
    w.on_frame(_frame(14, tracked=False), 0.131)
    w.on_status(_status(1_132_000), 0.132)
    assert w.check(0.132).reason == STALE_CAMERA
    # Bad messages are ignored and counted: corrupt, out of sequence.
    w.on_status(_status(1_132_000), 0.133)  # a duplicate
    w.on_frame(_frame(3), 0.133)  # reordered
    w.on_status(b"\x00" * 10, 0.133)
    assert w.check(0.133).dropped == 3
    # An e-stop shuts the gate for good.
    e = experiment_control_t()
    e.sequence, e.command = 1, experiment_control_t.ESTOP
    w.on_control(seal(e), 0.14)
    assert w.check(0.14).reason == ESTOP


def test_wait_for_streams_on_one_shared_memq_bus():
    channels = LcmChannels()
    lcm = DrakeLcm("memq://")
    now = [0.0]
    watchdog = StreamWatchdog().subscribe(lcm, channels, clock=lambda: now[0])
    lcm.Publish(channels.arm_status, _status(2_000_000))
    for k in range(5):
        lcm.Publish(channels.mocap_frame, _frame(k + 1))
    check = wait_for_streams(lcm, watchdog, timeout=1.0, clock=lambda: now[0])
    assert check.reason == READY and check.driver_time == 2.0
    # Nothing more arrives: on the real clock, the next wait times out on a stale status.
    lcm = DrakeLcm("memq://")
    watchdog = StreamWatchdog().subscribe(lcm, channels)
    lcm.Publish(channels.mocap_frame, _frame(1))
    check = wait_for_streams(lcm, watchdog, timeout=0.05)
    assert check.reason == STALE_ARM_STATUS and not check.ready
