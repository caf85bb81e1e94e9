"""Contact coordinates from poses (plain functions, no Drake systems)."""

from rolling_drake.estimation.contact import (
    ContactSolveError,
    InterpenetrationError,
    SeparatedBodiesError,
    contact_coordinates,
)
from rolling_drake.estimation.planar import planar_contact_coordinates

__all__ = [
    "ContactSolveError",
    "InterpenetrationError",
    "SeparatedBodiesError",
    "contact_coordinates",
    "planar_contact_coordinates",
]
