"""The scenario schema's vocabulary: shapes and their parameters, friction models, dynamic-only
fields, defaults. Shared by the schema, its loader and its builders (data only)."""

# Parameters of each shape, in the order the geometry constructor takes them [m].
SHAPE_PARAMETERS: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "ellipsoid": ("a", "b", "c"),
    "plane": (),
    "torus": ("R", "r"),
    "elliptic_cylinder": ("a", "c"),
}
# Fields every shape accepts besides its parameters.
COMMON_SURFACE_FIELDS: tuple[str, ...] = ("shape", "inward", "rotation_rpy")
FRICTION_MODELS: dict[str, int] = {"pure_rolling": 2, "rolling": 3}  # -> number of omega values
# The contact coordinates, the kinematic plant's state (Ch. 3).
CONTACT_COORDINATES: tuple[str, ...] = ("u_o", "v_o", "u_h", "v_h", "psi")
DYNAMIC_FIELDS: tuple[str, ...] = (
    "goal",
    "dynamic_planner",
    "gravity",
    "friction",
    "initial",
    "hand_acceleration",
    "dynamics_backend",
)
DYNAMICS_BACKENDS: tuple[str, ...] = ("auto", "python", "compiled")
DEFAULT_GRAVITY: tuple[float, float, float] = (0.0, 0.0, -9.81)  # [m/s^2]
# Fig 3.9's initial error eps(q(0)) of the kinematic stabilization runs, |eps| = 0.158.
DEFAULT_PERTURBATION: tuple[float, ...] = (0.1, 0.05, -0.05, -0.1, 0.0)
