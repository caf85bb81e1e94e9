"""First- and second-order rolling kinematics (plain, scalar-generic functions)."""

from rolling_drake.kinematics.rolling_pair import VARIANTS, RollingPair

__all__ = ["VARIANTS", "RollingPair"]
