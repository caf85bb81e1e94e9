"""Contact modes, guards, resets and transition maps (thesis Ch. 2.4.1), as plain data and
functions: `framework` (Mode, Guard, TransitionMap) and `planar` (the native planar model's
rolling / sliding / flight / impact modes). Drake systems that simulate them are in systems/."""

from rolling_drake.hybrid.framework import (
    DIRECTIONS,
    GUARD_KINDS,
    TRANSITIONS,
    Edge,
    Guard,
    HybridError,
    Mode,
    TransitionMap,
    identity_reset,
    impact_mode,
)
from rolling_drake.hybrid.planar import (
    HYBRID_STATE_NAMES,
    Impulse,
    PainleveError,
    PlanarHybridModel,
    PlateContact,
    plastic_impulse,
    routh_impulse,
)
from rolling_drake.hybrid.spatial import SpatialHybridModel

__all__ = [
    "DIRECTIONS",
    "GUARD_KINDS",
    "TRANSITIONS",
    "HYBRID_STATE_NAMES",
    "Edge",
    "Guard",
    "HybridError",
    "Impulse",
    "Mode",
    "PainleveError",
    "PlanarHybridModel",
    "PlateContact",
    "SpatialHybridModel",
    "TransitionMap",
    "identity_reset",
    "impact_mode",
    "plastic_impulse",
    "routh_impulse",
]
