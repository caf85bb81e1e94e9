"""A shooting planner for the rolling throw of thesis Ch. 5.9.5, on the planar hybrid model.

The hand motion is the thesis's low-dimensional one: a throw time t_throw and, for each of the
hand's body accelerations (alpha_y, a_x, a_z) (PlanarRollingModel's input u), one trapezoid on
[0, t_throw]: amplitude A, switched on at t_on and off at t_off (fractions of t_throw), with
linear ramps of ThrowBudget.ramp. The shooting step simulates it:

1. rolling (the hybrid model's rolling mode, PlanarRollingModel's exact dynamics) from rest, by
   fixed-step RK4 in normalized time (every candidate of a finite-difference Jacobian in one
   vectorized pass), checking along it that the contact holds with margin (f_z >= the budget's
   share of m g, |f_x| <= friction_use mu_s f_z);
2. the release at t_throw: the hand adds ThrowBudget.release_away along -z_h to its
   acceleration, which makes f_z < 0 at once (a controlled transition: the contact_lost guard);
   the reset to flight is the hybrid model's (free_body_from_contact);
3. free flight: the parabola x(t) = x_r + v_r t + g t^2 / 2 and the constant spin
   theta(t) = theta_r + w_r t (the flight mode's exact solution), up to the touch-down on the
   stationary flat hand at the catch pose: the lowest point, a c / |gamma'(s)| below the centre at
   the curve parameter s touching a flat plate at world angle theta, reaches the plate;
4. after the release the hand moves to the catch pose on a quintic in (beta, x, z) of {s},
   from its release pose, velocity and acceleration (including the away acceleration) to rest
   at the catch pose `settle` before the touch-down, then holds still; the flight keeps a
   clearance above the moving plate.

scipy's least_squares (trust-region reflective, bounds from the budget) solves for the ten
parameters (t_throw and three (A, t_on, t_off)) making the touch-down the goal: the object's
centre at the target (x, z) with its world angle theta_0 + turn; hinge residuals keep the contact
margins, the clearance and the arm's limits. The arm: along the plan (every ARM_SAMPLE_PERIOD)
the hand's pose, twist and acceleration in the table frame T (dynamics.planar_arm's
conversions), inverse kinematics (the home elbow branch), joint velocities J^-1 (phi', x', y')
and accelerations J^-1 (a_T - J' v), and the torques of task-space inverse dynamics with the
object's wrench on the plate while in contact: |v_j| <= velocity_use v_max and
|tau_j| <= torque_use tau_max. The acceleration budget is stated by ThrowBudget.

Public: ThrowBudget, ThrowGoal, ThrowPlan, plan_throw, ballistic_flight, flat_landing,
quintic_hand_motion, ThrowPlanningError.
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np
from scipy.optimize import least_squares

from rolling_drake.dynamics import planar_arm
from rolling_drake.errors import ArmInputError, RollingDrakeError
from rolling_drake.hybrid.planar import PlanarHybridModel

# Parameter layout: t_throw, then (amplitude, on fraction, length fraction) per channel.
CHANNELS = ("alpha_y", "a_x", "a_z")
NUM_PARAMETERS = 1 + 3 * len(CHANNELS)
# Fixed RK4 steps of the rolling phase; the arm is checked at every ARM_STRIDE-th of them, at
# RETURN_SAMPLES along the return and the clearance at CLEARANCE_SAMPLES (fixed counts: the
# residual vector's length must not depend on the parameters).
ROLLING_STEPS = 100
ARM_STRIDE = 5
RETURN_SAMPLES = 30
CLEARANCE_SAMPLES = 20
# A plan converges with every hinge residual below this (scaled units: 50 per unit of a joint
# limit's use share, 1 / 0.2 mm of clearance, 3 / (m g) of contact force).
HINGE_TOLERANCE = 1e-2
# The residual of an arm sample out of reach.
OUT_OF_REACH = 10.0


class ThrowPlanningError(RollingDrakeError, ValueError):
    """A throw's argument is invalid or the plan did not converge (names which)."""


