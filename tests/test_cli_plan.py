"""`rolling-drake plan`, `stabilize` and the demo, run in-process: artifacts, the thesis's
numbers (Sec 3.8.1, Fig 3.9(a)), plan statuses for bad requests, one-line errors."""

import json
import math
import os

import numpy as np
import pytest

from rolling_drake.cli import main

PI = math.pi
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EQUAL_SPHERES_YAML = """\
pair:
  object: {shape: sphere, radius: 1.0}
  hand: {shape: sphere, radius: 1.0}
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
q_goal: [1.0, 0.5, 1.2, 0.3, 0.2]
"""


def _result(out):
    result = json.loads((out / "result.json").read_text())
    for name in result["artifacts"]:
        assert (out / name).is_file(), name
    return result


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _meshcat_allowed() -> bool:
    return "meshcat" in os.environ.get("DRAKE_ALLOW_NETWORK", "meshcat").split(":")


@pytest.fixture(scope="module")
def sphere_plan(tmp_path_factory):
    """`plan sphere_on_sphere` (Sec 3.8.1), once for the module."""
    out = tmp_path_factory.mktemp("plan") / "sphere_on_sphere"
    code = main(["plan", "sphere_on_sphere", "--no-animation", "--output-dir", str(out)])
    return code, out


def test_plan_sphere_on_sphere_converges_and_writes_the_artifacts(sphere_plan):
    code, out = sphere_plan
    assert code == 0
    result = _result(out)
    assert {"result.json", "trajectory.npz", "plan.png", "scenario.yaml"} <= set(
        result["artifacts"]
    )
    assert sorted(p.name for p in out.iterdir()) == sorted(result["artifacts"])
    assert result["command"] == "plan" and result["kind"] == "kinematic"
    assert result["status"] == "converged" and result["success"] is True
    assert result["final_error"] <= 0.01
    assert result["planner"]["segments"] == 25  # Table 3.1, from the scenario
    assert len(result["iterations"]) >= 2
    for record in result["iterations"]:
        assert {"segments", "solver_status", "fine_final_error", "solve_time_s"} <= set(record)
    assert result["animation"] == {"written": False, "reason": "disabled (no_animation)"}
    assert (out / "plan.png").read_bytes()[:8] == PNG_MAGIC
    data = np.load(out / "trajectory.npz")
    t, q, omega = data["t"], data["q"], data["omega"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0)
    assert q.shape == (t.size, 5) and omega.shape == (t.size, 2)
    np.testing.assert_allclose(q[0], result["q_start"], atol=1e-9)
    assert np.abs(omega).max() <= 30.0 + 1e-9  # Table 3.1's control limit


