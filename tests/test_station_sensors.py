"""MocapCamera and JointEncoders: the station's sensors (RD-6 item 5)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.config.station import CameraParams, EncoderParams
from rolling_drake.errors import OptionsError
from rolling_drake.systems.joint_encoders import JointEncoders
from rolling_drake.systems.mocap_camera import MocapCamera, mocap_frame_draws

RATE = 250.0
PERIOD = 1.0 / RATE


def _ramp(values_at_0, slopes, duration=100.0):
    """A TrajectorySource of values_at_0 + slopes t (linear, so first-order hold is exact)."""
    start, slope = np.asarray(values_at_0, float), np.asarray(slopes, float)
    samples = np.column_stack([start, start + duration * slope])
    return TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, duration], samples))


def _camera_diagram(params, seed, source):
    builder = DiagramBuilder()
    camera = builder.AddNamedSystem("camera", MocapCamera(params, seed))
    src = builder.AddSystem(source)
    builder.Connect(src.get_output_port(), camera.GetInputPort("true_pose"))
    diagram = builder.Build()
    return diagram, camera


def _delivered_frames(params, seed, n_frames, pose=(0.1, 0.2, 0.3)):
    """(capture index or -1, pose) seen just before each next capture, frames 0..n-1."""
    diagram, camera = _camera_diagram(params, seed, ConstantVectorSource(np.array(pose)))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    camera_context = camera.GetMyContextFromRoot(context)
    seen = []
    for k in range(n_frames):
        simulator.AdvanceTo(k * PERIOD + params.latency + 0.5 * PERIOD)
        t_c = camera.GetOutputPort("capture_time").Eval(camera_context)[0]
        pose_out = camera.GetOutputPort("object_pose").Eval(camera_context).copy()
        seen.append((round(t_c * RATE) if math.isfinite(t_c) else -1, pose_out))
    return seen


def test_noise_statistics():
    params = CameraParams(position_noise=2e-4, angle_noise=3e-3)
    n = 20000
    noise = np.array([mocap_frame_draws(params, 7, k).noise for k in range(n)])
    sigma = np.array([2e-4, 2e-4, 3e-3])
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert np.all(np.abs(noise.std(axis=0) - sigma) < 4 * sigma / math.sqrt(2 * n))
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 4 / math.sqrt(n)


def test_delivered_frames_are_the_draws():
    # The system delivers truth + the frame's own noise, and loses exactly the dropped frames.
    params = CameraParams(drop_rate=0.2, latency=0.004)
    pose = np.array([0.1, 0.2, 0.3])
    seen = _delivered_frames(params, 3, 60, pose)
    last = -1
    for k, (index, value) in enumerate(seen):
        draws = mocap_frame_draws(params, 3, k)
        if not draws.dropped:
            last = k
            np.testing.assert_allclose(value, pose + draws.noise, atol=1e-15)
        assert index == last


def test_drop_fraction_within_three_sigma():
    params = CameraParams(drop_rate=0.01)
    n = 30000
    dropped = sum(mocap_frame_draws(params, 11, k).dropped for k in range(n))
    assert abs(dropped - n * 0.01) <= 3 * math.sqrt(n * 0.01 * 0.99)


def test_latency_exact():
    # A ramp x_T = t: each delivered frame carries its capture time's value, and frame k shows
    # up exactly at t_k + latency (latency not a multiple of the period).
    params = CameraParams(position_noise=0.0, angle_noise=0.0, drop_rate=0.0, latency=0.0061)
    diagram, camera = _camera_diagram(params, 0, _ramp([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    camera_context = camera.GetMyContextFromRoot(context)
    for k in range(1, 12):
        t_k = k * PERIOD
        simulator.AdvanceTo(t_k + params.latency - 1e-7)
        assert camera.GetOutputPort("capture_time").Eval(camera_context)[0] == pytest.approx(
            t_k - PERIOD, abs=1e-12
        )
        simulator.AdvanceTo(t_k + params.latency + 1e-7)
        t_c = camera.GetOutputPort("capture_time").Eval(camera_context)[0]
        assert t_c == pytest.approx(t_k, abs=1e-12)
        assert camera.GetOutputPort("object_pose").Eval(camera_context)[0] == pytest.approx(
            t_k, abs=1e-12
        )


def test_occlusion_bursts_of_the_stated_length():
    # 2 bursts/s of 40 ms (10 frames at 250 Hz), no drops: missing frames come in runs of 10
    # (two bursts closer than 10 frames merge into a longer run).
    params = CameraParams(drop_rate=0.0, latency=0.0, occlusion_rate=2.0, occlusion_length=0.04)
    n = 5000
    seen = _delivered_frames(params, 5, n)
    missing = [index != k for k, (index, _) in enumerate(seen)]
    runs, length = [], 0
    for m in missing + [False]:
        if m:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    starts = sum(mocap_frame_draws(params, 5, k).burst_start for k in range(n))
    expected = 2.0 * n * PERIOD
    assert abs(starts - expected) <= 3 * math.sqrt(expected)
    assert min(runs) == 10
    assert sum(r == 10 for r in runs) >= 0.8 * len(runs)
    assert sum(runs) <= 10 * starts


def test_reproducible_with_the_seed():
    params = CameraParams(drop_rate=0.1)
    a = _delivered_frames(params, 42, 40)
    b = _delivered_frames(params, 42, 40)
    c = _delivered_frames(params, 43, 40)
    assert all(i == j and np.array_equal(p, q) for (i, p), (j, q) in zip(a, b, strict=True))
    assert any(not np.array_equal(p, q) for (_, p), (_, q) in zip(a, c, strict=True))


def test_fresh_flag():
    # An occlusion of 5 frames: fresh until the latest frame is two periods old, then 0.
    params = CameraParams(drop_rate=0.0, latency=0.004, occlusion_rate=0.0)
    diagram, camera = _camera_diagram(params, 0, ConstantVectorSource(np.zeros(3)))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    camera_context = camera.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.001)
    assert camera.GetOutputPort("fresh").Eval(camera_context)[0] == 0.0  # no frame yet
    assert camera.GetOutputPort("capture_time").Eval(camera_context)[0] == -math.inf
    simulator.AdvanceTo(0.0405)
    assert camera.GetOutputPort("fresh").Eval(camera_context)[0] == 1.0
    late = _camera_diagram(dc.replace(params, latency=0.02), 0, ConstantVectorSource(np.zeros(3)))
    simulator = Simulator(late[0])
    simulator.AdvanceTo(0.1)
    assert late[1].GetOutputPort("fresh").Eval(late[1].GetMyContextFromRoot(
        simulator.get_context()))[0] == 0.0  # fmt: skip


def test_camera_bad_arguments_named():
    with pytest.raises(OptionsError, match="camera.drop_rate"):
        MocapCamera(CameraParams(drop_rate=1.5), 0)
    with pytest.raises(OptionsError, match="camera.seed"):
        MocapCamera(CameraParams(), -1)


def _encoder_run(params, q0, v, duration):
    builder = DiagramBuilder()
    encoders = builder.AddNamedSystem("encoders", JointEncoders(params))
    source = builder.AddSystem(_ramp([*q0, *v], [*v, 0.0, 0.0, 0.0]))
    builder.Connect(source.get_output_port(), encoders.GetInputPort("arm_state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = encoders.GetMyContextFromRoot(simulator.get_mutable_context())
    samples = []
    for k in range(round(duration * params.rate)):
        simulator.AdvanceTo((k + 0.5) / params.rate)
        samples.append(
            [encoders.GetOutputPort(name).Eval(context).copy()
             for name in ("position_measured", "velocity_estimated", "status_time")]
        )  # fmt: skip
    return encoders, samples


def test_quantization_step():
    params = EncoderParams(counts_per_revolution=4096)
    q0, v = np.array([0.3, -1.2, 2.0]), np.array([0.7, -0.4, 0.1])
    encoders, samples = _encoder_run(params, q0, v, 0.05)
    step = 2 * math.pi / 4096
    assert encoders.step == step
    for k, (q_m, _, t) in enumerate(samples):
        counts = q_m / step
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
        assert np.all(np.abs(q_m - (q0 + v * t[0])) <= step / 2 + 1e-12)
        assert t[0] == pytest.approx(k / params.rate, abs=1e-12)


def test_velocity_estimate_converges():
    params = EncoderParams()  # 2^18 counts, 1 kHz, 100 Hz cutoff
    v = np.array([1.5, -0.8, 3.0])
    _, samples = _encoder_run(params, [0.1, 0.2, 0.3], v, 0.2)
    estimates = np.array([s[1] for s in samples])
    step, dt = 2 * math.pi / params.counts_per_revolution, 1.0 / params.rate
    tail = estimates[100:]  # after 100 ms, 60 filter time constants
    assert np.all(np.abs(tail - v) <= step / dt)
    np.testing.assert_allclose(tail.mean(axis=0), v, atol=0.05 * step / dt)
    np.testing.assert_array_equal(estimates[0], np.zeros(3))  # no velocity at the start
