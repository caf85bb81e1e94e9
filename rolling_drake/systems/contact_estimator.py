"""ContactEstimator: the planar station's 1 kHz state estimator (RD-6 item 6).

Encoders give the hand (forward kinematics, closed form); the 250 Hz camera gives the object's
pose, from which `estimation.planar_contact_coordinates` gives the contact (s_o, u_h). A
model-based extended Kalman filter turns those noisy, delayed, sometimes missing measurements
into (s_o, u_h, ds_o); differencing the camera instead would give about 1 rad/s of noise on ds_o.

Frames (`rolling_drake.dynamics.planar_arm`): the camera reports the object's centre (x_T, y_T)
in the table frame T and theta_T, the angle from x_T to the object's x_o axis about z_T. In the
rolling model's frame {s} (origin at the computed home hand position, x_s = x_T, z_s = y_T,
y_s = -z_T) that is (x_T - x_home, y_T - y_home, -theta_T) (`object_pose_s_from_table`).

The filter. State xi = (s_o, ds_o, u_h), with the hand's pose and twist known from the encoders.
  * Prediction (every tick h = 1/rate): one Heun (RK2) step (cubic Hermite for the positions)
    of the 10-state PlanarRollingModel from the hand state measured at the previous tick under
    the commanded hand acceleration (input `hand_acceleration_command`, zero when unconnected):
    ds_o'' is the model's, u_h' = g(s_o) ds_o (the rolling constraint in rate form, so
    u_h - S(s_o) stays constant: the holonomic constraint is kept by the dynamics).
  * Process noise: white noise of spectral density q_a [rad^2/s^3] (`process_noise`) on ds_o''
    and q_u [m^2/s] (`slip_noise`) on u_h' (model mismatch and slip), Q_c = diag(0, q_a, q_u).
  * Measurement: z = (s_o, u_h) = planar_contact_coordinates(camera pose in {s}, hand pose in
    {s} at the frame's capture time), H = [[1, 0, 0], [0, 0, 1]]. Its covariance is the camera's
    noise carried through: s_o = phi^-1(theta - beta) gives sigma_s = angle_noise / k(s_o),
    k = a c / g^2; u_h = x-offset of the centre minus d_x(s_o) gives
    var u_h = position_noise^2 + d_x'^2 sigma_s^2, cov(s_o, u_h) = -d_x' sigma_s^2. Each standard
    deviation has a floor (`measurement_floor`) so that a noise-free camera keeps R > 0.
  * Latency compensation (delayed-state EKF with correction propagation, cf. Larsen et al.,
    1998): a ring buffer holds, for every tick of the last `history` seconds, the hand pose,
    twist, command and the filter's estimate. A frame captured at t_c (delivered later) is
    fused at t_c: the a-priori estimate xi_c and hand pose are read (interpolated) from the
    buffer, the covariance is propagated from the previous fused capture time t_a to t_c
    (P <- Phi P Phi^T + Q_d in steps of at most one camera period, Phi = I + A d + (A d)^2 / 2
    and Q_d by the trapezoidal rule, A = d(xi')/d(xi) by forward differences of the
    model at a recent tick: refreshed about once per camera period, on a tick without a frame
    where the prediction has just evaluated the model, to spread the work), the EKF update
    (P+ = P - K S K^T) gives the correction delta = xi_c+ - xi_c, and
    every later buffered estimate and the current one are re-predicted to now by
    xi_j += Phi(t_j - t_c) delta (the correction carried by the linearized model; the
    trajectory itself was already predicted through t_c with the same hand data). The
    covariance is kept at t_a only (it is needed nowhere else).
  * Dropped frames and blackouts are predicted through (the prediction never stops); the first
    frame initializes (s_o, u_h) to its measurement (s_o's branch nearest the prior, the
    station's initial state) with ds_o's prior standard deviation `initial_rate_std`.

Timing: the output is computed from the discrete state, so a controller updated at the same
instant reads the estimate of the previous tick (one period of delay, no algebraic loop).
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rolling_drake.compiled.build import (
    CompilationError,
    CompilerNotFoundError,
    fast_path_available,
    notify_python_fallback,
)
from rolling_drake.compiled.station import CompiledPlanarModel
from rolling_drake.config.station import StationParams
from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.dynamics.station_truth import PlanarStationTruth, disk_inertia
from rolling_drake.errors import ContactEstimationError, OptionsError
from rolling_drake.estimation.planar import planar_contact_coordinates

# Discrete state group 0 ("estimate"): [started, filtered (0 before the first frame), s_o, ds_o,
# u_h, P at t_a (9, row-major), t_a (capture time of the last fused frame), residual,
# hand pose (beta_sh, x_sh, z_sh), hand twist (w_sh_y, v_sh_x, v_sh_z), tick count, time,
# the linearization A (9, row-major) and the time of the row it was taken at, the capture
# times of the last fused frame (= t_a unless compensate_latency is off) and of the last frame
# examined (fused or rejected)].
_STARTED, _FILTERED, _XI, _P, _T_A, _RESIDUAL = 0, 1, slice(2, 5), slice(5, 14), 14, 15
_HAND, _TWIST, _TICK, _TIME = slice(16, 19), slice(19, 22), 22, 23
_HAND_TO_TIME, _A, _A_TIME, _CAPTURE, _SEEN = slice(16, 24), slice(24, 33), 33, 34, 35
_NUM_ESTIMATE = 36
# Each history row: [t, hand pose (3), hand twist (3), command (3), s_o, ds_o, u_h].
_H_T, _H_WIDTH = 0, 13


def station_rolling_model(
    station_params: StationParams, curve: EllipseCurve, *, mass: float | None = None
) -> PlanarRollingModel:
    """The station's object as a PlanarRollingModel in {s} (dynamics.station_truth): the curve,
    the object's mass, the uniform elliptical disk's inertia, the in-plane gravity
    (0, 0, -g sin(incline)) in {s} (y_T = z_s), mu_s and the rolling resistance."""
    m = station_params.object.mass if mass is None else mass
    return PlanarStationTruth(
        arm=station_params.arm,
        semi_axes=(curve.a, curve.c),
        mass=m,
        inertia=disk_inertia(m, curve.a, curve.c),
        mu_s=station_params.object.mu_s,
        rolling_resistance=station_params.object.rolling_resistance,
    ).object_model()


def hand_state_from_joints(link_lengths, home_hand_position, q, v) -> tuple[tuple, tuple]:
    """Closed-form forward kinematics of the 3R arm in the rolling model's frame {s}.

    H = L1 e(q1) + L2 e(q1 + q2) + L3 e(q1 + q2 + q3), phi = q1 + q2 + q3 - pi/2 (the same
    geometry as planar_arm.hand_pose, without a plant context: this runs every tick).

    Args:
        link_lengths: (L1, L2, L3) [m]. home_hand_position: (x, y) of H in T at home [m].
        q: joint angles [rad]. v: joint velocities [rad/s].
    Returns:
        ((beta_sh, x_sh, z_sh), (w_sh_y, v_sh_x, v_sh_z)): the hand pose in {s} (beta = -phi,
        not wrapped) and its body twist in {h}.
    """
    L1, L2, L3 = link_lengths
    a1, a12 = q[0], q[0] + q[1]
    a123 = a12 + q[2]
    w1, w12 = v[0], v[0] + v[1]
    w123 = w12 + v[2]
    c1, s1, c12, s12 = math.cos(a1), math.sin(a1), math.cos(a12), math.sin(a12)
    c123, s123 = math.cos(a123), math.sin(a123)
    x = L1 * c1 + L2 * c12 + L3 * c123
    y = L1 * s1 + L2 * s12 + L3 * s123
    xdot = -(L1 * s1 * w1 + L2 * s12 * w12 + L3 * s123 * w123)
    ydot = L1 * c1 * w1 + L2 * c12 * w12 + L3 * c123 * w123
    phi = a123 - 0.5 * math.pi
    cp, sp = math.cos(phi), math.sin(phi)
    pose = (-phi, x - home_hand_position[0], y - home_hand_position[1])
    twist = (-w123, cp * xdot + sp * ydot, -sp * xdot + cp * ydot)
    return pose, twist


def object_pose_s_from_table(pose_T, home_hand_position) -> tuple[float, float, float]:
    """Camera pose (x_T, y_T, theta_T) -> the object's planar pose (x, z, theta) in {s}."""
    return (
        float(pose_T[0]) - home_hand_position[0],
        float(pose_T[1]) - home_hand_position[1],
        -float(pose_T[2]),
    )


