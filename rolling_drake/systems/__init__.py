"""Drake LeafSystems: thin wrappers over the kinematics and dynamics math."""

from rolling_drake.lazy_exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "contact_estimator": ("ContactEstimator",),
        "dynamic_plant": (
            "DynamicRollingPlant",
            "DynamicRollingPlant_",
        ),
        "hand_acceleration_controller": (
            "HandAccelerationController",
            "HandControllerParams",
        ),
        "joint_encoders": ("JointEncoders",),
        "kinematic_plant": (
            "KinematicRollingPlant",
            "KinematicRollingPlant_",
        ),
        "mocap_camera": (
            "MocapCamera",
            "mocap_frame_draws",
        ),
        "planar_hybrid_plant": ("PlanarHybridPlant",),
        "planar_hybrid_station_plant": ("PlanarHybridStationPlant",),
        "planar_station_plant": ("PlanarStationPlant",),
        "rolling_controller": ("PlanarRollingController",),
        "spatial_hybrid_plant": ("SpatialHybridPlant",),
    },
)