def test_plan_prints_progress_per_idc_iteration(tmp_path, capsys):
    text = tmp_path / "short.yaml"
    text.write_text(
        "pair:\n  object: {shape: sphere, radius: 2.0}\n  hand: {shape: sphere, radius: 10.0}\n"
        "q_start: [1.5707963, 0.7853982, 1.5707963, 0.0, 0.0]\n"
        "q_goal: [1.6, 0.9, 1.5, 0.05, 0.0]\nplanner: {max_iterations: 1, segments: 10}\n"
    )
    code = main(["plan", str(text), "--no-animation", "--output-dir", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert "iDC iteration 1: N =   10" in out and "fine error" in out
    assert code in (0, 1)  # one iteration may or may not meet eta; the status says which
    result = _result(tmp_path / "o")
    assert (code == 0) == (result["status"] == "converged")


def test_stabilize_equator_roll_reproduces_fig_3_9a(tmp_path, capsys):
    out = tmp_path / "equator"
    argv = ["stabilize", "sphere_equator_roll", "--no-animation", "--output-dir", str(out)]
    assert main(argv) == 1  # rank deficient: the closed loop only halves the error
    assert "closed loop" in capsys.readouterr().out
    result = _result(out)
    assert sorted(p.name for p in out.iterdir()) == sorted(result["artifacts"])
    assert {"result.json", "trajectory.npz", "stabilization.png", "scenario.yaml"} <= set(
        result["artifacts"]
    )
    assert result["status"] == "rank_deficient"
    assert "rank 4 of 5" in result["message"]
    assert result["nominal"] == {"source": "omega_rel"}
    assert result["gramian_rank"] == 4  # Eq 3.13: the equator roll's linearization
    assert result["gramian_trace_inverse"] is None  # infinite: W_c is singular
    assert result["initial_error"] == pytest.approx(0.158, abs=0.001)
    assert result["final_error_closed_loop"] == pytest.approx(0.08, abs=0.01)
    assert result["final_error_open_loop"] > result["final_error_closed_loop"]
    assert result["perturbation"] == [0.1, 0.05, -0.05, -0.1, 0.0]
    assert result["tvlqr"]["Qf"] == [1e5] * 5 and result["tvlqr"]["R"] == [0.1] * 2
    # The residual sits in the uncontrollable direction (v_o, v_h); the goal is reported too.
    assert np.all(
        np.abs(np.array(result["final_error_per_coordinate_closed_loop"])[[0, 2, 4]]) < 1e-3
    )
    assert result["distance_to_goal_closed_loop"] == pytest.approx(0.08, abs=0.01)
    assert set(result["wall_time_s"]) >= {"nominal", "gramian", "tvlqr", "closed_loop", "total"}
    assert (out / "stabilization.png").read_bytes()[:8] == PNG_MAGIC
    data = np.load(out / "trajectory.npz")
    assert data["q_closed_loop"].shape == data["q_nominal"].shape == (data["t"].size, 5)


def test_stabilize_perturbation_from_the_command_line(tmp_path):
    out = tmp_path / "small"
    argv = ["stabilize", "sphere_equator_roll", "--no-animation", "--output-dir", str(out)]
    assert main([*argv, "--perturbation", "0", "0", "0", "0", "0.01"]) == 0
    result = _result(out)
    assert result["perturbation"] == [0.0, 0.0, 0.0, 0.0, 0.01]
    assert result["initial_error"] == pytest.approx(0.01)
    assert result["final_error_closed_loop"] < 1e-3  # psi is controllable on the equator


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--perturbation", "0.1", "0.2"], "--perturbation: needs one value per state (5), got 2"),
        (["--plan", "no/such/plan"], "--plan:"),
    ],
)
def test_stabilize_bad_arguments_exit_2(tmp_path, capsys, argv, expected):
    out = tmp_path / "bad"
    assert main(["stabilize", "sphere_equator_roll", "--output-dir", str(out), *argv]) == 2
    assert expected in _one_line_error(capsys)


