"""The `rolling-drake` command, run in-process: outputs, physics of the Fig 3.3 roll, bad input."""

import json
import math
import os

import numpy as np
import pytest

from rolling_drake.cli import main
from rolling_drake.scenarios import LoadScenario

PI = math.pi
# Fig 3.3: rho_o = 1, rho_h = 3, w = 4 pi / 3.
V_O_RATE = 3.0 * (4 * PI / 3) / (1.0 + 3.0)  # = pi
V_H_RATE = -1.0 * (4 * PI / 3) / (1.0 + 3.0)  # = -pi / 3


def _result(out):
    result = json.loads((out / "result.json").read_text())
    for name in result["artifacts"]:
        assert (out / name).is_file(), name
    assert sorted(p.name for p in out.iterdir()) == sorted(result["artifacts"])
    return result


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_help_lists_the_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("demo", "simulate", "plan", "stabilize", "kinematics", "scenarios"):
        assert command in out


def test_simulate_equator_roll_rolls_at_the_thesis_rates(tmp_path):
    out = tmp_path / "sim"
    assert (
        main(["simulate", "sphere_equator_roll", "--no-animation", "--output-dir", str(out)]) == 0
    )
    result = _result(out)
    assert result["scenario"] == "sphere_equator_roll"
    assert result["duration"] == pytest.approx(1.0)
    assert result["max_rolling_constraint_residual"] < 1e-10
    assert result["wall_time_s"] > 0
    np.testing.assert_allclose(result["q_final"], [PI / 2, PI, PI / 2, -PI / 3, 0.0], atol=1e-8)

    data = np.load(out / "trajectory.npz")
    t, q, omega = data["t"], data["q"], data["omega"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0) and np.all(np.diff(t) > 0)
    assert q.shape == (t.size, 5) and omega.shape == (t.size, 2)
    np.testing.assert_allclose(omega, np.tile([4 * PI / 3, 0.0], (t.size, 1)))
    # v_o and v_h change at constant rates; u_o, u_h stay on the equators; psi stays 0.
    np.testing.assert_allclose(q[:, 1], V_O_RATE * t, atol=1e-8)
    np.testing.assert_allclose(q[:, 3], V_H_RATE * t, atol=1e-8)
    np.testing.assert_allclose(q[:, [0, 2]], PI / 2, atol=1e-9)
    np.testing.assert_allclose(q[:, 4], 0.0, atol=1e-9)
    # The logged scenario reloads to the same scenario.
    logged = LoadScenario(out / "scenario.yaml")
    assert logged.name == "sphere_equator_roll" and logged.omega_rel == [4 * PI / 3, 0.0]


def test_simulate_duration_override_and_default_output_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "sphere_equator_roll", "--duration", "0.5", "--no-animation"]) == 0
    out = tmp_path / "rolling_drake_out" / "simulate-sphere_equator_roll"
    result = _result(out)
    assert result["duration"] == pytest.approx(0.5)
    assert result["q_final"][1] == pytest.approx(PI / 2, abs=1e-8)
    assert result["q_final"][3] == pytest.approx(-PI / 6, abs=1e-8)


