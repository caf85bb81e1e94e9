"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.systems.contact_estimator import ContactEstimator
from rolling_drake.systems.dynamic_plant import DynamicRollingPlant, DynamicRollingPlant_
from rolling_drake.systems.hand_acceleration_controller import (
    HandAccelerationController,
    HandControllerParams,
)
from rolling_drake.systems.joint_encoders import JointEncoders
from rolling_drake.systems.kinematic_plant import KinematicRollingPlant, KinematicRollingPlant_
from rolling_drake.systems.mocap_camera import MocapCamera, mocap_frame_draws
from rolling_drake.systems.planar_hybrid_plant import PlanarHybridPlant
from rolling_drake.systems.planar_station_plant import PlanarStationPlant
from rolling_drake.systems.rolling_controller import PlanarRollingController

__all__ = [
    "ContactEstimator",
    "DynamicRollingPlant",
    "DynamicRollingPlant_",
    "HandAccelerationController",
    "HandControllerParams",
    "JointEncoders",
    "KinematicRollingPlant",
    "KinematicRollingPlant_",
    "MocapCamera",
    "PlanarStationPlant",
    "PlanarHybridPlant",
    "PlanarRollingController",
    "mocap_frame_draws",
]
