"""KinematicRollingPlant: first-order rolling kinematics as a Drake LeafSystem."""

from __future__ import annotations

import math

from pydrake.common.value import Value
from pydrake.math import RigidTransform_
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem_,
    PublishEvent,
    WitnessFunctionDirection,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from rolling_drake.dynamics.guards import chart_boundary_witness
from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems.documentation import document_template_system

FRICTION_MODELS = ("pure_rolling", "rolling")
OUT_OF_CHART = ("raise", "nan")
# A bounded chart coordinate this close to its range's end stops a simulation [rad or m].
CHART_EVENT_MARGIN = 1e-3
COORDINATE_NAMES = ("u_o", "v_o", "u_h", "v_h")


@TemplateSystem.define("KinematicRollingPlant_")
def KinematicRollingPlant_(T):
    class Impl(LeafSystem_[T]):
        """The contact coordinates of two bodies rolling under a commanded omega_rel (Eq 5.1).

        State: q = (u_o, v_o, u_h, v_h, psi) (continuous, 5), q' = K1(q) omega_rel.

        Args:
            pair: the RollingPair (object and hand surfaces).
            friction_model: "pure_rolling" (omega_rel = (w_x, w_y), no spin) or "rolling"
                (omega_rel = (w_x, w_y, w_z)).
            out_of_chart: "raise" (a state outside the charts or at a singular point raises
                RollingDrakeError, naming it), or "nan" (its derivatives are NaN: for
                optimizers such as DirectCollocation, whose collocation points are unbounded
                and which shorten a step that meets a NaN).
            stop_at_chart_boundary: declare the chart witnesses (see Events).

        Input ports:
            omega_rel: the object's angular velocity relative to the hand, in {c_h} [rad/s];
                2 values (w_x, w_y) for "pure_rolling", 3 (w_x, w_y, w_z) for "rolling".

        Output ports:
            state: q (5) = (u_o, v_o, u_h, v_h, psi) [chart units: rad for angles, m for
                lengths; psi rad], the continuous state.
            object_pose: RigidTransform X_HO, the object frame in the hand frame [m].

        Events (float, stop_at_chart_boundary): a witness per bounded chart coordinate ends a
        simulation CHART_EVENT_MARGIN before the coordinate's bound, naming it
        (`chart_boundary:u_o ...`, and whether the bound is the chart's singular point, a
        pole), instead of an error once a step has crossed it (an error-controlled integrator
        then needs the context's accuracy set, as for every witness).

        Scalar-convertible to AutoDiffXd and symbolic::Expression (the math is scalar-generic).

        Raises:
            ValueError: friction_model or out_of_chart not one of the values above.
        """

        def _construct(
            self,
            pair: RollingPair,
            friction_model="pure_rolling",
            out_of_chart="raise",
            stop_at_chart_boundary=False,
            converter=None,
        ):
            super().__init__(converter)
            if friction_model not in FRICTION_MODELS:
                raise ValueError(
                    f"KinematicRollingPlant: friction_model must be one of {FRICTION_MODELS}, "
                    f"got {friction_model!r}"
                )
            if out_of_chart not in OUT_OF_CHART:
                raise ValueError(
                    f"KinematicRollingPlant: out_of_chart must be one of {OUT_OF_CHART}, "
                    f"got {out_of_chart!r}"
                )
            self.pair = pair
            self.friction_model = friction_model
            self.out_of_chart = out_of_chart
            self.stop_at_chart_boundary = bool(stop_at_chart_boundary)
            self._omega = self.DeclareVectorInputPort(
                "omega_rel", 2 if friction_model == "pure_rolling" else 3
            )
            state = self.DeclareContinuousState(5)
            self.DeclareStateOutputPort("state", state)
            self.DeclareAbstractOutputPort(
                "object_pose",
                lambda: Value[RigidTransform_[T]](),
                self._calc_object_pose,
                prerequisites_of_calc={self.all_state_ticket()},
            )
            self._witnesses = []
            if T is float and self.stop_at_chart_boundary:
                self._declare_chart_witnesses()

        def _declare_chart_witnesses(self):
            surfaces = (self.pair.object,) * 2 + (self.pair.hand,) * 2
            for k, name in enumerate(COORDINATE_NAMES):
                surface, is_u = surfaces[k], k % 2 == 0
                periodic = surface.u_periodic if is_u else surface.v_periodic
                lo, hi = (float(b) for b in (surface.u_range if is_u else surface.v_range))
                if periodic or not (math.isfinite(lo) or math.isfinite(hi)):
                    continue

                def distance(context, k=k, lo=lo, hi=hi, name=name):
                    q = context.get_continuous_state_vector()[k]
                    return chart_boundary_witness(q, lo, hi, CHART_EVENT_MARGIN, name).value

                def stop(system, context, event, k=k, lo=lo, hi=hi, name=name, surface=surface):
                    q = context.get_continuous_state_vector()[k]
                    bound = lo if abs(q - lo) < abs(q - hi) else hi
                    what = (
                        "the chart's singular point (a pole)"
                        if surface.collapses_at(k % 2 == 0, bound)
                        else "the chart's bound"
                    )
                    return EventStatus.ReachedTermination(
                        system,
                        f"chart_boundary:{name} at t = {context.get_time():.6g} s ({name} = "
                        f"{q:.6g}, {CHART_EVENT_MARGIN:g} from {what} {name} = {bound:.6g} of "
                        f"surface '{surface.name}')",
                    )

                self._witnesses.append(
                    self.MakeWitnessFunction(
                        f"chart_boundary:{name}",
                        WitnessFunctionDirection.kPositiveThenNonPositive,
                        distance,
                        PublishEvent(system_callback=stop),
                    )
                )

        def DoGetWitnessFunctions(self, context):
            return self._witnesses

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.pair,
                other.friction_model,
                other.out_of_chart,
                other.stop_at_chart_boundary,
                converter=converter,
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            q = context.get_continuous_state_vector().CopyToVector()
            omega = self._omega.Eval(context)
            try:
                # With chart witnesses the event stops the run before a bound; trial stages of a
                # step may overshoot the event's margin, so the range is not checked then.
                qdot = self.pair.first_order(q, omega, check_range=not self._witnesses)
            except RollingDrakeError:
                if self.out_of_chart == "raise":
                    raise
                qdot = q * math.nan
            derivatives.get_mutable_vector().SetFromVector(qdot)

        def _calc_object_pose(self, context, output):
            q = context.get_continuous_state_vector().CopyToVector()
            output.set_value(self.pair.object_pose(q))

    return Impl


document_template_system(KinematicRollingPlant_)
KinematicRollingPlant = KinematicRollingPlant_[None]