@pytest.mark.slow  # ~35 s; dynamic TVLQR: test_dynamic_planning; its CLI: test_workflows
def test_stabilize_a_dynamic_scenario_writes_the_fig_5_9_report(tmp_path):
    out = tmp_path / "dyn"
    assert main(["stabilize", "ball_on_plate_reorient", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["status"] == "stabilized" and result["plan_status"] == "converged"
    assert result["final_error_closed_loop"] <= 0.002 < result["final_error_open_loop"]
    assert result["tangent_space_dimension"] == 14
    for name in ("result.json", "trajectory.npz", "stabilization.png"):
        assert (out / name).is_file()
    assert (out / "plan" / "result.json").is_file()


def test_plan_two_equal_spheres_is_uncontrollable(tmp_path):
    path = tmp_path / "equal.yaml"
    path.write_text(EQUAL_SPHERES_YAML)
    out = tmp_path / "equal"
    assert main(["plan", str(path), "--output-dir", str(out)]) == 1
    result = _result(out)
    assert result["status"] == "uncontrollable" and result["success"] is False
    assert "equal radius" in result["message"]
    assert "scenario.yaml" in result["artifacts"] and "animation.html" not in result["artifacts"]


def test_plan_goal_outside_the_chart_is_an_invalid_problem(tmp_path):
    path = tmp_path / "pole.yaml"
    path.write_text(
        EQUAL_SPHERES_YAML.replace("radius: 1.0}\nq_start", "radius: 3.0}\nq_start").replace(
            "q_goal: [1.0", "q_goal: [3.5"
        )
    )
    out = tmp_path / "pole"
    assert main(["plan", str(path), "--no-animation", "--output-dir", str(out)]) == 1
    result = _result(out)
    assert result["status"] == "invalid_problem"
    assert "q_goal" in result["message"] and "outside" in result["message"]


def test_plan_without_a_goal_is_bad_input(tmp_path, capsys):
    out = tmp_path / "no_goal"
    assert main(["plan", "sphere_on_plane", "--no-animation", "--output-dir", str(out)]) == 2
    assert "q_goal: scenario 'sphere_on_plane' has no goal" in _one_line_error(capsys)
    assert not (out / "result.json").exists()


def test_stabilize_when_the_plan_fails_reports_it(tmp_path):
    path = tmp_path / "equal.yaml"
    path.write_text(EQUAL_SPHERES_YAML)
    out = tmp_path / "equal"
    assert main(["stabilize", str(path), "--no-animation", "--output-dir", str(out)]) == 1
    result = _result(out)
    assert result["status"] == "plan_failed"
    assert result["nominal"]["status"] == "uncontrollable"
    assert _result(out / "plan")["status"] == "uncontrollable"


def test_plan_interrupted_writes_the_status(tmp_path, monkeypatch):
    import rolling_drake.planning

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rolling_drake.planning, "plan_kinematic", interrupted)
    out = tmp_path / "interrupted"
    assert main(["plan", "sphere_on_sphere", "--no-animation", "--output-dir", str(out)]) == 1
    result = _result(out)
    assert result["status"] == "interrupted" and result["success"] is False


def test_plan_schema_error_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(EQUAL_SPHERES_YAML + "planner: {segments: 0}\n")
    assert main(["plan", str(path), "--output-dir", str(tmp_path / "o")]) == 2
    line = _one_line_error(capsys)
    assert "planner.segments: must be a positive integer" in line and "line 6" in line
    assert not (tmp_path / "o").exists()


def test_plan_dynamic_ball_on_plate_reorient_converges(tmp_path):
    out = tmp_path / "reorient"
    argv = ["plan", "ball_on_plate_reorient", "--no-animation", "--output-dir", str(out)]
    assert main(argv) == 0
    result = _result(out)
    assert result["kind"] == "dynamic" and result["status"] == "converged"
    assert result["final_error"] <= 0.1  # the scenario's goal tolerance
    assert result["min_normal_force"] > 0 and result["max_friction_ratio"] <= 1.0
    assert {"result.json", "trajectory.npz", "plan.png", "scenario.yaml"} <= set(
        result["artifacts"]
    )
    data = np.load(out / "trajectory.npz")
    assert data["s"].shape == (data["t"].size, 16) and data["u"].shape[1] == 2
    assert list(data["state_names"][:3]) == ["theta_sh", "beta_sh", "gamma_sh"]


@pytest.mark.meshcat
def test_plan_and_stabilize_write_the_meshcat_animation(tmp_path):
    if not _meshcat_allowed():
        pytest.skip("DRAKE_ALLOW_NETWORK does not allow meshcat")
    out = tmp_path / "equator"
    assert main(["stabilize", "sphere_equator_roll", "--output-dir", str(out)]) == 1
    result = _result(out)
    assert result["status"] == "rank_deficient"
    assert result["animation"] == {"written": True, "file": "animation.html"}
    html = (out / "animation.html").read_text()
    assert "<html" in html[:1000].lower() and len(html) > 100_000