class ContactEstimator(LeafSystem):
    """The planar station's contact estimator (see the module docstring for the filter).

    Input ports:
        position_measured: joint angles (shoulder, elbow, wrist) [rad] (3).
        velocity_estimated: joint velocities [rad/s] (3).
        object_pose: the latest camera frame, (x_T, y_T [m], theta_T [rad]) (3).
        capture_time: when that frame was captured [s] (1); a frame is new when this exceeds the
            capture time of the last fused frame (0 or unchanged: no new frame).
        camera_fresh: the station's freshness flag (1): a new frame is fused only while it is
            1.0 (the station clears it when its latest frame is older than two periods).
        hand_acceleration_command: the commanded hand body acceleration (alpha_y [rad/s^2],
            a_x, a_z [m/s^2]) in {h}, used for prediction (3; reads zero when unconnected).
    Output ports (from the discrete state):
        state: the estimated planar state (beta_sh, x_sh, z_sh, s_o, u_h, w_sh_y, v_sh_x,
            v_sh_z, ds_o, du_h) in {s} [rad, m, m, rad, m, rad/s, m/s, m/s, rad/s, m/s] (10):
            the hand part from the encoders' forward kinematics, (s_o, u_h, ds_o) from the
            filter and du_h = g(s_o) ds_o (rolling).
        quality: (age [s] of the newest fused frame's capture at the output's time (inf before
            the first), 1.0 if the estimate is valid (a frame fused within
            station_params.camera_stale_limit) else 0.0, the last fused frame's contact residual
            [m] from planar_contact_coordinates) (3).

    Args:
        station_params: the station (arm links, camera noise, stale limit, initial state).
        curve_or_model: the object's EllipseCurve (the model is then station_rolling_model) or
            a PlanarRollingModel (the controller's model of the object).
        rate: update rate [Hz].
        process_noise: q_a, spectral density of the white noise on ds_o'' [rad^2/s^3]. The
            default 0.05 gives the filter a bandwidth of about (q_a / r)^(1/4) = 30 rad/s for
            the default camera (r = sigma_s^2 / 250 Hz, sigma_s ~ 3.4e-3 rad per frame), which
            tracks the 5 % inertia error of the randomized trials and keeps the rate noise near
            0.02 rad/s (benchmarks/estimator.py).
        slip_noise: q_u, spectral density of the white noise on u_h' [m^2/s] (rolling is
            nearly exact: the default 1e-8 lets u_h drift by ~0.1 mm/s^(1/2)).
        initial_rate_std: prior standard deviation of ds_o at the first frame [rad/s].
        measurement_floor: (rad, m) floors of the measurement standard deviations.
        history: length of the buffer for latency compensation [s]; frames captured earlier
            than that are not fused.
        gap_tolerance: frames whose curve-plate gap exceeds this [m] are rejected.
        compensate_latency: False fuses every frame as if captured at the current tick (for
            comparison only).
        fast_path: evaluate the predictions' and the linearization's model through its
            compiled C (rolling_drake.compiled.station.CompiledPlanarModel, attribute
            `dynamics`) when a C compiler is available (else the Python model, with the one
            FastPathWarning per process); False: always the Python model.
    """

    def __init__(
        self,
        station_params: StationParams,
        curve_or_model: EllipseCurve | PlanarRollingModel,
        *,
        rate: float = 1000.0,
        process_noise: float = 0.05,
        slip_noise: float = 1e-8,
        initial_rate_std: float = 1.0,
        measurement_floor: tuple[float, float] = (1e-6, 1e-7),
        history: float = 0.05,
        gap_tolerance: float = 1e-3,
        compensate_latency: bool = True,
        fast_path: bool = True,
    ):
        super().__init__()
        if not isinstance(station_params, StationParams):
            raise OptionsError(
                "station_params", f"must be a StationParams, got {type(station_params).__name__}"
            )
        station_params.validate()
        if isinstance(curve_or_model, PlanarRollingModel):
            self.model = curve_or_model
        elif isinstance(curve_or_model, EllipseCurve):
            self.model = station_rolling_model(station_params, curve_or_model)
        else:
            raise OptionsError(
                "curve_or_model",
                f"must be an EllipseCurve or PlanarRollingModel, got {curve_or_model!r}",
            )
        for name, value in (
            ("rate", rate),
            ("initial_rate_std", initial_rate_std),
            ("history", history),
            ("gap_tolerance", gap_tolerance),
        ):
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise OptionsError(name, f"must be a finite number > 0, got {value!r}")
        for name, value in (("process_noise", process_noise), ("slip_noise", slip_noise)):
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise OptionsError(name, f"must be a finite number >= 0, got {value!r}")
        if history < station_params.camera.latency + 2.0 / rate:
            raise OptionsError(
                "history",
                f"must exceed the camera latency by two ticks ("
                f"{station_params.camera.latency + 2.0 / rate:g} s), got {history!r}",
            )
        floor = np.asarray(measurement_floor, dtype=float)
        if floor.shape != (2,) or not np.all(np.isfinite(floor)) or np.any(floor <= 0):
            raise OptionsError("measurement_floor", f"must be two numbers > 0, got {floor}")
        self.station_params = station_params
        # The predictions' and the linearization's model evaluations (the compiled model when
        # a C compiler is available; the measurement model is always the Python one).
        self.dynamics = self._compiled_dynamics() if fast_path else self.model
        self.period = 1.0 / rate
        self._rate = float(rate)
        self._compensate = bool(compensate_latency)
        self._gap_tolerance = float(gap_tolerance)
        self._stale_limit = station_params.camera_stale_limit
        camera = station_params.camera
        self._var_angle = max(camera.angle_noise, floor[0]) ** 2
        self._var_position = max(camera.position_noise, floor[1]) ** 2
        self._var_s_floor = floor[0] ** 2
        self._var_rate0 = initial_rate_std**2
        self._camera_period = 1.0 / camera.rate
        self._a_refresh = self._camera_period - 0.5 / rate
        self._Qc = np.diag([0.0, process_noise, slip_noise])
        self._links = tuple(float(v) for v in station_params.arm.link_lengths)
        self._home = _home_hand_position(self._links, station_params.arm.home_positions)
        self._num_history = max(2, int(math.ceil(history * rate)) + 1)

        self._position = self.DeclareVectorInputPort("position_measured", 3)
        self._velocity = self.DeclareVectorInputPort("velocity_estimated", 3)
        self._object_pose = self.DeclareVectorInputPort("object_pose", 3)
        self._capture_time = self.DeclareVectorInputPort("capture_time", 1)
        self._fresh = self.DeclareVectorInputPort("camera_fresh", 1)
        self._command = self.DeclareVectorInputPort("hand_acceleration_command", 3)
        initial = station_params.initial
        estimate = np.zeros(_NUM_ESTIMATE)
        estimate[_XI] = (initial.s_o, 0.0, initial.u_h)
        estimate[_A_TIME] = -math.inf  # no linearization yet
        self._estimate = self.DeclareDiscreteState(estimate)
        self._history = self.DeclareDiscreteState(self._num_history * _H_WIDTH)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        ticket = {self.xd_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("state", 10, self._calc_state, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("quality", 3, self._calc_quality, prerequisites_of_calc=ticket)

    def _compiled_dynamics(self):
        if fast_path_available():
            try:
                return CompiledPlanarModel(self.model)
            except (CompilerNotFoundError, CompilationError):
                pass
        notify_python_fallback("the contact estimator")
        return self.model

    # ---- outputs -------------------------------------------------------------------------------
    def _calc_state(self, context, output):
        e = context.get_discrete_state(self._estimate).get_value()
        s, ds, u = e[_XI]
        g = self.model.curve.terms(s, math).speed
        output.SetFromVector([*e[_HAND], s, u, *e[_TWIST], ds, g * ds])

    def _calc_quality(self, context, output):
        e = context.get_discrete_state(self._estimate).get_value()
        if e[_FILTERED] == 0.0:
            output.SetFromVector([math.inf, 0.0, 0.0])
            return
        age = context.get_time() - e[_CAPTURE]
        output.SetFromVector([age, 1.0 if age <= self._stale_limit else 0.0, e[_RESIDUAL]])

    # ---- the tick ------------------------------------------------------------------------------
    def _update(self, context, discrete_state):
        t = context.get_time()
        q = self._position.Eval(context).tolist()
        v = self._velocity.Eval(context).tolist()
        command = (
            self._command.Eval(context).tolist() if self._command.HasValue(context) else [0.0] * 3
        )
        if not math.isfinite(sum(q) + sum(v) + sum(command)):  # NaN and inf propagate
            raise ContactEstimationError(
                f"ContactEstimator: non-finite input at t = {t:g}: position_measured {q}, "
                f"velocity_estimated {v}, hand_acceleration_command {command}"
            )
        e = discrete_state.get_mutable_vector(self._estimate).get_mutable_value()
        hist = discrete_state.get_mutable_vector(self._history).get_mutable_value()
        rows = hist.reshape(self._num_history, _H_WIDTH)
        tick = int(e[_TICK])
        linearization = None
        if e[_STARTED] != 0.0:
            # Predict from the previous tick with its hand state and command.
            prev = rows[(tick - 1) % self._num_history].tolist()
            xi, k1 = self._predict(prev, t - prev[_H_T])
            linearization = (prev, k1)
        else:
            xi = e[_XI].tolist()
            e[_STARTED] = 1.0
        hand, twist = hand_state_from_joints(self._links, self._home, q, v)
        rows[tick % self._num_history] = (t, *hand, *twist, *command, *xi)
        e[_XI] = xi
        e[_HAND_TO_TIME] = (*hand, *twist, tick + 1, t)
        t_c = float(self._capture_time.Eval(context)[0])
        new_frame = t_c > e[_SEEN] and self._fresh.Eval(context)[0] >= 0.5
        # The linearization A is refreshed on a tick without a frame once it is a camera period
        # old, and on a frame's tick only if it is two periods old (spreading the work).
        age = t - e[_A_TIME]
        if linearization is not None and age > (2.0 if new_frame else 1.0) * self._a_refresh:
            e[_A] = [v for r in self._jacobian(*linearization) for v in r]
            e[_A_TIME] = linearization[0][_H_T]
        if new_frame:
            e[_SEEN] = t_c
            A = e[_A].reshape(3, 3).tolist() if e[_A_TIME] > -math.inf else None
            if self._fuse(context, e, rows, tick, t, min(t_c, t) if self._compensate else t, A):
                e[_CAPTURE] = t_c

    def _full_state(self, row, xi):
        """The 10-state from a history row's hand data (a list) and an estimate
        (s_o, ds_o, u_h)."""
        s, ds, u = xi
        g = self.model.curve.terms(s, math).speed
        return [row[1], row[2], row[3], s, u, row[4], row[5], row[6], ds, g * ds]

    def _predict(self, row, h):
        """One step of xi = (s_o, ds_o, u_h) over h from a history row (a list): Heun (RK2) for
        the rates and the cubic Hermite rule for the positions,
        s_o+ = s_o + h (ds_o + ds_o+) / 2 + h^2 (ds_o''(0) - ds_o''(h)) / 12 (likewise u_h), so
        that the positions' local error is O(h^4) (a filter trusting the camera reads a
        position error e as a rate error e / (camera period)).

        Returns:
            (xi at the end of the step, the model's derivative at the row (k1)).
        """
        model, command = self.dynamics, row[7:10]
        x0 = self._full_state(row, row[10:13])
        k1 = model.state_derivative(x0, command).tolist()
        x1 = [a + h * b for a, b in zip(x0, k1, strict=True)]
        k2 = model.state_derivative(x1, command).tolist()
        half, twelfth = 0.5 * h, h * h / 12.0
        ds = x0[8] + half * (k1[8] + k2[8])
        du = x0[9] + half * (k1[9] + k2[9])
        xi = (
            x0[3] + half * (x0[8] + ds) + twelfth * (k1[8] - k2[8]),
            ds,
            x0[4] + half * (x0[9] + du) + twelfth * (k1[9] - k2[9]),
        )
        return xi, k1

    def _jacobian(self, row, base=None):
        """A = d(s_o', ds_o'', u_h') / d(s_o, ds_o, u_h) at a history row (a list) by forward
        differences of the model (`base`: the model's derivative there, if known); rows as
        lists."""
        model, command, (s, ds, u) = self.dynamics, row[7:10], row[10:13]
        x = self._full_state(row, (s, ds, u))
        if base is None:
            base = model.state_derivative(x, command).tolist()
        g = model.curve.terms(s, math).speed
        columns = []
        for j, step in enumerate((1e-6, 1e-5, 1e-7)):
            if j == 0:
                xj = self._full_state(row, (s + step, ds, u))
            else:
                xj = list(x)
                xj[(8, 4)[j - 1]] += step
                xj[9] = g * xj[8]
            d = model.state_derivative(xj, command)
            columns.append(
                ((d[3] - base[3]) / step, (d[8] - base[8]) / step, (d[4] - base[4]) / step)
            )
        return [list(r) for r in zip(*columns, strict=True)]

    def _fuse(self, context, e, rows, tick, t, t_c, A) -> bool:
        """Fuses the frame captured at t_c (<= t) and re-predicts the correction to now;
        returns False when the frame is rejected (older than the buffer, or not in contact).

        A: the model's linearization (rows as lists; None: taken here at the frame's row).
        The 3x3 algebra is written in scalars: numpy's per-call cost dominates at this size.
        """
        n = self._num_history
        n_back = int(math.ceil((t - t_c) * self._rate - 1e-6))  # the row at or before t_c
        if n_back >= min(n - 1, tick + 1):
            return False  # older than the buffer: cannot be placed in time
        row = rows[(tick - n_back) % n].tolist()
        tau = t_c - row[_H_T]
        xi_c, hand_c = row[10:13], row[1:4]
        if n_back > 0 and tau > 1e-9:
            # Between two ticks: interpolate the buffered estimate (s_o by the cubic Hermite
            # rule on its rates, the rest linearly) and the hand pose (linearly).
            nxt = rows[(tick - n_back + 1) % n].tolist()
            span = nxt[_H_T] - row[_H_T]
            w = tau / span
            xi_c = [a + w * (b - a) for a, b in zip(xi_c, nxt[10:13], strict=True)]
            (s0, ds0), (s1, ds1) = row[10:12], nxt[10:12]
            w2, w3 = w * w, w * w * w
            xi_c[0] = (
                (2 * w3 - 3 * w2 + 1) * s0
                + (w3 - 2 * w2 + w) * span * ds0
                + (3 * w2 - 2 * w3) * s1
                + (w3 - w2) * span * ds1
            )
            hand_c = [a + w * (b - a) for a, b in zip(hand_c, nxt[1:4], strict=True)]
        pose_s = object_pose_s_from_table(self._object_pose.Eval(context), self._home)
        try:
            (s_m, u_m), residual = planar_contact_coordinates(
                self.model, pose_s, hand_c, gap_tolerance=self._gap_tolerance
            )
        except ContactEstimationError:
            return False  # not in contact within the tolerance: the frame is rejected
        s_m, u_m = float(s_m), float(u_m)
        r_ss, r_su, r_uu = self._measurement_covariance(s_m)
        if A is None:
            A = self._jacobian(row)
        if e[_FILTERED] == 0.0:
            # First frame: (s_o, u_h) from it (s_o on the branch nearest the prior).
            s_m += 2.0 * math.pi * round((xi_c[0] - s_m) / (2.0 * math.pi))
            delta = (s_m - xi_c[0], 0.0, u_m - xi_c[2])
            P = [r_ss, 0.0, r_su, 0.0, self._var_rate0, 0.0, r_su, 0.0, r_uu]
            e[_FILTERED] = 1.0
        else:
            P = self._propagate_covariance(e[_P].reshape(3, 3), np.array(A), t_c - e[_T_A])
            # EKF update with H = [[1, 0, 0], [0, 0, 1]] (z = (s_o, u_h)):
            # S = H P H^T + R, K = P H^T S^-1, P+ = P - K S K^T.
            (p00, p01, p02), (_, p11, p12), (_, _, p22) = P.tolist()
            s00, s01, s11 = p00 + r_ss, p02 + r_su, p22 + r_uu
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            K = (
                (p00 * i00 + p02 * i01, p00 * i01 + p02 * i11),
                (p01 * i00 + p12 * i01, p01 * i01 + p12 * i11),
                (p02 * i00 + p22 * i01, p02 * i01 + p22 * i11),
            )
            # s_o is periodic: the innovation is taken on the nearest branch.
            nu_s, nu_u = _wrap(s_m - xi_c[0]), u_m - xi_c[2]
            delta = tuple(k0 * nu_s + k1 * nu_u for k0, k1 in K)
            KS = [(k0 * s00 + k1 * s01, k0 * s01 + k1 * s11) for k0, k1 in K]
            flat = (p00, p01, p02, p01, p11, p12, p02, p12, p22)
            P = [
                flat[3 * i + j] - (K[i][0] * KS[j][0] + K[i][1] * KS[j][1])
                for i in range(3)
                for j in range(3)
            ]
        e[_P] = P
        e[_T_A], e[_RESIDUAL] = t_c, residual
        # Carry the correction to every later buffered estimate and to now:
        # xi_j += Phi(t_j - t_c) delta = delta + dt A delta + dt^2 / 2 A^2 delta.
        Ad = [r[0] * delta[0] + r[1] * delta[1] + r[2] * delta[2] for r in A]
        AAd = [r[0] * Ad[0] + r[1] * Ad[1] + r[2] * Ad[2] for r in A]
        for j in range(n_back, -1, -1):
            i = (tick - j) % n
            dt = rows[i, _H_T] - t_c
            half = 0.5 * dt * dt
            rows[i, 10:13] += (
                delta[0] + dt * Ad[0] + half * AAd[0],
                delta[1] + dt * Ad[1] + half * AAd[1],
                delta[2] + dt * Ad[2] + half * AAd[2],
            )
        e[_XI] = rows[tick % n, 10:13]
        return True

    def _measurement_covariance(self, s):
        """(var s_o, cov(s_o, u_h), var u_h) of z = (s_o, u_h) from the camera's noise (module
        docstring)."""
        a, c = self.model.curve.a, self.model.curve.c
        sn, cs = math.sin(s), math.cos(s)
        g2 = a * a * cs * cs + c * c * sn * sn
        var_s = max(self._var_angle * (g2 / (a * c)) ** 2, self._var_s_floor)
        # d_x = e / g with e = (c^2 - a^2) sin s cos s: d_x' = (e' - e^2 / g^2) / g.
        ex = (c * c - a * a) * sn * cs
        dx_prime = ((c * c - a * a) * (cs * cs - sn * sn) - ex * ex / g2) / math.sqrt(g2)
        return var_s, -dx_prime * var_s, self._var_position + dx_prime**2 * var_s

    def _propagate_covariance(self, P, A, span):
        """P over `span` in steps d of at most one camera period (module docstring):
        P <- Phi (P + Q_c d / 2) Phi^T + Q_c d / 2, the trapezoidal rule for
        Q_d = int_0^d Phi(t) Q_c Phi(t)^T dt (second order, like Phi)."""
        steps = max(1, int(math.ceil(span / self._camera_period - 1e-9)))
        d = span / steps
        Ad = A * d
        Phi = _EYE3 + Ad + 0.5 * (Ad @ Ad)
        Qh = (0.5 * d) * self._Qc
        for _ in range(steps):
            P = Phi @ (P + Qh) @ Phi.T + Qh
        return P


_EYE3 = np.eye(3)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _home_hand_position(links, home_positions) -> tuple[float, float]:
    """(x, y) of H in T at the home joint angles (the origin of {s})."""
    pose, _ = hand_state_from_joints(links, (0.0, 0.0), home_positions, (0.0, 0.0, 0.0))
    return pose[1], pose[2]
