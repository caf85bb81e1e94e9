"""Hand commands of the throw-and-catch experiments.

HandCommand: a planned hand acceleration u(t) as the input of the acceleration-controlled hand
(PlanarHybridPlant's `hand_acceleration`): the hand-level model's runs (the plans' checks and
the station trials' feed-forward prediction).

StationHandCommand: on the station, a policy of the encoders' hand and the camera's frames that
gives RD-6's HandAccelerationController its hand acceleration and predicted plate wrench.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from rolling_drake.dynamics.planar_arm import s_pose_from_table
from rolling_drake.hybrid.framework import HybridError
from rolling_drake.systems.contact_estimator import (
    hand_state_from_joints,
    object_pose_s_from_table,
)


class HandCommand(LeafSystem):
    """A planned hand acceleration as a Drake source (module docstring).

    Args:
        nominal: callable(t) -> (alpha_y, a_x, a_z).
    Output port: hand_acceleration (3).
    """

    def __init__(self, nominal: Callable):
        super().__init__()
        if not callable(nominal):
            raise HybridError("HandCommand: nominal must be a callable of time")
        self._nominal = nominal
        self.DeclareVectorOutputPort(
            "hand_acceleration",
            BasicVector(3),
            self._calc_output,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc_output(self, context, output):
        output.SetFromVector(np.asarray(self._nominal(float(context.get_time())), dtype=float))


class StationHandCommand(LeafSystem):
    """The station's hand command: a policy of the encoders' hand and the camera's frames that
    returns the hand's body acceleration and the wrench the object is predicted to apply to the
    plate, the inputs of RD-6's HandAccelerationController (task-space inverse dynamics).

    Timing: the value computed at t is read by the hand controller at t + period and its torque
    held over [t + period, t + 2 period], so the command is called with that interval's
    midpoint, t + 1.5 period (the time the command acts at; a planned acceleration evaluated at
    t would be realized 1.5 periods late, which on a throw is a late release).

    Every `period` it reads the encoders (q, v) and turns them into the hand's pose in {s} and
    body twist in {h} (contact_estimator.hand_state_from_joints), and the camera's newest frame
    (capture time, pose in T -> {s}; None before the first); it calls
    command(t, hand (6), frame) -> (u (3), wrench (3)) and holds both (zero-order, no direct
    feedthrough: HandAccelerationController updating at the same instant reads the previous
    tick's, as it reads PlanarRollingController's). The optional input `hand_reference` (that
    controller's output: its reference pose (phi, x, y) in T and twist in {h}) is passed on as
    the reference's pose in {s} and twist (6), None when unconnected: what the arm tracks, from
    which a re-planned hand motion starts so that the arm's reference ends where it is planned
    to.

    Args:
        command: callable(t, hand, frame, reference) -> (u, wrench); frame is (capture time,
            x, z, theta) of the object in {s} or None; reference the arm's hand reference (6)
            or None.
        link_lengths: the arm's (L1, L2, L3) [m]. home_hand_position: H's (x, y) in T at home.
        period: the update period [s].

    Input ports: arm.position_measured (3), arm.velocity_estimated (3), camera.object_pose (3),
        camera.capture_time (1), hand_reference (6, optional).
    Output ports: hand_acceleration (3), predicted_wrench (3).
    """

    def __init__(self, command: Callable, link_lengths, home_hand_position, period: float = 1e-3):
        super().__init__()
        if not callable(command):
            raise HybridError("StationHandCommand: command must be a callable")
        if not (isinstance(period, int | float) and period > 0):
            raise HybridError(f"StationHandCommand: period must be > 0, got {period!r}")
        self._command = command
        self._lead = 1.5 * float(period)
        self._links = tuple(float(v) for v in link_lengths)
        self._home = tuple(float(v) for v in home_hand_position)
        self._q = self.DeclareVectorInputPort("arm.position_measured", 3)
        self._v = self.DeclareVectorInputPort("arm.velocity_estimated", 3)
        self._pose = self.DeclareVectorInputPort("camera.object_pose", 3)
        self._capture = self.DeclareVectorInputPort("camera.capture_time", 1)
        self._reference = self.DeclareVectorInputPort("hand_reference", 6)
        self._held = self.DeclareDiscreteState(6)
        tickets = {self.xd_ticket()}
        for name, rows in (("hand_acceleration", slice(0, 3)), ("predicted_wrench", slice(3, 6))):
            self.DeclareVectorOutputPort(
                name,
                BasicVector(3),
                self._reader(rows),
                prerequisites_of_calc=tickets,
            )
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _reader(self, rows):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._held).value()[rows])

        return calc

    def _update(self, context, discrete_state):
        q, v = self._q.Eval(context).tolist(), self._v.Eval(context).tolist()
        pose, twist = hand_state_from_joints(self._links, self._home, q, v)
        capture = float(self._capture.Eval(context)[0])
        frame = None
        if math.isfinite(capture):
            frame = (capture, *object_pose_s_from_table(self._pose.Eval(context), self._home))
        reference = None
        if self._reference.HasValue(context):
            ref = self._reference.Eval(context)
            reference = np.array([*s_pose_from_table(ref[0:3], self._home), *ref[3:6]])
        u, wrench = self._command(
            float(context.get_time()) + self._lead, np.array([*pose, *twist]), frame, reference
        )
        value = np.concatenate([np.asarray(u, dtype=float), np.asarray(wrench, dtype=float)])
        if value.shape != (6,) or not np.all(np.isfinite(value)):
            raise HybridError(
                f"StationHandCommand: the command returned {value!r}, not 3 + 3 finite numbers"
            )
        discrete_state.get_mutable_vector(self._held).SetFromVector(value)
        return EventStatus.Succeeded()
