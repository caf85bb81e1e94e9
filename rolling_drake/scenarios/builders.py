"""Builders: a scenario's models from its data (surfaces, the rolling pair, the dynamics, the
consistent initial and goal states, the plant's state and input sizes).

The schema's methods (`scenario.make_pair()`, ...) delegate here. This module reads scenarios
by their attributes and does not import the schema; it imports the model layers (geometry,
kinematics, dynamics) inside the functions that need them, so that loading a scenario builds
nothing, and never planning, control, systems or diagrams.
"""

import numpy as np

from rolling_drake.config.dynamic_planner import DynamicPlannerOptions
from rolling_drake.errors import (
    InconsistentInitialStateError,
    InconsistentStateError,
    RollingDrakeError,
    ScenarioError,
)
from rolling_drake.scenarios.constants import (
    CONTACT_COORDINATES,
    FRICTION_MODELS,
    SHAPE_PARAMETERS,
)


def make_surface(spec, path: str = "surface"):
    """The `rolling_drake.geometry` surface of a SurfaceSpec.

    Args:
        spec: the SurfaceSpec.
        path: the spec's field path in messages (e.g. pair.object).

    Raises:
        ScenarioError: unknown shape, or the geometry rejects a value (names `path`).
    """
    from rolling_drake import geometry

    constructors = {
        "sphere": geometry.Sphere,
        "ellipsoid": geometry.Ellipsoid,
        "plane": geometry.Plane,
        "torus": geometry.Torus,
        "elliptic_cylinder": geometry.EllipticCylinder,
    }
    if spec.shape not in constructors:
        raise ScenarioError(f"{path}.shape: unknown shape {spec.shape!r}")
    args = [getattr(spec, name) for name in SHAPE_PARAMETERS[spec.shape]]
    rpy = None if spec.rotation_rpy is None else list(spec.rotation_rpy)
    try:
        return constructors[spec.shape](*args, inward=spec.inward, rotation_rpy=rpy)
    except (RollingDrakeError, ValueError, TypeError) as e:
        raise ScenarioError(f"{path}: {e}") from e


def make_pair(scenario):
    """The scenario's `rolling_drake.kinematics.RollingPair`.

    Raises:
        ScenarioError: a surface or the pair rejects a value (names pair.object / pair.hand).
    """
    from rolling_drake.kinematics import RollingPair

    obj = make_surface(scenario.pair.object, "pair.object")
    hand = make_surface(scenario.pair.hand, "pair.hand")
    try:
        return RollingPair(object=obj, hand=hand)
    except (RollingDrakeError, ValueError, TypeError) as e:
        raise ScenarioError(f"pair: {e}") from e


def make_dynamics(scenario, pair=None):
    """The scenario's dynamic model: RollingDynamics, or CompiledRollingDynamics for
    dynamics_backend "compiled" and for "auto" (the default) when a C compiler is present.

    Args:
        scenario: a dynamic scenario.
        pair: the scenario's RollingPair if already built.

    Raises:
        ScenarioError: not a dynamic scenario, or the model rejects a value (named).
    """
    from rolling_drake.dynamics import RollingDynamics

    if not scenario.is_dynamic:
        raise ScenarioError(
            f"object_inertia: scenario {scenario.name!r} is kinematic (give object_inertia "
            "to simulate its dynamics)"
        )
    pair = make_pair(scenario) if pair is None else pair
    friction = scenario.friction_spec()
    try:
        model = RollingDynamics(
            pair,
            scenario.object_inertia.mass,
            scenario.object_inertia.inertia_matrix(),
            friction_model=scenario.pair.friction_model,
            gravity=scenario.gravity_vector(),
            mu_s=friction.mu_s,
            mu_spin=friction.mu_spin,
        )
    except (RollingDrakeError, ValueError, TypeError) as e:
        raise ScenarioError(f"object_inertia: {e}") from e
    backend = scenario.dynamics_backend or "auto"
    if backend == "python":
        return model
    from rolling_drake.compiled import CompiledRollingDynamics, fast_dynamics

    if backend == "auto":
        return fast_dynamics(model)  # the Python model, with one notice, without a compiler
    try:
        return CompiledRollingDynamics(model)
    except RollingDrakeError as e:  # e.g. no C compiler on this machine
        raise ScenarioError(f"dynamics_backend: compiled: {e}") from e


