"""The checks the option dataclasses validate themselves with: each raises OptionsError naming
the field ("planner.segments: must be a positive integer, got 0")."""

import math
from collections.abc import Collection, Iterable

from rolling_drake.errors import OptionsError


def check_choice(field: str, value, allowed: Iterable[str]) -> None:
    """value is one of allowed."""
    allowed = tuple(allowed)
    if not (isinstance(value, str) and value in allowed):
        raise OptionsError(field, f"{value!r} is not one of {', '.join(allowed)}")


def check_integer(field: str, value, minimum: int) -> None:
    """value is an int (not a bool) >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise OptionsError(field, f"must be {what}, got {value!r}")


def is_real(value) -> bool:
    """value is a finite int or float (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def check_number(field: str, value, *, positive: bool) -> None:
    """value is a finite number, > 0 (positive) or >= 0."""
    if not (is_real(value) and (value > 0 if positive else value >= 0)):
        kind = "positive" if positive else "non-negative"
        raise OptionsError(field, f"must be {kind} and finite, got {value!r}")


def check_flag(field: str, value) -> None:
    """value is True or False."""
    if not isinstance(value, bool):
        raise OptionsError(field, f"must be true or false, got {value!r}")


def check_values(
    field: str, values, sizes: Collection[int] | None, what: str, *, positive: bool
) -> None:
    """values is a list whose length is in sizes (None: any length >= 1), each element finite
    and > 0 (positive) or >= 0; `what` says what the sizes count, e.g. "1 value or one per
    state (5)"."""
    if isinstance(values, str | bytes) or not isinstance(values, Iterable):
        raise OptionsError(field, f"expected a list of numbers, got {values!r}")
    values = list(values)
    if len(values) not in (sizes if sizes is not None else range(1, len(values) + 1)):
        raise OptionsError(field, f"needs {what}, got {len(values)}")
    for i, x in enumerate(values):
        if not (is_real(x) and (x > 0 if positive else x >= 0)):
            kind = "positive" if positive else "non-negative"
            raise OptionsError(f"{field}[{i}]", f"must be {kind} and finite, got {x!r}")


def check_solver_options(field: str, value) -> None:
    """value maps option names to numbers or strings (passed to the solver unchanged)."""
    if not isinstance(value, dict):
        raise OptionsError(field, f"expected a mapping, got {value!r}")
    for key, x in value.items():
        if not isinstance(key, str):
            raise OptionsError(field, f"option names must be strings, got {key!r}")
        if not isinstance(x, int | float | str):
            raise OptionsError(f"{field}.{key}", f"expected a number or a string, got {x!r}")
