"""ContactEstimator against synthetic truth: the planar model integrated with a rocking plate,
seen through quantized encoders and a noisy, delayed, dropping camera (estimator_streams)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from estimator_streams import CURVE, rms_errors, rocking_truth, run_estimator, sensor_streams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from rolling_drake.config.station import StationParams
from rolling_drake.dynamics.planar_arm import (
    build_planar_arm,
    hand_body_twist,
    hand_pose,
    set_arm_state,
)
from rolling_drake.errors import ContactEstimationError, OptionsError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems import ContactEstimator
from rolling_drake.systems.contact_estimator import (
    hand_state_from_joints,
    object_pose_s_from_table,
    station_rolling_model,
)

# RD-6's targets with the default camera noise.
TARGET_S, TARGET_DS = 2e-3, 0.05


@pytest.fixture(scope="module")
def station() -> StationParams:
    return LoadScenario("planar_station").station


@pytest.fixture(scope="module")
def truth(station):
    return rocking_truth(station)


@pytest.fixture(scope="module")
def fast_truth(station):
    """A fast roll: the plate rocks harder, ds_o reaches about 13 rad/s."""
    return rocking_truth(station, plate_amplitude=0.1)


def noise_free(station: StationParams) -> StationParams:
    camera = dc.replace(
        station.camera, position_noise=0.0, angle_noise=0.0, latency=0.0, drop_rate=0.0
    )
    return dc.replace(station, camera=camera)


def test_hand_state_from_joints_matches_the_plant(station):
    arm = build_planar_arm(station.arm)
    context = arm.plant.CreateDefaultContext()
    home = arm.home_hand_position
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2.0, 2.0, 3), rng.uniform(-3.0, 3.0, 3)
        set_arm_state(arm, context, q, v)
        pose, twist = hand_state_from_joints(station.arm.link_lengths, home, q, v)
        phi, x, y = hand_pose(arm, context)
        assert math.remainder(pose[0] + phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(pose[1:], [x - home[0], y - home[1]], atol=1e-12)
        np.testing.assert_allclose(twist, hand_body_twist(arm, context), atol=1e-12)
    home_pose, _ = hand_state_from_joints(
        station.arm.link_lengths, home, station.arm.home_positions, (0, 0, 0)
    )
    np.testing.assert_allclose(home_pose, 0.0, atol=1e-12)


def test_object_pose_conversion_matches_the_model(station, truth):
    """The camera's (x_T, y_T, theta_T) of the truth converts back to the model's pose in {s}."""
    model = station_rolling_model(station, CURVE)
    home = build_planar_arm(station.arm).home_hand_position
    x = truth.x[700]
    px, pz, theta = model.object_pose_planar(x)
    pose_s = object_pose_s_from_table((px + home[0], pz + home[1], -theta), home)
    np.testing.assert_allclose(pose_s, (px, pz, theta), atol=1e-15)


def test_default_noise_meets_the_rd6_targets(station, truth):
    streams = sensor_streams(station, truth, seed=11)
    states, quality, _ = run_estimator(ContactEstimator(station, CURVE), truth, streams)
    rms_s, rms_ds = rms_errors(truth, states, settle=0.2)
    # Measured: 1.6e-3 rad and 0.024 rad/s (5 seeds: benchmarks/estimator.py); the targets hold.
    assert rms_s < TARGET_S
    assert rms_ds < TARGET_DS
    keep = truth.t >= 0.2
    assert np.all(quality[keep, 1] == 1.0)
    assert np.all(quality[keep, 0] <= station.camera_stale_limit)
    assert np.all(quality[keep, 2] < 1e-3)  # the gap residual is camera noise, < 1 mm
    # u_h and du_h follow the rolling constraint; the hand part is the encoders' (quantized).
    rms_u = np.sqrt(np.mean((states[keep, 4] - truth.x[keep, 4]) ** 2))
    assert rms_u < 2e-4  # measured 6.7e-5 m
    np.testing.assert_allclose(states[keep, 0:3], truth.x[keep, 0:3], atol=1e-4)


def test_noise_free_estimate_converges_to_the_truth(station, truth):
    exact = noise_free(station)
    streams = sensor_streams(exact, truth, exact_encoders=True)
    states, quality, _ = run_estimator(ContactEstimator(exact, CURVE), truth, streams)
    keep = truth.t >= 0.2
    assert np.abs(states[keep, 3] - truth.x[keep, 3]).max() < 1e-5
    assert np.abs(states[keep, 8] - truth.x[keep, 8]).max() < 1e-5
    assert np.abs(states[keep, 4] - truth.x[keep, 4]).max() < 1e-5
    np.testing.assert_allclose(states[keep], truth.x[keep], atol=1e-5)
    assert np.all(quality[keep, 2] < 1e-9)
    # At the start the error is the prior's (s_o(0) = pi/2 + 0.3, the prior pi/2).
    assert abs(states[0, 3] - truth.x[0, 3]) == pytest.approx(0.3, abs=1e-9)


def test_frames_between_ticks_are_placed_in_time(station, truth):
    """Capture times off the tick grid (camera phase 0.5 ms, latency 4.5 ms): the buffered
    estimate and hand pose are interpolated to the capture time."""
    exact = noise_free(station)
    exact = dc.replace(exact, camera=dc.replace(exact.camera, latency=0.0045))
    streams = sensor_streams(exact, truth, exact_encoders=True, phase=0.0005)
    assert np.all(np.abs(streams.capture[streams.capture > 0] * 1000.0 % 1.0 - 0.5) < 1e-9)
    states, _, _ = run_estimator(ContactEstimator(exact, CURVE), truth, streams)
    keep = truth.t >= 0.2
    # Measured: 5e-7 rad and 8e-6 rad/s (linear interpolation of s_o instead: 1.7e-4 rad/s; no
    # interpolation, the frame placed at the tick after its capture: 3.5e-3 rad).
    assert np.abs(states[keep, 3] - truth.x[keep, 3]).max() < 1e-5
    assert np.abs(states[keep, 8] - truth.x[keep, 8]).max() < 2e-5


def test_blackout_is_predicted_through_and_flagged(station, truth):
    start, end = 1.75, 1.85
    streams = sensor_streams(station, truth, seed=5, blackout=(start, end))
    states, quality, _ = run_estimator(ContactEstimator(station, CURVE), truth, streams)
    t = truth.t
    last = streams.capture[streams.capture < start].max()  # the last frame captured before it
    dark = (t >= start) & (t < end + station.camera.latency)
    err_s = np.abs(states[:, 3] - truth.x[:, 3])
    err_ds = np.abs(states[:, 8] - truth.x[:, 8])
    # Predicted through 100 ms: the error stays at the noise level (measured 2.4e-3 rad,
    # 0.023 rad/s), while s_o itself moves by about 0.4 rad over the blackout.
    assert np.ptp(truth.x[dark, 3]) > 0.3
    assert err_s[dark].max() < 1e-2
    assert err_ds[dark].max() < 0.1
    # Valid until the stale limit after the last frame, invalid after, valid again when the
    # first frame after the blackout is delivered.
    stale_at = last + station.camera_stale_limit
    back_at = streams.capture[streams.capture >= end].min() + station.camera.latency
    invalid = t[(quality[:, 1] == 0.0) & (t > 0.2)]
    assert invalid.min() == pytest.approx(stale_at, abs=1e-3)
    assert invalid.max() == pytest.approx(back_at - 1e-3, abs=1e-6)
    assert len(invalid) == round((invalid.max() - invalid.min()) * 1000.0) + 1  # one stretch
    assert quality[np.searchsorted(t, back_at - 2e-3), 0] > station.camera_stale_limit
    after = t > end + 0.1
    assert np.sqrt(np.mean(err_s[after] ** 2)) < TARGET_S


def test_frames_off_the_plate_are_rejected(station, truth):
    """Frames whose object floats 5 mm above the plate (beyond gap_tolerance) are not fused: the
    estimate is predicted through them and flagged stale, as in a blackout."""
    streams = sensor_streams(station, truth, seed=6)
    lifted = (streams.capture >= 1.0) & (streams.capture < 1.05)
    pose = streams.pose.copy()
    pose[lifted, 1] += 0.005  # +y_T: the plate is horizontal near home
    streams = dc.replace(streams, pose=pose)
    states, quality, _ = run_estimator(ContactEstimator(station, CURVE), truth, streams)
    t = truth.t
    during = (t > 1.03) & (t < 1.05)
    assert np.all(quality[during, 1] == 0.0)
    assert np.all(quality[(t > 0.2) & (t < 1.0), 1] == 1.0)
    assert np.all(quality[t > 1.06, 1] == 1.0)
    assert np.all(quality[:, 2] < station.camera.position_noise * 6)  # only accepted frames
    assert np.abs(states[during, 3] - truth.x[during, 3]).max() < 1e-2


def test_latency_compensation_matters(station, fast_truth):
    streams = sensor_streams(station, fast_truth, seed=2)
    compensated = rms_errors(
        fast_truth, run_estimator(ContactEstimator(station, CURVE), fast_truth, streams)[0]
    )
    uncompensated = rms_errors(
        fast_truth,
        run_estimator(
            ContactEstimator(station, CURVE, compensate_latency=False), fast_truth, streams
        )[0],
    )
    # Measured: (1.4e-3 rad, 0.024 rad/s) with, (1.9e-2 rad, 0.18 rad/s) without: fusing a
    # 4 ms old frame as current misplaces s_o by ds_o * 4 ms.
    assert compensated[0] < 0.2 * uncompensated[0]
    assert compensated[1] < 0.3 * uncompensated[1]
    assert compensated[0] < TARGET_S and compensated[1] < TARGET_DS


def test_unconnected_command_reads_zero(station, truth):
    short = dc.replace(truth, t=truth.t[:120], x=truth.x[:120], u=np.zeros((120, 3)))
    streams = sensor_streams(station, short, seed=1)
    estimator = ContactEstimator(station, CURVE)
    zero = run_estimator(estimator, short, streams)[0]
    unconnected = run_estimator(estimator, short, streams, connect_command=False)[0]
    np.testing.assert_array_equal(zero, unconnected)


class Playback(LeafSystem):
    """Plays the synthetic streams back at the tick nearest the context's time."""

    def __init__(self, streams, rate):
        super().__init__()
        self.rate = rate
        for name, data in (
            ("position_measured", streams.q),
            ("velocity_estimated", streams.v),
            ("object_pose", streams.pose),
            ("capture_time", streams.capture[:, None]),
            ("camera_fresh", streams.fresh[:, None]),
            ("hand_acceleration_command", streams.command),
        ):
            self.DeclareVectorOutputPort(
                name, data.shape[1], self._calc(data), {self.time_ticket()}
            )

    def _calc(self, data):
        def calc(context, output: BasicVector):
            output.SetFromVector(data[int(round(context.get_time() * self.rate))])

        return calc


