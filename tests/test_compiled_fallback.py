"""Without a C compiler (ROLLING_DRAKE_CC=/nonexistent, in a subprocess) the kinematics, the
dynamics and a dynamic plan run on the Python path, agree with the compiled path, and one notice
per process says how to get the fast path."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rolling_drake.compiled import fast_path_available, find_c_compiler
from rolling_drake.compiled.build import CACHE_VARIABLE, COMPILER_VARIABLE

ROOT = Path(__file__).resolve().parents[1]
NO_COMPILER = "/nonexistent/cc"


def compute(stabilize: bool = False) -> dict:
    """Kinematics (a re-simulation), dynamics (the built-in plate for 0.3 s) and a tiny dynamic
    plan (ball_on_plate_reorient, 6 segments, one iteration), with stabilize its dynamic TVLQR
    stabilization too, with every warning recorded."""
    import warnings

    from rolling_drake.compiled import FastPathWarning, fast_path_reason
    from rolling_drake.control.dynamic_tvlqr import default_dynamic_tvlqr_options
    from rolling_drake.diagrams import SimulateDynamicScenario
    from rolling_drake.geometry import Sphere
    from rolling_drake.kinematics import RollingPair
    from rolling_drake.planning.dynamic_planner import plan_dynamic, planning_model
    from rolling_drake.planning.resimulation import resimulate
    from rolling_drake.scenarios import DumpScenario, LoadScenario
    from rolling_drake.workflows import stabilize_dynamic_plan

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pair = RollingPair(object=Sphere(1.5), hand=Sphere(4.0))
        t, omega = [0.0, 0.4, 0.8], [[0.3, 0.1], [0.2, -0.4], [0.0, 0.5]]
        q, _ = resimulate(pair, [math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0], t, omega)
        run = SimulateDynamicScenario(LoadScenario("ball_on_rotating_plate"), duration=0.3)
        text = DumpScenario(LoadScenario("ball_on_plate_reorient"))
        text = text.replace("segments: 50", "segments: 6")
        scenario = LoadScenario(data=text.replace("max_iterations: 4", "max_iterations: 1"))
        plan = plan_dynamic(scenario)
        closed_loop = None
        if stabilize:
            options = scenario.dynamic_planner
            view = planning_model(scenario.make_dynamics(), options)
            metrics, _ = stabilize_dynamic_plan(view, plan, default_dynamic_tvlqr_options(options))
            closed_loop = metrics["final_error_closed_loop"]
    return {
        "closed_loop": closed_loop,
        "available": fast_path_available(),
        "reason": fast_path_reason(),
        "backend": type(run.model).__name__,
        "q": q.tolist(),
        "s_final": run.s[-1].tolist(),
        "wrench_final": run.contact_wrench[-1].tolist(),
        "plan_u": np.asarray(plan.u).tolist(),
        "plan_error": plan.final_error,
        "notices": [str(w.message) for w in caught if issubclass(w.category, FastPathWarning)],
    }


# compute(stabilize) in a fresh process (the notice is once per process).
SCRIPT = f"""
import json, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_compiled_fallback import compute
print(json.dumps(compute(sys.argv[1] == "stabilize")))
"""


def _env(compiler: str | None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop(COMPILER_VARIABLE, None)
    if compiler is not None:
        env[COMPILER_VARIABLE] = compiler
    return env


def _run_in_a_subprocess(compiler: str | None, what: str = "plan") -> dict:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, what], env=_env(compiler), capture_output=True, text=True,
        timeout=600, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def python_path():
    return _run_in_a_subprocess(NO_COMPILER)


def test_without_a_compiler_everything_runs_with_one_notice(python_path):
    r = python_path
    assert r["available"] is False
    assert r["reason"] == f"no C compiler: ${COMPILER_VARIABLE}={NO_COMPILER} is not an executable"
    assert r["backend"] == "RollingDynamics"
    assert len(r["notices"]) == 1, r["notices"]  # kinematics, dynamics and planner: one notice
    assert "install a C compiler" in r["notices"][0] and "$CC" in r["notices"][0]
    assert np.all(np.isfinite(r["q"])) and np.all(np.isfinite(r["plan_u"]))


@pytest.mark.skipif(find_c_compiler() is None, reason="the compiled path needs a C compiler")
def test_the_python_path_agrees_with_the_compiled_path(python_path):
    compiled = compute()  # here, on the compiled path
    assert compiled["available"] is True and compiled["notices"] == []
    assert compiled["backend"] == "CompiledRollingDynamics"
    r = python_path
    np.testing.assert_allclose(r["q"], compiled["q"], atol=1e-9)
    # The same RK5 run of the plate: the models agree to rounding, the runs to the accuracy.
    np.testing.assert_allclose(r["s_final"], compiled["s_final"], atol=1e-7)
    np.testing.assert_allclose(r["wrench_final"], compiled["wrench_final"], atol=1e-6)
    # The planner's Jacobians are exact on both paths (AutoDiffXd / generated C): same iterates.
    np.testing.assert_allclose(r["plan_u"], compiled["plan_u"], atol=1e-5)
    assert r["plan_error"] == pytest.approx(compiled["plan_error"], rel=1e-6)


@pytest.mark.slow
@pytest.mark.skipif(find_c_compiler() is None, reason="the compiled path needs a C compiler")
def test_dynamic_stabilization_without_a_compiler_agrees_with_the_compiled_path():
    python = _run_in_a_subprocess(NO_COMPILER, "stabilize")
    assert len(python["notices"]) == 1
    compiled = compute(stabilize=True)
    assert python["closed_loop"] == pytest.approx(compiled["closed_loop"], rel=1e-6)


def test_the_cli_prints_the_notice_once_and_compiled_without_a_compiler_is_one_line(tmp_path):
    command = [sys.executable, "-m", "rolling_drake.cli", "simulate", "ball_on_rotating_plate"]
    command += ["--duration", "0.2", "--no-animation", "--output-dir", str(tmp_path / "run")]
    done = subprocess.run(command, env=_env(NO_COMPILER), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    notice = done.stderr.strip().splitlines()
    assert len(notice) == 1 and "FastPathWarning" in notice[0], done.stderr  # one line, once
    assert "install a C compiler" in notice[0]
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert result["dynamics_backend"] == "python"
    assert math.isclose(result["simulated_duration"], 0.2)
    scenario = tmp_path / "compiled.yaml"
    builtin = (ROOT / "rolling_drake" / "scenarios" / "ball_on_rotating_plate.yaml").read_text()
    scenario.write_text(builtin + "dynamics_backend: compiled\n")
    command[4] = str(scenario)
    done = subprocess.run(command, env=_env(NO_COMPILER), capture_output=True, text=True)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "dynamics_backend: compiled" in lines[0], done.stderr


def test_this_process_reports_its_path():
    assert fast_path_available() == (find_c_compiler() is not None)
    assert CACHE_VARIABLE == "ROLLING_DRAKE_CACHE_DIR"