@dc.dataclass(frozen=True)
class ThrowBudget:
    """What the plan may ask of the hand and the contact (the stated acceleration budget).

    Attributes:
        max_alpha: |alpha_y| of a trapezoid [rad/s^2].
        max_linear: |a_x|, |a_z| of a trapezoid [m/s^2].
        ramp: the trapezoids' ramp time [s].
        max_throw_time: t_throw's upper bound [s].
        release_away: the hand's extra acceleration along -z_h at the release [m/s^2].
        settle: the hand reaches the catch pose this long before the touch-down [s].
        min_return: the shortest return motion allowed [s].
        clearance: the flight's least height above the moving plate, reached clearance_time
            after the release (rising linearly from 0 at the release) [m].
        clearance_time: [s].
        normal_force_share: f_z >= this times m g while rolling.
        friction_use: |f_x| <= this times mu_s f_z while rolling.
        velocity_use, torque_use: the share of the arm's joint velocity and torque limits used.
    """

    max_alpha: float = 80.0
    max_linear: float = 15.0
    ramp: float = 0.03
    max_throw_time: float = 0.6
    release_away: float = 10.0
    settle: float = 0.05
    min_return: float = 0.12
    clearance: float = 0.004
    clearance_time: float = 0.1
    normal_force_share: float = 0.2
    friction_use: float = 0.7
    velocity_use: float = 0.9
    torque_use: float = 0.8

    def validate(self) -> None:
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ThrowPlanningError(f"ThrowBudget.{field.name}: must be > 0, got {value!r}")
        for name in ("friction_use", "velocity_use", "torque_use"):
            if getattr(self, name) > 1.0:
                raise ThrowPlanningError(f"ThrowBudget.{name}: must be <= 1")


@dc.dataclass(frozen=True)
class ThrowGoal:
    """The throw: from rest at (s_o, u_h) on the hand at home to a touch-down on the flat,
    stationary hand at the catch pose, the object's centre at `target` with its world angle
    turned by `turn`.

    Attributes:
        s_o: the object's initial contact parameter [rad] (pi/2: lying on its side).
        u_h: the initial contact on the plate [m].
        turn: the world angle's change at the touch-down [rad].
        target: (x, z) of the centre at the touch-down in {s} [m]; None: the start's.
        catch_x: the flat hand's x at the catch [m] (its height follows from the target).
    """

    s_o: float = math.pi / 2
    u_h: float = -0.1
    turn: float = math.pi
    target: tuple | None = None
    catch_x: float = 0.0


@dc.dataclass
class ThrowPlan:
    """A planned throw (plan_throw).

    Attributes:
        parameters: the ten shooting parameters (module docstring; t_on, t_off as times [s]).
        t_throw, t_land, t_arrive: release, planned touch-down and the hand's arrival [s].
        start: the hybrid 16-state at t = 0 (rolling). release: the hybrid state just after
            the release (flight). landing: the free body (x, z, theta, x', z', theta') at t_land.
        catch_pose: the hand's (beta, x, z) in {s} at the catch. catch_point: the planned
            contact point (x, z) in {s} at the touch-down.
        return_coefficients: (3, 6) quintic coefficients of (beta, x, z) in (t - t_throw).
        info: solver status, iterations, cost, wall time, the limits' worst use.
    """

    parameters: np.ndarray
    t_throw: float
    t_land: float
    t_arrive: float
    start: np.ndarray
    release: np.ndarray
    landing: np.ndarray
    catch_pose: np.ndarray
    catch_point: np.ndarray
    return_coefficients: np.ndarray
    ramp: float
    info: dict

    def throw_acceleration(self, t):
        """The trapezoids' (alpha_y, a_x, a_z) at t in [0, t_throw] (array t: (N, 3))."""
        return trapezoids(self.parameters, np.asarray(t, dtype=float), self.ramp)

    def hand_acceleration(self, t: float) -> np.ndarray:
        """The planned hand input u(t) (3): the trapezoids before t_throw, the return quintic's
        body-twist derivative until t_arrive, zero after (the hand at rest at the catch)."""
        if t < self.t_throw:
            return self.throw_acceleration(np.array([t]))[0]
        if t < self.t_arrive:
            return quintic_body_acceleration(self.return_coefficients, t - self.t_throw)
        return np.zeros(3)

    def hand_pose_world(self, t: float) -> np.ndarray:
        """The hand's planned (beta, x, z) in {s} after the release."""
        tau = min(max(t, self.t_throw), self.t_arrive) - self.t_throw
        return polyval_rows(self.return_coefficients, tau, 0)

    def to_dict(self) -> dict:
        return {
            "t_throw": self.t_throw,
            "t_land": self.t_land,
            "t_arrive": self.t_arrive,
            "parameters": [float(v) for v in self.parameters],
            "release_free_body": [float(v) for v in self.release[6:12]],
            "landing_free_body": [float(v) for v in self.landing],
            "catch_pose": [float(v) for v in self.catch_pose],
            "catch_point": [float(v) for v in self.catch_point],
            **self.info,
        }


# ---- the hand motion --------------------------------------------------------------------------
def trapezoids(p, t, ramp: float) -> np.ndarray:
    """(N, 3) inputs of parameters p (NUM_PARAMETERS; on/length as fractions) at times t (N)."""
    t = np.asarray(t, dtype=float)
    return trapezoids_batch(np.broadcast_to(p, (t.size, NUM_PARAMETERS)), t, ramp)


