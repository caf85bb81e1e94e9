"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.systems.dynamic_plant import DynamicRollingPlant, DynamicRollingPlant_
from rolling_drake.systems.kinematic_plant import KinematicRollingPlant, KinematicRollingPlant_

__all__ = [
    "DynamicRollingPlant",
    "DynamicRollingPlant_",
    "KinematicRollingPlant",
    "KinematicRollingPlant_",
]
