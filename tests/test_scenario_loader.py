"""The scenario loader's guards: every input that is wrong on its face is one ScenarioError
line naming the field (or the file) before any work; nothing hangs or gives a traceback."""

import math
import os
import time

import numpy as np
import pytest

from rolling_drake.errors import OutOfChartError, ScenarioError, SingularPointError
from rolling_drake.scenarios import DumpScenario, LoadScenario
from rolling_drake.scenarios.builders import state_and_input_sizes
from rolling_drake.scenarios.loader import MAX_DEPTH, MAX_NODES
from rolling_drake.scenarios.validation import INTEGRATION_SCHEMES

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
DYNAMIC_YAML = """\
name: ball_plate
pair:
  object: {shape: sphere, radius: 2.0}
  hand: {shape: plane}
  friction_model: rolling
object_inertia:
  mass: 1.0
  inertia: [1.6, 1.6, 1.6]
initial:
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
  omega_rel: [1.0, 0.0, -7.0]
duration: 0.5
"""


def one_line_error(text: str) -> str:
    with pytest.raises(ScenarioError) as info:
        LoadScenario(data=text)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    "simulator, expected",
    [
        ("{integration_scheme: rk45}", "simulator.integration_scheme: unknown scheme 'rk45'"),
        ("{integration_scheme: cenic}", "simulator.integration_scheme: unknown scheme 'cenic'"),
        ("{accuracy: 0.0}", "simulator.accuracy: must be positive and finite, got 0.0"),
        ("{accuracy: -1.0e-8}", "simulator.accuracy: must be positive and finite"),
        ("{accuracy: .nan}", "simulator.accuracy: must be positive and finite, got nan"),
        ("{start_time: .nan}", "simulator.start_time: must be finite, got nan"),
        ("{start_time: .inf}", "simulator.start_time: must be finite, got inf"),
        ("{max_step_size: 0.0}", "simulator.max_step_size: must be positive and finite"),
        ("{max_step_size: -0.1}", "simulator.max_step_size: must be positive and finite"),
        ("{target_realtime_rate: -1.0}", "simulator.target_realtime_rate: must be non-negative"),
    ],
)
def test_bad_simulator_config_is_rejected_at_load(simulator, expected):
    text = EQUATOR_YAML + f"simulator: {simulator}\n"
    message = one_line_error(text)
    assert message.startswith(expected)
    assert message.endswith("(<data>, line 9)")


def test_every_accepted_integration_scheme_applies_and_simulates():
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.primitives import Integrator

    assert "runge_kutta5" in INTEGRATION_SCHEMES and "cenic" not in INTEGRATION_SCHEMES
    for scheme in INTEGRATION_SCHEMES:
        s = LoadScenario(data=EQUATOR_YAML + f"simulator: {{integration_scheme: {scheme}}}\n")
        integrator = Integrator(1)
        simulator = Simulator(integrator)
        ApplySimulatorConfig(s.simulator, simulator)
        integrator.get_input_port().FixValue(simulator.get_mutable_context(), [2.0])
        simulator.AdvanceTo(0.25)
        x = simulator.get_context().get_continuous_state_vector()[0]
        assert x == pytest.approx(0.5, rel=1e-9), scheme  # x' = 2 from x(0) = 0


@pytest.mark.parametrize(
    "text, expected",
    [
        (EQUATOR_YAML + "duration: 2.0\n", "duration: duplicate key (first given on line 7"),
        (
            EQUATOR_YAML.replace("radius: 1.0}", "radius: 1.0, radius: 2.0}"),
            "pair.object.radius: duplicate key (first given on line 3",
        ),
        (EQUATOR_YAML + "simulator: {accuracy: 1.0e-6, accuracy: 1.0e-9}\n", "simulator.accuracy"),
        (EQUATOR_YAML + "1: 2\n", "scenario: a mapping key must be a field name, got '1'"),
        (EQUATOR_YAML + "? [a, b]\n: 3\n", "a mapping key must be a field name"),
    ],
)
def test_duplicate_and_non_name_keys_are_rejected(text, expected):
    message = one_line_error(text)
    assert expected in message and "line" in message


@pytest.mark.parametrize(
    "inertia, ok",
    [
        ("[1.0, 1.0, 2.0]", True),  # a flat disk: I1 + I2 = I3 exactly
        ("[0.25, 0.25, 0.5]", True),
        ("[1.0, 2.0, 2.5]", True),
        ("[1.0, 1.0, 2.1]", False),  # I1 + I2 < I3: no rigid body
        ("[0.1, 3.0, 1.0]", False),  # order does not matter: 0.1 + 1.0 < 3.0
        ("[[1, 0, 0], [0, 1, 0], [0, 0, 2.5]]", False),
    ],
)
def test_principal_moments_obey_the_triangle_inequality(inertia, ok):
    text = DYNAMIC_YAML.replace("[1.6, 1.6, 1.6]", inertia)
    if ok:
        assert LoadScenario(data=text).object_inertia.inertia_matrix().trace() > 0
        return
    message = one_line_error(text)
    assert "object_inertia.inertia: principal moments" in message
    assert "triangle inequality I1 + I2 >= I3" in message and "line 8" in message


