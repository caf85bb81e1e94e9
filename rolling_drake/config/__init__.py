"""Option dataclasses of the planners and controllers, as data: the scenario schema holds them
and the algorithms read them, so this package imports neither planning nor control.

Each class validates itself in one place, `validate()`, raising OptionsError naming the field;
the scenario loader and the algorithms run that same check.
"""

from rolling_drake.config.dynamic_planner import (
    CONTROL_SETS,
    DYNAMIC_GUESSES,
    GOAL_TYPES,
    MODEL_VIEWS,
    DynamicPlannerOptions,
)
from rolling_drake.config.hybrid import HybridOptions
from rolling_drake.config.planner import (
    COLLOCATIONS,
    GOAL_CONSTRAINTS,
    INITIAL_GUESSES,
    SOLVERS,
    PlannerOptions,
)
from rolling_drake.config.tvlqr import LINEARIZATIONS, TvlqrOptions
from rolling_drake.errors import OptionsError

__all__ = [
    "COLLOCATIONS",
    "CONTROL_SETS",
    "DYNAMIC_GUESSES",
    "GOAL_CONSTRAINTS",
    "GOAL_TYPES",
    "INITIAL_GUESSES",
    "LINEARIZATIONS",
    "MODEL_VIEWS",
    "SOLVERS",
    "DynamicPlannerOptions",
    "HybridOptions",
    "OptionsError",
    "PlannerOptions",
    "TvlqrOptions",
]
