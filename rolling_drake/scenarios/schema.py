"""The scenario schema: typed dataclasses that a scenario YAML file is loaded into.

One schema serves every `rolling-drake` command. A scenario file holds one scenario::

    name: sphere_equator_roll
    description: Fig 3.3, a unit sphere rolling along the equator of a radius-3 sphere.
    pair:
      object: {shape: sphere, radius: 1.0}      # [m]
      hand: {shape: sphere, radius: 3.0}        # [m]
      friction_model: pure_rolling              # rolling | pure_rolling
    q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]   # (u_o, v_o, u_h, v_h, psi)
    duration: 1.0                                # [s]
    omega_rel: [4.1887902047863905, 0.0]         # [rad/s] in {c_h}
    simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}

Planning and stabilization (Ch. 3.6-3.8) add three optional fields: `planner` (PlannerOptions,
the kinematic planner's settings; Table 3.1 defaults), `stabilize` (TvlqrOptions, the TVLQR
weights and limits of `rolling-drake stabilize`; Table 3.2 defaults) and `perturbation` (the
initial error eps(q(0)) of the stabilization runs, one value per state of the plant)::

    planner: {segments: 25, max_iterations: 4, goal_tolerance: 0.01, solver: ipopt}
    stabilize: {Q: [100.0], R: [0.1], Qf: [1.0e+5], command_limits: [30.0]}
    perturbation: [0.1, 0.05, -0.05, -0.1, 0.0]

A scenario with `object_inertia` is *dynamic* (thesis Ch. 5.5-5.6): it adds the object's mass
and inertia, gravity, friction limits, the initial state and the hand's acceleration::

    object_inertia: {mass: 1.0, inertia: [1.6, 1.6, 1.6]}   # [kg], [kg m^2] principal values
    gravity: [0.0, 0.0, -9.81]                               # [m/s^2] in {s}
    friction: {mu_s: 1.0, mu_spin: 1.0}                      # [-], [m]
    initial: {q: [1.5707963267948966, 0, 0, 0, 0], V_sh: [0, 0, 7, 0, 0, 0], omega_rel: [1, 0, -7]}
    hand_acceleration: {constant: [0, 0, 0, 0, 0, 0]}        # or {t: [...], values: [[6], ...]}

`inertia` is 3 principal values, 9 values (a row-major 3x3 matrix) or a nested 3x3 list; the
nested form is flattened to 9 values before typed loading (the typed field is one `list[float]`).

Loading goes in two passes: the raw YAML (safe loading only) is first checked against the
dataclasses below so that every problem is reported with its field path and line
("pair.object.a: ..."), then `pydrake.common.yaml.yaml_load_typed` builds the objects. This
module must not use `from __future__ import annotations`: yaml_load_typed reads the field types
from `dataclasses.fields`, which would then be strings.
"""

import dataclasses as dc
import math
import re
import types
import typing
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from rolling_drake.control.tvlqr import LINEARIZATIONS, TvlqrOptions
from rolling_drake.dynamics.rolling_dynamics import InconsistentStateError
from rolling_drake.errors import RollingDrakeError, ScenarioError
from rolling_drake.planning.dynamic_planner import CONTROL_SETS, DynamicPlannerOptions
from rolling_drake.planning.options import PlannerOptions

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


class ScenarioNotFoundError(ScenarioError, FileNotFoundError):
    """A scenario file does not exist and no built-in scenario has that name."""


@dc.dataclass
class SurfaceSpec:
    """One body's surface. `shape` selects which parameters apply (see SHAPE_PARAMETERS);
    a parameter that does not belong to the shape is an error. Lengths in [m], angles in [rad].

    Attributes:
        shape: sphere | ellipsoid | plane | torus | elliptic_cylinder.
        radius: sphere radius.
        a, b, c: ellipsoid semi-axes (the orthogonal chart needs a == b); elliptic cylinder
            semi-axes a (along x) and c (along z).
        R, r: torus central-circle and tube radii.
        inward: use the inward normal (a dish or bowl) instead of the outward one.
        rotation_rpy: fixed roll-pitch-yaw rotation of the chart in the body frame.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("shape",)

    shape: str = ""
    radius: float | None = None
    a: float | None = None
    b: float | None = None
    c: float | None = None
    R: float | None = None
    r: float | None = None
    inward: bool = False
    rotation_rpy: list[float] | None = None

    def make_surface(self, path: str = "surface"):
        """Builds the `rolling_drake.geometry` surface. Errors name `path` (e.g. pair.object)."""
        from rolling_drake import geometry

        constructors = {
            "sphere": geometry.Sphere,
            "ellipsoid": geometry.Ellipsoid,
            "plane": geometry.Plane,
            "torus": geometry.Torus,
            "elliptic_cylinder": geometry.EllipticCylinder,
        }
        if self.shape not in constructors:
            raise ScenarioError(f"{path}.shape: unknown shape {self.shape!r}")
        args = [getattr(self, name) for name in SHAPE_PARAMETERS[self.shape]]
        rpy = None if self.rotation_rpy is None else list(self.rotation_rpy)
        try:
            return constructors[self.shape](*args, inward=self.inward, rotation_rpy=rpy)
        except (RollingDrakeError, ValueError, TypeError) as e:
            raise ScenarioError(f"{path}: {e}") from e


@dc.dataclass
class PairSpec:
    """The rolling pair: the object o rolls on the hand h (Ch. 3's objects 1 and 2).

    Attributes:
        object: the rolling object's surface.
        hand: the hand's (base's) surface.
        friction_model: pure_rolling (omega_z = 0, omega_rel has 2 values (wx, wy)) or
            rolling (free spin, omega_rel has 3 values (wx, wy, wz)).
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("object", "hand")

    object: SurfaceSpec = dc.field(default_factory=SurfaceSpec)
    hand: SurfaceSpec = dc.field(default_factory=SurfaceSpec)
    friction_model: str = "pure_rolling"