def test_flat_disk_inertia_from_its_formula_is_accepted():
    # A uniform disk m = 2, r = 0.3: I_x = I_y = m r^2 / 4, I_z = m r^2 / 2 (rounding included).
    m, r = 2.0, 0.3
    values = [m * r * r / 4, m * r * r / 4, m * r * r / 2]
    text = DYNAMIC_YAML.replace("[1.6, 1.6, 1.6]", str(values))
    J = LoadScenario(data=text).object_inertia.inertia_matrix()
    assert J[0, 0] + J[1, 1] == pytest.approx(J[2, 2], rel=1e-15)


def test_alias_bomb_is_rejected_quickly():
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 10):  # 10^10 nodes once expanded
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    text = EQUATOR_YAML + "\n".join(lines) + "\n"
    start = time.perf_counter()
    message = one_line_error(text)
    assert time.perf_counter() - start < 2.0
    assert f"more than {MAX_NODES} YAML nodes once aliases are expanded" in message
    # A few modest aliases are fine (Drake's templates use them): private `_` keys are dropped.
    text = "_radius: &r 1.0\n" + EQUATOR_YAML.replace("radius: 1.0}", "radius: *r}")
    assert LoadScenario(data=text).pair.object.radius == 1.0


@pytest.mark.parametrize("opening, closing", [("[", "]"), ("{a: ", "}")])
def test_deep_nesting_is_rejected_without_recursion_error(opening, closing):
    depth = 100_000
    text = EQUATOR_YAML + "junk: " + opening * depth + "1" + closing * depth + "\n"
    message = one_line_error(text)
    assert f"nested more than {MAX_DEPTH} levels deep" in message and "line 9" in message


def test_nesting_within_the_bound_is_judged_by_the_schema():
    text = EQUATOR_YAML + "junk: " + "[" * 10 + "1" + "]" * 10 + "\n"
    assert one_line_error(text).startswith("junk: unknown field")


def test_non_utf8_and_binary_files_are_rejected(tmp_path):
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes(EQUATOR_YAML.replace("custom_roll", "caf\xe9").encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"latin1\.yaml: not UTF-8 text \(byte 0xe9 .*line 1\)"):
        LoadScenario(latin)
    binary = tmp_path / "blob.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ScenarioError, match=r"blob\.yaml: a binary file \(it holds NUL bytes\)"):
        LoadScenario(binary)
    with pytest.raises(ScenarioError, match="not UTF-8 text"):
        LoadScenario(data=b"name: \xff\xfe\n")
    assert LoadScenario(data=EQUATOR_YAML.encode()).name == "custom_roll"
    with pytest.raises(ScenarioError, match="data: expected YAML text"):
        LoadScenario(data=42)


def test_a_directory_fifo_or_device_is_not_a_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"is a directory, not a scenario file"):
        LoadScenario(tmp_path)
    with pytest.raises(ScenarioError, match=r"is a character device, not a scenario file"):
        LoadScenario("/dev/null")
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # nobody writes: opening it would block forever
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=r"pipe\.yaml: is a FIFO \(named pipe\)"):
        LoadScenario(fifo)
    assert time.perf_counter() - start < 1.0


def test_an_empty_file_and_a_non_mapping_are_named(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ScenarioError, match="the scenario file is empty"):
        LoadScenario(empty)
    assert "scenario: expected a mapping of fields, got a list" in one_line_error("[1, 2]\n")
    assert "scenario: expected a mapping of fields" in one_line_error("just text\n")


def test_a_sphere_pole_is_the_charts_singular_point_not_out_of_range():
    at_pole = EQUATOR_YAML.replace("q_start: [1.5707963267948966,", "q_start: [0.0,")
    s = LoadScenario(data=at_pole)
    with pytest.raises(SingularPointError, match=r"u_o = 0 is the chart's singular point \(a pole"):
        s.make_pair().check_state(s.q_start)
    south = EQUATOR_YAML.replace("0.0, 1.5707963267948966, 0.0, 0.0]", f"0.0, {math.pi}, 0.0, 0.0]")
    s = LoadScenario(data=south)
    with pytest.raises(SingularPointError, match=r"u_h = 3.14159 is the chart's singular point"):
        s.make_pair().check_state(s.q_start)
    # Past the pole is out of range, as before.
    s = LoadScenario(data=EQUATOR_YAML.replace("q_start: [1.5707963267948966,", "q_start: [-0.1,"))
    with pytest.raises(OutOfChartError, match="outside the chart's open range"):
        s.make_pair().check_state(s.q_start)
    # A dynamic scenario names the field.
    dyn = LoadScenario(data=DYNAMIC_YAML.replace("q: [1.5707963267948966,", "q: [0.0,"))
    with pytest.raises(ScenarioError, match=r"^initial\.q: .*u_o = 0 is the chart's singular"):
        dyn.initial_state()


