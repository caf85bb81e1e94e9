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

This module holds the dataclasses (data only). `loader.py` loads and validates them (LoadScenario,
DumpScenario) and `builders.py` builds their models; the methods that build (`make_pair`,
`make_dynamics`, `initial_state`, ...) delegate there. This module must not use
`from __future__ import annotations`: yaml_load_typed reads the field types from
`dataclasses.fields`, which would then be strings.
"""

import dataclasses as dc
from typing import ClassVar

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from rolling_drake.config.dynamic_planner import DynamicPlannerOptions
from rolling_drake.config.hybrid import HybridOptions
from rolling_drake.config.planner import PlannerOptions
from rolling_drake.config.station import StationParams
from rolling_drake.config.tvlqr import TvlqrOptions
from rolling_drake.errors import (  # noqa: F401 (re-exported: importable from here as before)
    InconsistentInitialStateError,
    ScenarioError,
    ScenarioNotFoundError,
)
from rolling_drake.scenarios import builders
from rolling_drake.scenarios.constants import (  # noqa: F401 (re-exported)
    COMMON_SURFACE_FIELDS,
    DEFAULT_GRAVITY,
    DEFAULT_PERTURBATION,
    DYNAMIC_FIELDS,
    DYNAMICS_BACKENDS,
    FRICTION_MODELS,
    SHAPE_PARAMETERS,
)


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
        return builders.make_surface(self, path)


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
        station: the planar rolling station (RD-6: arm, object, sensors, randomization, initial
            state, seed; rolling_drake.config.station.StationParams). Its object's shape is
            `pair.object`, an ellipsoid of revolution (a, a, c) on a `plane` hand.
        hybrid: contact-mode switching (RD-7: rolling, sliding, flight, impact;
            rolling_drake.config.HybridOptions); absent or `enabled: false`, a simulation stops
            at the friction cone and at lost contact with a named event.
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
    station: StationParams | None = None
    hybrid: HybridOptions | None = None

    @property
    def is_station(self) -> bool:
        """True for a planar-station scenario (it has `station`: run by `experiment`)."""
        return self.station is not None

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
        """Builds the scenario's dynamic model (see builders.make_dynamics: compiled by default
        where a C compiler is present).

        Args:
            pair: the scenario's RollingPair if already built.

        Raises:
            ScenarioError: not a dynamic scenario, or the model rejects a value (named).
        """
        return builders.make_dynamics(self, pair)

    def initial_state(self, model=None) -> np.ndarray:
        """The consistent initial state s0 (22,) of a dynamic scenario (Eq 5.1).

        Args:
            model: the scenario's dynamics if already built (else make_dynamics()).

        Raises:
            InconsistentInitialStateError: pure rolling with omega_rel's w_z != 0 (names
                initial.omega_rel).
            ScenarioError: initial.q outside the charts (names initial.q).
        """
        return builders.initial_state(self, model)

    def goal_state(self, model=None) -> np.ndarray:
        """The goal state (22,) of a dynamic plan, consistent like initial_state.

        Raises:
            ScenarioError: no goal, or a goal outside the charts (names goal.*).
        """
        return builders.goal_state(self, model)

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
        return builders.state_and_input_sizes(self)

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
        return builders.make_pair(self)
