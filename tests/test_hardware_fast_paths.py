"""The RD-9 hot loops' fast paths agree with the generic ones: the whole-message struct codec
(hardware.messages.FixedCodec) with the lcm-gen code, byte for byte and verdict for verdict on
random and corrupted messages; the receiver's immutable state with a deep copy."""

import copy
import math
import zlib

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from rolling_drake.config.station import EncoderParams
from rolling_drake.hardware import messages
from rolling_drake.hardware.interface import Accepted, LcmMessageReceiver
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
    object_truth_t,
)
from rolling_drake.hardware.watchdog import ESTOP, STALE_ARM_STATUS, StreamWatchdog
from rolling_drake.systems.joint_encoders import JointEncoders

FIXED = (arm_command_t, arm_status_t, mocap_frame_t, object_truth_t)
_RANGES = {"int8_t": 7, "int16_t": 15, "int32_t": 31, "int64_t": 63}


def _random_message(message_type, rng):
    m = message_type()
    for name, typename, dims in zip(
        message_type.__slots__,
        message_type.__typenames__,
        message_type.__dimensions__,
        strict=True,
    ):
        if name == "checksum":
            continue

        def draw(typename=typename):
            if typename == "double":
                return float(rng.choice([rng.normal() * 10.0 ** rng.integers(-3, 4), 0.0]))
            if typename == "boolean":
                return bool(rng.integers(2))
            bits = _RANGES[typename]
            return int(rng.integers(-(2**bits), 2**bits - 1))

        setattr(m, name, draw() if dims is None else [draw() for _ in range(dims[0])])
    return m


def _verdict(message_type, data, fast):
    try:
        m = messages.decode_checked(message_type, data, fast=fast)
    except messages.MessageRejected as e:
        return ("rejected", e.reason)
    return ("accepted", repr([(s, getattr(m, s)) for s in message_type.__slots__]))  # nan


def test_only_the_string_type_lacks_a_codec():
    assert set(messages.CODECS) == set(FIXED)
    with pytest.raises(ValueError, match="experiment"):
        messages.FixedCodec(experiment_control_t)


@pytest.mark.parametrize("message_type", FIXED)
def test_codec_encodes_and_decodes_as_the_generated_code(message_type):
    rng = np.random.default_rng(7)
    codec = messages.CODECS[message_type]
    for _ in range(200):
        m = _random_message(message_type, rng)
        assert codec.encode(m) == m.encode()
        data = m.encode()
        fast, generic = codec.decode(data), message_type.decode(data)
        for name in message_type.__slots__:
            a, b = getattr(fast, name), getattr(generic, name)
            assert type(a) is type(b) and a == b, name
        # seal's checksum is the CRC-32 of the encoding with checksum 0 (as int32).
        m.checksum = 0
        crc = zlib.crc32(m.encode())
        sealed = messages.seal(m)
        assert m.checksum == (crc - 2**32 if crc >= 2**31 else crc)
        assert sealed == m.encode() == messages.seal(copy.copy(m), fast=False)


@pytest.mark.parametrize("message_type", FIXED)
def test_fast_and_generic_checks_agree_on_corrupted_messages(message_type):
    rng = np.random.default_rng(11)
    reasons = set()
    for _ in range(20):
        m = _random_message(message_type, rng)
        data = messages.seal(m)
        bad = [data, data[:-1], data + b"\x00", data[:8], b"", arm_command_t().encode()]
        for i in range(len(data)):  # every byte, and every boolean byte's non-canonical 2
            flipped = bytearray(data)
            flipped[i] ^= 1 << int(rng.integers(8))
            bad.append(bytes(flipped))
            two = bytearray(data)
            two[i] = 2
            bad.append(bytes(two))
        nan = copy.copy(m)
        doubles = [n for n, t in zip(m.__slots__, m.__typenames__, strict=True) if t == "double"]
        value = getattr(nan, doubles[0])
        setattr(nan, doubles[0], math.nan if not isinstance(value, list) else [math.nan] * 3)
        bad.append(messages.seal(nan))
        for data in bad:
            fast, generic = _verdict(message_type, data, True), _verdict(message_type, data, False)
            assert fast == generic, data
            reasons.add(fast[1] if fast[0] == "rejected" else "accepted")
    assert {messages.MALFORMED, messages.BAD_CHECKSUM, messages.INVALID} <= reasons


