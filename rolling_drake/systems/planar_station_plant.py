"""PlanarStationPlant: the 3R arm and the object rolling on its plate, coupled exactly (RD-6).

One LeafSystem integrates the arm (rolling_drake.dynamics.planar_arm) and the object's native
planar rolling model (rolling_drake.dynamics.planar_curve) together. Frames and signs are those
of `planar_arm`'s docstring: the table frame T (the plant's world), the rolling model's frame
{s} (origin at the computed home hand position, x_s = x_T, z_s = y_T, y_s = -z_T), the hand
frames H (in T) and {h} (x_h = x_H, z_h = y_H, y_h = -z_H).

The coupled equations (derived here; the tests check energy conservation, the massless-object
limit, equilibria and the rolling constraint). Per evaluation, at the state (q, v, s_o, u_h,
ds_o, du_h):

1. The arm: M vdot + b = tau + J^T w_T, with b = C v - tau_g, J and Jdot v the rows
   (w_z, v_x, v_y) of H's Jacobian in T, tau the saturated torque and w_T = (tau_z, f_x, f_y)
   the wrench the object applies to the plate, in T, torque about H's origin.
2. The hand: a_T = (phiddot, xddot, yddot) = J vdot + Jdot v, and the planar model's input, the
   derivative of the hand's body twist in {h}, is u = P a_T + c (P = diag(-1, R_TH^T),
   c = (0, -omega_y v_z, omega_y v_x): `body_acceleration_from_table`, affine in a_T).
3. The object: its accelerations and the hand's wrench on it are affine in u,
   (dds_o, ddu_h) = f0 + B (u + du) and w_c = (tau_y, f_x, f_z) = w0 + W (u + du)
   (PlanarRollingModel's control_affine / wrench_affine: four evaluations of
   derivative_and_wrench, shared by both), du the disturbance's equivalent input (below).
4. The plate feels w_T = K w_c, K linear (`plate_wrench_from_contact_wrench`: negate, carry the
   torque from the contact at (u_h, 0) to H; `table_wrench_from_body`: {h} -> T).

Substituting 2-4 into 1 gives one 3x3 linear system for vdot, with no lag and no loop:

    (M - J^T G J) vdot = tau - b + J^T K (w0 + W (P Jdot_v + c + du)),   G = K W P,

after which u follows from 2 and the object's accelerations and the contact wrench from 3.
-J^T G J is the object's inertia as the arm feels it through the contact (symmetric positive
semidefinite: (tau_z, f_x, f_y) is the dual of (phidot, xdot, ydot)), so the matrix is M plus a
positive semidefinite term. The equations are linear in vdot because the model's wrench and
accelerations are affine in u (the denominator of its phi'' does not depend on u).

Disturbance. A wrench (tau_d about the object's centre of mass, F_d in {s}) applied to the
object is the same, for the object's equations, as shifting the input the object sees by
du = (delta_alpha, delta_a), delta_alpha = -tau_d / I and delta_a = -R_sh^T F_d / m
- delta_alpha J r (r the centre of mass in {h}, J (x, z) = (z, -x)): the model's rotational
equation carries -I alpha and its translational one m (a + alpha J r - g_h); the first part
adds tau_d to the rotational balance, the second adds F_d to the translational one and cancels
the rotational shift's effect on it. The arm feels only the contact wrench.

Scalar type: float only. Fast path (the default when a C compiler is available): the
equations above traced once per truth and compiled to C (rolling_drake.compiled.station's
CompiledStationDynamics, on the closed-form arm planar_arm.closed_form_arm_terms; the tests
check it against the Python path), and the kinematics outputs from the closed-form arm
(compiled: CompiledArmTerms).
Python path (fast_path=False, or no compiler): the arm is a float MultibodyPlant evaluated on
one scratch context (overwritten from the state before every use), and the object's affine
terms are float evaluations. Nothing optimizes or linearizes this plant (the controllers are
designed on the planar model). Python per evaluation is kept small: one memo of the solve
keyed on the bytes of (state, inputs) (a Drake cache entry is not used, as in
DynamicRollingPlant: an integrator that restores the state after a rejected step does not
invalidate it) and one of the kinematics keyed on the state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem,
    PublishEvent,
    WitnessFunctionDirection,
)

from rolling_drake.compiled.build import (
    CompilationError,
    CompilerNotFoundError,
    fast_path_available,
    notify_python_fallback,
)
from rolling_drake.compiled.station import CompiledArmTerms, compiled_station_dynamics
from rolling_drake.dynamics.guards import (
    CONTACT_LOST,
    FRICTION_CONE_EXCEEDED,
    contact_loss_witness,
    friction_cone_witness,
)
from rolling_drake.dynamics.planar_arm import (
    arm_terms,
    body_acceleration_from_table,
    body_twist_from_table_velocity,
    build_planar_arm,
    plate_wrench_from_contact_wrench,
    saturate,
    table_wrench_from_body,
)
from rolling_drake.dynamics.station_truth import PlanarStationTruth
from rolling_drake.errors import ArmInputError

OFF_PLATE_EDGE = "off_plate_edge"
JOINT_VELOCITY_LIMIT = "joint_velocity_limit"
STATION_EVENT_NAMES = (CONTACT_LOST, FRICTION_CONE_EXCEEDED, OFF_PLATE_EDGE, JOINT_VELOCITY_LIMIT)
# State layout: arm q (3), v (3), then the object's s_o, u_h, ds_o, du_h.
STATE_SIZE = 10


def _solve3(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = A^-1 b for a 3x3 A (Cramer's rule through the adjugate: no LAPACK call per step; A
    is M plus a positive semidefinite term, well conditioned)."""
    (a, b_, c), (d, e, f), (g, h, i) = A.tolist()
    r0, r1, r2 = b.tolist()
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * c0 + b_ * c1 + c * c2
    x0 = (c0 * r0 + (c * h - b_ * i) * r1 + (b_ * f - c * e) * r2) / det
    x1 = (c1 * r0 + (a * i - c * g) * r1 + (c * d - a * f) * r2) / det
    x2 = (c2 * r0 + (b_ * g - a * h) * r1 + (a * e - b_ * d) * r2) / det
    return np.array([x0, x1, x2])