def test_estimator_in_a_diagram_equals_direct_updates(station, truth):
    n = 300
    short = dc.replace(truth, t=truth.t[:n], x=truth.x[:n], u=truth.u[:n])
    streams = sensor_streams(station, short, seed=4)
    direct = run_estimator(ContactEstimator(station, CURVE), short, streams)[0]
    builder = DiagramBuilder()
    playback = builder.AddNamedSystem("playback", Playback(streams, 1000.0))
    estimator = builder.AddNamedSystem("estimator", ContactEstimator(station, CURVE))
    for i in range(playback.num_output_ports()):
        port = playback.get_output_port(i)
        builder.Connect(port, estimator.GetInputPort(port.get_name()))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = estimator.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(short.t[-1])
    # AdvanceTo(t) leaves the discrete update due at t for the next step: compare one tick back.
    np.testing.assert_allclose(
        estimator.GetOutputPort("state").Eval(context), direct[-2], rtol=0, atol=1e-12
    )


def test_quality_before_the_first_frame(station):
    estimator = ContactEstimator(station, CURVE)
    context = estimator.CreateDefaultContext()
    quality = estimator.GetOutputPort("quality").Eval(context)
    assert quality[0] == math.inf and quality[1] == 0.0
    state = estimator.GetOutputPort("state").Eval(context)
    np.testing.assert_allclose(state[3:5], (station.initial.s_o, station.initial.u_h))


def test_bad_arguments_and_inputs_raise_named_errors(station):
    with pytest.raises(OptionsError, match="rate"):
        ContactEstimator(station, CURVE, rate=0.0)
    with pytest.raises(OptionsError, match="curve_or_model"):
        ContactEstimator(station, "ellipse")
    with pytest.raises(OptionsError, match="station_params"):
        ContactEstimator(None, CURVE)
    with pytest.raises(OptionsError, match="history"):
        ContactEstimator(station, CURVE, history=0.004)
    with pytest.raises(OptionsError, match="process_noise"):
        ContactEstimator(station, CURVE, process_noise=-1.0)
    estimator = ContactEstimator(station, CURVE)
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("position_measured").FixValue(context, [np.nan, 0.0, 0.0])
    estimator.GetInputPort("velocity_estimated").FixValue(context, np.zeros(3))
    estimator.GetInputPort("object_pose").FixValue(context, np.zeros(3))
    estimator.GetInputPort("capture_time").FixValue(context, [0.0])
    estimator.GetInputPort("camera_fresh").FixValue(context, [0.0])
    with pytest.raises(ContactEstimationError, match="position_measured"):
        estimator.EvalUniquePeriodicDiscreteUpdate(context)
