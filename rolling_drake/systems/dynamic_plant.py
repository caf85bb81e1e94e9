"""DynamicRollingPlant: the dynamic rolling model (Ch. 5.6) as a Drake LeafSystem."""

from __future__ import annotations

from collections.abc import Sequence
from struct import unpack_from

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import Value
from pydrake.math import RigidTransform_, RotationMatrix_
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem_,
    PublishEvent,
    WitnessFunctionDirection,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from rolling_drake.dynamics.guards import (
    CHART_BOUNDARY,
    CONTACT_LOST,
    FRICTION_CONE_EXCEEDED,
    SPIN_FRICTION_EXCEEDED,
    chart_boundary_witness,
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
)
from rolling_drake.dynamics.lie import rpy_rotation
from rolling_drake.geometry.surface import math_namespace
from rolling_drake.systems.documentation import document_template_system

# A bounded chart coordinate closer than this to its range's end stops the simulation.
DEFAULT_CHART_MARGIN = 1e-3  # [coordinate units]


def _margins(mu_s, mu_spin, wrench):
    """(normal force, friction-cone margin, spin-torque margin) witness values, scalar-generic."""
    return (
        contact_loss_witness(wrench).value,
        friction_cone_witness(wrench, mu_s).value,
        spin_friction_witness(wrench, mu_spin).value,
    )


