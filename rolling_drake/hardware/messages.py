"""The station's LCM messages (rolling_drake_lcm, docs/hardware.md): sealing with a checksum,
and the receiver's checks.

Integrity: every message carries `checksum`, the CRC-32 (zlib.crc32) of the message encoded
with checksum = 0, stored as a signed int32. A receiver accepts a message only if it decodes
(LCM fingerprint, length, canonical bytes), its checksum matches, and every field is valid
(finite numbers, known enum codes, non-negative counters); `decode_checked` names the first
failure. The sequence order (a key that must strictly increase) is the receiver's to check:
`order_key`.

Fast path: a type whose fields all have fixed sizes (all but experiment_control_t) is encoded
and decoded with one struct.Struct for the whole message (FixedCodec), byte for byte what the
lcm-gen code writes and reads (tests/test_hardware_fast_paths.py compares the two on random
and corrupted messages); `decode_checked(..., fast=False)` and `seal(..., fast=False)` take
the generated code's path.
"""

from __future__ import annotations

import math
import struct
import zlib

from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
    object_truth_t,
)

MESSAGE_TYPES = (arm_command_t, arm_status_t, mocap_frame_t, experiment_control_t, object_truth_t)
# experiment_control_t.experiment: a name of lower-case letters, digits and underscores.
EXPERIMENT_NAME_LIMIT = 64  # [characters]

# Why a message was dropped (the receivers' counters, in this order after `accepted`).
MALFORMED, BAD_CHECKSUM, INVALID, OUT_OF_SEQUENCE = (
    "malformed",
    "bad_checksum",
    "invalid",
    "out_of_sequence",
)
DROP_REASONS = (MALFORMED, BAD_CHECKSUM, INVALID, OUT_OF_SEQUENCE)


class MessageRejected(Exception):
    """A received message that must be dropped; `reason` is one of DROP_REASONS."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


# Every type's last field is `checksum` (int32, big-endian): the last 4 bytes of its encoding.
_CHECKSUM_BYTES = 4
_ZERO_CHECKSUM = bytes(_CHECKSUM_BYTES)
_CHECKSUM = struct.Struct(">i")


def _signed(crc: int) -> int:
    return crc - (1 << 32) if crc >= (1 << 31) else crc


def _crc_of_encoding(data: bytes) -> int:
    """The checksum of an encoded message: the CRC-32 of `data` with its checksum bytes zero."""
    body = memoryview(data)[:-_CHECKSUM_BYTES]
    return _signed(zlib.crc32(_ZERO_CHECKSUM, zlib.crc32(body)))


# struct codes of the LCM primitive types (big-endian, as lcm-gen's Python writes them).
_STRUCT_CODES = {
    "int8_t": "b",
    "int16_t": "h",
    "int32_t": "i",
    "int64_t": "q",
    "float": "f",
    "double": "d",
    "boolean": "b",
    "byte": "B",
}


class FixedCodec:
    """One struct.Struct for a whole message of fixed-size fields (the lcm-gen class's
    __slots__, __typenames__ and __dimensions__): encode and decode as the generated code does,
    without its per-field BytesIO reads and writes.

    Raises:
        ValueError: a field of variable size (a string, a nested type, a variable-length or
            multi-dimensional array).
    """

    def __init__(self, message_type):
        self.message_type = message_type
        self.fingerprint = message_type().encode()[:8]  # LCM's 8-byte type fingerprint
        fields, codes = [], ">"
        for name, typename, dims in zip(
            message_type.__slots__,
            message_type.__typenames__,
            message_type.__dimensions__,
            strict=True,
        ):
            code = _STRUCT_CODES.get(typename)
            if (
                code is None
                or dims is not None
                and (len(dims) != 1 or not isinstance(dims[0], int))
            ):
                raise ValueError(f"{message_type.__name__}.{name}: not of a fixed size")
            count = None if dims is None else dims[0]
            fields.append((name, count, typename == "boolean"))
            codes += code if count is None else f"{count}{code}"
        self.fields = tuple(fields)
        self.struct = struct.Struct(codes)
        self.size = len(self.fingerprint) + self.struct.size

    def encode(self, message) -> bytes:
        """message.encode()'s bytes."""
        values = []
        for name, count, _ in self.fields:
            value = getattr(message, name)
            if count is None:
                values.append(value)
            else:
                values.extend(value[:count])
        return self.fingerprint + self.struct.pack(*values)

    def decode(self, data: bytes):
        """The message of `data` (arrays as tuples, booleans as bool, like the generated
        decode).

        Raises:
            MessageRejected: malformed (wrong length, type or a boolean byte other than 0 / 1:
                what the generated decode and the canonical re-encoding reject).
        """
        name = self.message_type.__name__
        if len(data) != self.size:
            raise MessageRejected(MALFORMED, f"{len(data)} bytes, expected {self.size}")
        if data[: len(self.fingerprint)] != self.fingerprint:
            raise MessageRejected(MALFORMED, f"{name}: Decode error")
        values = self.struct.unpack_from(data, len(self.fingerprint))
        message = object.__new__(self.message_type)
        i = 0
        for field, count, boolean in self.fields:
            if count is None:
                value = values[i]
                if boolean:
                    if value not in (0, 1):
                        raise MessageRejected(MALFORMED, f"{name}: not canonically encoded")
                    value = bool(value)
                i += 1
            else:
                value = values[i : i + count]
                if boolean:
                    if any(v not in (0, 1) for v in value):
                        raise MessageRejected(MALFORMED, f"{name}: not canonically encoded")
                    value = tuple(bool(v) for v in value)
                i += count
            setattr(message, field, value)
        return message


