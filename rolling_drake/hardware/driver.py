"""The arm driver's side of the wire (RD-9): how the hardware simulator behaves, and how a real
driver for the planar arm must behave (docs/hardware.md, "Driver safety").

ArmDriver applies accepted arm commands and publishes arm_status_t every period; MocapPublisher
publishes one mocap_frame_t per delivered camera frame. Driver-side safety, every period:

- a new command (a sequence not seen before) is rejected and counted when it is out of the
  torque limits (|tau_i| > torque_limits_i), stale (utime older than command_timeout, or from
  more than command_timeout in the future: another clock), or was already held when the driver
  published its first status (the start guard: a controller must answer a status); non-finite,
  corrupt and out-of-sequence commands never get here (the receiver drops and counts them);
- no command accepted for more than command_timeout (or none yet, or MODE_HOLD, or an e-stop):
  HOLDING with the reason (command_timeout, no_command, hold_requested, estop): the arm is
  damped to rest and held where holding began, bumplessly: tau = tau_hold - (tau_g(q) -
  tau_g(q_hold)) + M(q) (w^2 (q_hold - q) - 2 zeta w v), with tau_hold the torque applied
  when holding began, and M, tau_g the mass matrix and gravity torque of the driver's own arm
  model (the driver knows nothing of the object), saturated;
- an e-stop (experiment_control_t ESTOP) latches holding until the driver restarts;
- a STOP (experiment_control_t, the end of a trial: RequestHold) holds with hold_requested
  until the driver restarts (the hardware simulator builds a new driver per trial).

TruthPublisher publishes the simulated truth (object_truth_t, the hardware simulator only).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rolling_drake.dynamics.planar_arm import build_planar_arm, saturate
from rolling_drake.hardware import messages
from rolling_drake.hardware.interface import COUNT_NAMES, utime_from_seconds
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    mocap_frame_t,
    object_truth_t,
)

# Rejections counted by the driver itself (output `rejections`, then the receiver's drops).
REJECTION_NAMES = ("before_start", "stale", "out_of_limits", "dropped_by_receiver")
_DROPS = [COUNT_NAMES.index(n) for n in (*messages.DROP_REASONS, "overflow")]
# Discrete state.
_STATE, _REASON, _LAST_SEEN, _APPLIED, _ACCEPT_TIME, _FIRST = 0, 1, 2, 3, 4, 5
_REJ = slice(6, 9)
_TAU = slice(9, 12)
_QHOLD = slice(12, 15)
_MODE = 15  # the last accepted command's mode
_LAST_STATUS = 16
_NSTATUS = 17  # statuses published
_THOLD = slice(18, 21)  # the torque applied when holding began
_STOPPED = 21  # 1.0 once RequestHold was called (a trial's STOP)
_SIZE = 22
_NONE = -1.0
DRIVER_PHASE = 0.1  # the driver's update offset [periods]


class ArmDriver(LeafSystem):
    """The arm driver's safety logic and status publisher (the module docstring).

    Args:
        lcm: the DrakeLcm the status is published on.
        channel: the arm status channel.
        arm: the arm's parameters (config.station.PlanarArmParams): torque limits, gravity.
        period: the driver's period [s] (1 kHz).
        command_timeout: [s] (station.lcm.command_timeout).
        hold_frequency: w / (2 pi) [Hz]; hold_damping_ratio: zeta.

    Input ports:
        command: the latest accepted arm_command_t (abstract; from an LcmMessageReceiver).
        command_counts: that receiver's counts (8).
        estop: 1.0 once an e-stop was received (1).
        position_measured (3) [rad], velocity_estimated (3) [rad/s], status_time (1) [s]:
            the encoders; torque_measured (3) [N m]: the torque applied.
    Output ports:
        torque (3): the torque to apply [N m].
        driver (4): (driver_state, reason, last applied sequence, commands rejected).
        rejections (4): REJECTION_NAMES counts.
    """

    def __init__(
        self,
        lcm,
        channel: str,
        arm,
        period: float,
        command_timeout: float,
        hold_frequency: float,
        hold_damping_ratio: float,
    ):
        super().__init__()
        self._lcm, self.channel, self.period = lcm, channel, float(period)
        self.command_timeout = float(command_timeout)
        omega = 2.0 * np.pi * float(hold_frequency)
        self.hold_stiffness, self.hold_damping = omega**2, 2.0 * float(hold_damping_ratio) * omega
        self._arm = build_planar_arm(arm)
        self._arm_context = self._arm.plant.CreateDefaultContext()
        self.torque_limits = self._arm.torque_limits
        self._limit_list = np.asarray(self.torque_limits, dtype=float).tolist()
        self._command = self.DeclareAbstractInputPort("command", AbstractValue.Make(None))
        self._counts = self.DeclareVectorInputPort("command_counts", len(COUNT_NAMES))
        self._estop = self.DeclareVectorInputPort("estop", 1)
        self._q = self.DeclareVectorInputPort("position_measured", 3)
        self._v = self.DeclareVectorInputPort("velocity_estimated", 3)
        self._t_status = self.DeclareVectorInputPort("status_time", 1)
        self._tau_measured = self.DeclareVectorInputPort("torque_measured", 3)
        x0 = np.zeros(_SIZE)
        x0[[_STATE, _REASON]] = arm_status_t.STATE_HOLDING, arm_status_t.REASON_NO_COMMAND
        x0[[_LAST_SEEN, _FIRST, _LAST_STATUS]] = _NONE
        self._xd = self.DeclareDiscreteState(x0)
        ticket = {self.discrete_state_ticket(self._xd)}
        self.DeclareVectorOutputPort("torque", 3, self._reader(_TAU), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "driver",
            4,
            self._calc_driver,
            prerequisites_of_calc=ticket | {self.input_port_ticket(self._counts.get_index())},
        )
        self.DeclareVectorOutputPort(
            "rejections",
            4,
            self._calc_rejections,
            prerequisites_of_calc=ticket | {self.input_port_ticket(self._counts.get_index())},
        )
        # A tenth of a period after the encoders sample and the receiver decodes: each status
        # carries that period's sample, each accepted command is applied within 1.1 periods.
        self.DeclarePeriodicDiscreteUpdateEvent(
            self.period, DRIVER_PHASE * self.period, self._update
        )

    def _reader(self, rows):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._xd).value()[rows])

        return calc

    def _dropped(self, context) -> float:
        counts = self._counts.Eval(context).tolist()
        return float(sum(counts[i] for i in _DROPS))

    def _calc_rejections(self, context, output):
        x = context.get_discrete_state(self._xd).value()
        output.SetFromVector([*x[_REJ], self._dropped(context)])

    def _calc_driver(self, context, output):
        x = context.get_discrete_state(self._xd).value()
        rejected = float(np.sum(x[_REJ])) + self._dropped(context)
        output.SetFromVector([x[_STATE], x[_REASON], x[_APPLIED], rejected])

    def hold_torque(self, q, v, q_hold, tau_hold) -> np.ndarray:
        """tau_hold - (tau_g(q) - tau_g(q_hold)) + M(q) (w^2 (q_hold - q) - 2 zeta w v),
        saturated [N m]."""
        q, v, q_hold = (np.asarray(a, dtype=float) for a in (q, v, q_hold))
        plant, context = self._arm.plant, self._arm_context
        plant.SetPositions(context, q_hold)
        tau_g_hold = plant.CalcGravityGeneralizedForces(context)
        plant.SetPositions(context, q)
        tau = (
            np.asarray(tau_hold, dtype=float)
            - (plant.CalcGravityGeneralizedForces(context) - tau_g_hold)
            + plant.CalcMassMatrix(context)
            @ (self.hold_stiffness * (q_hold - q) - self.hold_damping * v)
        )
        return saturate(tau, self.torque_limits)[0]

    def SetInitialTorque(self, context, tau) -> None:
        """The torque applied before the driver's first period (the arm held before the driver
        started: the hardware simulator passes the station's holding torque), in this
        system's context."""
        x = context.get_discrete_state(self._xd).value().copy()
        x[_TAU] = tau
        context.get_mutable_discrete_state(self._xd).SetFromVector(x)

    def RequestHold(self, context) -> None:
        """Holds the arm from the next period on (REASON_HOLD_REQUESTED), whatever the
        commands, until the driver restarts: a trial's STOP (this system's context)."""
        x = context.get_discrete_state(self._xd).value().copy()
        x[_STOPPED] = 1.0
        context.get_mutable_discrete_state(self._xd).SetFromVector(x)

    def PublishStopped(self, context, t_status: float) -> None:
        """Publishes a status after the (simulated) plant stopped: the last encoder sample,
        zero torque, STATE_FAULTED with REASON_PLANT_STOPPED, utime from t_status [s] (later
        than every status before; this system's context)."""
        x = context.get_discrete_state(self._xd).value().copy()
        status = arm_status_t()
        status.utime = utime_from_seconds(t_status)
        status.joint_position = self._q.Eval(context).tolist()
        status.joint_velocity = [0.0, 0.0, 0.0]
        status.joint_torque = [0.0, 0.0, 0.0]
        status.last_command_sequence = int(x[_APPLIED])
        status.commands_rejected = int(np.sum(x[_REJ]) + self._dropped(context))
        status.driver_state = arm_status_t.STATE_FAULTED
        status.reason = arm_status_t.REASON_PLANT_STOPPED
        self._lcm.Publish(self.channel, messages.seal(status), t_status)

    def _examine(self, x, command, t) -> None:
        """A new command: accept it (x updated) or count why not."""
        if x[_FIRST] == _NONE:
            x[_REJ.start + REJECTION_NAMES.index("before_start")] += 1
            return
        age = t - command.utime / 1e6
        if abs(age) > self.command_timeout * (1 + 1e-9):
            x[_REJ.start + REJECTION_NAMES.index("stale")] += 1
            return
        tau = command.joint_torque
        if command.mode == arm_command_t.MODE_TORQUE and any(
            abs(a) > b for a, b in zip(tau, self._limit_list, strict=True)
        ):
            x[_REJ.start + REJECTION_NAMES.index("out_of_limits")] += 1
            return
        x[_APPLIED], x[_ACCEPT_TIME], x[_MODE] = command.sequence, t, command.mode
        if command.mode == arm_command_t.MODE_TORQUE:
            x[_TAU] = tau  # a MODE_HOLD's joint_torque is ignored: the hold starts bumplessly

    def _update(self, context, discrete_state):
        t = context.get_time()
        x = context.get_discrete_state(self._xd).value().copy()
        command = self._command.Eval(context)
        if command is not None and command.sequence != x[_LAST_SEEN]:
            x[_LAST_SEEN] = command.sequence
            self._examine(x, command, t)
        q, v = self._q.Eval(context), self._v.Eval(context)
        reason = arm_status_t.REASON_NONE
        if self._estop.Eval(context)[0] > 0.5:
            reason = arm_status_t.REASON_ESTOP
        elif x[_STOPPED] > 0.5:
            reason = arm_status_t.REASON_HOLD_REQUESTED
        elif x[_APPLIED] == 0:
            reason = arm_status_t.REASON_NO_COMMAND
        elif t - x[_ACCEPT_TIME] > self.command_timeout * (1 + 1e-9):
            reason = arm_status_t.REASON_COMMAND_TIMEOUT
        elif x[_MODE] == arm_command_t.MODE_HOLD:
            reason = arm_status_t.REASON_HOLD_REQUESTED
        if reason == arm_status_t.REASON_NONE:
            x[_STATE], x[_REASON] = arm_status_t.STATE_RUNNING, reason
            tau = x[_TAU].copy()
        else:
            if x[_STATE] != arm_status_t.STATE_HOLDING or x[_FIRST] == _NONE:
                x[_QHOLD], x[_THOLD] = q, x[_TAU]  # hold where and as holding began
            x[_STATE], x[_REASON] = arm_status_t.STATE_HOLDING, reason
            tau = self.hold_torque(q, v, x[_QHOLD], x[_THOLD])
        self._publish_status(context, x, q, v)
        if x[_FIRST] == _NONE:
            x[_FIRST] = t  # the first status is out: commands from now on may be accepted
        x[_TAU] = tau  # while holding, the accepted command's torque is not kept
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)

    def statuses_published(self, context) -> int:
        """How many arm statuses this driver has published (its context)."""
        return int(context.get_discrete_state(self._xd).value()[_NSTATUS])

    def _publish_status(self, context, x, q, v) -> None:
        """Publishes this period's encoder sample (q, v: its position_measured and
        velocity_estimated) unless the encoders have not sampled since the last status."""
        t_status = self._t_status.Eval(context)[0]
        if t_status <= x[_LAST_STATUS]:
            return  # the encoders have not sampled since the last status
        x[_LAST_STATUS] = t_status
        status = arm_status_t()
        status.utime = utime_from_seconds(t_status)
        status.joint_position, status.joint_velocity = q.tolist(), v.tolist()
        status.joint_torque = self._tau_measured.Eval(context).tolist()
        state, reason, applied = x[[_STATE, _REASON, _APPLIED]].tolist()
        status.last_command_sequence = int(applied)
        status.commands_rejected = int(sum(x[_REJ].tolist()) + self._dropped(context))
        status.driver_state, status.reason = int(state), int(reason)
        self._lcm.Publish(self.channel, messages.seal(status), context.get_time())
        x[_NSTATUS] += 1