def conversion_maps(phi: float, twist_h, u_h: float):
    """The linear maps of the coupling (planar_arm's conversions written as matrices; a test
    checks them against those functions).

    Args:
        phi: the hand's angle in T [rad]. twist_h: its body twist (omega_y, v_x, v_z) in {h}.
        u_h: the contact's position along x_h [m].
    Returns:
        (P, c, K): u = P a_T + c (body_acceleration_from_table: P = diag(-1, R_TH^T),
        c = (0, -omega_y v_z, omega_y v_x)), and w_T = K w_c (plate_wrench_from_contact_wrench
        then table_wrench_from_body: tau_z = tau_y - u_h f_z, f_T = -R_TH (f_x, f_z)).
    """
    co, si = math.cos(phi), math.sin(phi)
    omega, v_x, v_z = (float(t) for t in twist_h)
    P = np.array([[-1.0, 0.0, 0.0], [0.0, co, si], [0.0, -si, co]])
    c = np.array([0.0, -omega * v_z, omega * v_x])
    K = np.array([[1.0, 0.0, -u_h], [0.0, -co, si], [0.0, -si, -co]])
    return P, c, K


class StationSolution(NamedTuple):
    """One evaluation of the coupled equations (float arrays, read-only by convention).

    xdot (10), contact_wrench (tau_y, f_x, f_z) of the hand on the object in {c_h}, torque the
    applied (saturated) torque (3), saturation flags (3), hand_acceleration u (3) in {h}.
    """

    xdot: np.ndarray
    contact_wrench: np.ndarray
    torque: np.ndarray
    saturation: np.ndarray
    hand_acceleration: np.ndarray


class StationKinematics(NamedTuple):
    """The arm's terms at a state (planar_arm.ArmTerms) and the object's 10-state in {s}."""

    terms: object
    twist: np.ndarray
    object_state: list