def _fixed_codec(message_type):
    try:
        return FixedCodec(message_type)
    except ValueError:
        return None


CODECS = {t: c for t in MESSAGE_TYPES if (c := _fixed_codec(t)) is not None}


def seal(message, *, fast: bool = True) -> bytes:
    """Sets message.checksum and returns the encoded bytes (what a sender publishes); `fast`:
    through the type's FixedCodec when it has one."""
    codec = CODECS.get(type(message)) if fast else None
    message.checksum = 0
    data = message.encode() if codec is None else codec.encode(message)
    message.checksum = _signed(zlib.crc32(data))
    return data[:-_CHECKSUM_BYTES] + _CHECKSUM.pack(message.checksum)


def _finite(values, name: str) -> None:
    for v in values if isinstance(values, list | tuple) else (values,):
        if not math.isfinite(v):
            raise MessageRejected(INVALID, f"{name} must be finite, got {v!r}")


def _non_negative(value, name: str) -> None:
    if value < 0:
        raise MessageRejected(INVALID, f"{name} must be >= 0, got {value}")


def _one_of(value, allowed, name: str) -> None:
    if value not in allowed:
        raise MessageRejected(INVALID, f"{name} must be one of {sorted(allowed)}, got {value}")


def _check_arm_command(m) -> None:
    _non_negative(m.utime, "utime")
    if m.sequence < 1:
        raise MessageRejected(INVALID, f"sequence must be >= 1, got {m.sequence}")
    _one_of(m.mode, {arm_command_t.MODE_TORQUE, arm_command_t.MODE_HOLD}, "mode")
    _finite(m.joint_torque, "joint_torque")


_DRIVER_STATES = {
    arm_status_t.STATE_RUNNING,
    arm_status_t.STATE_HOLDING,
    arm_status_t.STATE_FAULTED,
}
_REASONS = {
    arm_status_t.REASON_NONE,
    arm_status_t.REASON_NO_COMMAND,
    arm_status_t.REASON_COMMAND_TIMEOUT,
    arm_status_t.REASON_HOLD_REQUESTED,
    arm_status_t.REASON_ESTOP,
    arm_status_t.REASON_PLANT_STOPPED,
}


def _check_arm_status(m) -> None:
    _non_negative(m.utime, "utime")
    for name in ("joint_position", "joint_velocity", "joint_torque"):
        _finite(getattr(m, name), name)
    _non_negative(m.last_command_sequence, "last_command_sequence")
    _non_negative(m.commands_rejected, "commands_rejected")
    _one_of(m.driver_state, _DRIVER_STATES, "driver_state")
    _one_of(m.reason, _REASONS, "reason")


def _check_mocap_frame(m) -> None:
    _non_negative(m.capture_utime, "capture_utime")
    _non_negative(m.frame_number, "frame_number")
    if m.tracking_valid:
        _finite([m.x_T, m.y_T, m.theta_T], "pose")