@pytest.mark.parametrize(
    "planner, sizes",
    [
        ("{model: ball_on_plate}", (16, 2)),
        ("{model: planar}", (10, 3)),
        ("{controls: rotational}", (22, 3)),
        ("{controls: subset, control_indices: [0, 4]}", (22, 2)),
        ("{}", (22, 6)),
    ],
)
def test_state_and_input_sizes_are_the_models(planner, sizes):
    from rolling_drake.planning.dynamic_planner import planning_model

    s = LoadScenario(data=DYNAMIC_YAML + f"dynamic_planner: {planner}\n")
    assert state_and_input_sizes(s) == s.state_and_input_sizes() == sizes
    view = planning_model(s.make_dynamics(), s.dynamic_planner)
    n = getattr(view, "num_states", None) or len(view.reduce_state(np.zeros(22)))
    assert (n, len(getattr(view, "input_names", ()) or range(6))) == sizes


def test_bad_dynamic_planner_options_name_the_field_and_line():
    message = one_line_error(DYNAMIC_YAML + "dynamic_planner: {controls: subset}\n")
    assert message.startswith("dynamic_planner.control_indices: controls: subset needs")
    assert "line 13" in message
    message = one_line_error(DYNAMIC_YAML + "dynamic_planner: {model: planar, R: [1, 1]}\n")
    assert message.startswith("dynamic_planner.R: needs one weight per control (3), got 2")
    message = one_line_error(DYNAMIC_YAML + "dynamic_planner: {segments: 0}\n")
    assert message.startswith("dynamic_planner.segments: must be a positive integer, got 0")


def test_huge_integers_for_number_fields_are_named():
    message = one_line_error(EQUATOR_YAML.replace("duration: 1.0", "duration: " + "9" * 400))
    assert message.startswith("duration: expected a number")
    nested = DYNAMIC_YAML.replace(
        "[1.6, 1.6, 1.6]", "[[1, 0, 0], [0, 1, 0], [0, 0, 1" + "0" * 400 + "]]"
    )
    message = one_line_error(nested)
    assert message.startswith("object_inertia.inertia[2][2]: expected a number, got 1000")
    assert len(message) < 200  # the junk value is cut short


def test_the_planar_station_scenario_loads_and_its_fields_are_checked():
    from rolling_drake.config.station import StationParams

    scenario = LoadScenario("planar_station")
    assert scenario.is_station and scenario.station == StationParams()  # the YAML = defaults
    text = DumpScenario(scenario)
    assert LoadScenario(data=text).station == scenario.station
    for bad, field in (
        ("  camera: {rate: 0.0}", "station.camera.rate"),
        ("  camera: {drop_rate: 1.5}", "station.camera.drop_rate"),
        ("  initial: {u_h: 0.5}", "station.initial.u_h"),
        ("  arm: {link_masses: [2.0, -1.5, 0.5]}", "station.arm.link_masses"),
        ("  object: {mass: 0.0}", "station.object.mass"),
    ):
        data = text.split("station:")[0] + "station:\n" + bad + "\n"
        with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
            LoadScenario(data=data)
    sphere = text.replace("shape: ellipsoid", "shape: sphere\n    radius: 0.03\n    #")
    with pytest.raises(ScenarioError, match="pair.object"):
        LoadScenario(data=sphere)


HYBRID_SCENARIO = """
name: h
pair: {object: {shape: sphere, radius: 0.1}, hand: {shape: plane}}
object_inertia: {mass: 1.0, inertia: [0.004, 0.004, 0.004]}
initial: {q: [1.5707963267948966, 0, 0, 0, 0]}
"""


def test_hybrid_block_is_read_and_checked():
    s = LoadScenario(data=HYBRID_SCENARIO + "hybrid: {enabled: true, mu_k: 0.3}\n")
    assert s.hybrid.enabled and s.hybrid.mu_k == 0.3 and s.hybrid.restitution == 0.0
    for bad, field in (
        ("{restitution: 1.5}", "hybrid.restitution"),
        ("{mu_k: -1}", "hybrid.mu_k"),
        ("{capture_speed: .nan}", "hybrid.capture_speed"),
        ("{enabled: 1}", "hybrid.enabled"),
        ("{bounce: 1}", "hybrid.bounce"),
    ):
        with pytest.raises(ScenarioError, match=field):
            LoadScenario(data=HYBRID_SCENARIO + f"hybrid: {bad}\n")
