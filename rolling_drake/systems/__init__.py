"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.systems.contact_estimator import ContactEstimator
from rolling_drake.systems.dynamic_plant import DynamicRollingPlant, DynamicRollingPlant_
from rolling_drake.systems.hand_acceleration_controller import (
    HandAccelerationController,
    HandControllerParams,
)
from rolling_drake.systems.kinematic_plant import KinematicRollingPlant, KinematicRollingPlant_

__all__ = [
    "ContactEstimator",
    "DynamicRollingPlant",
    "DynamicRollingPlant_",
    "HandAccelerationController",
    "HandControllerParams",
    "KinematicRollingPlant",
    "KinematicRollingPlant_",
]