class MocapPublisher(LeafSystem):
    """Publishes each newly delivered camera frame as a mocap_frame_t (frame_number =
    round(capture_time * rate): gaps are the camera's dropped frames).

    Args:
        lcm, channel: where to publish. rate: the camera's rate [Hz]. period: how often the
        camera's output is checked [s].

    Input ports:
        object_pose (3): (x_T, y_T [m], theta_T [rad]); capture_time (1) [s] (-inf: none).
    Output ports:
        published (1): frames published.
    """

    def __init__(self, lcm, channel: str, rate: float, period: float):
        super().__init__()
        self._lcm, self.channel, self.rate = lcm, channel, float(rate)
        self._pose = self.DeclareVectorInputPort("object_pose", 3)
        self._capture_time = self.DeclareVectorInputPort("capture_time", 1)
        self._xd = self.DeclareDiscreteState(np.array([-np.inf, 0.0]))
        self.DeclareVectorOutputPort(
            "published",
            1,
            lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._xd).value()[1]
            ),
            prerequisites_of_calc={self.discrete_state_ticket(self._xd)},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), 0.0, self._update)

    def _update(self, context, discrete_state):
        last, count = context.get_discrete_state(self._xd).value()
        capture_time = self._capture_time.Eval(context)[0]
        if not capture_time > last:
            return
        frame = mocap_frame_t()
        frame.capture_utime = utime_from_seconds(capture_time)
        frame.frame_number = round(capture_time * self.rate)
        frame.x_T, frame.y_T, frame.theta_T = self._pose.Eval(context).tolist()
        frame.tracking_valid = True
        self._lcm.Publish(self.channel, messages.seal(frame), context.get_time())
        discrete_state.get_mutable_vector(self._xd).SetFromVector([capture_time, count + 1])