def test_receiver_state_is_shared_by_copies_and_empty_drains_keep_it():
    accepted = Accepted("message", 3)
    assert copy.deepcopy(accepted) is accepted and copy.copy(accepted) is accepted
    lcm = DrakeLcm("memq://")
    receiver = LcmMessageReceiver(lcm, "STATUS", arm_status_t, 0.001)
    simulator = Simulator(receiver)
    simulator.Initialize()
    context = simulator.get_mutable_context()
    status = arm_status_t()
    status.utime, status.joint_position = 5, [0.25, 0.5, 0.75]
    status.driver_state = arm_status_t.STATE_RUNNING
    lcm.Publish("STATUS", messages.seal(status))
    lcm.HandleSubscriptions(0)
    simulator.AdvanceTo(0.001)
    got = receiver.GetOutputPort("message").Eval(context)
    assert got.utime == 5 and got.joint_position == (0.25, 0.5, 0.75)
    held = context.get_abstract_state(0).get_value()
    assert held.message.utime == 5 and context.Clone().get_abstract_state(0).get_value() is held
    assert receiver.counts(context)["accepted"] == 1
    # Nothing pending: the updates leave the message and the counts as they were.
    simulator.AdvanceTo(0.005)
    assert context.get_abstract_state(0).get_value() is held
    assert receiver.counts(context) == {
        **dict.fromkeys(receiver.counts(context), 0),
        "received": 1,
        "accepted": 1,
    }


def test_encoders_scalar_sampling_equals_the_vector_formulas():
    # The samples and the filtered velocity, bit for bit, against quantize and the numpy
    # filter v += -expm1(-w dt) (raw - v), on a random walk that crosses count boundaries.
    params = EncoderParams(rate=1000.0, counts_per_revolution=4096, velocity_cutoff=100.0)
    encoders = JointEncoders(params)
    simulator = Simulator(encoders)
    context = simulator.get_mutable_context()
    rng = np.random.default_rng(3)
    arm = np.zeros(6)
    encoders.get_input_port().FixValue(context, arm)
    simulator.Initialize()
    q_ref, v_ref, t_ref = encoders.quantize(arm[:3]), np.zeros(3), 0.0
    gain_rate = 2.0 * math.pi * params.velocity_cutoff
    for k in range(1, 200):
        arm = arm + np.concatenate([rng.normal(0.0, 0.003, 3), np.zeros(3)])
        arm[0] = (round(arm[0] / encoders.step) + 0.5) * encoders.step  # an exact half count
        encoders.get_input_port().FixValue(context, arm)
        simulator.AdvanceTo(k / params.rate)  # samples arm at t = (k - 1) / rate
        t = encoders.GetOutputPort("status_time").Eval(context)[0]  # the sample's own time
        assert t == pytest.approx((k - 1) / params.rate, abs=1e-12)
        q = encoders.quantize(arm[:3])
        if t > t_ref:
            gain = -math.expm1(-gain_rate * (t - t_ref))
            v_ref = v_ref + gain * ((q - q_ref) / (t - t_ref) - v_ref)
        q_ref, t_ref = q, t
        out = {
            n: encoders.GetOutputPort(n).Eval(context)
            for n in ("position_measured", "velocity_estimated")
        }
        assert out["position_measured"].tobytes() == q_ref.tobytes()
        assert out["velocity_estimated"].tobytes() == v_ref.tobytes()
    assert np.abs(v_ref).max() > 0.1  # the filter moved


def test_a_paused_watchdog_skips_streams_but_sees_estops_until_reset():
    watchdog = StreamWatchdog(status_limit=0.005, camera_limit=0.02, frames=1)
    status = arm_status_t()
    status.utime = 1000
    frame = mocap_frame_t()
    frame.frame_number, frame.tracking_valid = 1, True
    watchdog.pause()
    watchdog.on_status(messages.seal(status), 0.0)
    watchdog.on_frame(messages.seal(frame), 0.0)
    assert watchdog.check(0.001).reason == STALE_ARM_STATUS and watchdog.dropped == 0
    watchdog.reset()  # ends the pause
    watchdog.on_status(messages.seal(status), 0.0)
    watchdog.on_frame(messages.seal(frame), 0.0)
    assert watchdog.check(0.001).ready and watchdog.check(0.001).driver_time == 0.001
    watchdog.pause()
    estop = experiment_control_t()
    estop.utime, estop.sequence, estop.command = 1, 1, experiment_control_t.ESTOP
    watchdog.on_control(messages.seal(estop), 0.0)
    assert watchdog.check(0.001).reason == ESTOP
