"""Kinematic motion planning of rolling bodies (thesis Ch. 3.6): two-state control and
iterative direct collocation."""

from rolling_drake.planning.kinematic_planner import plan_kinematic, plan_kinematic_problem
from rolling_drake.planning.options import (
    STATUSES,
    PlanFileError,
    PlannerOptions,
    PlanResult,
    TrajectoryArrays,
)

__all__ = [
    "PlanFileError",
    "PlanResult",
    "PlannerOptions",
    "STATUSES",
    "TrajectoryArrays",
    "plan_kinematic",
    "plan_kinematic_problem",
]
