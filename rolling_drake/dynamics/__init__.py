"""The dynamic rolling model (plain, scalar-generic functions; Drake systems wrap it)."""

from rolling_drake.dynamics.guards import (
    Witness,
    chart_boundary_witness,
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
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
    "STATE_NAMES",
    "WRENCH_NAMES",
    "FrictionMargins",
    "InconsistentStateError",
    "RollingDynamics",
    "Witness",
    "chart_boundary_witness",
    "contact_loss_witness",
    "friction_cone_witness",
    "spin_friction_witness",
]
