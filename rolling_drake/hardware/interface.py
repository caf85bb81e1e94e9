"""LCM interface systems (RD-9): a guarded receiver for one channel, the converters from
messages to the station's contract ports, and the arm command sender.

The receiver subscribes to raw bytes (DrakeLcm.Subscribe; the diagram's LcmInterfaceSystem
dispatches them while the simulator advances) and decodes them itself, every period, with
rolling_drake.hardware.messages.decode_checked: a malformed, corrupt, invalid or
out-of-sequence message is counted on the `counts` output and dropped, never raised (a typed
LcmSubscriberSystem raises "Decode error" out of AdvanceTo). Received bytes wait in a bounded
queue owned by the system (one context per receiver at a time: a cloned context does not
share it).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_command_t, experiment_control_t
from rolling_drake.systems.mocap_camera import FRESH_PERIODS, NO_FRAME_TIME

# The receiver's `counts` output, in this order.
COUNT_NAMES = (
    "received",
    "accepted",
    *messages.DROP_REASONS,
    "overflow",
    "unusable",
)
_COUNT = {name: i for i, name in enumerate(COUNT_NAMES)}
# Discrete state of the receiver: counts, then the latch flag.
_LATCH = len(COUNT_NAMES)


class Accepted:
    """The receiver's abstract state: the latest usable message (or None) and the last accepted
    order key (or None). Never mutated once made (a drain makes a new one), so a copy of it is
    itself: Drake copies a system's whole state around every unrestricted update, and a deep
    copy of the message would cost more than the decode."""

    __slots__ = ("message", "key")

    def __init__(self, message=None, key=None):
        self.message, self.key = message, key

    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def utime_from_seconds(t: float) -> int:
    """Microseconds from seconds (rounded to the nearest)."""
    return round(t * 1e6)


class LcmMessageReceiver(LeafSystem):
    """The latest valid message of one channel, with counts of what was dropped and why.

    Args:
        lcm: the DrakeLcm to subscribe on (the diagram holds an LcmInterfaceSystem on it).
        channel: the channel name.
        message_type: the rolling_drake_lcm class.
        period: how often queued messages are decoded [s] (also once at initialization).
        usable: accepted messages for which this is False advance the sequence but are not
            kept (counted `unusable`; e.g. an untracked mocap frame). Default: all usable.
        latch: the `latched` output becomes 1.0 once an accepted message satisfies it (e.g.
            an e-stop) and stays so. Default: never.
        queue_limit: messages held between decodes; older ones are dropped (`overflow`).

    Output ports:
        message: the latest accepted, usable message (abstract; None before the first).
        counts: COUNT_NAMES (received, accepted, malformed, bad_checksum, invalid,
            out_of_sequence, overflow, unusable) since start (8).
        latched: 1.0 once a message satisfied `latch`, else 0.0 (1).
    """

    def __init__(
        self,
        lcm,
        channel: str,
        message_type,
        period: float,
        *,
        usable=None,
        latch=None,
        queue_limit: int = 1000,
    ):
        super().__init__()
        self.channel, self.message_type, self.period = channel, message_type, float(period)
        self._usable, self._latch = usable, latch
        self._pending: deque[bytes] = deque()
        self._queue_limit = int(queue_limit)
        self._overflow = 0
        self._attached = True
        lcm.Subscribe(channel, self._on_message)
        self._latest = self.DeclareAbstractState(AbstractValue.Make(Accepted()))
        self._counts = self.DeclareDiscreteState(len(COUNT_NAMES) + 1)
        self.DeclareAbstractOutputPort(
            "message",
            lambda: AbstractValue.Make(None),
            self._calc_message,
            prerequisites_of_calc={self.abstract_state_ticket(self._latest)},
        )
        ticket = {self.discrete_state_ticket(self._counts)}
        self._counts_port = self.DeclareVectorOutputPort(
            "counts", len(COUNT_NAMES), self._calc_counts, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort("latched", 1, self._calc_latched, prerequisites_of_calc=ticket)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._drain)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._drain)

    def discard_pending(self) -> int:
        """Drops the messages received and not yet decoded (e.g. those of an earlier trial,
        before a new context starts); returns how many."""
        count = len(self._pending) + self._overflow
        self._pending.clear()
        self._overflow = 0
        return count

    def detach(self) -> None:
        """Ignores every message from now on (a DrakeLcm subscription cannot be removed: a
        retired diagram's receivers detach)."""
        self._attached = False
        self.discard_pending()

    def _on_message(self, data: bytes) -> None:  # called from LCM: must never raise
        if not self._attached:
            return
        self._pending.append(data)
        if len(self._pending) > self._queue_limit:
            self._pending.popleft()
            self._overflow += 1

    def _drain(self, context, state):
        if not self._pending and not self._overflow:
            return  # nothing arrived: the state (copied in by Drake) stays as it was
        accepted = context.get_abstract_state(self._latest).get_value()
        latest, last_key = accepted.message, accepted.key
        counts = context.get_discrete_state(self._counts).value().copy()
        counts[_COUNT["overflow"]] += self._overflow
        counts[_COUNT["received"]] += self._overflow
        self._overflow = 0
        while self._pending:
            data = self._pending.popleft()
            counts[_COUNT["received"]] += 1
            try:
                message = messages.decode_checked(self.message_type, data)
                key = messages.order_key(message)
                if last_key is not None and key <= last_key:
                    raise messages.MessageRejected(
                        messages.OUT_OF_SEQUENCE, f"key {key} after {last_key}"
                    )
            except messages.MessageRejected as e:
                counts[_COUNT[e.reason]] += 1
                continue
            counts[_COUNT["accepted"]] += 1
            last_key = key
            if self._latch is not None and self._latch(message):
                counts[_LATCH] = 1.0
            if self._usable is None or self._usable(message):
                latest = message
            else:
                counts[_COUNT["unusable"]] += 1
        state.get_mutable_abstract_state(self._latest).set_value(Accepted(latest, last_key))
        state.get_mutable_discrete_state(self._counts).set_value(counts)

    def _calc_message(self, context, output):
        output.set_value(context.get_abstract_state(self._latest).get_value().message)

    def _calc_counts(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._counts).value()[:_LATCH])

    def _calc_latched(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._counts).value()[_LATCH])

    def counts(self, context) -> dict[str, int]:
        """The counts in this system's context, by name."""
        values = self._counts_port.Eval(context)
        return {name: int(v) for name, v in zip(COUNT_NAMES, values, strict=True)}


