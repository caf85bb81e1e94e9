"""Synthetic truth and sensor streams for the ContactEstimator's tests and benchmark.

The truth integrates the station's PlanarRollingModel (scipy solve_ivp, DOP853, tight
tolerances) with the hand rocking in place (beta_sh = amplitude sin(w t): body twist rate
alpha_y = -amplitude w^2 sin(w t), held over each tick) from a rocking start (s_o displaced from
rest, at rest on the plate). The streams are what the station would deliver at each 1 kHz tick:
encoder angles (the inverse kinematics of the true hand pose, quantized), filtered-difference
joint velocities (or the exact ones), and the latest delivered camera frame (noise, latency,
drops, blackouts; seeded).
"""

import dataclasses as dc
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from rolling_drake.config.station import StationParams
from rolling_drake.dynamics.planar_arm import (
    build_planar_arm,
    joint_positions_from_hand_pose,
    joint_velocities_from_body_twist,
    set_arm_state,
    table_pose_from_s,
)
from rolling_drake.dynamics.planar_curve import EllipseCurve
from rolling_drake.systems.contact_estimator import station_rolling_model

CURVE = EllipseCurve(0.0252, 0.0377)  # planar_station's object: Ellipsoid(0.0252, 0.0252, 0.0377)


@dc.dataclass
class Truth:
    """Ticks t (N,), true 10-states x (N, 10) and commanded hand accelerations u (N, 3)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray


def rocking_truth(
    station: StationParams,
    *,
    duration: float = 2.5,
    rate: float = 1000.0,
    s_offset: float = 0.3,
    plate_amplitude: float = 0.03,
    plate_frequency: float = 1.5,
) -> Truth:
    """The object rocking on a rocking plate (module docstring); s_o(0) = pi/2 + s_offset."""
    model = station_rolling_model(station, CURVE)
    w = 2.0 * math.pi * plate_frequency

    def command(t):
        return [-plate_amplitude * w * w * math.sin(w * t), 0.0, 0.0]

    x0 = model.consistent_state(
        (0.0, 0.0, 0.0), math.pi / 2 + s_offset, 0.0, (plate_amplitude * w, 0.0, 0.0), 0.0
    )
    t = np.arange(int(round(duration * rate)) + 1) / rate
    u = np.array([command(tt) for tt in t])
    # The command is held over each tick (zero-order hold), as the 1 kHz controller's is.
    x = np.empty((len(t), 10))
    x[0] = x0
    for k in range(len(t) - 1):
        sol = solve_ivp(
            lambda _, xx, uk=u[k]: model.state_derivative(xx, uk),
            (t[k], t[k + 1]),
            x[k],
            method="DOP853",
            rtol=1e-11,
            atol=1e-13,
        )
        assert sol.success, sol.message
        x[k + 1] = sol.y[:, -1]
    f_z = np.array([model.contact_wrench(xi, ui)[2] for xi, ui in zip(x, u, strict=True)])
    assert f_z.min() > 0.0, "the synthetic truth lost contact"
    return Truth(t=t, x=x, u=u)


@dc.dataclass
class Streams:
    """Per tick: encoder angles q and velocities v (N, 3), the latest delivered frame's pose
    (N, 3), capture time (N,) and freshness (N,), and the command (N, 3)."""

    q: np.ndarray
    v: np.ndarray
    pose: np.ndarray
    capture: np.ndarray
    fresh: np.ndarray
    command: np.ndarray


def sensor_streams(
    station: StationParams,
    truth: Truth,
    *,
    seed: int = 0,
    exact_encoders: bool = False,
    blackout: tuple[float, float] | None = None,
    phase: float = 0.0,
) -> Streams:
    """The station's sensor streams for `truth` with the camera settings of station.camera.

    Args:
        exact_encoders: True gives unquantized angles and the exact joint velocities; False
            quantizes to station.encoders.counts_per_revolution and differences the quantized
            angles through a first-order filter at station.encoders.velocity_cutoff.
        blackout: (start, end) [s] of capture times with no frames.
        phase: the camera clock's offset [s]: frames are captured at i / rate + phase (between
            ticks when phase is not a multiple of the tick; the truth there is integrated from
            the tick before under its held command).
    """
    rng = np.random.default_rng(seed)
    arm = build_planar_arm(station.arm)
    context = arm.plant.CreateDefaultContext()
    home = arm.home_hand_position
    model = station_rolling_model(station, CURVE)
    n = len(truth.t)
    dt = truth.t[1] - truth.t[0]
    q = np.array(
        [joint_positions_from_hand_pose(arm, table_pose_from_s(x[0:3], home)) for x in truth.x]
    )
    q = np.unwrap(q, axis=0)
    v_exact = np.empty((n, 3))
    for k, x in enumerate(truth.x):
        set_arm_state(arm, context, q[k])
        v_exact[k] = joint_velocities_from_body_twist(arm, context, x[5:8])
    if exact_encoders:
        v = v_exact
    else:
        count = 2.0 * math.pi / station.encoders.counts_per_revolution
        q = np.round(q / count) * count
        alpha = 1.0 - math.exp(-2.0 * math.pi * station.encoders.velocity_cutoff * dt)
        v = np.empty((n, 3))
        v[0] = v_exact[0]
        for k in range(1, n):
            v[k] = v[k - 1] + alpha * ((q[k] - q[k - 1]) / dt - v[k - 1])
    camera = station.camera
    period = 1.0 / camera.rate
    frames = []  # (capture time, pose in T)
    for i in range(1, int((truth.t[-1] - phase) / period) + 1):
        t_c = i * period + phase
        k = int(math.floor(t_c / dt + 1e-9))
        x_c = truth.x[k]
        if t_c - truth.t[k] > 1e-12:
            x_c = solve_ivp(
                lambda _, xx, uk=truth.u[k]: model.state_derivative(xx, uk),
                (truth.t[k], t_c),
                truth.x[k],
                method="DOP853",
                rtol=1e-11,
                atol=1e-13,
            ).y[:, -1]
        dropped = rng.random() < camera.drop_rate
        noise = rng.normal(size=3) * [
            camera.position_noise,
            camera.position_noise,
            camera.angle_noise,
        ]
        if dropped or (blackout is not None and blackout[0] <= t_c < blackout[1]):
            continue
        px, pz, theta = model.object_pose_planar(x_c)
        frames.append((t_c, np.array([px + home[0], pz + home[1], -theta]) + noise))
    pose, capture, fresh = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    j = -1
    for k, t in enumerate(truth.t):
        while j + 1 < len(frames) and frames[j + 1][0] + camera.latency <= t + 1e-9:
            j += 1
        if j >= 0:
            capture[k], pose[k] = frames[j]
            fresh[k] = 1.0 if t - capture[k] <= 2.0 * period + 1e-9 else 0.0
    return Streams(q=q, v=v, pose=pose, capture=capture, fresh=fresh, command=truth.u)


def run_estimator(estimator, truth: Truth, streams: Streams, *, connect_command: bool = True):
    """Drives the estimator's periodic update tick by tick on one context.

    Returns:
        (states (N, 10), quality (N, 3), tick times (N, 2) [s]: wall clock and this thread's CPU
        time, which leaves out the time other processes held the core) read after each tick.
    """
    context = estimator.CreateDefaultContext()
    ports = {
        name: estimator.GetInputPort(name)
        for name in (
            "position_measured",
            "velocity_estimated",
            "object_pose",
            "capture_time",
            "camera_fresh",
            "hand_acceleration_command",
        )
    }
    state_port, quality_port = estimator.GetOutputPort("state"), estimator.GetOutputPort("quality")
    n = len(truth.t)
    states, quality, ticks = np.empty((n, 10)), np.empty((n, 3)), np.empty((n, 2))
    for k, t in enumerate(truth.t):
        context.SetTime(t)
        ports["position_measured"].FixValue(context, streams.q[k])
        ports["velocity_estimated"].FixValue(context, streams.v[k])
        ports["object_pose"].FixValue(context, streams.pose[k])
        ports["capture_time"].FixValue(context, [streams.capture[k]])
        ports["camera_fresh"].FixValue(context, [streams.fresh[k]])
        if connect_command:
            ports["hand_acceleration_command"].FixValue(context, streams.command[k])
        start, start_cpu = time.perf_counter(), time.thread_time()
        values = estimator.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(values)
        ticks[k] = time.perf_counter() - start, time.thread_time() - start_cpu
        states[k] = state_port.Eval(context)
        quality[k] = quality_port.Eval(context)
    return states, quality, ticks


def rms_errors(truth: Truth, states: np.ndarray, settle: float = 0.2) -> tuple[float, float]:
    """RMS errors of s_o [rad] and ds_o [rad/s] after `settle` seconds."""
    keep = truth.t >= settle
    e_s = states[keep, 3] - truth.x[keep, 3]
    e_ds = states[keep, 8] - truth.x[keep, 8]
    return float(np.sqrt(np.mean(e_s**2))), float(np.sqrt(np.mean(e_ds**2)))
