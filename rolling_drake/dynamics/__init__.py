"""The dynamic rolling model (plain, scalar-generic functions; Drake systems wrap it)."""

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
]