def _check_experiment_control(m) -> None:
    _non_negative(m.utime, "utime")
    if m.sequence < 1:
        raise MessageRejected(INVALID, f"sequence must be >= 1, got {m.sequence}")
    _one_of(
        m.command,
        {
            experiment_control_t.START_TRIAL,
            experiment_control_t.STOP,
            experiment_control_t.ESTOP,
        },
        "command",
    )
    _non_negative(m.trial_number, "trial_number")
    _non_negative(m.seed, "seed")
    name = m.experiment
    if len(name) > EXPERIMENT_NAME_LIMIT or not all(c in _NAME_CHARACTERS for c in name):
        raise MessageRejected(
            INVALID,
            f"experiment must be at most {EXPERIMENT_NAME_LIMIT} of [a-z0-9_], got {name!r}",
        )
    if m.command == experiment_control_t.START_TRIAL and not name:
        raise MessageRejected(INVALID, "experiment must be named for START_TRIAL")


_NAME_CHARACTERS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789_")
_EVENTS = {
    object_truth_t.EVENT_NONE,
    object_truth_t.EVENT_CONTACT_LOST,
    object_truth_t.EVENT_FRICTION_CONE_EXCEEDED,
    object_truth_t.EVENT_OFF_PLATE_EDGE,
    object_truth_t.EVENT_JOINT_VELOCITY_LIMIT,
    object_truth_t.EVENT_OTHER,
}


def _check_object_truth(m) -> None:
    _non_negative(m.utime, "utime")
    if m.sequence < 1:
        raise MessageRejected(INVALID, f"sequence must be >= 1, got {m.sequence}")
    if m.trial_number < -1:
        raise MessageRejected(INVALID, f"trial_number must be >= -1, got {m.trial_number}")
    for name in (
        "x_T",
        "y_T",
        "theta_T",
        "vx_T",
        "vy_T",
        "omega_T",
        "s_o",
        "u_h",
        "ds_o",
        "du_h",
        "object_state",
        "arm_state",
        "contact_wrench",
    ):
        _finite(getattr(m, name), name)
    _one_of(m.stop_event, _EVENTS, "stop_event")


_CHECKS = {
    arm_command_t: _check_arm_command,
    arm_status_t: _check_arm_status,
    mocap_frame_t: _check_mocap_frame,
    experiment_control_t: _check_experiment_control,
    object_truth_t: _check_object_truth,
}
_ORDER = {
    arm_command_t: lambda m: m.sequence,
    arm_status_t: lambda m: m.utime,
    mocap_frame_t: lambda m: m.frame_number,
    experiment_control_t: lambda m: m.sequence,
    object_truth_t: lambda m: m.sequence,
}


def decode_checked(message_type, data: bytes, *, fast: bool = True):
    """Decodes `data` as `message_type` and checks it (module docstring); `fast`: through the
    type's FixedCodec when it has one (the same verdicts as the generated code's path).

    Raises:
        MessageRejected: with reason malformed (wrong type, truncated, trailing bytes),
            bad_checksum or invalid (a field out of range or non-finite).
    """
    data = bytes(data)
    codec = CODECS.get(message_type) if fast else None
    if codec is not None:
        message = codec.decode(data)
    else:
        try:
            message = message_type.decode(data)
        except (ValueError, struct.error, TypeError) as e:
            raise MessageRejected(MALFORMED, f"{message_type.__name__}: {e}") from None
        encoded = message.encode()
        if len(encoded) != len(data):
            raise MessageRejected(MALFORMED, f"{len(data)} bytes, expected {len(encoded)}")
        if encoded != data:  # e.g. a boolean byte other than 0 / 1
            raise MessageRejected(MALFORMED, f"{message_type.__name__}: not canonically encoded")
    if _crc_of_encoding(data) != message.checksum:
        raise MessageRejected(BAD_CHECKSUM, f"{message_type.__name__}: checksum mismatch")
    _CHECKS[message_type](message)
    return message


def order_key(message) -> int:
    """The message's sequence key (must strictly increase from one accepted message to the
    next): arm_command_t, experiment_control_t and object_truth_t `sequence`, arm_status_t
    `utime`, mocap_frame_t `frame_number`."""
    return _ORDER[type(message)](message)
