"""KinematicRollingPlant: first-order rolling kinematics as a Drake LeafSystem."""

from __future__ import annotations

import math

from pydrake.common.value import Value
from pydrake.math import RigidTransform_
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems.documentation import document_template_system

FRICTION_MODELS = ("pure_rolling", "rolling")
OUT_OF_CHART = ("raise", "nan")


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

        Input ports:
            omega_rel: the object's angular velocity relative to the hand, in {c_h} [rad/s];
                2 values (w_x, w_y) for "pure_rolling", 3 (w_x, w_y, w_z) for "rolling".

        Output ports:
            state: q (5) = (u_o, v_o, u_h, v_h, psi) [chart units: rad for angles, m for
                lengths; psi rad], the continuous state.
            object_pose: RigidTransform X_HO, the object frame in the hand frame [m].

        Scalar-convertible to AutoDiffXd and symbolic::Expression (the math is scalar-generic).

        Raises:
            ValueError: friction_model or out_of_chart not one of the values above.
        """

        def _construct(
            self,
            pair: RollingPair,
            friction_model="pure_rolling",
            out_of_chart="raise",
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

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other.pair, other.friction_model, other.out_of_chart, converter=converter
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            q = context.get_continuous_state_vector().CopyToVector()
            omega = self._omega.Eval(context)
            try:
                qdot = self.pair.first_order(q, omega)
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