def trapezoids_batch(P, t, ramp: float) -> np.ndarray:
    """(B, 3) inputs of the parameter rows P (B, NUM_PARAMETERS) at their times t (B)."""
    P = np.asarray(P, dtype=float)
    T = P[:, 0]
    amp, on, length = P[:, 1::3], P[:, 2::3], P[:, 3::3]
    t_on = on * T[:, None]
    t_off = t_on + length * (T[:, None] - t_on)
    r = np.maximum(np.minimum(ramp, 0.5 * (t_off - t_on)), 1e-6)
    tt = np.asarray(t, dtype=float)[:, None]
    return amp * np.clip(np.minimum(tt - t_on, t_off - tt) / r, 0.0, 1.0)


def quintic_hand_motion(p0, v0, a0, p1, duration: float) -> np.ndarray:
    """(3, 6) coefficients c (ascending powers of tau) of the quintic from (p0, v0, a0) at
    tau = 0 to rest at p1 at tau = duration, per row of (beta, x, z)."""
    T = float(duration)
    rows = []
    for q0, dq0, ddq0, q1 in zip(p0, v0, a0, p1, strict=True):
        h = q1 - q0 - dq0 * T - 0.5 * ddq0 * T * T
        dh = -dq0 - ddq0 * T
        ddh = -ddq0
        A = np.array(
            [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
        )
        c3, c4, c5 = np.linalg.solve(A, [h, dh, ddh])
        rows.append([q0, dq0, 0.5 * ddq0, c3, c4, c5])
    return np.array(rows)


def polyval_rows(c: np.ndarray, tau: float, derivative: int) -> np.ndarray:
    """The rows' polynomial (ascending coefficients) or its derivative at tau."""
    out = np.zeros(c.shape[0])
    for n in range(derivative, c.shape[1]):
        factor = math.factorial(n) / math.factorial(n - derivative)
        out += factor * c[:, n] * tau ** (n - derivative)
    return out


def quintic_samples(c: np.ndarray, taus) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose, velocity, acceleration) (K, rows) of the rows' polynomials at the times taus (K)."""
    taus = np.asarray(taus, dtype=float)
    n = c.shape[1]
    powers = taus[:, None] ** np.arange(n)[None, :]
    k = np.arange(n)
    p = powers @ c.T
    v = (powers[:, :-1] * k[1:]) @ c[:, 1:].T
    a = (powers[:, :-2] * (k[2:] * k[1:-1])) @ c[:, 2:].T
    return p, v, a


def body_twist_from_world(pose, velocity) -> np.ndarray:
    """(w, v_x, v_z): the hand's body twist in {h} from (beta, x, z)' in {s}: p' = R(beta) v."""
    beta = pose[0]
    c, s = math.cos(beta), math.sin(beta)
    return np.array(
        [velocity[0], c * velocity[1] - s * velocity[2], s * velocity[1] + c * velocity[2]]
    )


def quintic_body_acceleration(coeffs, tau: float) -> np.ndarray:
    """The body-twist derivative (alpha_y, a_x, a_z) following the quintic at tau."""
    pose, vel, acc = quintic_samples(coeffs, [tau])
    return body_acceleration_from_world(pose, vel, acc)[0]


def body_twist_from_world_rows(pose, vel) -> np.ndarray:
    """body_twist_from_world for (K, 3) rows."""
    c, s = np.cos(pose[:, 0]), np.sin(pose[:, 0])
    return np.column_stack(
        [vel[:, 0], c * vel[:, 1] - s * vel[:, 2], s * vel[:, 1] + c * vel[:, 2]]
    )


def body_acceleration_from_world(pose, vel, acc) -> np.ndarray:
    """(K, 3) body-twist derivatives (alpha_y, a_x, a_z) of world (beta, x, z) motions (rows):
    v = R(beta)^T p', so v' = R^T p'' + beta' (dR/dbeta)^T p'."""
    c, s = np.cos(pose[:, 0]), np.sin(pose[:, 0])
    w = vel[:, 0]
    ax = c * acc[:, 1] - s * acc[:, 2] + w * (-s * vel[:, 1] - c * vel[:, 2])
    az = s * acc[:, 1] + c * acc[:, 2] + w * (c * vel[:, 1] - s * vel[:, 2])
    return np.column_stack([acc[:, 0], ax, az])