@dc.dataclass
class OmegaTable:
    """A tabulated relative angular velocity, interpolated piecewise linearly (first-order
    hold) and held at its last value after the last time.

    Attributes:
        t: strictly increasing times [s], at least two.
        values: one omega_rel row per time [rad/s], each of the friction model's length.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("t", "values")

    t: list[float] = dc.field(default_factory=list)
    values: list[list[float]] = dc.field(default_factory=list)


@dc.dataclass
class ObjectInertiaSpec:
    """The object's mass properties about its centre of mass, in the object frame {o}.

    Attributes:
        mass: [kg], positive.
        inertia: rotational inertia [kg m^2]: 3 principal values (a diagonal matrix), or 9
            values of a row-major symmetric 3x3 matrix (a nested 3x3 list in YAML is accepted
            and flattened to 9 values on loading). Must be positive definite.
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("mass", "inertia")

    mass: float = 0.0
    inertia: list[float] = dc.field(default_factory=list)

    def inertia_matrix(self) -> np.ndarray:
        """The 3x3 rotational inertia [kg m^2]."""
        values = np.asarray(self.inertia, dtype=float)
        return np.diag(values) if values.size == 3 else values.reshape(3, 3)


@dc.dataclass
class FrictionSpec:
    """Friction limits the dynamic simulation checks (it stops when they are exceeded).

    Attributes:
        mu_s: static (Coulomb) friction coefficient [-]: |f_t| <= mu_s f_z.
        mu_spin: spin (torsional) friction coefficient [m]: |tau_z| <= mu_spin f_z (binds for
            pure_rolling only).
    """

    mu_s: float = 1.0
    mu_spin: float = 1.0


@dc.dataclass
class InitialStateSpec:
    """The dynamic scenario's initial state, made consistent by RollingDynamics.initial_state
    (q' = K1(q) omega_rel, Eq 5.1): the contact velocities are never given directly.

    Attributes:
        Phi_sh: hand roll-pitch-yaw (theta, beta, gamma) [rad], R_sh = Rz Ry Rx.
        r_sh: hand origin in the space frame {s} [m].
        q: contact coordinates (u_o, v_o, u_h, v_h, psi); defaults to the scenario's q_start.
        V_sh: hand body twist (w_x, w_y, w_z, v_x, v_y, v_z) in {h} [rad/s, m/s].
        omega_rel: angular velocity of o relative to h in {c_h} [rad/s]: (wx, wy, wz), or
            (wx, wy) for pure_rolling (wz = 0).
    """

    Phi_sh: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    r_sh: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    q: list[float] | None = None
    V_sh: list[float] = dc.field(default_factory=lambda: [0.0] * 6)
    omega_rel: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dc.dataclass
class HandAccelerationSpec:
    """The hand's body acceleration u = d/dt V_sh = (alpha_x, alpha_y, alpha_z, a_x, a_y, a_z)
    in {h} [rad/s^2, m/s^2] (CONVENTIONS.md: the component-wise derivative of the body twist).
    Give `constant`, or the table `t` + `values` (first-order hold, held after the last time);
    absent means zero.

    Attributes:
        constant: 6 values.
        t: strictly increasing times [s], at least two.
        values: one 6-value row per time.
    """

    constant: list[float] | None = None
    t: list[float] | None = None
    values: list[list[float]] | None = None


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


class InconsistentInitialStateError(ScenarioError, InconsistentStateError):
    """The scenario's initial velocities violate the rolling constraints (Eq 5.32/5.33); both a
    ScenarioError (naming the field) and the dynamics' InconsistentStateError."""


def _default_simulator_config() -> SimulatorConfig:
    # Dormand-Prince RK5 with a tight error tolerance: the kinematics is smooth and cheap.
    return SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10)


