"""The LCM message types (RD-9 item 1): generated code matches lcm-gen, seal/check round trips,
and every corruption is classified (never raised as anything but MessageRejected)."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
    object_truth_t,
)

LCMTYPES = Path(messages.__file__).parent / "lcmtypes"


def _lcm_gen() -> str:
    path = Path(sys.executable).parent / "lcm-gen"
    found = str(path) if path.exists() else shutil.which("lcm-gen")
    if found is None:
        pytest.skip("lcm-gen not installed (pip install 'lcm==1.5.3', the dev extra)")
    return found


def test_generated_modules_are_lcm_gen_output(tmp_path):
    sources = sorted(LCMTYPES.glob("*.lcm"))
    assert [s.stem for s in sources] == [
        "arm_command_t",
        "arm_status_t",
        "experiment_control_t",
        "mocap_frame_t",
        "object_truth_t",
    ]
    version = subprocess.run([_lcm_gen(), "--version"], capture_output=True, text=True)
    assert "1.5.3" in version.stdout + version.stderr
    subprocess.run(
        [_lcm_gen(), "--python", "--ppath", str(tmp_path), *map(str, sources)], check=True
    )
    generated = sorted(p.name for p in (tmp_path / "rolling_drake_lcm").iterdir())
    committed = sorted(
        p.name for p in (LCMTYPES / "rolling_drake_lcm").iterdir() if p.suffix == ".py"
    )
    assert generated == committed
    for name in generated:
        assert (tmp_path / "rolling_drake_lcm" / name).read_bytes() == (
            LCMTYPES / "rolling_drake_lcm" / name
        ).read_bytes(), name


def _examples():
    c = arm_command_t()
    c.utime, c.sequence, c.mode, c.joint_torque = 1_000, 7, arm_command_t.MODE_TORQUE, [1.5, -2, 0]
    s = arm_status_t()
    s.utime, s.joint_position, s.joint_velocity = 2_000, [1.0, -1.0, 1.5], [0.1, 0.2, -0.3]
    s.joint_torque, s.last_command_sequence = [3.0, 2.0, 1.0], 7
    s.driver_state, s.reason = arm_status_t.STATE_HOLDING, arm_status_t.REASON_COMMAND_TIMEOUT
    m = mocap_frame_t()
    m.capture_utime, m.frame_number, m.x_T, m.y_T, m.theta_T = 3_000, 4, 0.55, 0.52, -0.25
    m.tracking_valid = True
    e = experiment_control_t()
    e.utime, e.sequence, e.command = 4_000, 1, experiment_control_t.START_TRIAL
    e.trial_number, e.seed, e.experiment = 3, 12345, "flip_up"
    o = object_truth_t()
    o.utime, o.sequence, o.trial_number, o.x_T, o.theta_T = 5_000, 2, 1, 0.55, -1.6
    o.object_state, o.arm_state = [0.1 * i for i in range(10)], [0.5] * 6
    o.stop_event = object_truth_t.EVENT_CONTACT_LOST
    return [c, s, m, e, o]


@pytest.mark.parametrize("message", _examples(), ids=lambda m: type(m).__name__)
def test_seal_round_trip_and_corruptions(message):
    t = type(message)
    data = messages.seal(message)
    back = messages.decode_checked(t, data)
    for name in t.__slots__:
        assert (
            list(getattr(back, name)) == list(getattr(message, name))
            if isinstance(getattr(message, name), list | tuple)
            else getattr(back, name) == getattr(message, name)
        ), name
    assert messages.order_key(back) == messages.order_key(message)
    # Truncated, extended, another type, every single flipped byte: all rejected.
    for bad, reason in ((data[:-3], "malformed"), (data + b"\0", "malformed")):
        with pytest.raises(messages.MessageRejected) as info:
            messages.decode_checked(t, bad)
        assert info.value.reason == reason
    other = next(o for o in _examples() if type(o) is not t)
    with pytest.raises(messages.MessageRejected) as info:
        messages.decode_checked(t, messages.seal(other))
    assert info.value.reason == "malformed"
    for i in range(8, len(data)):
        bad = bytearray(data)
        bad[i] ^= 0x10
        with pytest.raises(messages.MessageRejected) as info:
            messages.decode_checked(t, bytes(bad))
        assert info.value.reason in ("bad_checksum", "malformed"), i


def test_invalid_fields_are_named():
    c, s, m, e, o = _examples()
    c.joint_torque = [math.nan, 0.0, 0.0]
    s.reason = 99
    m.theta_T = math.inf
    e.command = 0
    o.object_state = [math.nan] * 10
    for message, field in (
        (c, "joint_torque"),
        (s, "reason"),
        (m, "pose"),
        (e, "command"),
        (o, "object_state"),
    ):
        with pytest.raises(messages.MessageRejected) as info:
            messages.decode_checked(type(message), messages.seal(message))
        assert info.value.reason == "invalid" and field in str(info.value)
    m.tracking_valid = False  # an untracked frame's pose is not checked
    assert messages.decode_checked(mocap_frame_t, messages.seal(m)).tracking_valid is False


def test_start_trial_names_its_experiment():
    e = _examples()[3]
    for name in ("", "Damping", "x" * 65, "flip-up"):
        e.experiment = name
        with pytest.raises(messages.MessageRejected) as info:
            messages.decode_checked(experiment_control_t, messages.seal(e))
        assert info.value.reason == "invalid" and "experiment" in str(info.value), name
    e.command, e.experiment = experiment_control_t.STOP, ""  # only START_TRIAL needs one
    assert messages.decode_checked(experiment_control_t, messages.seal(e)).experiment == ""
