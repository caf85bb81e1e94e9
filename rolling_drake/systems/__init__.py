"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.systems.kinematic_plant import KinematicRollingPlant, KinematicRollingPlant_

__all__ = ["KinematicRollingPlant", "KinematicRollingPlant_"]