@dc.dataclass
class Scenario:
    """Everything a run needs. Later issues add fields (planner, controller).

    A scenario is *kinematic* (omega_rel prescribed, Ch. 3-4) unless it has `object_inertia`,
    which makes it *dynamic* (Ch. 5.5-5.6: the object moves under gravity and the contact wrench
    of an acceleration-controlled hand); the fields from `gravity` on apply to dynamic scenarios
    only.

    Attributes:
        name: the scenario's name (defaults to the file's stem).
        description: one line saying what the scenario shows.
        pair: the two surfaces and the friction model.
        q_start: initial contact coordinates (u_o, v_o, u_h, v_h, psi) [rad or m, per chart];
            optional for dynamic scenarios (then initial.q), filled from initial.q on loading.
        q_goal: optional goal contact coordinates (plotted as stars; used by planners).
        duration: simulated time [s].
        omega_rel: constant angular velocity of o relative to h in {c_h} [rad/s].
        omega_rel_table: or a tabulated omega_rel (give at most one of the two).
        simulator: Drake's SimulatorConfig, applied with ApplySimulatorConfig.
        object_inertia: the object's mass and inertia; makes the scenario dynamic.
        gravity: gravity in the space frame [m/s^2] (default DEFAULT_GRAVITY).
        friction: friction limits (default mu_s = mu_spin = 1).
        initial: the initial state (hand pose and twist, q, omega_rel).
        hand_acceleration: the hand's body acceleration input (default zero).
        dynamics_backend: auto (default: CompiledRollingDynamics when a C compiler is present,
            else RollingDynamics with one notice), python (RollingDynamics) or compiled
            (CompiledRollingDynamics; an error without a C compiler).
        goal: the goal state of a dynamic plan (same fields as `initial`; velocities from
            omega_rel, zero for a stationary goal).
        dynamic_planner: options of the dynamic planner (rolling_drake.planning, Ch. 5.7).
        planner: options of the kinematic planner (PlannerOptions; Table 3.1 defaults when
            absent); kinematic scenarios only.
        stabilize: TVLQR options of `rolling-drake stabilize` (TvlqrOptions; Table 3.2 defaults
            when absent). Q and Qf take 1 value or one per state, R and command_limits 1 value
            or one per input.
        perturbation: the initial error eps(q(0)) added to the nominal's start for the
            stabilization runs, one value per state (default DEFAULT_PERTURBATION, Fig 3.9).
    """

    REQUIRED_FIELDS: ClassVar[tuple[str, ...]] = ("pair",)

    name: str = ""
    description: str = ""
    pair: PairSpec = dc.field(default_factory=PairSpec)
    q_start: list[float] = dc.field(default_factory=list)
    q_goal: list[float] | None = None
    duration: float = 1.0
    omega_rel: list[float] | None = None
    omega_rel_table: OmegaTable | None = None
    simulator: SimulatorConfig = dc.field(default_factory=_default_simulator_config)
    object_inertia: ObjectInertiaSpec | None = None
    gravity: list[float] | None = None
    friction: FrictionSpec | None = None
    initial: InitialStateSpec | None = None
    hand_acceleration: HandAccelerationSpec | None = None
    dynamics_backend: str | None = None
    goal: InitialStateSpec | None = None
    dynamic_planner: DynamicPlannerOptions | None = None
    planner: PlannerOptions | None = None
    stabilize: TvlqrOptions | None = None
    perturbation: list[float] | None = None

    @property
    def is_dynamic(self) -> bool:
        """True for a dynamic scenario (it has object_inertia)."""
        return self.object_inertia is not None

    def gravity_vector(self) -> np.ndarray:
        """Gravity in {s} [m/s^2] (DEFAULT_GRAVITY unless given)."""
        return np.array(DEFAULT_GRAVITY if self.gravity is None else self.gravity, dtype=float)

    def friction_spec(self) -> FrictionSpec:
        """The friction limits (defaults unless given)."""
        return FrictionSpec() if self.friction is None else self.friction

    def initial_spec(self) -> InitialStateSpec:
        """The initial-state spec with q filled in from q_start when absent."""
        spec = dc.replace(self.initial) if self.initial is not None else InitialStateSpec()
        if spec.q is None:
            spec.q = list(self.q_start)
        return spec

    def make_dynamics(self, pair=None):
        """Builds the scenario's dynamic model: RollingDynamics, or CompiledRollingDynamics for
        dynamics_backend "compiled" and for "auto" (the default) when a C compiler is present.

        Args:
            pair: the scenario's RollingPair if already built.

        Raises:
            ScenarioError: not a dynamic scenario, or the model rejects a value (named).
        """
        from rolling_drake.dynamics import RollingDynamics

        if not self.is_dynamic:
            raise ScenarioError(
                f"object_inertia: scenario {self.name!r} is kinematic (give object_inertia "
                "to simulate its dynamics)"
            )
        pair = self.make_pair() if pair is None else pair
        friction = self.friction_spec()
        try:
            model = RollingDynamics(
                pair,
                self.object_inertia.mass,
                self.object_inertia.inertia_matrix(),
                friction_model=self.pair.friction_model,
                gravity=self.gravity_vector(),
                mu_s=friction.mu_s,
                mu_spin=friction.mu_spin,
            )
        except (RollingDrakeError, ValueError, TypeError) as e:
            raise ScenarioError(f"object_inertia: {e}") from e
        backend = self.dynamics_backend or "auto"
        if backend == "python":
            return model
        from rolling_drake.compiled import CompiledRollingDynamics, fast_dynamics

        if backend == "auto":
            return fast_dynamics(model)  # the Python model, with one notice, without a compiler
        try:
            return CompiledRollingDynamics(model)
        except RollingDrakeError as e:  # e.g. no C compiler on this machine
            raise ScenarioError(f"dynamics_backend: compiled: {e}") from e

    def initial_state(self, model=None) -> np.ndarray:
        """The consistent initial state s0 (22,) of a dynamic scenario (Eq 5.1).

        Args:
            model: the scenario's dynamics if already built (else make_dynamics()).

        Raises:
            InconsistentInitialStateError: pure rolling with omega_rel's w_z != 0 (names
                initial.omega_rel).
            ScenarioError: initial.q outside the charts (names initial.q).
        """
        model = self.make_dynamics() if model is None else model
        spec = self.initial_spec()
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

    def goal_state(self, model=None) -> np.ndarray:
        """The goal state (22,) of a dynamic plan, consistent like initial_state.

        Raises:
            ScenarioError: no goal, or a goal outside the charts (names goal.*).
        """
        model = self.make_dynamics() if model is None else model
        if self.goal is None:
            raise ScenarioError(f"goal: scenario {self.name!r} has no goal state to plan to")
        spec = self.goal
        q = spec.q if spec.q is not None else self.q_goal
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

    def hand_acceleration_at(self, t: float) -> np.ndarray:
        """The hand's body acceleration at time t (6,) [rad/s^2, m/s^2]."""
        spec = self.hand_acceleration
        if spec is None or (spec.constant is None and spec.t is None):
            return np.zeros(6)
        if spec.constant is not None:
            return np.array(spec.constant, dtype=float)
        times = np.asarray(spec.t, dtype=float)
        values = np.asarray(spec.values, dtype=float)
        return np.array([np.interp(t, times, values[:, i]) for i in range(6)])

    def state_and_input_sizes(self) -> tuple[int, int]:
        """(n, m): the numbers of states and inputs of the plant that `stabilize` and the
        planners use: (5, 2 or 3) for a kinematic scenario (q, omega_rel); for a dynamic one
        those of the dynamic planner's model (22 states and 6 inputs unless reduced)."""
        if not self.is_dynamic:
            return 5, self.omega_size
        planner = self.dynamic_planner or DynamicPlannerOptions()
        n_inputs = (
            len(planner.control_indices or ())
            if planner.controls == "subset"
            else len(CONTROL_SETS.get(planner.controls) or ())
        )
        sizes = {"ball_on_plate": (16, 2), "planar": (10, 3)}
        return sizes.get(planner.model, (22, n_inputs))

    def perturbation_vector(self) -> np.ndarray:
        """The stabilization runs' initial error eps(q(0)) (the scenario's `perturbation`, else
        DEFAULT_PERTURBATION for a kinematic scenario).

        Raises:
            ScenarioError: a dynamic scenario without `perturbation` (no default there).
        """
        if self.perturbation is not None:
            return np.array(self.perturbation, dtype=float)
        if self.is_dynamic:
            n, _ = self.state_and_input_sizes()
            raise ScenarioError(f"perturbation: a dynamic scenario needs one ({n} values)")
        return np.array(DEFAULT_PERTURBATION, dtype=float)

    def stabilize_options(self) -> TvlqrOptions:
        """The scenario's TVLQR options (TvlqrOptions defaults, Table 3.2, when absent)."""
        return dc.replace(self.stabilize) if self.stabilize is not None else TvlqrOptions()

    @property
    def omega_size(self) -> int:
        """Number of omega_rel values the friction model takes (2 or 3)."""
        return FRICTION_MODELS[self.pair.friction_model]

    def has_omega(self) -> bool:
        """True when the scenario prescribes omega_rel (constant or tabulated)."""
        return self.omega_rel is not None or self.omega_rel_table is not None

    def omega_at(self, t: float) -> np.ndarray:
        """The prescribed omega_rel at time t, of the friction model's length [rad/s]."""
        if self.omega_rel is not None:
            return np.array(self.omega_rel, dtype=float)
        if self.omega_rel_table is not None:
            times = np.asarray(self.omega_rel_table.t, dtype=float)
            values = np.asarray(self.omega_rel_table.values, dtype=float)
            return np.array([np.interp(t, times, values[:, i]) for i in range(values.shape[1])])
        raise ScenarioError(
            f"omega_rel: scenario {self.name!r} prescribes no relative angular velocity "
            "(give omega_rel or omega_rel_table)"
        )

    def omega_rel3_at(self, t: float) -> np.ndarray:
        """omega_rel at time t padded to (wx, wy, wz), wz = 0 for pure rolling [rad/s]."""
        w = self.omega_at(t)
        return np.concatenate([w, np.zeros(3 - w.size)])

    def make_pair(self):
        """Builds the `rolling_drake.kinematics.RollingPair` of this scenario."""
        from rolling_drake.kinematics import RollingPair

        obj = self.pair.object.make_surface("pair.object")
        hand = self.pair.hand.make_surface("pair.hand")
        try:
            return RollingPair(object=obj, hand=hand)
        except (RollingDrakeError, ValueError, TypeError) as e:
            raise ScenarioError(f"pair: {e}") from e


