"""Exceptions raised by rolling_drake.

Every error names what is wrong and where (the surface, the coordinate, the field), so a user
never has to read a traceback to find the bad input.
"""


class RollingDrakeError(Exception):
    """Base class of all rolling_drake errors."""


class ChartError(RollingDrakeError, ValueError):
    """A surface chart cannot be used as given (base of the chart errors below)."""


class NonOrthogonalChartError(ChartError):
    """The chart's natural basis is not orthogonal: f_u . f_v is not identically zero."""


class SingularPointError(ChartError):
    """The chart is singular at the point: f_u x f_v = 0 (for example a sphere's pole)."""


class OutOfChartError(ChartError):
    """A bounded coordinate lies outside the chart's open range."""


class NonFiniteError(RollingDrakeError, ValueError):
    """An input or a computed quantity is NaN or infinite."""


class ScenarioError(RollingDrakeError, ValueError):
    """A scenario file or dictionary is malformed: unknown field, wrong type, bad value."""


class ScenarioNotFoundError(ScenarioError, FileNotFoundError):
    """A scenario file does not exist and no built-in scenario has that name."""


class InconsistentStateError(RollingDrakeError, ValueError):
    """Initial velocities that violate the rolling constraints (Eq 5.32/5.33)."""


class InconsistentInitialStateError(ScenarioError, InconsistentStateError):
    """The scenario's initial velocities violate the rolling constraints (Eq 5.32/5.33); both a
    ScenarioError (naming the field) and the dynamics' InconsistentStateError."""


class DegenerateContactError(RollingDrakeError, ValueError):
    """The relative curvature at the contact is singular (H_rel = R_psi H_o R_psi + H_h)."""


class ContactEstimationError(RollingDrakeError, ValueError):
    """Contact coordinates cannot be recovered from the poses given (rolling_drake.estimation)."""


class OptionsError(RollingDrakeError, ValueError):
    """An options dataclass (PlannerOptions, DynamicPlannerOptions, TvlqrOptions) holds a bad
    value. `field` is the dotted field path (e.g. "planner.segments"); the message starts
    with it."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


class ArmInputError(RollingDrakeError, ValueError):
    """An arm parameter or an argument of an arm function is malformed (names the field)."""
