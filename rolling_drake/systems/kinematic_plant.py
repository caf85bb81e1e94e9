"""KinematicRollingPlant: first-order rolling kinematics as a Drake LeafSystem."""

from __future__ import annotations

from pydrake.common.value import Value
from pydrake.math import RigidTransform_
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from rolling_drake.kinematics import RollingPair

FRICTION_MODELS = ("pure_rolling", "rolling")


@TemplateSystem.define("KinematicRollingPlant_")
def KinematicRollingPlant_(T):
    class Impl(LeafSystem_[T]):
        """The contact coordinates of two bodies rolling under a commanded omega_rel (Eq 5.1).

        State: q = (u_o, v_o, u_h, v_h, psi) (continuous, 5), q' = K1(q) omega_rel.

        Input ports:
            omega_rel: the object's angular velocity relative to the hand, in {c_h} [rad/s];
                2 values (w_x, w_y) for "pure_rolling", 3 (w_x, w_y, w_z) for "rolling".
        Output ports:
            contact_coordinates: q (5) [rad or m, as the charts' coordinates].
            object_pose: RigidTransform X_HO, the object frame in the hand frame [m].

        Scalar-convertible to AutoDiffXd and symbolic::Expression (the math is scalar-generic).
        """

        def _construct(self, pair: RollingPair, friction_model="pure_rolling", converter=None):
            super().__init__(converter)
            if friction_model not in FRICTION_MODELS:
                raise ValueError(
                    f"KinematicRollingPlant: friction_model must be one of {FRICTION_MODELS}, "
                    f"got {friction_model!r}"
                )
            self.pair = pair
            self.friction_model = friction_model
            self._omega = self.DeclareVectorInputPort(
                "omega_rel", 2 if friction_model == "pure_rolling" else 3
            )
            state = self.DeclareContinuousState(5)
            self.DeclareStateOutputPort("contact_coordinates", state)
            self.DeclareAbstractOutputPort(
                "object_pose",
                lambda: Value[RigidTransform_[T]](),
                self._calc_object_pose,
                prerequisites_of_calc={self.all_state_ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.pair, other.friction_model, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            q = context.get_continuous_state_vector().CopyToVector()
            omega = self._omega.Eval(context)
            derivatives.get_mutable_vector().SetFromVector(self.pair.first_order(q, omega))

        def _calc_object_pose(self, context, output):
            q = context.get_continuous_state_vector().CopyToVector()
            output.set_value(self.pair.object_pose(q))

    return Impl


KinematicRollingPlant = KinematicRollingPlant_[None]