class PlanarStationPlant(LeafSystem):
    """The arm and the object on its plate as one continuous system (module docstring).

    Args:
        truth: the simulated truth (station_truth(scenario), possibly randomized).
        detect_events: declare the termination events (below); False holds the contact as
            bilateral (the equations hold whatever the sign of f_z) and lets every limit pass.
        fast_path: evaluate the equations through the compiled C of
            rolling_drake.compiled.station (CompiledStationDynamics) and the arm's kinematics in
            closed form (planar_arm.closed_form_arm_terms) when a C compiler is available (else
            the Python path below, with one FastPathWarning per process); False: always the
            Python path (MultibodyPlant arm terms, the object's Python model).

    State (continuous, 10): the arm's q (3) [rad], v (3) [rad/s], then s_o [rad], u_h [m],
    ds_o [rad/s], du_h [m/s] (rolling: du_h = g(s_o) ds_o, see consistent_state).

    Input ports:
        torque: joint torques (3) [N m], clipped to +-the arm's torque limits.
        disturbance_wrench: applied to the object (3): torque about its centre of mass about
            y_s [N m], force along x_s and z_s [N]; optional, zero when unconnected.
    Output ports:
        arm_state: (q, v) (6) [rad, rad/s].
        object_state: the planar state (10) in {s}: (beta_sh, x_sh, z_sh [rad, m], s_o, u_h,
            omega_y, v_x, v_z, ds_o, du_h), the hand's part from the arm's forward kinematics.
        contact_wrench: (tau_y [N m], f_x, f_z [N]) of the hand on the object in {c_h}, torque
            about the contact point (3).
        torque_applied: the saturated torque (3) [N m].
        saturation: 1.0 for each joint whose torque was clipped, else 0.0 (3).
        object_pose_T: (x_T, y_T [m], theta_T [rad]) of the object frame {o} in T: its centre
            and the angle of x_o from x_T about z_T (= -theta about y_s; not wrapped) (3).

    Events (detect_events): one witness function, the least of the margins f_z [N],
    mu_s^2 f_z^2 - f_x^2 [N^2], plate_width / 2 - |u_h| [m] and v_limit_i - |v_i| [rad/s], ends
    the simulation (SimulatorStatus reached termination) naming each margin <= 0:
    `contact_lost`, `friction_cone_exceeded`, `off_plate_edge`, `joint_velocity_limit`. A state
    that starts beyond a margin stops at initialization, and one that an input jump put beyond
    it (no crossing within a step for the witness to isolate) at the end of that step (a
    per-step check).

    Raises:
        OptionsError: a bad truth field. ArmInputError (at evaluation): a non-finite input.
    """

    def __init__(
        self, truth: PlanarStationTruth, *, detect_events: bool = True, fast_path: bool = True
    ):
        super().__init__()
        self.truth = truth
        self.object_model = truth.object_model()
        self.arm = build_planar_arm(truth.arm)
        self.detect_events = bool(detect_events)
        self._plant_context = self.arm.plant.CreateDefaultContext()
        self._limits = self.arm.torque_limits
        self._vlimits = [float(v) for v in self.arm.velocity_limits]
        self._half_width = 0.5 * float(truth.arm.plate_width)
        self._mu_s = float(truth.mu_s)
        self._home = self.arm.home_hand_position
        self._zero3 = np.zeros(3)
        # The inputs 0, e_1, e_2, e_3 as three arrays: one vectorized (numpy) evaluation of the
        # object's model gives its affine terms.
        self._inputs = list(np.column_stack([np.zeros(3), np.eye(3)]))
        self._memo = (None, None)
        self._kin_memo = (None, None)
        self.compiled, self.compiled_arm = self._compiled_dynamics() if fast_path else (None, None)
        self._torque = self.DeclareVectorInputPort("torque", 3)
        self._disturbance = self.DeclareVectorInputPort("disturbance_wrench", 3)
        self.DeclareContinuousState(3, 3, 4)  # arm q, v; the object's four as misc
        state = {self.all_state_ticket()}
        self.DeclareVectorOutputPort(
            "arm_state", 6, self._calc_arm_state, prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort(
            "object_state", 10, self._calc_object_state, prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort("contact_wrench", 3, self._calc_wrench)
        self.DeclareVectorOutputPort("torque_applied", 3, self._calc_torque)
        self.DeclareVectorOutputPort("saturation", 3, self._calc_saturation)
        self.DeclareVectorOutputPort(
            "object_pose_T", 3, self._calc_object_pose, prerequisites_of_calc=state
        )
        self._witnesses = []
        if self.detect_events:
            self._witnesses.append(
                self.MakeWitnessFunction(
                    "station_margins",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    self._least_margin,
                    PublishEvent(system_callback=self._on_margin_crossed),
                )
            )
            self.DeclareInitializationPublishEvent(self._check_initial_margins)
            self.DeclarePerStepPublishEvent(self._check_step_margins)

    def _compiled_dynamics(self):
        """(the compiled equations, the compiled arm terms), or (None, None): the Python path,
        said once per process."""
        if fast_path_available():
            try:
                return (
                    compiled_station_dynamics(self.truth, self._home, self._limits),
                    CompiledArmTerms(self.arm.params),
                )
            except (CompilerNotFoundError, CompilationError):
                pass
        notify_python_fallback("the planar station")
        return None, None

    # ---- states -------------------------------------------------------------------------------
    def consistent_state(self, s_o: float, u_h: float, q=None, v=None, ds_o: float = 0.0):
        """The plant state (10) with the rolling constraint du_h = g(s_o) ds_o.

        Args:
            s_o: the contact's curve parameter [rad]. u_h: its position along x_h [m].
            q, v: the arm's joint angles [rad] and velocities [rad/s] (default home, rest).
            ds_o: the contact's rate [rad/s].
        """
        q = self.arm.home_positions if q is None else np.asarray(q, dtype=float)
        v = np.zeros(3) if v is None else np.asarray(v, dtype=float)
        values = np.concatenate([q, v, [s_o, u_h, ds_o]])
        if values.shape != (9,) or not np.all(np.isfinite(values)):
            raise ArmInputError("consistent_state: expected finite q (3), v (3), s_o, u_h, ds_o")
        g = self.object_model.curve.terms(float(s_o), math).speed
        return np.concatenate([values, [g * float(ds_o)]])

    def kinematics(self, x) -> StationKinematics:
        """The arm's terms and the object's planar state at the plant state x (10)."""
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        memo = self._kin_memo
        if key == memo[0]:
            return memo[1]
        terms = None
        if self.compiled_arm is not None:
            terms = self.compiled_arm.terms(x[:3], x[3:6])  # None for a non-finite state
        if terms is None:
            context = self._plant_context
            self.arm.plant.SetPositionsAndVelocities(context, x[:6])
            terms = arm_terms(self.arm, context)
        phi, px, py = terms.pose.tolist()
        twist = body_twist_from_table_velocity(phi, terms.velocity)
        s_o, u_h, ds_o, du_h = x[6:].tolist()
        object_state = [-phi, px - self._home[0], py - self._home[1], s_o, u_h]
        object_state += [*twist.tolist(), ds_o, du_h]
        result = StationKinematics(terms, twist, object_state)
        self._kin_memo = (key, result)
        return result

    def solve(self, x, torque, disturbance=None) -> StationSolution:
        """The coupled accelerations at state x (10) for the commanded torque (3) [N m] and the
        disturbance wrench (3) on the object (module docstring)."""
        x = np.asarray(x, dtype=float)
        torque = np.asarray(torque, dtype=float)
        disturbance = self._zero3 if disturbance is None else np.asarray(disturbance, float)
        key = x.tobytes() + torque.tobytes() + disturbance.tobytes()
        memo = self._memo
        if key == memo[0]:
            return memo[1]
        if not all(map(math.isfinite, torque.tolist())):
            raise ArmInputError(f"torque: non-finite input {list(torque)}")
        if not all(map(math.isfinite, disturbance.tolist())):
            raise ArmInputError(f"disturbance_wrench: non-finite input {list(disturbance)}")
        if self.compiled is not None:
            status, out = self.compiled.evaluate_packed(key)
            if status == 0:  # else the Python path below, for its values or errors
                result = StationSolution(out[:10], out[10:13], out[13:16], out[16:19], out[19:])
                self._memo = (key, result)
                return result
        kin = self.kinematics(x)
        terms, twist, xo = kin.terms, kin.twist, kin.object_state
        phi, u_h = terms.pose[0], xo[4]
        # The object's affine terms: rows 8, 9 of x' (dds_o, ddu_h) and the wrench.
        model = self.object_model
        d, w = model.derivative_and_wrench(xo, self._inputs)
        values = np.array([d[8], d[9], *np.broadcast_arrays(*w)], dtype=float)  # (5, 4)
        f0, w0 = values[:2, 0], values[2:, 0]
        B = values[:2, 1:] - f0[:, None]
        W = values[2:, 1:] - w0[:, None]
        P, c, K = conversion_maps(phi, twist, u_h)
        du = self.disturbance_input(xo, disturbance) if disturbance.any() else self._zero3
        tau, flags = saturate(torque, self._limits)
        J, Jt = terms.J, terms.J.T
        KW = K @ W
        lhs = terms.M - Jt @ (KW @ P) @ J
        rhs = tau - terms.bias + Jt @ (K @ w0 + KW @ (P @ terms.Jdot_v + c + du))
        vdot = _solve3(lhs, rhs)
        u = P @ (J @ vdot + terms.Jdot_v) + c
        u_object = u + du
        obj_acc = f0 + B @ u_object
        wrench = w0 + W @ u_object
        xdot = np.concatenate([x[3:6], vdot, x[8:10], obj_acc])
        result = StationSolution(xdot, wrench, tau, flags, u)
        self._memo = (key, result)
        return result

    def disturbance_input(self, xo, disturbance):
        """du (3): the shift of the hand acceleration the object sees equivalent to the
        disturbance wrench (3) on it, at its planar state xo (10) (module docstring)."""
        model = self.object_model
        tau_d, fx, fz = disturbance.tolist()
        beta, xh, zh = xo[0], xo[1], xo[2]
        cb, sb = math.cos(beta), math.sin(beta)
        gx, gz = model.com_position_planar(xo).tolist()
        # The centre of mass in {h}: R_sh^T (p_SG - p_SH), R_sh = R_y(beta).
        rx, rz = cb * (gx - xh) - sb * (gz - zh), sb * (gx - xh) + cb * (gz - zh)
        fhx, fhz = cb * fx - sb * fz, sb * fx + cb * fz
        d_alpha = -tau_d / model.inertia
        return np.array(
            [d_alpha, -fhx / model.mass - d_alpha * rz, -fhz / model.mass + d_alpha * rx]
        )

    def holding_torque(self, x) -> np.ndarray:
        """The torque [N m] that gives vdot = 0 at state x (unsaturated): at rest, gravity
        compensation -tau_g plus the object's weight through J^T, tau = b - J^T w_T."""
        x = np.asarray(x, dtype=float)
        kin = self.kinematics(x)
        terms, twist, xo = kin.terms, kin.twist, kin.object_state
        phi = terms.pose[0]
        u = body_acceleration_from_table(phi, twist, terms.Jdot_v)
        w_c = self.object_model.contact_wrench(xo, u)
        w_T = table_wrench_from_body(phi, plate_wrench_from_contact_wrench(w_c, xo[4]))
        return terms.bias - terms.J.T @ w_T

    def energy(self, x) -> tuple[float, float]:
        """(kinetic, potential) energy [J] of arm + object at state x (potential: gravity)."""
        kin = self.kinematics(x)
        plant, context = self.arm.plant, self._plant_context
        plant.SetPositionsAndVelocities(context, np.asarray(x, dtype=float)[:6])
        model, xo = self.object_model, kin.object_state
        kinetic = plant.CalcKineticEnergy(context) + float(model.kinetic_energy(xo))
        potential = plant.CalcPotentialEnergy(context) + float(model.potential_energy(xo))
        return float(kinetic), float(potential)

    def object_pose_T(self, x) -> np.ndarray:
        """(x_T, y_T, theta_T) of the object frame in T at state x."""
        fast = self._fast_pose(x)
        if fast is not None:
            return fast[10:]
        xo = self.kinematics(x).object_state
        px, pz, theta = self.object_model.object_pose_planar(xo).tolist()
        return np.array([self._home[0] + px, self._home[1] + pz, -theta])

    # ---- Drake callbacks ----------------------------------------------------------------------
    def _state(self, context):
        return context.get_continuous_state_vector().get_value()

    def _solve_context(self, context):
        disturbance = (
            self._disturbance.Eval(context) if self._disturbance.HasValue(context) else None
        )
        return self.solve(self._state(context), self._torque.Eval(context), disturbance)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(self._solve_context(context).xdot)

    def _calc_arm_state(self, context, output):
        output.SetFromVector(self._state(context)[:6])

    def _fast_pose(self, x):
        """The compiled (object_state (10), object_pose_T (3)) at x, or None (Python path)."""
        if self.compiled is None:
            return None
        status, out = self.compiled.pose(x)
        return out if status == 0 else None

    def _calc_object_state(self, context, output):
        x = self._state(context)
        fast = self._fast_pose(x)
        if fast is not None:
            output.SetFromVector(fast[:10])
            return
        output.SetFromVector(np.array(self.kinematics(x).object_state))

    def _calc_wrench(self, context, output):
        output.SetFromVector(self._solve_context(context).contact_wrench)

    def _calc_torque(self, context, output):
        output.SetFromVector(self._solve_context(context).torque)

    def _calc_saturation(self, context, output):
        output.SetFromVector(self._solve_context(context).saturation)

    def _calc_object_pose(self, context, output):
        output.SetFromVector(self.object_pose_T(self._state(context)))

    # ---- events -------------------------------------------------------------------------------
    def margins(self, x, wrench) -> list[tuple[str, str, float]]:
        """(event name, label, margin) for each guard at state x with contact wrench
        (tau_y, f_x, f_z); every margin is > 0 while the run may go on."""
        tau_y, fx, fz = (float(w) for w in wrench)
        spatial = (0.0, tau_y, 0.0, fx, 0.0, fz)
        out = [
            (CONTACT_LOST, "f_z", contact_loss_witness(spatial).value),
            (
                FRICTION_CONE_EXCEEDED,
                "cone margin",
                friction_cone_witness(spatial, self._mu_s).value,
            ),
            (OFF_PLATE_EDGE, "edge margin", self._half_width - abs(float(x[7]))),
        ]
        for i, name in enumerate(("shoulder", "elbow", "wrist")):
            out.append(
                (JOINT_VELOCITY_LIMIT, f"{name} margin", self._vlimits[i] - abs(float(x[3 + i])))
            )
        return out

    def least_margin(self, x, wrench) -> float:
        """min of margins(x, wrench)'s values, computed without building the list (the
        witness runs this several times per step)."""
        _, fx, fz = wrench.tolist() if isinstance(wrench, np.ndarray) else wrench
        xs = x.tolist() if isinstance(x, np.ndarray) else list(x)
        mu, (l0, l1, l2) = self._mu_s, self._vlimits
        return min(
            fz,
            mu * mu * fz * fz - fx * fx - 0.0 * 0.0,  # friction_cone_witness with f_y = 0
            self._half_width - abs(xs[7]),
            l0 - abs(xs[3]),
            l1 - abs(xs[4]),
            l2 - abs(xs[5]),
        )

    def _least_margin(self, context):
        return self.least_margin(self._state(context), self._solve_context(context).contact_wrench)

    def _describe(self, context):
        x = self._state(context)
        margins = self.margins(x, self._solve_context(context).contact_wrench)
        crossed = [m for m in margins if m[2] <= 0.0] or [min(margins, key=lambda m: m[2])]
        t = context.get_time()
        return "; ".join(
            f"{name} at t = {t:.6g} s ({label} = {v:.6g})" for name, label, v in crossed
        )

    def _on_margin_crossed(self, system, context, event):
        return EventStatus.ReachedTermination(self, self._describe(context))

    def _check_initial_margins(self, context):
        # A witness only sees crossings: a run that starts beyond a margin stops at once.
        return self._check_margins(context, "at the initial state: ")

    def _check_step_margins(self, context):
        # Nor does it see a margin that an input jump (a sampled controller's new torque)
        # crossed between two steps: such a run stops at the end of the step. (At a crossing
        # the witness isolated, this check names the same margins.)
        return self._check_margins(context, "")

    def _check_margins(self, context, prefix: str):
        if self._least_margin(context) <= 0.0:
            return EventStatus.ReachedTermination(self, prefix + self._describe(context))
        return EventStatus.Succeeded()

    def DoGetWitnessFunctions(self, context):
        return self._witnesses
