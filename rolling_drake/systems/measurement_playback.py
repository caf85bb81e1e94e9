"""MeasurementPlayback: logged arm statuses and camera frames played back as the station's
measurement ports (RD-9 item 6, `rolling-drake replay`), a discrete system.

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