# ----------------------------------------------------------------------------------------------
# Loading.

BUILTIN_DIR = Path(__file__).resolve().parent


def BuiltinScenarioNames() -> list[str]:
    """Names of the built-in scenarios (the *.yaml files of this package)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def LoadScenario(name_or_path: str | Path | None = None, *, data: str | None = None) -> Scenario:
    """Loads a scenario from a YAML file, a built-in name, or a YAML string.

    Args:
        name_or_path: a path to a YAML file holding one scenario, or the name of a built-in
            scenario (a file `rolling_drake/scenarios/<name>.yaml`).
        data: a YAML string instead (exactly one of the two).

    Returns:
        The validated Scenario.

    Raises:
        ScenarioNotFoundError: no such file and no such built-in.
        ScenarioError: malformed YAML, unknown field, wrong type or bad value; the message
            names the field path (e.g. "pair.object.radius: ...") and the line.
    """
    if (name_or_path is None) == (data is None):
        raise ValueError("LoadScenario: give exactly one of name_or_path and data")
    if data is not None:
        return _load_text(data, source="<data>", default_name="")
    path = _resolve(name_or_path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file: {e.strerror}") from e
    return _load_text(text, source=str(path), default_name=path.stem)


def DumpScenario(scenario: Scenario, filename: str | Path | None = None) -> str:
    """Writes the scenario as YAML (yaml_dump_typed); loading it back gives an equal scenario.

    Args:
        scenario: the scenario.
        filename: if given, also write the YAML there.

    Returns:
        The YAML text.
    """
    text = yaml_dump_typed(scenario, schema=Scenario)
    if scenario.stabilize is not None and scenario.stabilize.command_limits is None:
        # yaml_dump_typed leaves out None, which would load back as the default limits.
        text = text.replace("\nstabilize:\n", "\nstabilize:\n  command_limits: null\n", 1)
    if filename is not None:
        Path(filename).write_text(text)
    return text


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.is_file():
        return path
    looks_like_path = path.suffix in (".yaml", ".yml") or len(path.parts) > 1
    if not looks_like_path and (BUILTIN_DIR / f"{path.name}.yaml").is_file():
        return BUILTIN_DIR / f"{path.name}.yaml"
    if looks_like_path:
        raise ScenarioNotFoundError(f"{name_or_path}: no such scenario file")
    raise ScenarioNotFoundError(
        f"{name_or_path}: no such scenario file or built-in scenario "
        f"(built-ins: {', '.join(BuiltinScenarioNames())})"
    )


def _load_text(text: str, *, source: str, default_name: str) -> Scenario:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        raw = yaml_load_data(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        where = f"{source}, line {mark.line + 1}" if mark is not None else source
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ScenarioError(f"malformed YAML ({where}): {problem}") from e
    lines = _node_lines(root)
    context = _Context(source=source, lines=lines)
    if raw is None:
        raise ScenarioError(f"{source}: the scenario file is empty")
    text = _flatten_inertia_matrix(text, root, raw, context)
    _check_schema(Scenario, raw, "", context)
    _check_kind(raw, context)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as e:  # backstop: the check above should catch
        raise ScenarioError(f"{source}: {e}") from e
    if not scenario.name:
        scenario.name = default_name
    _check_values(scenario, context)
    if scenario.is_dynamic:
        _check_dynamic_values(scenario, context)
    _check_control_values(scenario, context)
    return scenario


def _mapping_child(node, key: str):
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if k.value == key:
                return v
    return None


def _is_number(x) -> bool:
    return (isinstance(x, int | float) and not isinstance(x, bool)) or (
        isinstance(x, str) and _parses(float, x)
    )


def _flatten_inertia_matrix(text: str, root, raw, ctx: "_Context") -> str:
    """A nested 3x3 `object_inertia.inertia` becomes 9 row-major values, in `raw` and in the
    text handed to yaml_load_typed (whose schema has one `list[float]` field for both forms)."""
    block = raw.get("object_inertia") if isinstance(raw, dict) else None
    matrix = block.get("inertia") if isinstance(block, dict) else None
    if not (isinstance(matrix, list) and any(isinstance(row, list) for row in matrix)):
        return text
    path = "object_inertia.inertia"
    if len(matrix) != 3:
        raise ctx.error(path, f"{path}: a nested matrix needs 3 rows, got {len(matrix)}")
    for i, row in enumerate(matrix):
        if not isinstance(row, list) or len(row) != 3:
            raise ctx.error(
                f"{path}[{i}]", f"{path}[{i}]: expected a row of 3 numbers, got {row!r}"
            )
        for j, x in enumerate(row):
            if not _is_number(x):
                raise ctx.error(f"{path}[{i}]", f"{path}[{i}][{j}]: expected a number, got {x!r}")
    flat = [float(x) for row in matrix for x in row]
    block["inertia"] = flat
    node = _mapping_child(_mapping_child(root, "object_inertia"), "inertia")
    # repr() of a float always has a dot or an exponent sign that YAML 1.1 reads as a float.
    flow = "[" + ", ".join(repr(x) for x in flat) + "]"
    start, end = node.start_mark.index, node.end_mark.index
    replaced = text[start:end]
    # A block sequence ends at the next token: keep the line breaks (and comments) it spans.
    tail = replaced[len(replaced.rstrip()) :] if "\n" in replaced else ""
    return text[:start] + flow + tail + text[end:]


def _check_kind(raw: dict, ctx: "_Context") -> None:
    """Kinematic scenarios need q_start; dynamic-only fields need object_inertia."""
    if "object_inertia" in raw:
        if "planner" in raw:
            raise ctx.error(
                "planner",
                "planner: only for kinematic scenarios; a dynamic scenario plans with "
                "dynamic_planner",
            )
        initial = raw.get("initial") or {}
        if "q_start" not in raw and "q" not in initial:
            raise ctx.error(
                "initial" if "initial" in raw else "",
                "initial.q: missing (a dynamic scenario needs initial.q or q_start)",
            )
        return
    for name in DYNAMIC_FIELDS:
        if name in raw:
            raise ctx.error(
                name,
                f"{name}: only for dynamic scenarios; add object_inertia: {{mass, inertia}} "
                "(or remove the field)",
            )
    if "q_start" not in raw:
        raise ctx.error("", "q_start: missing required field")


@dc.dataclass
class _Context:
    source: str
    lines: dict[str, int]

    def error(self, path: str, message: str) -> ScenarioError:
        # The line of the field, else of its nearest enclosing field.
        p = path
        while p and p not in self.lines:
            p = re.sub(r"(\.?[^.\[\]]+|\[\d+\])$", "", p, count=1)
        line = self.lines.get(p)
        where = f"{self.source}, line {line}" if line is not None else self.source
        return ScenarioError(f"{message} ({where})")


def _node_lines(node, path: str = "") -> dict[str, int]:
    """Maps each field path ("pair.object.radius", "q_start[2]") to its 1-based line."""
    out: dict[str, int] = {}
    if node is None:
        return out
    out.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = f"{path}.{key.value}" if path else str(key.value)
            out[sub] = key.start_mark.line + 1
            for k, v in _node_lines(value, sub).items():
                out.setdefault(k, v)
    elif isinstance(node, yaml.SequenceNode):
        for i, value in enumerate(node.value):
            out.update(_node_lines(value, f"{path}[{i}]"))
    return out


def _fields(schema) -> dict[str, typing.Any]:
    if dc.is_dataclass(schema):
        return {f.name: f.type for f in dc.fields(schema)}
    return {f.name: f.type for f in schema.__fields__}  # Drake's bound config structs


def _type_name(schema) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
    if schema in names:
        return names[schema]
    if typing.get_origin(schema) is list:
        return "a list"
    return "a mapping"


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _parses(kind, text: str) -> bool:
    try:
        kind(text)
        return True
    except ValueError:
        return False


def _check_schema(schema, raw, path: str, ctx: _Context) -> None:
    """Checks raw YAML data against a schema type; raises ScenarioError naming the field."""
    label = path or "scenario"
    optional = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        if raw is None:
            return
        (schema,) = optional
    if schema in (float, int, str, bool):
        ok = {
            # YAML 1.1 reads 1e-6 (no dot) as a string; like yaml_load_typed, accept it.
            float: (isinstance(raw, int | float) and not isinstance(raw, bool))
            or (isinstance(raw, str) and _parses(float, raw)),
            int: (isinstance(raw, int) and not isinstance(raw, bool))
            or (isinstance(raw, str) and _parses(int, raw)),
            str: isinstance(raw, str),
            bool: isinstance(raw, bool),
        }[schema]
        if not ok:
            raise ctx.error(
                path, f"{label}: expected {_type_name(schema)}, got {type(raw).__name__} {raw!r}"
            )
        return
    if typing.get_origin(schema) is dict:
        if not isinstance(raw, dict):
            raise ctx.error(path, f"{label}: expected a mapping, got {type(raw).__name__} {raw!r}")
        for key, value in raw.items():
            if not isinstance(value, int | float | str):
                raise ctx.error(
                    _join(path, str(key)),
                    f"{_join(path, str(key))}: expected a number, string or bool, got {value!r}",
                )
        return
    if typing.get_origin(schema) is list:
        if not isinstance(raw, list):
            raise ctx.error(path, f"{label}: expected a list, got {type(raw).__name__} {raw!r}")
        (item,) = typing.get_args(schema)
        for i, value in enumerate(raw):
            _check_schema(item, value, f"{path}[{i}]", ctx)
        return
    # A structure: a dataclass of ours or one of Drake's config structs.
    if not isinstance(raw, dict):
        raise ctx.error(path, f"{label}: expected a mapping, got {type(raw).__name__} {raw!r}")
    fields = _fields(schema)
    allowed = list(fields)
    if schema is SurfaceSpec:
        shape = raw.get("shape")
        if "shape" not in raw:
            raise ctx.error(path, f"{label}.shape: missing (one of {', '.join(SHAPE_PARAMETERS)})")
        if shape not in SHAPE_PARAMETERS:
            raise ctx.error(
                _join(path, "shape"),
                f"{label}.shape: unknown shape {shape!r} (one of {', '.join(SHAPE_PARAMETERS)})",
            )
        allowed = list(SHAPE_PARAMETERS[shape]) + list(COMMON_SURFACE_FIELDS)
        for name in raw:
            if name in fields and name not in allowed:
                raise ctx.error(
                    _join(path, str(name)),
                    f"{_join(path, str(name))}: field {name!r} does not belong to shape "
                    f"{shape!r} (allowed: {', '.join(allowed)})",
                )
        for name in SHAPE_PARAMETERS[shape]:
            if name not in raw:
                raise ctx.error(path, f"{_join(path, name)}: missing (shape {shape!r} needs it)")
    for name in raw:
        if name not in allowed:
            raise ctx.error(
                _join(path, str(name)),
                f"{_join(path, str(name))}: unknown field (allowed: {', '.join(allowed)})",
            )
    for name in getattr(schema, "REQUIRED_FIELDS", ()):
        if name not in raw:
            raise ctx.error(path, f"{_join(path, name)}: missing required field")
    for name, value in raw.items():
        _check_schema(fields[name], value, _join(path, name), ctx)


def _check_values(s: Scenario, ctx: _Context) -> None:
    """Checks values the types cannot express (lengths, signs, consistency)."""

    def finite_vector(path: str, values, size: int | None = None) -> None:
        if size is not None and len(values) != size:
            raise ctx.error(path, f"{path}: expected {size} values, got {len(values)}")
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ctx.error(f"{path}[{i}]", f"{path}[{i}]: not finite ({x})")

    for which in ("object", "hand"):
        spec: SurfaceSpec = getattr(s.pair, which)
        path = f"pair.{which}"
        for name in SHAPE_PARAMETERS[spec.shape]:
            value = getattr(spec, name)
            if not (math.isfinite(value) and value > 0):
                raise ctx.error(
                    f"{path}.{name}", f"{path}.{name}: must be positive and finite, got {value}"
                )
        if spec.rotation_rpy is not None:
            finite_vector(f"{path}.rotation_rpy", spec.rotation_rpy, 3)
    if s.pair.friction_model not in FRICTION_MODELS:
        raise ctx.error(
            "pair.friction_model",
            f"pair.friction_model: unknown model {s.pair.friction_model!r} "
            f"(one of {', '.join(FRICTION_MODELS)})",
        )
    if s.q_start or not s.is_dynamic:
        finite_vector("q_start", s.q_start, 5)
    if s.q_goal is not None:
        finite_vector("q_goal", s.q_goal, 5)
    if not (math.isfinite(s.duration) and s.duration > 0):
        raise ctx.error("duration", f"duration: must be positive and finite, got {s.duration}")
    n = FRICTION_MODELS[s.pair.friction_model]
    what = "(wx, wy)" if n == 2 else "(wx, wy, wz)"
    if s.omega_rel is not None and s.omega_rel_table is not None:
        raise ctx.error("omega_rel_table", "omega_rel_table: give omega_rel or the table, not both")
    if s.omega_rel is not None and len(s.omega_rel) != n:
        raise ctx.error(
            "omega_rel",
            f"omega_rel: friction_model {s.pair.friction_model} takes {n} values {what}, "
            f"got {len(s.omega_rel)}",
        )
    if s.omega_rel is not None:
        finite_vector("omega_rel", s.omega_rel)
    table = s.omega_rel_table
    if table is not None:
        path = "omega_rel_table"
        if len(table.t) < 2:
            raise ctx.error(f"{path}.t", f"{path}.t: needs at least two times")
        finite_vector(f"{path}.t", table.t)
        if any(t1 <= t0 for t0, t1 in zip(table.t[:-1], table.t[1:], strict=True)):
            raise ctx.error(f"{path}.t", f"{path}.t: times must be strictly increasing")
        if len(table.values) != len(table.t):
            raise ctx.error(
                f"{path}.values",
                f"{path}.values: {len(table.values)} rows for {len(table.t)} times",
            )
        for i, row in enumerate(table.values):
            if len(row) != n:
                raise ctx.error(
                    f"{path}.values[{i}]",
                    f"{path}.values[{i}]: friction_model {s.pair.friction_model} takes {n} "
                    f"values {what}, got {len(row)}",
                )
            finite_vector(f"{path}.values[{i}]", row)


def _check_dynamic_values(s: Scenario, ctx: _Context) -> None:
    """Checks a dynamic scenario's values: mass, inertia, gravity, friction, initial state and
    hand acceleration. Fills q_start from initial.q (or initial.q from q_start)."""

    def finite_vector(path: str, values, sizes: tuple[int, ...]) -> None:
        if len(values) not in sizes:
            expected = " or ".join(str(n) for n in sizes)
            raise ctx.error(path, f"{path}: expected {expected} values, got {len(values)}")
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ctx.error(f"{path}[{i}]", f"{path}[{i}]: not finite ({x})")

    inertia = s.object_inertia
    mass = inertia.mass
    if not (math.isfinite(mass) and mass > 0):
        raise ctx.error(
            "object_inertia.mass", f"object_inertia.mass: must be positive and finite, got {mass}"
        )
    finite_vector("object_inertia.inertia", inertia.inertia, (3, 9))
    J = inertia.inertia_matrix()
    if not np.allclose(J, J.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(J).max()))):
        raise ctx.error(
            "object_inertia.inertia",
            f"object_inertia.inertia: the matrix must be symmetric, got {J.tolist()}",
        )
    eigenvalues = np.linalg.eigvalsh(J)
    if eigenvalues.min() <= 0:
        raise ctx.error(
            "object_inertia.inertia",
            "object_inertia.inertia: must be positive definite, eigenvalues "
            f"{[float(f'{e:.6g}') for e in eigenvalues]}",
        )
    if s.gravity is not None:
        finite_vector("gravity", s.gravity, (3,))
    if s.friction is not None:
        for name in ("mu_s", "mu_spin"):
            value = getattr(s.friction, name)
            if not (math.isfinite(value) and value >= 0):
                raise ctx.error(
                    f"friction.{name}", f"friction.{name}: must be >= 0 and finite, got {value}"
                )
    if s.dynamics_backend is not None and s.dynamics_backend not in DYNAMICS_BACKENDS:
        raise ctx.error(
            "dynamics_backend",
            f"dynamics_backend: unknown backend {s.dynamics_backend!r} "
            f"(one of {', '.join(DYNAMICS_BACKENDS)})",
        )

    if s.dynamic_planner is not None:
        n, m = s.state_and_input_sizes()
        problems = s.dynamic_planner.validate(n, m)
        if problems:
            field = problems[0].split(":")[0]
            raise ctx.error(field, problems[0])
    if s.goal is not None:
        for name, size in (("Phi_sh", 3), ("r_sh", 3), ("V_sh", 6)):
            finite_vector(f"goal.{name}", getattr(s.goal, name), (size,))
        if s.goal.q is not None:
            finite_vector("goal.q", s.goal.q, (5,))
    initial = s.initial if s.initial is not None else InitialStateSpec()
    for name, size in (("Phi_sh", 3), ("r_sh", 3), ("V_sh", 6)):
        finite_vector(f"initial.{name}", getattr(initial, name), (size,))
    n_omega = FRICTION_MODELS[s.pair.friction_model]
    finite_vector("initial.omega_rel", initial.omega_rel, (2, 3) if n_omega == 2 else (3,))
    if n_omega == 2 and len(initial.omega_rel) == 3 and initial.omega_rel[2] != 0.0:
        raise InconsistentInitialStateError(
            str(
                ctx.error(
                    "initial.omega_rel",
                    "initial.omega_rel: pure_rolling needs w_z = 0 (no spin, Eq 5.33), got "
                    f"w_z = {initial.omega_rel[2]}",
                )
            )
        )
    if initial.q is not None:
        finite_vector("initial.q", initial.q, (5,))
        if s.q_start and list(s.q_start) != list(initial.q):
            raise ctx.error(
                "initial.q", "initial.q: differs from q_start (give one, or the same values)"
            )
        s.q_start = list(initial.q)
    elif s.initial is not None:
        s.initial.q = list(s.q_start)
    if abs(initial.Phi_sh[1]) >= 0.5 * math.pi - 1e-6:
        raise ctx.error(
            "initial.Phi_sh",
            f"initial.Phi_sh: pitch beta = {initial.Phi_sh[1]} is at the roll-pitch-yaw "
            "singularity (|beta| must be < pi/2)",
        )

    spec = s.hand_acceleration
    if spec is not None:
        path = "hand_acceleration"
        has_table = spec.t is not None or spec.values is not None
        if spec.constant is not None and has_table:
            raise ctx.error(path, f"{path}: give constant or the table (t, values), not both")
        if spec.constant is not None:
            finite_vector(f"{path}.constant", spec.constant, (6,))
        if has_table:
            if spec.t is None or spec.values is None:
                missing = "t" if spec.t is None else "values"
                raise ctx.error(path, f"{path}.{missing}: missing (a table needs t and values)")
            if len(spec.t) < 2:
                raise ctx.error(f"{path}.t", f"{path}.t: needs at least two times")
            finite_vector(f"{path}.t", spec.t, (len(spec.t),))
            if any(t1 <= t0 for t0, t1 in zip(spec.t[:-1], spec.t[1:], strict=True)):
                raise ctx.error(f"{path}.t", f"{path}.t: times must be strictly increasing")
            if len(spec.values) != len(spec.t):
                raise ctx.error(
                    f"{path}.values",
                    f"{path}.values: {len(spec.values)} rows for {len(spec.t)} times",
                )
            for i, row in enumerate(spec.values):
                finite_vector(f"{path}.values[{i}]", row, (6,))


def _check_control_values(s: Scenario, ctx: _Context) -> None:
    """Checks `planner`, `stabilize` and `perturbation` against the plant's sizes (n states,
    m inputs; see Scenario.state_and_input_sizes)."""
    if s.planner is not None:
        problems = s.planner.validate()
        if problems:
            raise ctx.error(problems[0].split(":")[0], problems[0])
    n, m = s.state_and_input_sizes()
    if s.stabilize is not None:
        options = s.stabilize
        for name, size, what, positive in (
            ("Q", n, "state", False),
            ("Qf", n, "state", False),
            ("R", m, "input", True),
            ("command_limits", m, "input", True),
        ):
            values = getattr(options, name)
            if values is None:  # command_limits: null = no saturation
                continue
            path = f"stabilize.{name}"
            if len(values) not in (1, size):
                raise ctx.error(
                    path,
                    f"{path}: needs 1 value or one per {what} ({size}), got {len(values)}",
                )
            for i, x in enumerate(values):
                ok = math.isfinite(x) and (x > 0 if positive else x >= 0)
                if not ok:
                    kind = "positive" if positive else "non-negative"
                    raise ctx.error(
                        f"{path}[{i}]", f"{path}[{i}]: must be {kind} and finite, got {x}"
                    )
        if options.linearization not in LINEARIZATIONS:
            raise ctx.error(
                "stabilize.linearization",
                f"stabilize.linearization: {options.linearization!r} is not one of "
                f"{', '.join(LINEARIZATIONS)}",
            )
        if options.linearization_samples < 4:
            raise ctx.error(
                "stabilize.linearization_samples",
                "stabilize.linearization_samples: needs at least 4, got "
                f"{options.linearization_samples}",
            )
        accuracy = options.riccati_accuracy
        if not (math.isfinite(accuracy) and accuracy > 0):
            raise ctx.error(
                "stabilize.riccati_accuracy",
                f"stabilize.riccati_accuracy: must be positive and finite, got {accuracy}",
            )
        if not options.feedback:
            raise ctx.error(
                "stabilize.feedback",
                "stabilize.feedback: must be true (stabilize always runs the open loop as well)",
            )
    if s.perturbation is not None:
        if len(s.perturbation) != n:
            raise ctx.error(
                "perturbation",
                f"perturbation: needs one value per state ({n}), got {len(s.perturbation)}",
            )
        for i, x in enumerate(s.perturbation):
            if not math.isfinite(x):
                raise ctx.error(f"perturbation[{i}]", f"perturbation[{i}]: not finite ({x})")
