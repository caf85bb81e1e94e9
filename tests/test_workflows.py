"""The workflows (RD-10): library functions with result objects, the CLI writing the API's
numbers, output directories that never lose or mix files, Ctrl-C keeping what was computed."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rolling_drake import workflows
from rolling_drake.cli import main
from rolling_drake.diagrams import simulation
from rolling_drake.diagrams.dynamic_rolling import logs_every_step
from rolling_drake.diagrams.kinematic_rolling import sample_period
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows.output import (
    ArtifactWriter,
    OutputDirectory,
    OutputDirectoryError,
    write_json_atomic,
)

POLE_YAML = """\
name: pole_run
pair:
  object: {shape: sphere, radius: 1.0}
  hand: {shape: sphere, radius: 3.0}
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
duration: 2.0
omega_rel: [0.0, 4.0]
"""


def _result(out: Path) -> dict:
    return json.loads((out / "result.json").read_text())


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# --- output directories -----------------------------------------------------------------------


def test_output_directory_is_created_and_an_empty_one_accepted(tmp_path):
    with OutputDirectory(tmp_path / "new" / "deep") as out:
        assert out.path.is_dir() and out.cleaned == []
    (tmp_path / "empty").mkdir()
    with OutputDirectory(tmp_path / "empty") as out:
        assert out.cleaned == []
    assert not (tmp_path / "empty" / ".rolling_drake.lock").exists()


def test_an_earlier_run_is_cleaned_first_and_foreign_files_are_refused(tmp_path):
    out_dir = tmp_path / "run"
    with OutputDirectory(out_dir) as out:
        writer = ArtifactWriter(out)
        writer.add("a.txt", lambda p: p.write_text("a"))
        writer.add("sub/b.txt", lambda p: p.write_text("b"))
        writer.finish({"status": "done"})
    with OutputDirectory(out_dir) as out:
        assert out.cleaned == [] and (out_dir / "a.txt").exists()  # kept until a write
        out.clean()
        assert sorted(out.cleaned) == ["a.txt", "result.json", "sub/b.txt"]
        assert list(out_dir.iterdir()) == [out_dir / ".rolling_drake.lock"]
    (out_dir / "mine.txt").write_text("not a rolling-drake file")
    with pytest.raises(OutputDirectoryError, match="no earlier rolling-drake run"):
        OutputDirectory(out_dir).__enter__()
    assert (out_dir / "mine.txt").exists()
    # An earlier run plus a foreign file: nothing is deleted.
    (out_dir / "result.json").write_text(json.dumps({"artifacts": ["result.json"]}))
    with pytest.raises(OutputDirectoryError, match="not the earlier run's"):
        OutputDirectory(out_dir).__enter__()
    assert (out_dir / "result.json").exists() and (out_dir / "mine.txt").exists()


def test_bad_input_found_after_the_claim_leaves_the_earlier_run_intact(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["simulate", "sphere_equator_roll", "--no-animation", "--output-dir", str(out)]
    assert main(argv) == 0
    before = sorted(p.name for p in out.iterdir())
    assert main([*argv, "--duration", "-1"]) == 2
    assert "--duration" in _error_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_file_a_locked_directory_and_a_protected_path_are_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputDirectoryError, match="not a directory"):
        OutputDirectory(tmp_path / "file").__enter__()
    with OutputDirectory(tmp_path / "busy"):
        with pytest.raises(OutputDirectoryError, match="another rolling-drake run"):
            OutputDirectory(tmp_path / "busy").__enter__()
    plan_dir = tmp_path / "plan"
    for path in (plan_dir, plan_dir / "inner", tmp_path):
        with pytest.raises(OutputDirectoryError, match="overlaps"):
            OutputDirectory(path, protect=[plan_dir]).__enter__()


def test_a_lock_held_by_another_process_refuses_the_directory(tmp_path):
    code = (
        "import sys, time; from rolling_drake.workflows.output import OutputDirectory\n"
        f"with OutputDirectory({str(tmp_path / 'shared')!r}):\n"
        "    print('locked', flush=True); time.sleep(30)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputDirectoryError, match="another rolling-drake run"):
            OutputDirectory(tmp_path / "shared").__enter__()
    finally:
        holder.kill()
        holder.wait()


def test_result_json_is_strict_and_written_atomically(tmp_path):
    path = write_json_atomic(
        tmp_path / "r.json", {"x": math.nan, "y": [np.inf, np.float64(1.5)], "n": np.int64(3)}
    )
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"x": None, "y": [None, 1.5], "n": 3}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary left
    # The same permissions as a file written directly (mkstemp's are 0600).
    (tmp_path / "plain").write_text("")
    assert path.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777


def test_ctrl_c_while_writing_keeps_a_result_listing_exactly_the_files_present(tmp_path):
    def interrupted(path):
        path.write_text("partial")
        raise KeyboardInterrupt

    with OutputDirectory(tmp_path / "run") as out:
        writer = ArtifactWriter(out)
        writer.add("first.txt", lambda p: p.write_text("1"))
        writer.add("plot.png", interrupted)
        writer.add("later.txt", lambda p: p.write_text("3"))
        result = writer.finish({"status": "done"})
    assert result["interrupted_while_writing"] is True
    assert result["not_written"] == ["plot.png", "later.txt"]
    present = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert present == sorted(result["artifacts"]) == ["first.txt", "result.json"]


def test_a_scenario_name_cannot_leave_the_output_root():
    path = workflows.default_output_dir("plan", "../../etc/evil")
    assert path.parent == Path("rolling_drake_out") and ".." not in path.name
    assert workflows.safe_name("") == "unnamed"


# --- the CLI writes the API's numbers ---------------------------------------------------------


def test_simulate_cli_writes_the_api_numbers(tmp_path):
    scenario = LoadScenario("sphere_equator_roll")
    api = workflows.simulate(scenario).to_json_dict()
    assert main(["simulate", "sphere_equator_roll", "--no-animation", "--output-dir",
                 str(tmp_path)]) == 0  # fmt: skip
    cli = _result(tmp_path)
    for key in ("q_final", "max_rolling_constraint_residual", "status", "num_samples"):
        assert cli[key] == api[key], key


def test_plan_cli_writes_the_api_numbers(tmp_path):
    report = workflows.plan(LoadScenario("sphere_on_sphere"))
    assert report.status == "converged" and report.success
    assert main(["plan", "sphere_on_sphere", "--no-animation", "--output-dir",
                 str(tmp_path)]) == 0  # fmt: skip
    cli = _result(tmp_path)
    assert cli["final_error"] == pytest.approx(report.plan.final_error, rel=1e-9)
    assert cli["cost"] == pytest.approx(report.plan.cost, rel=1e-9)
    assert len(cli["iterations"]) == len(report.plan.iterations)


def test_stabilize_cli_writes_the_api_numbers_and_a_saved_plan_loads_back(tmp_path):
    scenario = LoadScenario("sphere_on_sphere")
    report = workflows.plan(scenario)
    plan_dir = tmp_path / "plan"
    report.write(plan_dir, animation=False)
    from rolling_drake.planning import PlanResult

    saved = PlanResult.load(plan_dir)
    np.testing.assert_allclose(saved.omega, report.plan.omega, rtol=0, atol=0)
    assert saved.status == report.plan.status and saved.cost == pytest.approx(report.plan.cost)
    api = workflows.stabilize(scenario, saved)
    assert api.status == "stabilized", api.message
    out = tmp_path / "stab"
    argv = ["stabilize", "sphere_on_sphere", "--plan", str(plan_dir), "--no-animation"]
    assert main([*argv, "--output-dir", str(out)]) == 0
    cli = _result(out)
    assert cli["final_error_closed_loop"] == pytest.approx(api.final_error_closed_loop, rel=1e-6)
    assert cli["gramian_rank"] == api.gramian["gramian_rank"] == 5  # 3.8.1 is full rank (3.7.3)
    assert cli["nominal"]["source"] == "saved_plan" and cli["nominal"]["status"] == "converged"
    assert cli["final_error_closed_loop"] < 0.01 < cli["final_error_open_loop"]
    # The nominal is the plan's controls re-simulated: it ends within eta of the goal.
    assert cli["distance_to_goal_nominal"] <= 0.01
    assert cli["distance_to_goal_closed_loop"] < 0.02


def test_stabilize_refuses_another_scenarios_plan_and_its_own_plan_dir(tmp_path, capsys):
    plan_dir = tmp_path / "plan"
    workflows.plan(LoadScenario("sphere_on_sphere")).write(plan_dir, animation=False)
    argv = ["stabilize", "ellipsoid_on_ellipsoid", "--plan", str(plan_dir)]
    assert main([*argv, "--output-dir", str(tmp_path / "x")]) == 2
    line = _error_line(capsys)
    assert "planned for scenario 'sphere_on_sphere'" in line and "pair" in line
    before = sorted(p.name for p in plan_dir.iterdir())
    argv = ["stabilize", "sphere_on_sphere", "--plan", str(plan_dir), "--output-dir"]
    assert main([*argv, str(plan_dir)]) == 2
    assert "overlaps" in _error_line(capsys)
    assert sorted(p.name for p in plan_dir.iterdir()) == before


def test_stabilize_a_dynamic_scenario_without_a_goal_is_bad_input(tmp_path, capsys):
    out = tmp_path / "plate"
    assert main(["stabilize", "ball_on_rotating_plate", "--output-dir", str(out)]) == 2
    assert "has no goal" in _error_line(capsys)


def test_an_output_path_that_is_a_file_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    argv = ["simulate", "sphere_equator_roll", "--output-dir", str(tmp_path / "f")]
    assert main(argv) == 2
    assert "exists and is not a directory" in _error_line(capsys)


# --- stops, long runs and Ctrl-C --------------------------------------------------------------


def test_a_kinematic_run_into_a_pole_stops_with_an_event_and_keeps_its_files(tmp_path):
    path = tmp_path / "pole.yaml"
    path.write_text(POLE_YAML)
    out = tmp_path / "pole"
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(out)]) == 0
    result = _result(out)
    assert result["status"] == "stopped"
    (event,) = result["events"]
    assert event["event"] == "chart_boundary:u_o"
    assert "singular point (a pole) u_o = 3.14159 of surface 'Sphere(1)'" in event["message"]
    # The object's colatitude rises at rho_h w / (rho_o + rho_h) = 3 rad/s from pi/2: the event
    # CHART_EVENT_MARGIN before the pole u_o = pi is at t = (pi/2 - 1e-3) / 3.
    assert event["time"] == pytest.approx((math.pi / 2 - 1e-3) / 3, abs=1e-7)
    assert result["duration"] == pytest.approx(event["time"])
    assert result["q_final"][0] == pytest.approx(math.pi - 1e-3, abs=1e-7)
    assert {"trajectory.npz", "trajectory.png"} <= set(result["artifacts"])


def test_long_runs_report_progress_and_ctrl_c_keeps_what_was_computed(monkeypatch):
    monkeypatch.setattr(simulation, "PROGRESS_INTERVAL", 0.0)
    lines = []

    def progress(line):
        lines.append(line)
        if float(re.search(r"t = (\S+) of", line).group(1)) >= 1.0:
            raise KeyboardInterrupt  # as Ctrl-C one simulated second in

    result = workflows.simulate(LoadScenario("sphere_equator_roll"), 10.0, progress=progress)
    assert result.status == "interrupted" and not result.success
    assert "of 10 s" in lines[0] and "left" in lines[0]
    t = result.run.t
    assert 0.5 < t[-1] < 10.0 and t.size > 10
    # What was computed is the exact equator roll: v_o = pi t, v_h = -pi t / 3.
    np.testing.assert_allclose(result.run.q[:, 1], np.pi * t, atol=1e-8)
    assert result.to_json_dict()["events"][0]["event"] == "interrupted"


def test_ctrl_c_in_stabilize_keeps_the_gramian(monkeypatch, tmp_path):
    import rolling_drake.control as control

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(control, "ComputeTvlqr", interrupt)
    result = workflows.stabilize(LoadScenario("sphere_equator_roll"))
    assert result.status == "interrupted" and result.gramian["gramian_rank"] == 4
    written = result.write(tmp_path / "out", animation=False)
    assert written["status"] == "interrupted" and written["gramian_rank"] == 4
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(written["artifacts"])


def test_the_cli_prints_no_traceback_for_an_unexpected_error(monkeypatch, capsys, tmp_path):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(workflows, "simulate", broken)
    monkeypatch.delenv("ROLLING_DRAKE_DEBUG", raising=False)
    assert main(["simulate", "sphere_equator_roll", "--output-dir", str(tmp_path)]) == 3
    assert "internal error: ZeroDivisionError: boom" in _error_line(capsys)


def test_a_perturbation_outside_the_chart_is_named(tmp_path, capsys):
    argv = ["stabilize", "sphere_equator_roll", "--output-dir", str(tmp_path / "p")]
    assert main([*argv, "--perturbation", "2.0", "0", "0", "0", "0"]) == 2
    line = _error_line(capsys)
    assert line.startswith("rolling-drake: error: --perturbation: q_nom(0) + perturbation")
    assert "outside the charts" in line


def test_a_long_dynamic_run_reports_progress_and_ctrl_c_keeps_what_was_computed(monkeypatch):
    monkeypatch.setattr(simulation, "PROGRESS_INTERVAL", 0.0)
    lines = []

    def progress(line):
        lines.append(line)
        if float(re.search(r"t = (\S+) of", line).group(1)) >= 1.0:
            raise KeyboardInterrupt  # as Ctrl-C one simulated second in

    result = workflows.simulate(LoadScenario("ball_on_rotating_plate"), 200.0, progress=progress)
    assert result.status == "interrupted"
    assert "of 200 s" in lines[0]
    run = result.run
    assert run.events[-1]["event"] == "interrupted" and run.events[-1]["time"] == run.t[-1]
    assert 0.5 < run.t[-1] < 200.0
    # What was computed is physics: the ball keeps its 1 m orbit about (1, 0).
    point = run.contact_point_space
    radius = np.hypot(point[:, 0] - 1.0, point[:, 1])
    assert np.max(np.abs(radius - 1.0)) < 1e-6
    # A run of 1e7 s is logged periodically, at most MAX_SAMPLES samples.
    assert not logs_every_step(1e7) and sample_period(1e7) == pytest.approx(100.0)


def test_kinematics_and_scenarios_cli_print_the_api_results(capsys):
    from rolling_drake.workflows.inspect import kinematics, list_scenarios

    assert main(["kinematics", "sphere_equator_roll"]) == 0
    printed = json.loads(capsys.readouterr().out)
    api = kinematics(LoadScenario("sphere_equator_roll")).to_json_dict()
    assert printed == json.loads(json.dumps(api))
    # Fig 3.3: v_o' = rho_h w / (rho_o + rho_h) = 3 (4 pi / 3) / 4 = pi.
    assert printed["qdot"][1] == pytest.approx(math.pi)
    assert main(["scenarios"]) == 0
    assert capsys.readouterr().out.strip() == list_scenarios().summary()


def test_demo_cli_writes_the_api_numbers(tmp_path, monkeypatch, capsys):
    api = workflows.demo()
    assert api.status == "stabilized" and api.command == "demo"
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--no-animation"]) == 0  # default output ./rolling_drake_out/demo/
    out = tmp_path / "rolling_drake_out" / "demo"
    assert str(out.relative_to(tmp_path)) in capsys.readouterr().out
    cli = _result(out)
    assert cli["final_error_closed_loop"] == pytest.approx(api.final_error_closed_loop, rel=1e-6)
    assert cli["nominal"]["cost"] == pytest.approx(api.nominal_info["cost"], rel=1e-9)
    assert cli["command"] == "demo" and cli["scenario"] == "ellipsoid_on_ellipsoid"
    assert cli["status"] == "stabilized" and cli["nominal"]["status"] == "converged"
    assert cli["nominal"]["final_error"] <= 0.01
    assert cli["gramian_rank"] == 5  # the 3.8.2 plan is full rank
    assert cli["initial_error"] == pytest.approx(0.158, abs=0.001)
    # Fig 3.9(b): the thesis ends at 0.0004; target <= 1e-4.
    assert cli["final_error_closed_loop"] <= 1e-4 < 0.01 < cli["final_error_open_loop"]
    assert cli["thesis"]["final_error_closed_loop"] == 0.0004
    assert {"plan/result.json", "plan/plan.png", "stabilization.png"} <= set(cli["artifacts"])


def test_a_nominal_that_leaves_the_chart_names_its_source(tmp_path, capsys):
    path = tmp_path / "pole.yaml"
    path.write_text(POLE_YAML)  # omega_rel reaches the object's pole at t = 0.52 s of 2 s
    assert main(["stabilize", str(path), "--output-dir", str(tmp_path / "out")]) == 2
    line = _error_line(capsys)
    assert "the nominal from omega_rel leaves the chart" in line
    assert "past its singular point u = 3.14159 (a pole)" in line


def test_a_failing_file_writer_loses_neither_the_other_files_nor_result_json(tmp_path):
    def broken_plot(path):
        path.write_text("half a figure")
        raise ValueError("surface 'Sphere(0.04)': coordinate u is nan\nmore lines")

    with OutputDirectory(tmp_path / "run") as out:
        writer = ArtifactWriter(out)
        assert writer.add("a.txt", lambda p: p.write_text("a"))
        assert not writer.add("plot.png", broken_plot)
        assert writer.add("b.txt", lambda p: p.write_text("b"))
        result = writer.finish({"status": "done"})
    assert result["artifacts"] == ["a.txt", "b.txt", "result.json"]
    assert result["artifacts_failed"] == {
        "plot.png": "ValueError: surface 'Sphere(0.04)': coordinate u is nan"
    }
    assert not (tmp_path / "run" / "plot.png").exists()
    on_disk = json.loads((tmp_path / "run" / "result.json").read_text())
    assert on_disk["artifacts_failed"] == result["artifacts_failed"]
    with OutputDirectory(tmp_path / "run") as out:  # the directory is still a run's: reusable
        ArtifactWriter(out).finish({"status": "again"})