def world_velocity_from_body(pose, twist) -> np.ndarray:
    """(beta', x', z') in {s} from the body twist (w, v_x, v_z): p' = R(beta) v."""
    c, s = math.cos(pose[0]), math.sin(pose[0])
    return np.array([twist[0], c * twist[1] + s * twist[2], -s * twist[1] + c * twist[2]])


def world_acceleration_from_body(pose, twist, accel) -> np.ndarray:
    """(beta'', x'', z'') in {s}: p'' = R(beta) (v' + w J v), J (x, z) = (z, -x)."""
    c, s = math.cos(pose[0]), math.sin(pose[0])
    w, vx, vz = twist
    bx, bz = accel[1] + w * vz, accel[2] - w * vx
    return np.array([accel[0], c * bx + s * bz, -s * bx + c * bz])


# ---- flight and landing -----------------------------------------------------------------------
def ballistic_flight(body, gravity, t: float) -> np.ndarray:
    """The free body (x, z, theta, x', z', theta') t after `body` under gravity (g_x, g_z):
    the parabola and the constant spin (the flight mode's exact solution)."""
    b = np.asarray(body, dtype=float)
    g = np.asarray(gravity, dtype=float)
    return np.array(
        [
            b[0] + b[3] * t + 0.5 * g[0] * t * t,
            b[1] + b[4] * t + 0.5 * g[1] * t * t,
            b[2] + b[5] * t,
            b[3] + g[0] * t,
            b[4] + g[1] * t,
            b[5],
        ]
    )


def lowest_depth(curve, theta: float) -> float:
    """The centre's height above a flat plate (beta = 0) that the curve touches at world angle
    theta: a c / |gamma'(s)| at s = phi^-1(theta)."""
    s = curve.parameter_from_angle(theta)
    return float(curve.terms(s, math).offset_z)


def flat_landing(curve, body, gravity, plate_z: float, t_min: float = 0.0) -> float:
    """The first time t > t_min after which the free body, flying ballistically, touches the
    flat plate z = plate_z on the way down (nan if it never does within 5 s)."""
    b = np.asarray(body, dtype=float)
    gz = float(gravity[1])

    def gap(t):
        f = ballistic_flight(b, gravity, t)
        return f[1] - plate_z - lowest_depth(curve, f[2])

    # The apex, then march down to bracket the crossing, then bisect-secant.
    t_apex = max(t_min, -b[4] / gz if gz < 0 else t_min)
    step = 0.01
    t0 = t_apex
    if gap(t0) <= 0.0:
        t0 = t_min
        if gap(t0) <= 0.0:
            return math.nan
    t1 = t0
    while gap(t1) > 0.0:
        t0, t1 = t1, t1 + step
        if t1 > 5.0:
            return math.nan
    for _ in range(60):
        tm = 0.5 * (t0 + t1)
        if gap(tm) > 0.0:
            t0 = tm
        else:
            t1 = tm
        if t1 - t0 < 1e-12:
            break
    return 0.5 * (t0 + t1)