# The plant's termination events (PlanarStationPlant) -> object_truth_t.stop_event.
STOP_EVENTS = {
    "contact_lost": object_truth_t.EVENT_CONTACT_LOST,
    "friction_cone_exceeded": object_truth_t.EVENT_FRICTION_CONE_EXCEEDED,
    "off_plate_edge": object_truth_t.EVENT_OFF_PLATE_EDGE,
    "joint_velocity_limit": object_truth_t.EVENT_JOINT_VELOCITY_LIMIT,
}


class TruthPublisher(LeafSystem):
    """Publishes the simulated truth as object_truth_t every period (the hardware simulator
    only: what a run against it is judged by; docs/hardware.md).

    Args:
        lcm, channel: where to publish.
        model: the truth's object model (dynamics.PlanarRollingModel, with the trial's draws).
        home: the home hand position (x, y) in T [m], the origin of {s}.
        period: [s] (250 Hz: the camera's rate).
        trial_number: the trial (-1: none started).
        sequence: an iterator of sequence numbers shared by every publisher of the process
            (next() gives 1, 2, ...), so the order key increases across trials.

    Input ports:
        object_state (10): the planar state in {s}; arm_state (6); contact_wrench (3).
    """

    def __init__(self, lcm, channel: str, model, home, period: float, trial_number, sequence):
        super().__init__()
        self._lcm, self.channel, self.model = lcm, channel, model
        self.home = np.asarray(home, dtype=float)
        self.trial_number, self._sequence = int(trial_number), sequence
        self._object = self.DeclareVectorInputPort("object_state", 10)
        self._arm = self.DeclareVectorInputPort("arm_state", 6)
        self._wrench = self.DeclareVectorInputPort("contact_wrench", 3)
        self.DeclarePeriodicPublishEvent(float(period), 0.0, self._publish)

    def message(self, t: float, xo, arm_state, wrench, stop_event: int):
        """The object_truth_t at time t [s] (its sequence drawn from the shared iterator)."""
        xo = np.asarray(xo, dtype=float)
        px, pz, theta = (float(v) for v in self.model.object_pose_planar(xo))
        vx, vz, dtheta = (float(v) for v in self.model.object_velocity(xo))
        m = object_truth_t()
        m.utime, m.sequence, m.trial_number = (
            utime_from_seconds(t),
            next(self._sequence),
            self.trial_number,
        )
        m.x_T, m.y_T, m.theta_T = float(self.home[0] + px), float(self.home[1] + pz), -theta
        m.vx_T, m.vy_T, m.omega_T = vx, vz, -dtheta
        m.s_o, m.u_h, m.ds_o, m.du_h = (float(xo[i]) for i in (3, 4, 8, 9))
        m.object_state = xo.tolist()
        m.arm_state = np.asarray(arm_state, dtype=float).tolist()
        m.contact_wrench = np.asarray(wrench, dtype=float).tolist()
        m.stop_event = int(stop_event)
        return m

    def publish_at(self, context, t: float, stop_event: int) -> None:
        """Publishes the truth of this system's context stamped t [s] with stop_event (after
        the plant stopped: its last state, the event named)."""
        m = self.message(
            t,
            self._object.Eval(context),
            self._arm.Eval(context),
            self._wrench.Eval(context),
            stop_event,
        )
        self._lcm.Publish(self.channel, messages.seal(m), t)

    def _publish(self, context):
        self.publish_at(context, context.get_time(), object_truth_t.EVENT_NONE)
