"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.systems.dynamic_plant import DynamicRollingPlant, DynamicRollingPlant_
from rolling_drake.systems.hand_acceleration_controller import (
    HandAccelerationController,
    HandControllerParams,
)
from rolling_drake.systems.kinematic_plant import KinematicRollingPlant, KinematicRollingPlant_
from rolling_drake.systems.planar_station_plant import (
    PlanarStationPlant,
    PlanarStationTruth,
    station_truth,
)

__all__ = [
    "DynamicRollingPlant",
    "DynamicRollingPlant_",
    "HandAccelerationController",
    "HandControllerParams",
    "KinematicRollingPlant",
    "KinematicRollingPlant_",
    "PlanarStationPlant",
    "PlanarStationTruth",
    "station_truth",
]
