"""Logged arm statuses and camera frames played back as the station's measurement ports (RD-9
item 6, `rolling-drake replay`): MeasurementPlayback on the simulated station's sampling
schedule, ScheduledPlayback on a logged controller's own schedule.

MeasurementPlayback is a discrete system.

It holds samples on the simulated station's own schedule, so that an estimator fed by it sees
what it saw beside the simulated station (JointEncoders, MocapCamera):

- arm: at initialization and every 1 / encoder_rate from 0, the latest status sampled at or
  before the current time (at initialization: the first status if none is that early);
- camera: every 1 / camera_rate from `latency` (the camera's delivery events), the latest frame
  captured at least `latency` before the current time.

Times are compared in whole microseconds (the messages' utime), so the choice does not depend
on floating-point rounding. A frame captured off that schedule (a real camera) is held until the
next delivery event, at most one camera period later than it would arrive.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from rolling_drake.errors import OptionsError
from rolling_drake.systems.mocap_camera import FRESH_PERIODS, NO_FRAME_TIME

# Discrete state groups: arm (q (3), v (3), sample time) and camera (pose (3), capture time).
_Q, _V, _STATUS_TIME = slice(0, 3), slice(3, 6), 6
_POSE, _CAPTURE_TIME = slice(0, 3), 3


def _microseconds(t: float) -> int:
    return round(t * 1e6)


class MeasurementPlayback(LeafSystem):
    """Logged measurements as the station's measurement ports (see the module docstring).

    Args:
        status_utime: (N,) increasing sample times of the arm statuses [us] (N >= 1).
        position: (N, 3) joint angles [rad]; velocity: (N, 3) joint velocities [rad/s].
        capture_utime: (M,) increasing capture times of the tracked frames [us] (M >= 0).
        object_pose: (M, 3) (x_T, y_T [m], theta_T [rad]).
        encoder_rate: the arm's sample rate [Hz]; camera_rate: the camera's [Hz];
        latency: the camera's delivery delay [s] (>= 0).

    Output ports (from the discrete state):
        position_measured (3) [rad], velocity_estimated (3) [rad/s], status_time (1) [s]:
            the held status.
        object_pose (3): (x_T, y_T [m], theta_T [rad]) of the held frame (zeros before one).
        capture_time (1) [s]: its capture time (-inf before the first).
        fresh (1): 1.0 when that frame is at most FRESH_PERIODS / camera_rate old, else 0.0.
    """

    def __init__(
        self,
        status_utime,
        position,
        velocity,
        capture_utime,
        object_pose,
        *,
        encoder_rate: float,
        camera_rate: float,
        latency: float,
    ):
        super().__init__()
        self._status_utime = np.asarray(status_utime, dtype=np.int64).reshape(-1)
        n = self._status_utime.size
        self._position = np.asarray(position, dtype=float).reshape(n, 3)
        self._velocity = np.asarray(velocity, dtype=float).reshape(n, 3)
        self._capture_utime = np.asarray(capture_utime, dtype=np.int64).reshape(-1)
        self._pose = np.asarray(object_pose, dtype=float).reshape(self._capture_utime.size, 3)
        if n == 0:
            raise OptionsError("status_utime", "needs at least one arm status")
        for name, times in (
            ("status_utime", self._status_utime),
            ("capture_utime", self._capture_utime),
        ):
            if np.any(np.diff(times) <= 0):
                raise OptionsError(name, "must strictly increase")
        for name, value in (("encoder_rate", encoder_rate), ("camera_rate", camera_rate)):
            if not (math.isfinite(value) and value > 0):
                raise OptionsError(name, f"must be a finite number > 0, got {value!r}")
        if not (math.isfinite(latency) and latency >= 0):
            raise OptionsError("latency", f"must be a finite number >= 0, got {latency!r}")
        self.latency = float(latency)
        self._camera_period = 1.0 / float(camera_rate)
        self._arm = self.DeclareDiscreteState(7)
        self._camera = self.DeclareDiscreteState(BasicVector([0.0, 0.0, 0.0, NO_FRAME_TIME]))
        arm_ticket = {self.discrete_state_ticket(self._arm)}
        camera_ticket = {self.discrete_state_ticket(self._camera)}
        for name, size, group, index, ticket in (
            ("position_measured", 3, self._arm, _Q, arm_ticket),
            ("velocity_estimated", 3, self._arm, _V, arm_ticket),
            ("status_time", 1, self._arm, slice(_STATUS_TIME, _STATUS_TIME + 1), arm_ticket),
            ("object_pose", 3, self._camera, _POSE, camera_ticket),
            (
                "capture_time",
                1,
                self._camera,
                slice(_CAPTURE_TIME, _CAPTURE_TIME + 1),
                camera_ticket,
            ),
        ):
            self.DeclareVectorOutputPort(
                name, size, self._output(group, index), prerequisites_of_calc=ticket
            )
        self.DeclareVectorOutputPort(
            "fresh", 1, self._calc_fresh, prerequisites_of_calc=camera_ticket | {self.time_ticket()}
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / float(encoder_rate), 0.0, self._sample_arm)
        self.DeclarePeriodicDiscreteUpdateEvent(self._camera_period, self.latency, self._deliver)

    def _output(self, group, index):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(group).value()[index])

        return calc

    def _arm_sample(self, t: float, first_if_none: bool):
        i = int(np.searchsorted(self._status_utime, _microseconds(t), side="right")) - 1
        if i < 0:
            if not first_if_none:
                return None
            i = 0
        return [*self._position[i], *self._velocity[i], self._status_utime[i] / 1e6]

    def _camera_sample(self, t: float):
        cutoff = _microseconds(t - self.latency)
        i = int(np.searchsorted(self._capture_utime, cutoff, side="right")) - 1
        if i < 0:
            return None
        return [*self._pose[i], self._capture_utime[i] / 1e6]

    def _initialize(self, context, discrete_state):
        t = context.get_time()
        discrete_state.get_mutable_vector(self._arm).SetFromVector(self._arm_sample(t, True))
        frame = self._camera_sample(t)
        if frame is not None:
            discrete_state.get_mutable_vector(self._camera).SetFromVector(frame)

    def _sample_arm(self, context, discrete_state):
        sample = self._arm_sample(context.get_time(), False)
        if sample is not None:
            discrete_state.get_mutable_vector(self._arm).SetFromVector(sample)

    def _deliver(self, context, discrete_state):
        frame = self._camera_sample(context.get_time())
        if frame is not None:
            discrete_state.get_mutable_vector(self._camera).SetFromVector(frame)

    def _calc_fresh(self, context, output):
        age = context.get_time() - context.get_discrete_state(self._camera).value()[_CAPTURE_TIME]
        limit = FRESH_PERIODS * self._camera_period * (1 + 1e-9)
        output.SetAtIndex(0, 1.0 if age <= limit else 0.0)


# ScheduledPlayback's state: q (3), v (3), tau (3), status time, pose (3), capture time, estop.
_S_Q, _S_V, _S_TAU, _S_STATUS_TIME = slice(0, 3), slice(3, 6), slice(6, 9), 9
_S_POSE, _S_CAPTURE_TIME, _S_ESTOP, _S_SIZE = slice(10, 13), 13, 14, 15


class ScheduledPlayback(LeafSystem):
    """Logged measurements as the hardware station's contract ports, held on a given schedule:
    at each tick k (tick_utime[k]) the status status_index[k] and the frame frame_index[k]
    (-1: none yet), and the e-stop flag estop[k], as the hardware station's receivers held them
    when the controller computed its command at that tick.

    Updates are unrestricted (at initialization and every `period` from 0, like the hardware
    station's LcmMessageReceiver), so a discrete controller ticking at the same time sees the
    tick's values. A time between ticks holds the last tick at or before it (the first tick's
    values before it).

    Args:
        tick_utime: (K,) strictly increasing tick times [us] (K >= 1).
        status_index, frame_index: (K,) indices into the statuses and frames, -1 for none.
        estop: (K,) bool, the e-stop latched at that tick.
        status_utime: (N,) [us]; position, velocity, torque: (N, 3) joint angles [rad],
            velocities [rad/s], torques [N m].
        capture_utime: (M,) [us]; object_pose: (M, 3) (x_T, y_T [m], theta_T [rad]).
        period: the update period [s] (the controller's); camera_rate: [Hz] (freshness).

    Output ports: position_measured, velocity_estimated, torque_measured (3 each; zeros before
    a status), status_time (1) [s] (-inf before a status), object_pose (3; zeros before a
    frame), capture_time (1) [s] (-inf before a frame), fresh (1: 1.0 when the held frame is at
    most FRESH_PERIODS / camera_rate old), estop (1: 1.0 or 0.0).
    """

    def __init__(
        self,
        tick_utime,
        status_index,
        frame_index,
        estop,
        status_utime,
        position,
        velocity,
        torque,
        capture_utime,
        object_pose,
        *,
        period: float,
        camera_rate: float,
    ):
        super().__init__()
        self._ticks = np.asarray(tick_utime, dtype=np.int64).reshape(-1)
        k = self._ticks.size
        if k == 0:
            raise OptionsError("tick_utime", "needs at least one tick")
        if np.any(np.diff(self._ticks) <= 0):
            raise OptionsError("tick_utime", "must strictly increase")
        status_utime = np.asarray(status_utime, dtype=np.int64).reshape(-1)
        capture_utime = np.asarray(capture_utime, dtype=np.int64).reshape(-1)
        n, m = status_utime.size, capture_utime.size
        self._status_index = np.asarray(status_index, dtype=np.int64).reshape(k)
        self._frame_index = np.asarray(frame_index, dtype=np.int64).reshape(k)
        self._estop = np.asarray(estop, dtype=bool).reshape(k)
        for name, index, size in (
            ("status_index", self._status_index, n),
            ("frame_index", self._frame_index, m),
        ):
            if np.any((index < -1) | (index >= size)):
                raise OptionsError(name, f"must lie in [-1, {size - 1}]")
        for name, value in (("period", period), ("camera_rate", camera_rate)):
            if not (math.isfinite(value) and value > 0):
                raise OptionsError(name, f"must be a finite number > 0, got {value!r}")
        self._status = np.column_stack(
            [
                np.asarray(position, dtype=float).reshape(n, 3),
                np.asarray(velocity, dtype=float).reshape(n, 3),
                np.asarray(torque, dtype=float).reshape(n, 3),
                status_utime / 1e6,
            ]
        )
        self._frame = np.column_stack(
            [np.asarray(object_pose, dtype=float).reshape(m, 3), capture_utime / 1e6]
        )
        self._camera_period = 1.0 / float(camera_rate)
        initial = np.zeros(_S_SIZE)
        initial[_S_STATUS_TIME] = initial[_S_CAPTURE_TIME] = NO_FRAME_TIME
        self._held = self.DeclareDiscreteState(BasicVector(initial))
        ticket = {self.discrete_state_ticket(self._held)}
        for name, index in (
            ("position_measured", _S_Q),
            ("velocity_estimated", _S_V),
            ("torque_measured", _S_TAU),
            ("status_time", slice(_S_STATUS_TIME, _S_STATUS_TIME + 1)),
            ("object_pose", _S_POSE),
            ("capture_time", slice(_S_CAPTURE_TIME, _S_CAPTURE_TIME + 1)),
            ("estop", slice(_S_ESTOP, _S_ESTOP + 1)),
        ):
            size = index.stop - index.start
            self.DeclareVectorOutputPort(
                name, size, self._output(index), prerequisites_of_calc=ticket
            )
        self.DeclareVectorOutputPort(
            "fresh", 1, self._calc_fresh, prerequisites_of_calc=ticket | {self.time_ticket()}
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), 0.0, self._update)

    def _output(self, index):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._held).value()[index])

        return calc

    def _update(self, context, state):
        k = int(np.searchsorted(self._ticks, _microseconds(context.get_time()), side="right"))
        k = max(k - 1, 0)
        held = context.get_discrete_state(self._held).value().copy()
        i, j = self._status_index[k], self._frame_index[k]
        if i >= 0:
            held[: _S_STATUS_TIME + 1] = self._status[i]
        if j >= 0:
            held[_S_POSE.start : _S_CAPTURE_TIME + 1] = self._frame[j]
        held[_S_ESTOP] = 1.0 if self._estop[k] else 0.0
        state.get_mutable_discrete_state(self._held).set_value(held)

    def _calc_fresh(self, context, output):
        age = context.get_time() - context.get_discrete_state(self._held).value()[_S_CAPTURE_TIME]
        limit = FRESH_PERIODS * self._camera_period * (1 + 1e-9)
        output.SetAtIndex(0, 1.0 if age <= limit else 0.0)
