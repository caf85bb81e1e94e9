"""Scenario schema: built-ins load, round-trip through YAML, and every bad input names its field."""

import math
from pathlib import Path

import numpy as np
import pytest

from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import (
    SHAPE_PARAMETERS,
    BuiltinScenarioNames,
    DumpScenario,
    LoadScenario,
    ScenarioNotFoundError,
    SurfaceSpec,
)

BUILTINS = [
    "ball_on_torus",
    "ellipsoid_on_ellipsoid",
    "sphere_equator_roll",
    "sphere_on_plane",
    "sphere_on_sphere",
]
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


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_loads_builds_its_pair_and_round_trips(name):
    scenario = LoadScenario(name)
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
