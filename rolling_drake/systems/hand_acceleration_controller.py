"""HandAccelerationController: the arm's 1 kHz task-space controller (RD-6 item 4).

It realizes a commanded hand acceleration, the planar rolling model's input (alpha_y, a_x, a_z)
(the derivative of the hand's body twist, components in {h}), on the 3R arm by task-space
inverse dynamics; frames and signs are those of `rolling_drake.dynamics.planar_arm`.

Each update (every `period`, and once at initialization) it
1. reads the measured joint state (q, v) and evaluates M, C - tau_g, J, Jdot v and the hand's
   pose and velocity: on the fast path (the default when a C compiler is available) by the
   compiled closed-form arm (rolling_drake.compiled.station.CompiledArmTerms of
   planar_arm.closed_form_arm_terms), else on its own plant context (a cache entry of this
   system) through the MultibodyPlant;
2. forms the desired acceleration of H in T,
   a_des = a_ff + K_d (V_ref - V) + K_p (X_ref - X), with a_ff = the command converted to T about
   the reference (phiddot = -alpha_y, R_TH_ref (a + omega_ref x v_ref)), X = (phi, x, y) and
   V = (phidot, xdot, ydot) in T (the angle error wrapped), K_p = w^2, K_d = 2 zeta w;
3. solves vdot = J^-1 (a_des - Jdot v) by damped least squares (`planar_arm.DampingRule`) and
   tau = M vdot + (C - tau_g) - J^T w_obj, w_obj the predicted wrench the object applies to the
   plate (input `contact_wrench`, converted from {h} to T at the measured hand angle);
4. clips each joint torque to +-its actuator's effort limit and flags the clipped joints;
5. advances its reference (X_ref, V_ref) by the command over one period
   (`planar_arm.integrate_hand_reference`).

The reference is the hand pose and twist obtained by integrating the controller's own
commands from the measured hand at initialization (Simulator.Initialize(); or the first update
of a context that was never initialized): the PD terms cancel drift (discretization,
model error, unmodelled loads) relative to what was commanded, not relative to any plan (that
feedback is the rolling controller's job).
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from rolling_drake.compiled.build import (
    CompilationError,
    CompilerNotFoundError,
    fast_path_available,
    notify_python_fallback,
)
from rolling_drake.compiled.station import CompiledArmTerms
from rolling_drake.dynamics.planar_arm import (
    ArmInputError,
    DampingRule,
    PlanarArm,
    arm_terms,
    body_twist_from_table_velocity,
    integrate_hand_reference,
    inverse_dynamics_torque,
    table_acceleration_from_body,
    table_velocity_from_body_twist,
    table_wrench_from_body,
    wrap_angle,
)

# Discrete state layout: [initialized, X_ref (phi, x, y) in T, V_ref (omega_y, v_x, v_z) in {h},
# torque (3), saturation flags (3)].
_INITIALIZED, _POSE, _TWIST, _REFERENCE = 0, slice(1, 4), slice(4, 7), slice(1, 7)
_TORQUE, _SATURATION, _NUM_STATES = slice(7, 10), slice(10, 13), 13


@dc.dataclass
class HandControllerParams:
    """Settings of the HandAccelerationController.

    Attributes:
        period: update period [s] (1 kHz).
        tracking_frequency: w of the PD on the reference [rad/s]; K_p = w^2, K_d = 2 zeta w,
            the same for the angle and both position coordinates.
        tracking_damping_ratio: zeta [-].
        damping: the damped-least-squares rule for J^-1.
    """

    period: float = 1e-3
    tracking_frequency: float = 30.0
    tracking_damping_ratio: float = 1.0
    damping: DampingRule = dc.field(default_factory=DampingRule)

    def validate(self, path: str = "hand_controller") -> None:
        for name in ("period", "tracking_frequency", "tracking_damping_ratio"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0.0:
                raise ArmInputError(f"{path}.{name}: must be a finite number > 0, got {value!r}")
        self.damping.validate(f"{path}.damping")


class HandAccelerationController(LeafSystem):
    """Task-space inverse dynamics of the planar arm at a fixed rate (see the module docstring).

    Args:
        arm: the PlanarArm. params: the settings.
        fast_path: the compiled closed-form arm terms when a C compiler is available (else the
            MultibodyPlant, with the one FastPathWarning per process); False: the plant always.

    Input ports:
        arm_state: measured (q [rad], v [rad/s]) of the shoulder, elbow and wrist (6).
        hand_acceleration: commanded (alpha_y [rad/s^2], a_x, a_z [m/s^2]), the derivative of
            the hand's body twist, components in {h} (3).
        contact_wrench: predicted (tau_y [N m], f_x, f_z [N]) that the object applies to the
            plate, in {h}, torque about H (3; optional: reads zero when unconnected).
    Output ports (all from the discrete state: no direct feedthrough):
        torque: joint torques after saturation [N m] (3).
        saturation: 1.0 for each joint whose torque was clipped at the latest update, else 0.0
            (3).
        hand_reference: the internal reference, (phi [rad], x, y [m]) of H in T and
            (omega_y [rad/s], v_x, v_z [m/s]) in {h} (6).
    """

    def __init__(
        self, arm: PlanarArm, params: HandControllerParams | None = None, fast_path: bool = True
    ):
        super().__init__()
        self.arm = arm
        self.params = HandControllerParams() if params is None else params
        self.params.validate()
        w, zeta = self.params.tracking_frequency, self.params.tracking_damping_ratio
        self._kp, self._kd = w * w, 2.0 * zeta * w
        self.compiled_terms = self._compiled_terms() if fast_path else None
        self._limits = [float(t) for t in arm.torque_limits]
        self._arm_state = self.DeclareVectorInputPort("arm_state", 6)
        self._command = self.DeclareVectorInputPort("hand_acceleration", 3)
        self._wrench = self.DeclareVectorInputPort("contact_wrench", 3)
        self._xd = self.DeclareDiscreteState(_NUM_STATES)
        plant = arm.plant
        # The plant context lives in this system's cache (one per controller context), set
        # from the measured state when that input changes.
        self._plant_context = self.DeclareCacheEntry(
            "plant_context",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                calc=self._calc_plant_context,
            ),
            {self._arm_state.ticket()},
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.params.period, 0.0, self._periodic_update)
        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "torque", 3, self._output(_TORQUE), prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "saturation", 3, self._output(_SATURATION), prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "hand_reference",
            6,
            self._output(_REFERENCE),
            prerequisites_of_calc=ticket,
        )

    def _compiled_terms(self):
        """The compiled closed-form arm terms, or None (the MultibodyPlant path)."""
        if fast_path_available():
            try:
                return CompiledArmTerms(self.arm.params)
            except (CompilerNotFoundError, CompilationError):
                pass
        notify_python_fallback("the hand-acceleration controller")
        return None

    def _measured_state(self, context):
        x = self._arm_state.Eval(context)
        if not np.isfinite(x).all():
            raise ArmInputError(f"arm_state: non-finite measured state {list(x)}")
        return x

    def _calc_plant_context(self, context, value):
        plant_context = value.get_mutable_value()
        self.arm.plant.SetPositionsAndVelocities(plant_context, self._measured_state(context))

    def _terms(self, context):
        """The arm's terms at the measured state (the compiled closed form, or the plant)."""
        if self.compiled_terms is not None:
            x = self._measured_state(context)
            terms = self.compiled_terms.terms(x[:3], x[3:])
            if terms is not None:
                return terms
        return arm_terms(self.arm, self._plant_context.Eval(context))

    def _output(self, index):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._xd).value()[index])

        return calc

    def _initialize(self, context, discrete_state):
        self._update(context, discrete_state, seed=True, advance=False)

    def _periodic_update(self, context, discrete_state):
        self._update(context, discrete_state, seed=False, advance=True)

    def _update(self, context, discrete_state, seed: bool, advance: bool):
        """One tick; `seed` (or a context never initialized) restarts the reference at the
        measured hand, `advance` moves the reference on by one period."""
        # Scalar lists throughout: numpy's per-call cost dominates on 3-vectors at 1 kHz.
        terms = self._terms(context)
        pose, velocity = terms.pose.tolist(), terms.velocity.tolist()
        phi = pose[0]
        x = context.get_discrete_state(self._xd).value().tolist()
        if seed or x[_INITIALIZED] == 0.0:
            x[_INITIALIZED] = 1.0
            x[_POSE] = pose
            x[_TWIST] = body_twist_from_table_velocity(phi, velocity).tolist()
        command = self._command.Eval(context).tolist()
        if not all(map(math.isfinite, command)):
            raise ArmInputError(f"hand_acceleration: non-finite command {command}")
        wrench_T = None
        if self._wrench.HasValue(context):
            wrench_h = self._wrench.Eval(context).tolist()
            if not all(map(math.isfinite, wrench_h)):
                raise ArmInputError(f"contact_wrench: non-finite wrench {wrench_h}")
            wrench_T = table_wrench_from_body(phi, wrench_h).tolist()
        pose_ref, twist_ref = x[_POSE], x[_TWIST]
        error = [r - m for r, m in zip(pose_ref, pose, strict=True)]
        error[0] = wrap_angle(error[0])
        velocity_ref = table_velocity_from_body_twist(pose_ref[0], twist_ref).tolist()
        feedforward = table_acceleration_from_body(pose_ref[0], twist_ref, command).tolist()
        kp, kd = self._kp, self._kd
        a_des = [
            a + kd * (r - m) + kp * e
            for a, r, m, e in zip(feedforward, velocity_ref, velocity, error, strict=True)
        ]
        tau, _ = inverse_dynamics_torque(terms, a_des, wrench_T, self.params.damping)
        x[_TORQUE] = clipped = [min(max(t, -limit), limit) for t, limit in zip(
            tau.tolist(), self._limits, strict=True)]  # fmt: skip
        x[_SATURATION] = [float(c != t) for c, t in zip(clipped, tau.tolist(), strict=True)]
        if advance:
            pose_next, twist_next = integrate_hand_reference(
                pose_ref, twist_ref, command, self.params.period
            )
            x[_POSE], x[_TWIST] = pose_next.tolist(), twist_next.tolist()
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)
