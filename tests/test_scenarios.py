"""Scenario schema: built-ins load, round-trip through YAML, and every bad input names its field."""

import math
from pathlib import Path

import numpy as np
import pytest

from rolling_drake.dynamics import InconsistentStateError, RollingDynamics
from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import (
    SHAPE_PARAMETERS,
    BuiltinScenarioNames,
    DumpScenario,
    LoadScenario,
    ScenarioNotFoundError,
    SurfaceSpec,
)

KINEMATIC_BUILTINS = [
    "ball_on_torus",
    "ellipsoid_on_ellipsoid",
    "sphere_equator_goal",
    "sphere_equator_roll",
    "sphere_on_plane",
    "sphere_on_sphere",
]
DYNAMIC_BUILTINS = [
    "ball_on_plate_reorient",
    "ball_on_rotating_plate",
    "ball_on_tilted_rotating_plate",
    "ball_toss_slide_roll",
    "ellipsoid_in_dish",
]
STATION_BUILTINS = ["planar_station", "planar_station_hybrid"]
BUILTINS = sorted(KINEMATIC_BUILTINS + DYNAMIC_BUILTINS + STATION_BUILTINS)
PI = math.pi

EQUATOR_YAML = """\
name: custom_roll
pair:
  object: {shape: sphere, radius: 1.0}
  hand: {shape: sphere, radius: 3.0}
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
duration: 1.0
omega_rel: [4.1887902047863905, 0.0]
"""


def test_builtin_names_are_the_packaged_files():
    assert BuiltinScenarioNames() == BUILTINS


@pytest.mark.parametrize("name", KINEMATIC_BUILTINS)
def test_every_builtin_loads_builds_its_pair_and_round_trips(name):
    scenario = LoadScenario(name)
    assert not scenario.is_dynamic
    assert scenario.name == name
    assert scenario.description.strip() and "\n" not in scenario.description
    assert len(scenario.q_start) == 5
    assert scenario.has_omega()
    assert scenario.omega_at(0.0).shape == (scenario.omega_size,)
    pair = scenario.make_pair()
    pair.check_state(scenario.q_start)
    text = DumpScenario(scenario)
    again = LoadScenario(data=text)
    assert DumpScenario(again) == text