class ArmStatusDecoder(LeafSystem):
    """arm_status_t -> the station's arm ports.

    Input ports:
        status: the latest arm_status_t (abstract; None: none yet).
    Output ports:
        position_measured (3) [rad], velocity_estimated (3) [rad/s], torque_measured (3)
        [N m]: the status's joint_position, joint_velocity, joint_torque (zeros before the
        first status).
        status_time (1) [s]: utime / 1e6 (-inf before the first status: stale).
        driver (4): (driver_state, reason, last_command_sequence, commands_rejected)
        (-1, 0, 0, 0 before the first status).
    """

    def __init__(self):
        super().__init__()
        self._status = self.DeclareAbstractInputPort("status", AbstractValue.Make(None))
        for name, field in (
            ("position_measured", "joint_position"),
            ("velocity_estimated", "joint_velocity"),
            ("torque_measured", "joint_torque"),
        ):
            self.DeclareVectorOutputPort(name, 3, self._field(field))
        self.DeclareVectorOutputPort("status_time", 1, self._calc_time)
        self.DeclareVectorOutputPort("driver", 4, self._calc_driver)

    def _field(self, field: str):
        def calc(context, output):
            status = self._status.Eval(context)
            output.SetFromVector(np.zeros(3) if status is None else getattr(status, field))

        return calc

    def _calc_time(self, context, output):
        status = self._status.Eval(context)
        output.SetAtIndex(0, NO_FRAME_TIME if status is None else status.utime / 1e6)

    def _calc_driver(self, context, output):
        s = self._status.Eval(context)
        if s is None:
            output.SetFromVector([-1.0, 0.0, 0.0, 0.0])
        else:
            output.SetFromVector(
                [s.driver_state, s.reason, s.last_command_sequence, s.commands_rejected]
            )


