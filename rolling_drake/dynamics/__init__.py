"""The dynamic rolling model (plain, scalar-generic functions; Drake systems wrap it)."""

from rolling_drake.dynamics.guards import (
    Witness,
    chart_boundary_witness,
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
)
from rolling_drake.dynamics.planar_curve import (
    PLANAR_INPUT_NAMES,
    PLANAR_STATE_NAMES,
    PLANAR_WRENCH_NAMES,
    EllipseCurve,
    PlanarModelError,
    PlanarRollingModel,
    object_pose_from_contact,
    planar_to_rigid_transform,
)
from rolling_drake.dynamics.rolling_dynamics import (
    FRICTION_MODELS,
    INPUT_NAMES,
    STATE_NAMES,
    WRENCH_NAMES,
    FrictionMargins,
    InconsistentStateError,
    RollingDynamics,
)

__all__ = [
    "FRICTION_MODELS",
    "INPUT_NAMES",
    "PLANAR_INPUT_NAMES",
    "PLANAR_STATE_NAMES",
    "PLANAR_WRENCH_NAMES",
    "STATE_NAMES",
    "WRENCH_NAMES",
    "EllipseCurve",
    "FrictionMargins",
    "InconsistentStateError",
    "PlanarModelError",
    "PlanarRollingModel",
    "RollingDynamics",
    "object_pose_from_contact",
    "planar_to_rigid_transform",
    "Witness",
    "chart_boundary_witness",
    "contact_loss_witness",
    "friction_cone_witness",
    "spin_friction_witness",
]