def test_equator_roll_is_thesis_fig_3_3():
    s = LoadScenario("sphere_equator_roll")
    assert (s.pair.object.shape, s.pair.object.radius) == ("sphere", 1.0)
    assert (s.pair.hand.shape, s.pair.hand.radius) == ("sphere", 3.0)
    assert s.pair.friction_model == "pure_rolling"
    np.testing.assert_allclose(s.q_start, [PI / 2, 0, PI / 2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(s.omega_rel, [4 * PI / 3, 0.0], atol=1e-15)
    assert s.duration == 1.0
    assert s.simulator.integration_scheme == "runge_kutta5"
    assert s.simulator.accuracy <= 1e-8


def test_thesis_planning_examples_record_start_and_goal():
    s = LoadScenario("sphere_on_sphere")
    assert (s.pair.object.radius, s.pair.hand.radius) == (2.0, 10.0)
    np.testing.assert_allclose(s.q_start, [PI / 2, PI / 4, PI / 2, 0, 0], atol=1e-7)
    np.testing.assert_allclose(s.q_goal, [2.19, -3 * PI / 4, 0.96, PI / 4, 0], atol=1e-7)
    e = LoadScenario("ellipsoid_on_ellipsoid")
    assert (e.pair.object.a, e.pair.object.b, e.pair.object.c) == (1.0, 1.0, 1.5)
    assert (e.pair.hand.a, e.pair.hand.b, e.pair.hand.c) == (3.0, 3.0, 5.0)
    np.testing.assert_allclose(e.q_goal, [PI / 2, 0, PI / 4, -PI / 2, -PI / 4], atol=1e-15)


def test_planning_builtins_carry_table_3_1_and_3_2():
    for name, guess in (("sphere_on_sphere", "tsc_hand"), ("ellipsoid_on_ellipsoid", "tsc_object")):
        s = LoadScenario(name)
        assert s.duration == 1.0
        p = s.planner
        assert (p.initial_guess, p.collocation, p.segments, p.max_iterations) == (
            guess,
            "trapezoidal",
            25,
            4,
        )
        assert (p.goal_tolerance, p.control_limit, p.solver) == (0.01, 30.0, "ipopt")
        assert (p.P1, p.Q, p.R) == ([100.0] * 5, [1.0] * 5, [0.1, 0.1])
    for name in ("sphere_equator_roll", "ellipsoid_on_ellipsoid"):
        s = LoadScenario(name)
        options = s.stabilize_options()
        assert (options.Q, options.R, options.Qf) == ([100.0] * 5, [0.1] * 2, [1e5] * 5)
        np.testing.assert_allclose(s.perturbation_vector(), [0.1, 0.05, -0.05, -0.1, 0.0])
        assert np.linalg.norm(s.perturbation_vector()) == pytest.approx(0.158, abs=1e-3)


def test_control_fields_default_when_absent():
    s = LoadScenario(data=EQUATOR_YAML)
    assert s.planner is None and s.stabilize is None and s.perturbation is None
    np.testing.assert_allclose(s.perturbation_vector(), [0.1, 0.05, -0.05, -0.1, 0.0])
    assert s.stabilize_options().Qf == [1e5]  # TvlqrOptions' defaults (Table 3.2)
    assert s.state_and_input_sizes() == (5, 2)
    text = EQUATOR_YAML + (
        "planner: {segments: 10, solver_options: {max_iter: 50}}\n"
        "stabilize: {Q: [1.0], R: [0.5, 0.5], command_limits: null}\n"
        "perturbation: [0.0, 0.0, 0.0, 0.0, 0.01]\n"
    )
    s = LoadScenario(data=text)
    assert s.planner.segments == 10 and s.planner.solver_options == {"max_iter": 50}
    assert s.stabilize.command_limits is None and s.stabilize.R == [0.5, 0.5]
    assert s.perturbation == [0.0, 0.0, 0.0, 0.0, 0.01]
    dumped = DumpScenario(s)
    assert DumpScenario(LoadScenario(data=dumped)) == dumped


@pytest.mark.parametrize(
    "extra, expected",
    [
        ("planner: {segments: 0}", "planner.segments: must be a positive integer"),
        ("planner: {solver: cplex}", "planner.solver: 'cplex' is not one of ipopt, snopt"),
        ("planner: {R: [0.1, 0.0]}", "planner.R: control weights must be positive"),
        ("planner: {P1: [1, 1]}", "planner.P1: needs 5 non-negative finite weights"),
        ("planner: {segmants: 3}", "planner.segmants: unknown field"),
        ("planner: {segments: many}", "planner.segments: expected an integer"),
        ("stabilize: {Q: [1, 2]}", "stabilize.Q: needs 1 value or one per state (5), got 2"),
        ("stabilize: {R: [0.1, 0.0]}", "stabilize.R[1]: must be positive and finite"),
        ("stabilize: {Qf: [-1.0]}", "stabilize.Qf[0]: must be non-negative and finite"),
        ("stabilize: {command_limits: [1, 2, 3]}", "stabilize.command_limits: needs 1 value"),
        ("stabilize: {linearization: exact}", "stabilize.linearization: 'exact' is not one of"),
        ("stabilize: {feedback: false}", "stabilize.feedback: must be true"),
        ("stabilize: {gain: 3}", "stabilize.gain: unknown field"),
        ("perturbation: [0.1, 0.2]", "perturbation: needs one value per state (5), got 2"),
        ("perturbation: [0.1, 0, 0, 0, .nan]", "perturbation[4]: not finite"),
        ("perturbation: 0.1", "perturbation: expected a list"),
    ],
)
def test_bad_control_fields_name_the_field_and_line(extra, expected):
    text = EQUATOR_YAML + extra + "\n"
    with pytest.raises(ScenarioError) as info:
        LoadScenario(data=text)
    message = str(info.value)
    assert expected in message
    assert f"line {text.count(chr(10))}" in message and "\n" not in message


def test_load_from_file_defaults_and_simulator_merge(tmp_path):
    path = tmp_path / "my_roll.yaml"
    path.write_text(
        EQUATOR_YAML.replace("name: custom_roll\n", "") + "simulator: {accuracy: 1e-6}\n"
    )
    s = LoadScenario(path)
    assert s.name == "my_roll"  # defaults to the file's stem
    assert s.simulator.accuracy == 1e-6
    assert s.simulator.integration_scheme == "runge_kutta5"  # our default is kept
    assert s.q_goal is None and s.omega_rel_table is None
    assert LoadScenario(str(path)).name == "my_roll"


def test_omega_table_interpolates_and_holds():
    text = EQUATOR_YAML.replace(
        "omega_rel: [4.1887902047863905, 0.0]",
        "omega_rel_table: {t: [0.0, 1.0, 2.0], values: [[0, 0], [2, 1], [4, -1]]}",
    )
    s = LoadScenario(data=text)
    np.testing.assert_allclose(s.omega_at(0.5), [1.0, 0.5])
    np.testing.assert_allclose(s.omega_at(1.5), [3.0, 0.0])
    np.testing.assert_allclose(s.omega_at(5.0), [4.0, -1.0])
    np.testing.assert_allclose(s.omega_rel3_at(0.5), [1.0, 0.5, 0.0])


@pytest.mark.parametrize(
    "old, new, expected",
    [
        # unknown top-level field
        ("duration: 1.0\n", "duration: 1.0\nbogus: 3\n", "bogus: unknown field"),
        # a field that does not belong to the shape
        (
            "object: {shape: sphere, radius: 1.0}",
            "object: {shape: sphere, radius: 1, a: 2}",
            "pair.object.a: field 'a' does not belong to shape 'sphere'",
        ),
        (
            "hand: {shape: sphere, radius: 3.0}",
            "hand: {shape: plane, radius: 3.0}",
            "pair.hand.radius",
        ),
        # wrong types
        ("radius: 1.0}", "radius: big}", "pair.object.radius: expected a number"),
        ("duration: 1.0", "duration: [1.0]", "duration: expected a number"),
        (
            "q_start: [1.5707963267948966, 0.0,",
            "q_start: [1.57, zero,",
            "q_start[1]: expected a number",
        ),
        (
            "  object: {shape: sphere, radius: 1.0}\n  hand: {shape: sphere, radius: 3.0}\n"
            "  friction_model: pure_rolling\n",
            "",
            "pair: expected a mapping, got NoneType",
        ),
        ("  friction_model: pure_rolling\n", "  friction_model: 7\n", "pair.friction_model"),
        # unknown shape / model, missing parameter, bad value
        (
            "shape: sphere, radius: 3.0",
            "shape: cube, radius: 3.0",
            "pair.hand.shape: unknown shape",
        ),
        ("friction_model: pure_rolling", "friction_model: sliding", "pair.friction_model: unknown"),
        ("{shape: sphere, radius: 3.0}", "{shape: torus, R: 3.0}", "pair.hand.r: missing"),
        ("radius: 3.0}", "radius: -3.0}", "pair.hand.radius: must be positive"),
        ("  hand: {shape: sphere, radius: 3.0}\n", "", "pair.hand: missing required field"),
        # lengths
        (
            "omega_rel: [4.1887902047863905, 0.0]",
            "omega_rel: [1.0, 0.0, 0.5]",
            "omega_rel: friction_model pure_rolling takes 2",
        ),
        (
            "friction_model: pure_rolling",
            "friction_model: rolling",
            "omega_rel: friction_model rolling takes 3",
        ),
        ("q_start: [1.5707963267948966, 0.0,", "q_start: [", "q_start: expected 5 values"),
        (
            "omega_rel: [4.1887902047863905, 0.0]",
            "omega_rel_table: {t: [0, 1], values: [[1, 0], [1, 0, 0]]}",
            "omega_rel_table.values[1]",
        ),
        (
            "omega_rel: [4.1887902047863905, 0.0]",
            "omega_rel_table: {t: [0, 0], values: [[1, 0], [1, 0]]}",
            "omega_rel_table.t: times must be strictly increasing",
        ),
        (
            "duration: 1.0\n",
            "duration: 1.0\nomega_rel_table: {t: [0, 1], values: [[1, 0], [1, 0]]}\n",
            "not both",
        ),
        # Drake's SimulatorConfig fields are checked too
        (
            "duration: 1.0\n",
            "duration: 1.0\nsimulator: {acuracy: 1.0}\n",
            "simulator.acuracy: unknown field",
        ),
    ],
)
def test_bad_input_names_the_field(old, new, expected):
    assert old in EQUATOR_YAML
    with pytest.raises(ScenarioError) as info:
        LoadScenario(data=EQUATOR_YAML.replace(old, new))
    message = str(info.value)
    assert expected in message
    assert "line" in message and "\n" not in message


def test_malformed_yaml_reports_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(EQUATOR_YAML.replace("q_start: [", "q_start: [[", 1))
    with pytest.raises(ScenarioError, match=r"malformed YAML .*broken\.yaml, line \d+"):
        LoadScenario(path)


def test_missing_file_and_unknown_builtin():
    with pytest.raises(ScenarioNotFoundError, match="no such scenario file") as info:
        LoadScenario("does/not/exist.yaml")
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, ScenarioError)
    with pytest.raises(ScenarioError, match="sphere_equator_roll"):  # lists the built-ins
        LoadScenario("no_such_builtin")


def test_chart_errors_become_scenario_errors_naming_the_body():
    s = LoadScenario(
        data=EQUATOR_YAML.replace(
            "{shape: sphere, radius: 1.0}", "{shape: ellipsoid, a: 1, b: 2, c: 3}"
        )
    )
    with pytest.raises(ScenarioError, match=r"^pair\.object: "):
        s.make_pair()


def test_no_omega_is_allowed_until_a_command_needs_it():
    s = LoadScenario(data=EQUATOR_YAML.replace("omega_rel: [4.1887902047863905, 0.0]\n", ""))
    assert not s.has_omega()
    with pytest.raises(ScenarioError, match="omega_rel"):
        s.omega_at(0.0)


@pytest.mark.parametrize("shape", sorted(SHAPE_PARAMETERS))
def test_every_shape_builds_its_surface(shape):
    values = {"radius": 2.0, "a": 1.0, "b": 1.0, "c": 1.5, "R": 3.0, "r": 1.0}
    spec = SurfaceSpec(shape=shape, **{k: values[k] for k in SHAPE_PARAMETERS[shape]})
    surface = spec.make_surface()
    u = 0.5 * sum(x for x in surface.u_range if math.isfinite(x)) or 0.3
    p = np.asarray(surface.position(u, 0.2), dtype=float)
    assert p.shape == (3,) and np.all(np.isfinite(p))


def test_shape_options_inward_and_rotation():
    text = EQUATOR_YAML.replace(
        "hand: {shape: sphere, radius: 3.0}",
        "hand: {shape: sphere, radius: 3.0, inward: true,"
        " rotation_rpy: [0.0, 1.5707963267948966, 0.0]}",
    )
    s = LoadScenario(data=text)
    assert s.pair.hand.inward and s.pair.hand.rotation_rpy == [0.0, PI / 2, 0.0]
    hand = s.pair.hand.make_surface()
    assert hand.inward
    # The rotated chart's pole (u = 0 would be +z) now points along +x.
    p = np.asarray(hand.position(1e-9, 0.0), dtype=float)
    np.testing.assert_allclose(np.abs(p), [3.0, 0.0, 0.0], atol=1e-6)
    assert "inward: true" in DumpScenario(s)


def test_dump_writes_a_file_that_loads(tmp_path):
    s = LoadScenario("ball_on_torus")
    path = tmp_path / "scenario.yaml"
    DumpScenario(s, path)
    again = LoadScenario(path)
    assert again.name == "ball_on_torus"
    assert again.omega_rel_table.values == s.omega_rel_table.values
    assert Path(path).read_text() == DumpScenario(again)


# ---- dynamic scenarios (object_inertia, Ch. 5.5-5.6) -----------------------------------------

DYNAMIC_YAML = """\
name: ball_plate
pair:
  object: {shape: sphere, radius: 2.0}
  hand: {shape: plane}
  friction_model: rolling
object_inertia:
  mass: 1.0
  inertia: [1.6, 1.6, 1.6]
friction: {mu_s: 0.8, mu_spin: 0.1}
initial:
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
  V_sh: [0.0, 0.0, 7.0, 0.0, 0.0, 0.0]
  omega_rel: [1.0, 0.0, -7.0]
duration: 0.5
"""


@pytest.mark.parametrize("name", DYNAMIC_BUILTINS)
def test_every_dynamic_builtin_loads_builds_its_model_and_round_trips(name):
    scenario = LoadScenario(name)
    assert scenario.name == name and scenario.is_dynamic
    assert scenario.description.strip() and "\n" not in scenario.description
    model = scenario.make_dynamics()
    # dynamics_backend auto: the compiled model where a C compiler is present.
    assert isinstance(getattr(model, "model", model), RollingDynamics)
    s0 = scenario.initial_state(model)
    assert s0.shape == (22,)
    model.check_consistent(s0)
    np.testing.assert_allclose(s0[6:11], scenario.q_start)  # q_start is filled from initial.q
    assert model.friction_margins(s0, scenario.hand_acceleration_at(0.0)).normal_force > 0
    text = DumpScenario(scenario)
    assert DumpScenario(LoadScenario(data=text)) == text


def test_dynamic_builtins_are_the_thesis_examples():
    plate = LoadScenario("ball_on_rotating_plate")
    assert (plate.pair.object.radius, plate.pair.hand.shape) == (2.0, "plane")
    assert plate.object_inertia.mass == 1.0
    np.testing.assert_allclose(plate.object_inertia.inertia_matrix(), 1.6 * np.eye(3))
    s0 = plate.initial_state()
    # Eq 5.31 from omega_rel0 = (1, 0, -7): q'0 = (0, 1, 0, -2, +7) (CONVENTIONS erratum 8).
    np.testing.assert_allclose(s0[17:22], [0, 1, 0, -2, 7], atol=1e-12)
    np.testing.assert_allclose(s0[11:17], [0, 0, 7, 0, 0, 0])
    tilted = LoadScenario("ball_on_tilted_rotating_plate")
    np.testing.assert_allclose(tilted.initial_state()[0:3], [0.1, 0, 0])
    assert tilted.hand_acceleration is None
    np.testing.assert_allclose(tilted.hand_acceleration_at(1.0), np.zeros(6))
    dish = LoadScenario("ellipsoid_in_dish")
    a, b, c = 1.0, 1.0, 1.5
    J = np.diag([b**2 + c**2, a**2 + c**2, a**2 + b**2]) / 5
    np.testing.assert_allclose(dish.object_inertia.inertia_matrix(), J)
    assert dish.pair.hand.inward and dish.pair.hand.rotation_rpy == [0.0, PI / 2, 0.0]
    assert (dish.duration, dish.pair.friction_model) == (10.0, "rolling")
    s0 = dish.initial_state()
    np.testing.assert_allclose(s0[6:11], [PI / 2, 0, PI / 2, 0, 0])
    np.testing.assert_allclose(s0[11:17], np.zeros(6))


def test_dish_also_loads_with_pure_rolling():
    text = LoadScenario("ellipsoid_in_dish")
    text.pair.friction_model = "pure_rolling"
    s = LoadScenario(data=DumpScenario(text))
    model = s.make_dynamics()
    assert model.friction_model == "pure_rolling"
    model.check_consistent(s.initial_state(model))


def test_inertia_forms_principal_row_major_and_nested_agree():
    principal = LoadScenario(
        data=DYNAMIC_YAML.replace("[1.6, 1.6, 1.6]", "[1.0, 2.0, 3.0]")
    ).object_inertia.inertia_matrix()
    flat = LoadScenario(data=DYNAMIC_YAML.replace("[1.6, 1.6, 1.6]", "[1, 0, 0, 0, 2, 0, 0, 0, 3]"))
    nested_block = DYNAMIC_YAML.replace(
        "  inertia: [1.6, 1.6, 1.6]\n",
        "  inertia:\n    - [1, 0, 0]\n    - [0, 2, 0]\n    - [0, 0, 3]\n",
    )
    nested = LoadScenario(data=nested_block)
    for s in (flat, nested):
        np.testing.assert_allclose(s.object_inertia.inertia_matrix(), principal)
    assert nested.object_inertia.inertia == [1.0, 0, 0, 0, 2.0, 0, 0, 0, 3.0]
    assert nested.friction.mu_s == 0.8  # the fields after the rewritten matrix are kept
    # A full (non-diagonal) matrix reaches the model unchanged and round-trips as 9 values.
    full = LoadScenario(
        data=DYNAMIC_YAML.replace("[1.6, 1.6, 1.6]", "[[1.6, 0.1, 0], [0.1, 1.6, 0], [0, 0, 1.6]]")
    )
    np.testing.assert_allclose(full.make_dynamics().inertia[0, 1], 0.1)
    text = DumpScenario(full)
    assert DumpScenario(LoadScenario(data=text)) == text


def test_dynamic_defaults_and_q_start_instead_of_initial_q():
    text = DYNAMIC_YAML.replace("friction: {mu_s: 0.8, mu_spin: 0.1}\n", "").replace(
        "  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]\n", ""
    )
    s = LoadScenario(data=text + "q_start: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]\n")
    np.testing.assert_allclose(s.gravity_vector(), [0, 0, -9.81])
    assert (s.friction_spec().mu_s, s.friction_spec().mu_spin) == (1.0, 1.0)
    assert s.initial.q == s.q_start
    np.testing.assert_allclose(s.hand_acceleration_at(0.3), np.zeros(6))
    model = s.make_dynamics()
    assert model.mu_s == 1.0 and model.gravity[2] == -9.81
    # No `initial` at all: the hand at rest, q from q_start, omega_rel zero.
    bare = LoadScenario(
        data="pair: {object: {shape: sphere, radius: 1}, hand: {shape: plane}}\n"
        "object_inertia: {mass: 2, inertia: [0.8, 0.8, 0.8]}\n"
        "q_start: [1.5707963267948966, 0, 0, 0, 0]\n"
    )
    s0 = bare.initial_state()
    np.testing.assert_allclose(s0[11:], np.zeros(11))


def test_hand_acceleration_constant_and_table():
    s = LoadScenario(data=DYNAMIC_YAML + "hand_acceleration: {constant: [0, 0, 0, 0, 0, -2]}\n")
    np.testing.assert_allclose(s.hand_acceleration_at(5.0), [0, 0, 0, 0, 0, -2])
    s = LoadScenario(
        data=DYNAMIC_YAML + "hand_acceleration:\n  t: [0.0, 1.0]\n"
        "  values: [[0, 0, 0, 0, 0, 0], [0, 0, 1, 0, 0, -12]]\n"
    )
    np.testing.assert_allclose(s.hand_acceleration_at(0.5), [0, 0, 0.5, 0, 0, -6])
    np.testing.assert_allclose(s.hand_acceleration_at(3.0), [0, 0, 1, 0, 0, -12])


@pytest.mark.parametrize(
    "old, new, expected",
    [
        ("mass: 1.0", "mass: -1.0", "object_inertia.mass: must be positive"),
        ("mass: 1.0", "mass: heavy", "object_inertia.mass: expected a number"),
        (
            "[1.6, 1.6, 1.6]",
            "[1.6, -1.6, 1.6]",
            "object_inertia.inertia: must be positive definite",
        ),
        (
            "[1.6, 1.6, 1.6]",
            "[[1, 2, 0], [2, 1, 0], [0, 0, 1]]",
            "object_inertia.inertia: must be positive definite",
        ),
        (
            "[1.6, 1.6, 1.6]",
            "[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]",
            "object_inertia.inertia: the matrix must be symmetric",
        ),
        ("[1.6, 1.6, 1.6]", "[1.6, 1.6]", "object_inertia.inertia: expected 3 or 9 values"),
        ("[1.6, 1.6, 1.6]", "[[1, 0, 0], [0, 1, 0]]", "object_inertia.inertia: a nested matrix"),
        ("[1.6, 1.6, 1.6]", "[[1, 0, 0], [0, 1, 0], [0, x, 1]]", "object_inertia.inertia[2][1]"),
        ("  inertia: [1.6, 1.6, 1.6]\n", "", "object_inertia.inertia: missing required field"),
        ("  mass: 1.0\n", "  mass: 1.0\n  density: 3\n", "object_inertia.density: unknown field"),
        ("friction_model: rolling", "friction_model: sticky", "pair.friction_model: unknown"),
        ("mu_s: 0.8", "mu_s: -0.8", "friction.mu_s: must be >= 0"),
        ("mu_spin: 0.1}", "mu_spin: 0.1, mu_k: 1}", "friction.mu_k: unknown field"),
        ("duration: 0.5\n", "duration: 0.5\ngravity: [0, -9.81]\n", "gravity: expected 3 values"),
        ("omega_rel: [1.0, 0.0, -7.0]", "omega_rel: [1.0, 0.0]", "initial.omega_rel: expected 3"),
        ("V_sh: [0.0, 0.0, 7.0, 0.0, 0.0, 0.0]", "V_sh: [0, 0, 7]", "initial.V_sh: expected 6"),
        ("  q: [1.5707963267948966, 0.0,", "  q: [1.57, 0.0, 0.0,", "initial.q: expected 5"),
        ("  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]\n", "", "initial.q: missing"),
        ("  V_sh:", "  Phi_sh: [0, 1.5707963267948966, 0]\n  V_sh:", "initial.Phi_sh: pitch"),
        ("  V_sh:", "  omega: [1, 2, 3]\n  V_sh:", "initial.omega: unknown field"),
        (
            "duration: 0.5\n",
            "duration: 0.5\nq_start: [1.0, 0.0, 0.0, 0.0, 0.0]\n",
            "initial.q: differs from q_start",
        ),
        (
            "duration: 0.5\n",
            "duration: 0.5\nhand_acceleration: {constant: [0, 0, 0]}\n",
            "hand_acceleration.constant: expected 6 values",
        ),
        (
            "duration: 0.5\n",
            "duration: 0.5\nhand_acceleration: {t: [0, 0], values: [[0, 0, 0, 0, 0, 0], "
            "[0, 0, 0, 0, 0, 0]]}\n",
            "hand_acceleration.t: times must be strictly increasing",
        ),
        (
            "duration: 0.5\n",
            "duration: 0.5\nhand_acceleration: {t: [0, 1], values: [[0, 0, 0, 0, 0, 0]]}\n",
            "hand_acceleration.values: 1 rows for 2 times",
        ),
        (
            "duration: 0.5\n",
            "duration: 0.5\nhand_acceleration: {t: [0, 1]}\n",
            "hand_acceleration.values: missing",
        ),
        (
            "duration: 0.5\n",
            "duration: 0.5\nhand_acceleration: {constant: [0, 0, 0, 0, 0, 0], t: [0, 1], "
            "values: [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]}\n",
            "not both",
        ),
        ("duration: 0.5\n", "duration: 0.5\ndynamics_backend: cuda\n", "dynamics_backend: unknown"),
        (
            "object_inertia:\n  mass: 1.0\n  inertia: [1.6, 1.6, 1.6]\n",
            "",
            "friction: only for dynamic scenarios; add object_inertia",
        ),
    ],
)
def test_dynamic_bad_input_names_the_field(old, new, expected):
    assert old in DYNAMIC_YAML
    with pytest.raises(ScenarioError) as info:
        LoadScenario(data=DYNAMIC_YAML.replace(old, new))
    message = str(info.value)
    assert expected in message
    assert "line" in message and "\n" not in message


def test_pure_rolling_with_spin_is_an_inconsistent_initial_state():
    text = DYNAMIC_YAML.replace("friction_model: rolling", "friction_model: pure_rolling")
    with pytest.raises(InconsistentStateError) as info:
        LoadScenario(data=text)
    assert isinstance(info.value, ScenarioError)
    assert "initial.omega_rel: pure_rolling needs w_z = 0" in str(info.value)
    assert "line 13" in str(info.value)
    # Two values (wx, wy) or w_z = 0 are consistent.
    for omega in ("[1.0, 0.0]", "[1.0, 0.0, 0.0]"):
        s = LoadScenario(data=text.replace("[1.0, 0.0, -7.0]", omega))
        s.make_dynamics().check_consistent(s.initial_state())


def test_initial_q_outside_the_chart_names_the_field():
    s = LoadScenario(data=DYNAMIC_YAML.replace("[1.5707963267948966, 0.0, 0.0,", "[0.0, 0.0, 0.0,"))
    with pytest.raises(ScenarioError, match=r"^initial\.q: "):
        s.initial_state()


def test_dynamic_scenario_plans_with_dynamic_planner_not_planner():
    with pytest.raises(ScenarioError, match="planner: only for kinematic scenarios"):
        LoadScenario(data=DYNAMIC_YAML + "planner: {segments: 10}\n")
    # A dynamic scenario has no default perturbation; it takes one per planning state.
    s = LoadScenario("ball_on_plate_reorient")
    assert s.state_and_input_sizes() == (16, 2)
    with pytest.raises(ScenarioError, match="perturbation: a dynamic scenario needs one"):
        s.perturbation_vector()
    with pytest.raises(ScenarioError, match=r"perturbation: needs one value per state \(22\)"):
        LoadScenario(data=DYNAMIC_YAML + "perturbation: [0.1, 0, 0, 0, 0]\n")


def test_kinematic_scenario_has_no_dynamics():
    s = LoadScenario("sphere_on_plane")
    assert s.object_inertia is None
    with pytest.raises(ScenarioError, match="object_inertia: .* is kinematic"):
        s.make_dynamics()