# float and AutoDiffXd only: the per-step linear solve has no symbolic form (by design).
@TemplateSystem.define("DynamicRollingPlant_", T_list=[float, AutoDiffXd])
def DynamicRollingPlant_(T):
    class Impl(LeafSystem_[T]):
        """An object rolling on an acceleration-controlled hand (Eq 5.12).

        State: the model's state (continuous; 22 for RollingDynamics, 16 for BallOnPlateView,
        10 for PlanarView), in the model's ordering (model.state_names).

        Args:
            model: a RollingDynamics (22 states, 6 inputs), a CompiledRollingDynamics (float
                evaluations through its evaluate_packed fast path: the state is read in place,
                one C call per new (state, input)) or a reduced view (BallOnPlateView,
                PlanarView, ControlSubsetView).
            input_indices: the model inputs the `hand_acceleration` port carries (default:
                all); the others are held at `fixed_input`.
            fixed_input: the held values of all model.num_inputs inputs (default zeros)
                [rad/s^2, m/s^2].
            chart_margin: a bounded chart coordinate within this distance of its range's end
                stops the simulation (`chart_boundary:<coordinate>`) [rad or m].
            detect_events: declare the witness function (below); False leaves it out, for long
                runs known to keep contact (it costs ~10 % of a simulation).

        Input ports:
            hand_acceleration: len(input_indices) of the model's inputs (for RollingDynamics
                the 6 hand body accelerations (alpha, a) in {h} [rad/s^2, m/s^2]).

        Output ports:
            state: the continuous state (model.num_states) [m, rad, m/s, rad/s as named].
            object_pose: RigidTransform X_SO [m].
            hand_pose: RigidTransform X_SH [m].
            contact_wrench: (tau_x, tau_y, tau_z, f_x, f_y, f_z) (6) of the hand on the object,
                in {c_h} [N m, N].
            friction_margin: (f_z, mu_s^2 f_z^2 - f_x^2 - f_y^2, mu_spin^2 f_z^2 - tau_z^2) (3)
                [N, N^2, N^2 m^2]; all >= 0 while the contact holds (the last only binds for
                pure rolling); the witness values of rolling_drake.dynamics.guards.

        Events (float only): one witness function, the least of the guards' witness values
        (rolling_drake.dynamics.guards: contact_loss_witness, friction_cone_witness,
        spin_friction_witness for pure rolling, chart_boundary_witness per bounded chart
        coordinate; periodic and unbounded coordinates have none), stops the simulation with a
        named reason (SimulatorStatus.FormatMessage()): `contact_lost`,
        `friction_cone_exceeded`, `spin_friction_exceeded`, `chart_boundary:<coordinate>`,
        naming each guard <= 0 at the isolated time. A contact that starts broken stops at
        initialization.

        Scalar conversion: AutoDiffXd differentiates through the per-step linear solve;
        symbolic conversion is not supported.

        Raises:
            ValueError: input_indices outside the model's inputs, or fixed_input of the wrong
                size.
        """

        def _construct(
            self,
            model,
            input_indices: Sequence[int] | None = None,
            fixed_input: Sequence[float] | None = None,
            chart_margin: float = DEFAULT_CHART_MARGIN,
            detect_events: bool = True,
            converter=None,
        ):
            super().__init__(converter)
            self.model = model
            n_in = model.num_inputs if hasattr(model, "num_inputs") else 6
            self.input_indices = (
                tuple(range(n_in))
                if input_indices is None
                else tuple(int(i) for i in input_indices)
            )
            if any(not 0 <= i < n_in for i in self.input_indices):
                raise ValueError(
                    f"DynamicRollingPlant: input_indices {self.input_indices} outside 0..{n_in - 1}"
                )
            self.fixed_input = (
                np.zeros(n_in) if fixed_input is None else np.asarray(fixed_input, dtype=float)
            )
            if self.fixed_input.shape != (n_in,):
                raise ValueError(f"DynamicRollingPlant: fixed_input must have {n_in} entries")
            self.chart_margin = float(chart_margin)
            self.detect_events = bool(detect_events)
            self._mu_s, self._mu_spin = float(model.mu_s), float(model.mu_spin)
            self._all_inputs = self.input_indices == tuple(range(n_in))
            self._n_in = n_in
            n = model.num_states if hasattr(model, "num_states") else 22
            self._u = self.DeclareVectorInputPort("hand_acceleration", len(self.input_indices))
            state = self.DeclareContinuousState(n)
            self.DeclareStateOutputPort("state", state)
            self.DeclareAbstractOutputPort(
                "object_pose",
                lambda: Value[RigidTransform_[T]](),
                self._calc_object_pose,
                prerequisites_of_calc={self.all_state_ticket()},
            )
            self.DeclareAbstractOutputPort(
                "hand_pose",
                lambda: Value[RigidTransform_[T]](),
                self._calc_hand_pose,
                prerequisites_of_calc={self.all_state_ticket()},
            )
            # One solve of Eq 5.8/5.9 per (state, input), shared by derivatives, outputs and
            # witnesses. A Drake cache entry is not used: after a rejected error-controlled step
            # the integrator restores the state without invalidating it, so it returned stale
            # solutions (seen with RK5). This memo of a pure function keys on the values.
            self._memo = (None, None)
            # A compiled 22-state model evaluates straight from the key's bytes (float only).
            packed = getattr(model, "evaluate_packed", None)
            self._packed = packed if T is float and n == 22 and self._n_in == 6 else None
            self._witness_memo = (None, None)
            self.DeclareVectorOutputPort("contact_wrench", 6, self._calc_wrench)
            self.DeclareVectorOutputPort("friction_margin", 3, self._calc_margin)
            self._witnesses = []
            if T is float:
                if self.detect_events:
                    self._declare_witnesses()
                self.DeclareInitializationPublishEvent(self._check_initial_contact)

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.model,
                other.input_indices,
                other.fixed_input,
                other.chart_margin,
                other.detect_events,
                converter=converter,
            )

        # ---- helpers ------------------------------------------------------------------------
        def _state(self, context):
            return list(context.get_continuous_state_vector().CopyToVector())

        def _input(self, context):
            values = self._u.Eval(context)
            if self._all_inputs:
                return values
            u = self.fixed_input.astype(values.dtype)
            u[list(self.input_indices)] = values
            return u

        def _full_state(self, x):
            return self.model.full_state(x) if hasattr(self.model, "full_state") else x

        # ---- dynamics and outputs -----------------------------------------------------------
        def _solve(self, context):
            """(s', wrench) at the context; for float, arrays valid until the next evaluation
            (use them at once: every caller copies them into an output or reads floats)."""
            if T is float:
                return self._solve_float(context)[1]
            x = context.get_continuous_state_vector().CopyToVector()
            return self.model.derivative_and_wrench(x, self._input(context), check_range=False)

        def _solve_float(self, context):
            """(key, (s', wrench)) at the context: key is the bytes of (state, input), read
            without copying the state; the solve is memoized on it (a compiled model keeps
            its own memo, shared by every plant that uses it)."""
            x = context.get_continuous_state_vector().get_value()
            u = self._input(context)
            key = x.tobytes() + u.tobytes()
            # The chart witness guards bounded coordinates; trial stages may overshoot its margin.
            if self._packed is not None:
                return key, self._packed(key, False)
            memo = self._memo
            if key != memo[0]:
                memo = self._memo = (key, self.model.derivative_and_wrench(x, u, check_range=False))
            return memo

        def DoCalcTimeDerivatives(self, context, derivatives):
            packed = self._packed
            if packed is not None:  # the simulation's inner loop: _solve_float, inlined
                x = context.get_continuous_state_vector().get_value()
                key = x.tobytes() + self._input(context).tobytes()
                derivatives.SetFromVector(packed(key, False)[0])
            elif T is float:
                derivatives.SetFromVector(self._solve_float(context)[1][0])
            else:
                derivatives.SetFromVector(self._solve(context)[0])

        def _calc_wrench(self, context, output):
            output.SetFromVector(self._solve(context)[1])

        def _calc_margin(self, context, output):
            output.SetFromVector(
                np.array(_margins(self._mu_s, self._mu_spin, self._solve(context)[1]))
            )

        def _check_initial_contact(self, context):
            # A witness only sees crossings: a contact that starts broken must stop at once.
            fz, cone, spin = (
                float(v) for v in _margins(self._mu_s, self._mu_spin, self._solve(context)[1])
            )
            problems = [f"{CONTACT_LOST}: f_z = {fz:.6g} <= 0"] if fz <= 0 else []
            if cone < 0:
                problems.append(f"{FRICTION_CONE_EXCEEDED}: cone margin = {cone:.6g}")
            if self.model.friction_model == "pure_rolling" and spin < 0:
                problems.append(f"{SPIN_FRICTION_EXCEEDED}: spin margin = {spin:.6g}")
            if problems:
                return EventStatus.ReachedTermination(
                    self, "at the initial state: " + "; ".join(problems)
                )
            return EventStatus.Succeeded()

        def _calc_object_pose(self, context, output):
            s = self._full_state(self._state(context))
            R, p = (
                self.model.model.object_pose_arrays(s)
                if hasattr(self.model, "full_state")
                else self.model.object_pose_arrays(s)
            )
            output.set_value(RigidTransform_[T](RotationMatrix_[T](R), p))

        def _calc_hand_pose(self, context, output):
            s = self._full_state(self._state(context))
            R = rpy_rotation(s[0], s[1], s[2], math_namespace(*s[:3]))
            output.set_value(RigidTransform_[T](RotationMatrix_[T](R), np.array(s[3:6])))

        # ---- events ---------------------------------------------------------------------------
        def _declare_witnesses(self):
            # One witness, the least of every margin (each > 0 while the contact and the chart
            # hold): the minimum crosses zero when the first of them does, and the callback
            # names every margin that is <= 0 at the isolated time. One Python callback per
            # evaluation instead of one per margin, memoized on the (state, input) key: the
            # start of a step reuses the end of the last one.
            margins = [(0, CONTACT_LOST, "f_z"), (1, FRICTION_CONE_EXCEEDED, "cone margin")]
            if self.model.friction_model == "pure_rolling":
                margins.append((2, SPIN_FRICTION_EXCEEDED, "spin margin"))
            charts = []  # (state index or None, fixed value, lo, hi, name): bounded coordinates
            surfaces = (self.model.pair.object,) * 2 + (self.model.pair.hand,) * 2
            for k, name in enumerate(("u_o", "v_o", "u_h", "v_h")):
                surface = surfaces[k]
                periodic = surface.u_periodic if k % 2 == 0 else surface.v_periodic
                lo, hi = surface.u_range if k % 2 == 0 else surface.v_range
                if periodic or not (np.isfinite(lo) or np.isfinite(hi)):
                    continue
                charts.append((*self._chart_coordinate(6 + k), float(lo), float(hi), name))
            indices = tuple(i for i, _, _ in margins)
            reasons = [reason for _, reason, _ in margins]
            reasons += [f"{CHART_BOUNDARY}:{name}" for *_, name in charts]

            def coordinates(key):
                return [
                    fixed if j is None else unpack_from("d", key, 8 * j)[0]
                    for j, fixed, *_ in charts
                ]

            def distances(key, wrench):
                """The margins in the order of `reasons` (chart: distance to the margin)."""
                m = _margins(self._mu_s, self._mu_spin, wrench.tolist())
                out = [m[i] for i in indices]
                for (_, _, lo, hi, name), value in zip(charts, coordinates(key), strict=True):
                    out.append(chart_boundary_witness(value, lo, hi, self.chart_margin, name).value)
                return out

            def least(context):
                key, (_, wrench) = self._solve_float(context)
                memo = self._witness_memo
                if key != memo[0]:
                    memo = self._witness_memo = (key, min(distances(key, wrench)))
                return memo[1]

            def callback(system, context, event):
                t = context.get_time()
                key, (_, wrench) = self._solve_float(context)
                d = distances(key, wrench)
                quantities = [f"{label} = {d[k]:.6g}" for k, (_, _, label) in enumerate(margins)]
                quantities += [
                    f"{c[-1]} = {v:.6g}" for c, v in zip(charts, coordinates(key), strict=True)
                ]
                # The isolated time is where the minimum is <= 0; should rounding leave no
                # margin there, the least one is named.
                crossed = [k for k, v in enumerate(d) if v <= 0.0] or [d.index(min(d))]
                return EventStatus.ReachedTermination(
                    system,
                    "; ".join(f"{reasons[k]} at t = {t:.6g} s ({quantities[k]})" for k in crossed),
                )

            self._witnesses.append(
                self.MakeWitnessFunction(
                    "contact_and_chart_margins",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    least,
                    PublishEvent(system_callback=callback),
                )
            )

        def _chart_coordinate(self, i):
            """(index in the plant's state, None), or (None, value) when entry i of the full
            22-state is held fixed by a reduced view."""
            if not hasattr(self.model, "full_state"):
                return i, None
            if i in self.model.state_indices:
                return self.model.state_indices.index(i), None
            return None, float(self.model.fixed_state[i])

        def DoGetWitnessFunctions(self, context):
            return self._witnesses

    return Impl


document_template_system(DynamicRollingPlant_)
DynamicRollingPlant = DynamicRollingPlant_[None]