# ---- the planner ------------------------------------------------------------------------------
class _Shooter:
    """The shooting residuals of one throw problem (see plan_throw)."""

    def __init__(self, model: PlanarHybridModel, arm, goal: ThrowGoal, budget: ThrowBudget):
        self.model, self.rolling, self.curve = model, model.rolling, model.curve
        self.arm, self.goal, self.budget = arm, goal, budget
        self.start10 = self.rolling.consistent_state((0.0, 0.0, 0.0), goal.s_o, goal.u_h)
        self.start = model.from_rolling_state(self.start10)
        body0 = self.start[6:12]
        self.theta_goal = float(body0[2] + goal.turn)
        target = body0[0:2] if goal.target is None else np.asarray(goal.target, dtype=float)
        self.target = np.array(target, dtype=float)
        plate_z = self.target[1] - lowest_depth(self.curve, self.theta_goal)
        self.catch_pose = np.array([0.0, float(goal.catch_x), plate_z])
        self.gravity = model.gravity
        self.weight = model.mass * float(np.linalg.norm(self.gravity))
        self.scale = np.array([0.05, 0.02])  # rad, m: the goal residuals' units

    # The rolling phase, vectorized over a batch of parameter vectors (B, 10).
    def roll(self, P):
        B = P.shape[0]
        n = ROLLING_STEPS
        X = np.tile(self.start10, (B, 1))
        h = P[:, 0] / n
        states, wrenches, inputs = [X.copy()], [], []

        def f(X, tt):
            U = trapezoids_batch(P, tt, self.budget.ramp)
            xdot, w = self.rolling.derivative_and_wrench(list(X.T), list(U.T))
            F = np.array([v if np.ndim(v) else np.full(B, v) for v in xdot], dtype=float).T
            W = np.array([v if np.ndim(v) else np.full(B, v) for v in w], dtype=float).T
            return F, W, U

        for k in range(n):
            tk = h * k
            k1, W, U = f(X, tk)
            wrenches.append(W)
            inputs.append(U)
            k2, _, _ = f(X + 0.5 * h[:, None] * k1, tk + 0.5 * h)
            k3, _, _ = f(X + 0.5 * h[:, None] * k2, tk + 0.5 * h)
            k4, _, _ = f(X + h[:, None] * k3, tk + h)
            X = X + (h[:, None] / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            states.append(X.copy())
        _, W, U = f(X, h * n - 1e-12)
        wrenches.append(W)
        inputs.append(U)
        return np.array(states), np.array(wrenches), np.array(inputs)  # (n+1, B, .)

    def release_motion(self, x10, u_end):
        """(release hybrid state, return quintic start (pose, vel, acc)) at t_throw."""
        x = self.model.free_body_from_contact(self.model.from_rolling_state(x10))
        pose, twist = x10[0:3], x10[5:8]
        away = np.array([u_end[0], u_end[1], u_end[2] - self.budget.release_away])
        vel = world_velocity_from_body(pose, twist)
        acc = world_acceleration_from_body(pose, twist, away)
        return x, pose, vel, acc, away

    def evaluate(self, p, states, wrenches, inputs, b, details=False, catch=None):
        """The residuals of batch member b; `catch` = (catch pose, flight time) replaces the
        flat landing at the goal's catch pose (replan_catch)."""
        budget, model = self.budget, self.model
        catch_pose = self.catch_pose if catch is None else np.asarray(catch[0], dtype=float)
        T = p[0]
        X = states[:, b]
        W = wrenches[:, b]
        U = inputs[:, b]
        fz, fx = W[:, 2], W[:, 1]
        res_contact = np.concatenate(
            [
                np.maximum(0.0, budget.normal_force_share * self.weight - fz) / self.weight,
                np.maximum(0.0, np.abs(fx) - budget.friction_use * model.mu_s * fz) / self.weight,
            ]
        )
        x_rel, pose0, vel0, acc0, away = self.release_motion(X[-1], U[-1])
        # The release must be a release: f_z < 0 under the away acceleration at t_throw.
        fz_after = float(model.rolling.contact_wrench(X[-1], away)[2])
        res_release = np.array([max(0.0, fz_after + 0.2 * self.weight) / self.weight])
        body = x_rel[6:12]
        if catch is None:
            t_fly = flat_landing(self.curve, body, self.gravity, catch_pose[2], 0.02)
        else:
            t_fly = float(catch[1])
        if not math.isfinite(t_fly):
            t_fly = 0.0
        land = ballistic_flight(body, self.gravity, t_fly)
        # The angle modulo 2 pi: a turn by +pi or -pi gives the same pose.
        angle_error = (land[2] - self.theta_goal + math.pi) % (2.0 * math.pi) - math.pi
        res_goal = np.array(
            [angle_error / self.scale[0], (land[0] - self.target[0]) / self.scale[1]]
        )
        if t_fly == 0.0:
            res_goal = res_goal + 50.0
        duration = t_fly - budget.settle
        res_return = np.array([max(0.0, budget.min_return - duration) / 0.02])
        duration = max(duration, budget.min_return)
        coeffs = quintic_hand_motion(pose0, vel0, acc0, catch_pose, duration)
        # Clearance above the moving plate along the flight (until the hand has arrived).
        taus = np.linspace(duration / CLEARANCE_SAMPLES, duration, CLEARANCE_SAMPLES)
        gaps = []
        hand_poses = quintic_samples(coeffs, taus)[0]
        for tau, hand_pose in zip(taus, hand_poses, strict=True):
            fb = ballistic_flight(body, self.gravity, tau)
            xs = np.zeros(16)
            xs[0:3] = hand_pose
            xs[6:12] = fb
            need = budget.clearance * min(1.0, tau / budget.clearance_time)
            gaps.append(max(0.0, need - model.plate_contact(xs).distance) / 0.0002)
        res_clear = np.array(gaps)
        r = np.concatenate([res_goal, 3.0 * res_contact, 3.0 * res_release, res_return, res_clear])
        samples = self.arm_samples(X, W, U, coeffs, duration)
        if not details:
            return r, samples
        return (
            r,
            samples,
            {
                "release": x_rel,
                "t_land": T + t_fly,
                "t_arrive": T + duration,
                "landing": land,
                "coeffs": coeffs,
                "min_normal_force": float(np.min(fz)),
                "max_friction_ratio": float(np.max(np.abs(fx) / np.maximum(fz, 1e-12))),
                "normal_force_after_release": fz_after,
            },
        )

    def arm_samples(self, X, W, U, coeffs, duration):
        """(pose (K, 3), twist (K, 3), accel (K, 3), object's wrench on the plate in {h} about
        H (K, 3)) at every ARM_STRIDE-th rolling step and RETURN_SAMPLES along the return."""
        idx = np.arange(0, X.shape[0], ARM_STRIDE)
        pose, twist, accel = [X[idx, 0:3]], [X[idx, 5:8]], [U[idx]]
        wrench = [
            np.array([planar_arm.plate_wrench_from_contact_wrench(W[k], X[k, 4]) for k in idx])
        ]
        taus = np.linspace(0.0, duration, RETURN_SAMPLES)
        rp, rv, ra = quintic_samples(coeffs, taus)
        pose.append(rp)
        twist.append(body_twist_from_world_rows(rp, rv))
        accel.append(body_acceleration_from_world(rp, rv, ra))
        wrench.append(np.zeros((taus.size, 3)))
        return tuple(np.concatenate(parts) for parts in (pose, twist, accel, wrench))

    def arm_residuals(self, samples):
        """(residuals (K, 6), worst velocity use, worst torque use) of the arm samples."""
        p = self.arm.params
        vmax = np.array(p.velocity_limits, dtype=float)
        tmax = np.array(p.torque_limits, dtype=float)
        q, v, tau, reach = arm_joint_motion(self.arm, *samples)
        vu = np.abs(v) / (self.budget.velocity_use * vmax)
        tu = np.abs(tau) / (self.budget.torque_use * tmax)
        res = 50.0 * np.maximum(0.0, np.concatenate([vu, tu], axis=1) - 1.0)
        res[~reach] = OUT_OF_REACH
        v_use = float(np.max(vu) * self.budget.velocity_use) if np.all(reach) else math.inf
        t_use = float(np.max(tu) * self.budget.torque_use) if np.all(reach) else math.inf
        return res, v_use, t_use

    def residuals_batch(self, P):
        states, wrenches, inputs = self.roll(P)
        parts = [self.evaluate(P[b], states, wrenches, inputs, b) for b in range(len(P))]
        counts = [len(s[0]) for _, s in parts]
        merged = tuple(np.concatenate([s[i] for _, s in parts]) for i in range(4))
        arm, _, _ = self.arm_residuals(merged)
        rows = np.split(arm, np.cumsum(counts)[:-1])
        return np.array(
            [np.concatenate([r, a.ravel()]) for (r, _), a in zip(parts, rows, strict=True)]
        )


def arm_joint_motion(arm, pose_s, twist_h, accel_h, wrench_h):
    """(q, v, tau (K, 3), reachable (K,)) of the arm carrying the hand at the planar poses
    (beta, x, z) in {s} (K, 3) with body twists (w, v_x, v_z) and their derivatives:
    inverse kinematics (planar_arm.joint_positions_from_hand_pose, the home elbow branch),
    v = J^-1 (phi', x', y'), vdot = J^-1 (a_T - J' v), tau = M vdot + bias - J^T w_obj, with
    the object's wrench on the plate (tau_y, f_x, f_z) in {h} about H (zero: no contact).
    Poses out of reach get zeros and reachable False."""
    pose_s, twist_h, accel_h, wrench_h = (
        np.atleast_2d(np.asarray(a, dtype=float)) for a in (pose_s, twist_h, accel_h, wrench_h)
    )
    K = pose_s.shape[0]
    pose_T = np.array([planar_arm.table_pose_from_s(ps, arm.home_hand_position) for ps in pose_s])
    q = np.zeros((K, 3))
    reach = np.ones(K, dtype=bool)
    for k in range(K):
        try:
            q[k] = planar_arm.joint_positions_from_hand_pose(arm, pose_T[k])
        except ArmInputError:
            reach[k] = False
            q[k] = arm.home_positions
    vel_T = np.array(
        [planar_arm.table_velocity_from_body_twist(pose_T[k, 0], twist_h[k]) for k in range(K)]
    )
    a_T = np.array(
        [
            planar_arm.table_acceleration_from_body(pose_T[k, 0], twist_h[k], accel_h[k])
            for k in range(K)
        ]
    )
    w_T = np.array([planar_arm.table_wrench_from_body(pose_T[k, 0], wrench_h[k]) for k in range(K)])
    zero = np.zeros(K)
    J0 = planar_arm.closed_form_arm_terms(arm.params, list(q.T), [zero] * 3, np).J
    J = planar_arm.stack_arm_terms(J0, (3, 3), K)
    v = np.linalg.solve(J, vel_T[:, :, None])[:, :, 0]
    terms = planar_arm.closed_form_arm_terms(arm.params, list(q.T), list(v.T), np)
    M = planar_arm.stack_arm_terms(terms.M, (3, 3), K)
    bias = planar_arm.stack_arm_terms(terms.bias, (3,), K)
    jdot_v = planar_arm.stack_arm_terms(terms.Jdot_v, (3,), K)
    vdot = np.linalg.solve(J, (a_T - jdot_v)[:, :, None])[:, :, 0]
    tau = np.einsum("kij,kj->ki", M, vdot) + bias - np.einsum("kji,kj->ki", J, w_T)
    return q, v, tau, reach


def initial_parameters(budget: ThrowBudget) -> np.ndarray:
    """The shooting's start (found by a coarse grid over the thesis's example): a 0.2 s throw
    that pulls the plate along -x for its first 40 % (friction spins the object up), turns
    it up on the object's side (alpha_y > 0 lifts u_h < 0: the launch leans against the spin's
    drift) and lifts it for its last 70 % (a_z > 0)."""
    return np.array([0.2, 20.0, 0.0, 1.0, -5.0, 0.0, 0.4, 8.0, 0.3, 1.0])


def parameter_bounds(budget: ThrowBudget):
    lo = [
        0.08,
        -budget.max_alpha,
        0.0,
        0.1,
        -budget.max_linear,
        0.0,
        0.1,
        -budget.max_linear,
        0.0,
        0.1,
    ]
    hi = [
        budget.max_throw_time,
        budget.max_alpha,
        0.9,
        1.0,
        budget.max_linear,
        0.9,
        1.0,
        budget.max_linear,
        0.9,
        1.0,
    ]
    return np.array(lo), np.array(hi)


def plan_throw(
    model: PlanarHybridModel,
    arm,
    goal: ThrowGoal | None = None,
    budget: ThrowBudget | None = None,
    *,
    initial: np.ndarray | None = None,
    tolerance: float = 1e-3,
    max_iterations: int = 60,
) -> ThrowPlan:
    """Plans the throw (module docstring) by least squares over the shooting parameters.

    Args:
        model: the hybrid model (the controller's nominal object on the plate).
        arm: the PlanarArm (dynamics.planar_arm.build_planar_arm) whose limits bound the plan.
        goal: the start and the touch-down (default ThrowGoal(): the thesis's example).
        budget: the acceleration budget and margins (default ThrowBudget()).
        initial: the starting parameters (default initial_parameters(budget)).
        tolerance: the touch-down's allowed angle error [rad] (and tolerance * 0.4 m in x).
        max_iterations: least_squares' function evaluations cap (each a batch of 11).

    Returns:
        ThrowPlan; info["status"] is "converged" when the goal residuals are within tolerance
        and every hinge (contact, release, clearance, arm) is inactive.

    Raises:
        ThrowPlanningError: bad arguments, or the plan did not converge.
    """
    if not isinstance(model, PlanarHybridModel):
        raise ThrowPlanningError(f"plan_throw: model must be a PlanarHybridModel, got {model!r}")
    goal = ThrowGoal() if goal is None else goal
    budget = ThrowBudget() if budget is None else budget
    budget.validate()
    for name in ("s_o", "u_h", "turn", "catch_x"):
        value = getattr(goal, name)
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise ThrowPlanningError(f"ThrowGoal.{name}: must be a finite number, got {value!r}")
    half = 0.5 * model.plate_width
    if abs(goal.u_h) >= half:
        raise ThrowPlanningError(
            f"ThrowGoal.u_h: {goal.u_h:g} m is off the plate (|u_h| < {half:g})"
        )
    start = time.perf_counter()
    shooter = _Shooter(model, arm, goal, budget)
    lo, hi = parameter_bounds(budget)
    p0 = initial_parameters(budget) if initial is None else np.asarray(initial, dtype=float)
    p0 = np.clip(p0, lo, hi)
    steps = 1e-6 * np.maximum(1.0, np.abs(hi))
    evaluations = [0]

    def fun(p):
        evaluations[0] += 1
        return shooter.residuals_batch(p[None, :])[0]

    def jac(p):
        P = np.tile(p, (NUM_PARAMETERS + 1, 1))
        sign = np.where(p + steps > hi, -1.0, 1.0)
        for j in range(NUM_PARAMETERS):
            P[j + 1, j] += sign[j] * steps[j]
        R = shooter.residuals_batch(P)
        return ((R[1:] - R[0]) / (sign * steps)[:, None]).T

    def done(r) -> bool:
        error = np.abs(r[0:2]) * shooter.scale
        hinge = float(np.max(np.abs(r[2:]))) if r.size > 2 else 0.0
        return bool(
            error[0] <= tolerance and error[1] <= 0.4 * tolerance and hinge < HINGE_TOLERANCE
        )

    def callback(intermediate_result):
        if done(intermediate_result.fun):
            raise StopIteration

    sol = least_squares(
        fun,
        p0,
        jac=jac,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        max_nfev=max_iterations,
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
        callback=callback,
    )
    r, details = _final(shooter, sol.x)
    goal_error = np.abs(r[0:2]) * shooter.scale
    hinge = float(np.max(np.abs(r[2:]))) if r.size > 2 else 0.0
    converged = done(r)
    info = {
        "status": "converged" if converged else "not_converged",
        "message": str(sol.message),
        "evaluations": int(sol.nfev),
        "cost": float(sol.cost),
        "landing_angle_error": float(r[0] * shooter.scale[0]),
        "landing_x_error": float(r[1] * shooter.scale[1]),
        "max_hinge": hinge,
        "plan_time_s": time.perf_counter() - start,
        **{k: v for k, v in details.items() if isinstance(v, float)},
        "budget": dc.asdict(budget),
    }
    p = sol.x.copy()
    plan = ThrowPlan(
        parameters=p,
        t_throw=float(p[0]),
        t_land=float(details["t_land"]),
        t_arrive=float(details["t_arrive"]),
        start=shooter.start,
        release=details["release"],
        landing=details["landing"],
        catch_pose=shooter.catch_pose,
        catch_point=catch_point(model.curve, details["landing"], shooter.catch_pose),
        return_coefficients=details["coeffs"],
        ramp=budget.ramp,
        info=info,
    )
    if not converged:
        raise ThrowPlanningError(
            f"plan_throw: not converged after {sol.nfev} evaluations (landing angle error "
            f"{goal_error[0]:.3g} rad, x error {goal_error[1]:.3g} m, worst hinge {hinge:.3g}; "
            f"{sol.message})"
        )
    return plan


def _final(shooter, p, catch=None):
    """(residuals, details) of the parameters p, the arm's worst uses in details."""
    states, wrenches, inputs = shooter.roll(p[None, :])
    r, samples, details = shooter.evaluate(p, states, wrenches, inputs, 0, True, catch)
    arm, v_use, t_use = shooter.arm_residuals(samples)
    details.update(max_velocity_use=v_use, max_torque_use=t_use)
    return np.concatenate([r, arm.ravel()]), details


def catch_point(curve, landing, catch_pose) -> np.ndarray:
    """The contact point (x, z) in {s} of the free body `landing` touching the flat plate."""
    s = curve.parameter_from_angle(landing[2] - catch_pose[0])
    t = curve.terms(s, math)
    return np.array([landing[0] - t.offset_x, catch_pose[2]])


def replan_catch(
    model: PlanarHybridModel,
    arm,
    plan: ThrowPlan,
    catch_pose,
    t_catch: float,
    goal: ThrowGoal | None = None,
    budget: ThrowBudget | None = None,
) -> ThrowPlan:
    """The same throw with another catch: the hand, stationary at `catch_pose` (beta, x, z) in
    {s}, meets the flight t_catch after the release; the return quintic re-planned to arrive
    `settle` before, the clearance and the arm's limits checked again.

    Raises:
        ThrowPlanningError: the return is too short, the flight touches the plate before the
            catch, or the arm's limits do not hold.
    """
    goal = ThrowGoal() if goal is None else goal
    budget = ThrowBudget() if budget is None else budget
    shooter = _Shooter(model, arm, goal, budget)
    r, details = _final(shooter, plan.parameters, (catch_pose, t_catch))
    hinge = float(np.max(np.abs(r[2:])))
    if hinge >= HINGE_TOLERANCE:
        raise ThrowPlanningError(
            f"replan_catch: the catch at t = {plan.t_throw + t_catch:.4g} s, pose "
            f"{np.round(catch_pose, 4).tolist()} breaks a margin (worst hinge {hinge:.3g}: the "
            "return, the clearance or the arm's limits)"
        )
    info = dict(plan.info)
    info.update(
        {k: v for k, v in details.items() if isinstance(v, float)},
        max_hinge=hinge,
        replanned_catch=True,
    )
    catch_pose = np.asarray(catch_pose, dtype=float)
    return dc.replace(
        plan,
        t_land=float(details["t_land"]),
        t_arrive=float(details["t_arrive"]),
        landing=details["landing"],
        catch_pose=catch_pose,
        catch_point=catch_point(model.curve, details["landing"], catch_pose),
        return_coefficients=details["coeffs"],
        info=info,
    )