def initial_state(scenario, model=None) -> np.ndarray:
    """The consistent initial state s0 (22,) of a dynamic scenario (Eq 5.1).

    Args:
        scenario: a dynamic scenario.
        model: its dynamics if already built (else make_dynamics(scenario)).

    Raises:
        InconsistentInitialStateError: pure rolling with omega_rel's w_z != 0 (names
            initial.omega_rel).
        ScenarioError: initial.q outside the charts (names initial.q).
    """
    model = make_dynamics(scenario) if model is None else model
    spec = scenario.initial_spec()
    omega = list(spec.omega_rel) + [0.0] * (3 - len(spec.omega_rel))
    try:
        model.pair.check_state(spec.q)
    except (RollingDrakeError, ValueError) as e:
        raise ScenarioError(f"initial.q: {e}") from e
    try:
        s0 = model.initial_state(spec.Phi_sh, spec.r_sh, spec.q, spec.V_sh, omega)
    except InconsistentStateError as e:
        raise InconsistentInitialStateError(f"initial.omega_rel: {e}") from e
    except (RollingDrakeError, ValueError) as e:
        raise ScenarioError(f"initial: {e}") from e
    model.check_consistent(s0)
    return s0


def goal_state(scenario, model=None) -> np.ndarray:
    """The goal state (22,) of a dynamic plan, consistent like initial_state.

    Raises:
        ScenarioError: no goal, or a goal outside the charts (names goal.*).
    """
    model = make_dynamics(scenario) if model is None else model
    if scenario.goal is None:
        raise ScenarioError(f"goal: scenario {scenario.name!r} has no goal state to plan to")
    spec = scenario.goal
    q = spec.q if spec.q is not None else scenario.q_goal
    if q is None:
        raise ScenarioError("goal.q: missing (give goal.q or q_goal)")
    omega = list(spec.omega_rel) + [0.0] * (3 - len(spec.omega_rel))
    try:
        model.pair.check_state(q)
        return model.initial_state(spec.Phi_sh, spec.r_sh, q, spec.V_sh, omega)
    except InconsistentStateError as e:
        raise InconsistentInitialStateError(f"goal.omega_rel: {e}") from e
    except (RollingDrakeError, ValueError) as e:
        raise ScenarioError(f"goal: {e}") from e


def state_and_input_sizes(scenario) -> tuple[int, int]:
    """(n, m): the numbers of states and inputs of the plant that `stabilize` and the planners
    use: the contact coordinates and omega_rel's values (5, 2 or 3) for a kinematic scenario;
    for a dynamic one those of the dynamic planner's model (the full model's states and its
    controls, or a reduced view's sizes, dynamics.reduced.VIEW_SIZES)."""
    if not scenario.is_dynamic:
        return len(CONTACT_COORDINATES), FRICTION_MODELS[scenario.pair.friction_model]
    from rolling_drake.dynamics.reduced import VIEW_SIZES
    from rolling_drake.dynamics.rolling_dynamics import STATE_NAMES

    planner = scenario.dynamic_planner or DynamicPlannerOptions()
    if planner.model in VIEW_SIZES:
        return VIEW_SIZES[planner.model]
    return len(STATE_NAMES), planner.num_controls() or 0


def make_planar_model(scenario, draw=None):
    """The station's object as a dynamics.PlanarRollingModel (dynamics.station_truth): the
    ellipse of pair.object (x = a sin s_o, z = c cos s_o), station.object's mass, friction and
    rolling resistance, the inertia of a uniform elliptical disk m (a^2 + c^2) / 4, and the
    arm's in-plane gravity (g sin(incline) along -z_s).

    Args:
        scenario: a station scenario.
        draw: a config.station.TrialDraw to make the simulated truth (None: the nominal model,
            the controller's).
    """
    from rolling_drake.dynamics.station_truth import station_truth

    return station_truth(scenario).with_draw(draw).object_model()