def test_simulate_sphere_on_plane_contact_moves_at_radius_times_omega(tmp_path):
    # Rolling model with spin: on a plane the contact point moves at rho |(w_x, w_y)|
    # whatever w_z is, along a straight line ({c_h} does not turn on a plane).
    out = tmp_path / "plane"
    assert main(["simulate", "sphere_on_plane", "--no-animation", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["friction_model"] == "rolling"
    data = np.load(out / "trajectory.npz")
    t, q = data["t"], data["q"]
    assert data["omega"].shape[1] == 3
    speed = np.hypot(*np.gradient(q[:, 2:4], t, axis=0).T)
    np.testing.assert_allclose(speed, 1.0 * math.hypot(1.0, 0.5), rtol=1e-6)
    assert result["max_rolling_constraint_residual"] < 1e-10


def test_simulate_tabulated_omega_follows_the_table(tmp_path):
    out = tmp_path / "torus"
    assert main(["simulate", "ball_on_torus", "--no-animation", "--output-dir", str(out)]) == 0
    scenario = LoadScenario("ball_on_torus")
    data = np.load(out / "trajectory.npz")
    expected = np.array([scenario.omega_at(ti) for ti in data["t"]])
    np.testing.assert_allclose(data["omega"], expected, atol=1e-12)
    assert _result(out)["max_rolling_constraint_residual"] < 1e-10


def test_simulate_a_scenario_file(tmp_path):
    path = tmp_path / "slow_roll.yaml"
    text = (
        "pair:\n  object: {shape: sphere, radius: 1.0}\n  hand: {shape: plane}\n"
        "q_start: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]\nduration: 0.5\n"
        "omega_rel: [2.0, 0.0]\n"
    )
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["scenario"] == "slow_roll"
    # Rolling about the contact frame's x axis moves the contact along the plane at rho w.
    travelled = np.hypot(result["q_final"][2], result["q_final"][3])
    assert travelled == pytest.approx(1.0 * 2.0 * 0.5, rel=1e-8)


def test_kinematics_prints_qdot_and_qddot(capsys):
    assert main(["kinematics", "sphere_equator_roll"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["scenario"] == "sphere_equator_roll"
    np.testing.assert_allclose(result["q"], [PI / 2, 0, PI / 2, 0, 0])
    np.testing.assert_allclose(result["qdot"], [0.0, V_O_RATE, 0.0, V_H_RATE, 0.0], atol=1e-12)
    # Constant-rate equator roll: no acceleration of the contact coordinates.
    np.testing.assert_allclose(result["qddot"], 0.0, atol=1e-12)
    assert result["alpha_rel"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", ["ellipsoid_on_ellipsoid", "sphere_on_plane", "ball_on_torus"])
def test_kinematics_of_other_builtins_is_finite(name, capsys):
    assert main(["kinematics", name]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["qdot"]) == 5 and len(result["qddot"]) == 5
    assert np.all(np.isfinite(result["qdot"] + result["qddot"]))
    np.testing.assert_allclose(result["rolling_constraint_residual"], 0.0, atol=1e-12)


def test_unknown_scenario_is_a_one_line_error(capsys):
    assert main(["simulate", "no_such_scenario"]) == 2
    line = _one_line_error(capsys)
    assert "no_such_scenario" in line and "built-ins" in line


def test_bad_scenario_file_names_the_field(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "pair:\n  object: {shape: sphere, radius: 1, a: 2}\n  hand: {shape: plane}\n"
        "q_start: [1.57, 0, 0, 0, 0]\nomega_rel: [1, 0]\n"
    )
    assert main(["kinematics", str(path)]) == 2
    line = _one_line_error(capsys)
    assert "pair.object.a" in line and "bad.yaml" in line


def test_malformed_yaml_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "broken.yaml"
    path.write_text("pair: [\nq_start: 3\n")
    assert main(["simulate", str(path), "--no-animation"]) == 2
    assert "line" in _one_line_error(capsys)


def test_chart_error_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "skew.yaml"
    path.write_text(
        "pair:\n  object: {shape: ellipsoid, a: 1, b: 2, c: 3}\n  hand: {shape: plane}\n"
        "q_start: [1.57, 0, 0, 0, 0]\nomega_rel: [1, 0]\n"
    )
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(tmp_path / "o")]) == 2
    assert "pair.object" in _one_line_error(capsys)


def test_simulate_without_omega_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "no_omega.yaml"
    path.write_text(
        "pair:\n  object: {shape: sphere, radius: 1}\n  hand: {shape: plane}\n"
        "q_start: [1.57, 0, 0, 0, 0]\n"
    )
    assert main(["simulate", str(path), "--output-dir", str(tmp_path / "o")]) == 2
    assert "omega_rel" in _one_line_error(capsys)


@pytest.mark.parametrize(
    "argv",
    [
        ["frobnicate"],
        ["simulate"],
        ["simulate", "sphere_equator_roll", "--duration", "fast"],
        ["simulate", "sphere_equator_roll", "--duration", "-1"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    _one_line_error(capsys)


def test_missing_animation_is_recorded_not_fatal(tmp_path, monkeypatch):
    # Drake refuses to start Meshcat under DRAKE_ALLOW_NETWORK=none: the run still succeeds.
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    out = tmp_path / "no_meshcat"
    assert main(["simulate", "sphere_equator_roll", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["animation"]["written"] is False
    assert "DRAKE_ALLOW_NETWORK" in result["animation"]["reason"]
    assert "animation.html" not in result["artifacts"]


@pytest.mark.meshcat
def test_simulate_writes_the_meshcat_animation(tmp_path):
    if "meshcat" not in os.environ.get("DRAKE_ALLOW_NETWORK", "meshcat").split(":"):
        pytest.skip("Meshcat is disabled: run with DRAKE_ALLOW_NETWORK=meshcat (as CI does)")
    out = tmp_path / "anim"
    assert main(["simulate", "sphere_equator_roll", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["animation"] == {"written": True, "file": "animation.html"}
    html = (out / "animation.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:1000].lower()


# ---- dynamic scenarios ---------------------------------------------------------------------

FALLING_PLATE = """\
name: falling_plate
description: "The plate accelerates downward harder than gravity: the ball leaves it."
pair: {object: {shape: sphere, radius: 1.0}, hand: {shape: plane}, friction_model: rolling}
object_inertia: {mass: 1.0, inertia: [0.4, 0.4, 0.4]}
initial: {q: [1.5707963267948966, 0, 0, 0, 0], omega_rel: [1, 0, 0]}
hand_acceleration: {t: [0, 1], values: [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -12]]}
duration: 1.0
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-8}
"""


def test_simulate_dynamic_ball_on_rotating_plate_writes_the_artifacts(tmp_path, capsys):
    out = tmp_path / "plate"
    argv = ["simulate", "ball_on_rotating_plate", "--duration", "0.5", "--no-animation"]
    assert main([*argv, "--output-dir", str(out)]) == 0
    assert "reached t = 0.5 s" in capsys.readouterr().out
    result = _result(out)
    assert sorted(result["artifacts"]) == sorted(
        ["scenario.yaml", "trajectory.npz", "trajectory.png", "result.json"]
    )
    assert result["kind"] == "dynamic" and result["events"] == []
    assert result["duration"] == 0.5 and result["simulated_duration"] == pytest.approx(0.5)
    assert result["max_constraint_residual"] < 1e-7
    assert result["energy_conserved_expected"] is False  # the spinning plate does work
    assert result["animation"]["written"] is False
    assert (
        set(result["final_state"]) == set(result["state_names"])
        and len(result["state_names"]) == 22
    )
    data = np.load(out / "trajectory.npz")
    n = data["t"].size
    assert data["s"].shape == (n, 22) and data["contact_point_space"].shape == (n, 3)
    assert data["contact_wrench"].shape == (n, 6)
    assert list(data["state_names"]) == result["state_names"]
    assert data["t"][-1] == pytest.approx(0.5)
    # Sec 5.6.3: the contact point lies on the circle of radius 1 m about (1, 0).
    p = data["contact_point_space"]
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1.0, p[:, 1]), 1.0, atol=1e-5)
    np.testing.assert_allclose(data["contact_wrench"][:, 5], 9.81, atol=1e-6)
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The dumped scenario loads back to the same scenario.
    again = LoadScenario(out / "scenario.yaml")
    assert again.is_dynamic and again.initial.V_sh == [0.0, 0.0, 7.0, 0.0, 0.0, 0.0]


def test_simulate_plate_falling_faster_than_gravity_reports_the_event(tmp_path, capsys):
    path = tmp_path / "falling_plate.yaml"
    path.write_text(FALLING_PLATE)
    out = tmp_path / "fall"
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(out)]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    result = _result(out)
    assert result["stopped_early"] is True
    event = result["events"][0]
    assert event["event"] in ("contact_lost", "friction_cone_exceeded")
    assert event["time"] == pytest.approx(9.81 / 12.0, abs=1e-6)
    assert "contact_lost" in event["message"]
    assert result["simulated_duration"] == pytest.approx(event["time"])
    assert result["final_contact_wrench"][5] == pytest.approx(0.0, abs=1e-6)
    assert "stopped at t = 0.8175 s (contact_lost" in captured.out


def test_simulate_ellipsoid_in_dish_reports_energy_conservation(tmp_path):
    out = tmp_path / "dish"
    argv = ["simulate", "ellipsoid_in_dish", "--duration", "0.5", "--no-animation"]
    assert main([*argv, "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["energy_conserved_expected"] is True
    assert result["energy_drift"] < 1e-7
    assert result["real_time_factor"] > 0 and result["wall_time_s"] > 0


PURE_ROLLING = ("friction_model: rolling", "friction_model: pure_rolling")


@pytest.mark.parametrize(
    "replacements, field",
    [
        ([("mass: 1.0", "mass: -1.0")], "object_inertia.mass"),
        ([("[0.4, 0.4, 0.4]", "[0.4, 0.4, -0.4]")], "object_inertia.inertia"),
        ([("friction_model: rolling", "friction_model: skidding")], "pair.friction_model"),
        # Pure rolling forbids spin (Eq 5.33); the rolling model accepts any w_z.
        ([PURE_ROLLING, ("omega_rel: [1, 0, 0]", "omega_rel: [1, 0, 5]")], "initial.omega_rel"),
        ([("q: [1.5707963267948966, 0, 0, 0, 0]", "q: [0, 0, 0, 0, 0]")], "initial.q"),
    ],
)
def test_bad_dynamic_scenario_is_a_one_line_error(tmp_path, capsys, replacements, field):
    text = FALLING_PLATE
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert main(["simulate", str(path), "--output-dir", str(tmp_path / "o")]) == 2
    assert field in _one_line_error(capsys)


def test_kinematics_of_a_dynamic_scenario_uses_its_initial_omega(capsys):
    assert main(["kinematics", "ball_on_rotating_plate"]) == 0
    result = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(result["qdot"], [0, 1, 0, -2, 7], atol=1e-12)


@pytest.mark.meshcat
def test_simulate_dynamic_writes_the_meshcat_animation(tmp_path):
    if "meshcat" not in os.environ.get("DRAKE_ALLOW_NETWORK", "meshcat").split(":"):
        pytest.skip("Meshcat is disabled: run with DRAKE_ALLOW_NETWORK=meshcat (as CI does)")
    out = tmp_path / "anim"
    assert (
        main(["simulate", "ball_on_rotating_plate", "--duration", "0.3", "--output-dir", str(out)])
        == 0
    )
    result = _result(out)
    assert result["animation"] == {"written": True, "file": "animation.html"}
    html = (out / "animation.html").read_text()
    assert "<html" in html[:2000].lower() and len(html) > 100_000