class MocapDecoder(LeafSystem):
    """mocap_frame_t -> the station's camera ports (as MocapCamera's).

    Args:
        rate: the camera's frame rate [Hz] (fresh: at most FRESH_PERIODS / rate old).

    Input ports:
        frame: the latest tracked mocap_frame_t (abstract; None: none yet).
    Output ports:
        object_pose (3): (x_T, y_T [m], theta_T [rad]) (zeros before the first frame).
        capture_time (1) [s]: capture_utime / 1e6 (-inf before the first frame).
        fresh (1): 1.0 when t - capture_time <= FRESH_PERIODS / rate, else 0.0.
    """

    def __init__(self, rate: float):
        super().__init__()
        self.period = 1.0 / float(rate)
        self._frame = self.DeclareAbstractInputPort("frame", AbstractValue.Make(None))
        self.DeclareVectorOutputPort("object_pose", 3, self._calc_pose)
        self.DeclareVectorOutputPort("capture_time", 1, self._calc_time)
        self.DeclareVectorOutputPort("fresh", 1, self._calc_fresh)

    def _capture_time(self, context) -> float:
        frame = self._frame.Eval(context)
        return NO_FRAME_TIME if frame is None else frame.capture_utime / 1e6

    def _calc_pose(self, context, output):
        frame = self._frame.Eval(context)
        pose = np.zeros(3) if frame is None else [frame.x_T, frame.y_T, frame.theta_T]
        output.SetFromVector(pose)

    def _calc_time(self, context, output):
        output.SetAtIndex(0, self._capture_time(context))

    def _calc_fresh(self, context, output):
        age = context.get_time() - self._capture_time(context)
        output.SetAtIndex(0, 1.0 if age <= FRESH_PERIODS * self.period * (1 + 1e-9) else 0.0)


def is_estop(message) -> bool:
    """An experiment_control_t e-stop (the hardware station's operator.estop latch)."""
    return message.command == experiment_control_t.ESTOP


def is_tracked(message) -> bool:
    """A mocap frame whose pose is meaningful."""
    return bool(message.tracking_valid)


class ArmCommandSender(LeafSystem):
    """Publishes the joint-torque command every period (paced only when the simulator is paced
    to the wall clock: target_realtime_rate 1; unpaced publishing loses messages).

    Each command gets the next sequence number (1, 2, ...) and utime = the context time
    [us]. A non-finite torque is never sent: that period sends MODE_HOLD with zero torque.

    Args:
        lcm: the DrakeLcm to publish on.
        channel: the arm command channel.
        period: [s] (the controller's period).

    Input ports:
        torque (3): joint torques [N m].
    Output ports:
        sent (2): (the last sequence number sent, the number of hold commands sent for
        non-finite torques).
    """

    def __init__(self, lcm, channel: str, period: float):
        super().__init__()
        self._lcm, self.channel, self.period = lcm, channel, float(period)
        self._torque = self.DeclareVectorInputPort("torque", 3)
        self._sent = self.DeclareDiscreteState(2)
        self.DeclareVectorOutputPort(
            "sent",
            2,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._sent).value()
            ),
            prerequisites_of_calc={self.discrete_state_ticket(self._sent)},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._send)

    def _send(self, context, discrete_state):
        last, holds = context.get_discrete_state(self._sent).value().tolist()
        tau = self._torque.Eval(context).tolist()
        t = context.get_time()
        command = arm_command_t()
        command.utime = utime_from_seconds(t)
        command.sequence = int(last) + 1
        if all(map(math.isfinite, tau)):
            command.mode, command.joint_torque = arm_command_t.MODE_TORQUE, tau
        else:
            command.mode, command.joint_torque = arm_command_t.MODE_HOLD, [0.0, 0.0, 0.0]
            holds += 1
        self._lcm.Publish(self.channel, messages.seal(command), t)
        discrete_state.get_mutable_vector(self._sent).SetFromVector([command.sequence, holds])
