"""Batch studies (rolling_drake.batch): study files, jobs and seeds, the process pool and Dask
giving the same records, dead workers, failing jobs, resume, the compiled-model cache under
concurrent workers, the CLI. Tiny studies: a few 1-iteration plans with N = 6 on
sphere_on_sphere (about 0.3 s each)."""

import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from rolling_drake import batch
from rolling_drake.batch.worker import run_job
from rolling_drake.cli import main
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows import OutputDirectoryError

FAST = """
  planner.segments: [6]
  planner.max_iterations: [1]
  planner.goal_tolerance: [0.1]
  planner.retry: [[]]
"""


def tiny(count=4, extra="", name="tiny", seed=3) -> str:
    return (
        f"name: {name}\nbase: sphere_on_sphere\ncommand: plan\nseed: {seed}\naxes:\n"
        f"  random_goals: {{count: {count}}}\n{FAST}{extra}"
        "summary: {metrics: [success, solve_time_s, cost, final_error, iterations]}\n"
    )


def write(tmp_path, text, name="study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def records_by_id(result) -> dict:
    return {r["id"]: r for r in result.records}


# --- study files ---------------------------------------------------------------------------

BAD = [
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\ncolour: red\n", "colour"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\nseed: abc\n", "seed"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\nname: y\n", "duplicate key"),
    ("name: x\nbase: sphere_on_sphere\ncommand: fly\n", "command"),
    ("name: x\nbase: sphere_on_sphere\ncommand: experiment:juggle\n", "juggle"),
    ("name: x\nbase: no_such_scenario\ncommand: plan\n", "base"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {planner.bogus: [1]}\n",
     "planner.bogus"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {q_goal.x: [1]}\n", "axes.q_goal.x"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {planner.segments: 6}\n",
     "planner.segments"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {planner.segments: [-3]}\n",
     "planner.segments"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {random_goals: {count: 2, size: 1}}\n",
     "random_goals.size"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {random_goals: {count: 2, "
     "sampler: table_9}}\n", "sampler"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\nzip: true\naxes: {planner.segments: [5, 6], "
     "planner.max_iterations: [1, 2, 3]}\n", "zip"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\nsummary: {group_by: [planner.solver]}\n",
     "group_by"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\nrepeat: 0\n", "repeat"),
    ("name: x\nbase: sphere_on_sphere\ncommand: plan\naxes: {planner.segments: [6, 6]}\n",
     "same job"),
    ("- name: x\n", "mapping"),
]  # fmt: skip


@pytest.mark.parametrize("text, field", BAD)
def test_bad_study_files_give_one_line_errors_naming_the_field(tmp_path, text, field):
    with pytest.raises(batch.StudyError) as e:
        batch.expand_jobs(batch.LoadStudy(write(tmp_path, text)))  # two same jobs: on expansion
    assert field in str(e.value) and "\n" not in str(e.value)


def test_the_cli_reports_a_bad_study_in_one_line_with_exit_code_2(tmp_path, capsys):
    assert main(["batch", str(write(tmp_path, BAD[0][0]))]) == 2
    err = capsys.readouterr().err.strip()
    assert "colour" in err and len(err.splitlines()) == 1
    assert main(["batch", "no_such_study"]) == 2
    assert main(["batch", "--list"]) == 0
    assert "table_3_3" in capsys.readouterr().out.split()


def test_builtin_studies_load_and_table_3_3_draws_the_benchmark_goals():
    assert {"table_3_3", "table_3_4", "table_3_5", "tvlqr_perturbations", "flip_up_trials",
            "damping_trials"} <= set(batch.BuiltinStudyNames())  # fmt: skip
    study = batch.LoadStudy("table_3_3")
    jobs = batch.expand_jobs(study)
    assert len(jobs) == 200
    # benchmarks/kinematic_planning.py's draw, written out: default_rng(20240), the box.
    rng = np.random.default_rng(20240)
    goals = rng.uniform([0, -math.pi, 0, -math.pi, -math.pi], [math.pi] * 5, size=(100, 5))
    for job in (jobs[0], jobs[57], jobs[199]):
        s = LoadScenario(data=job.scenario_yaml)
        np.testing.assert_array_equal(s.q_goal, goals[job.axes["random_goals"]])
        np.testing.assert_allclose(s.q_start, [math.pi / 2, 0, math.pi / 2, 0, 0], atol=0)
        assert s.planner.goal_tolerance == 0.1
    assert LoadScenario(data=jobs[150].scenario_yaml).pair.object.shape == "ellipsoid"
    assert len(batch.expand_jobs(batch.LoadStudy("table_3_4"))) == 400


def test_jobs_have_spawned_seeds_content_ids_and_the_axis_values(tmp_path):
    text = tiny(count=2, extra="  planner.initial_guess: [tsc_hand, linear]\n") + "repeat: 2\n"
    study = batch.LoadStudy(write(tmp_path, text))
    jobs = batch.expand_jobs(study)
    assert len(jobs) == 2 * 2 * 2
    children = np.random.SeedSequence(3).spawn(len(jobs))
    for job, child in zip(jobs, children, strict=True):
        again = np.random.SeedSequence(job.seed["entropy"], spawn_key=tuple(job.seed["spawn_key"]))
        assert again.generate_state(4).tolist() == child.generate_state(4).tolist()
        s = LoadScenario(data=job.scenario_yaml)
        assert s.planner.initial_guess == job.axes["planner.initial_guess"]
        assert s.planner.segments == 6
        suffix = f"\nrepeat {job.axes['repeat']}" if job.axes["repeat"] else ""
        text = f"plan\n{job.scenario_yaml}{suffix}"
        assert job.id == hashlib.sha256(text.encode()).hexdigest()[:16]
    # The same study anywhere gives the same jobs; zip pairs the axes instead of crossing them.
    assert [j.id for j in batch.expand_jobs(batch.LoadStudy(data=text_of(tmp_path)))] == [
        j.id for j in jobs
    ]
    zipped = tiny(count=2, extra="  planner.initial_guess: [tsc_hand, linear]\n")
    zipped = zipped.replace("  planner.segments: [6]\n", "  planner.segments: [6, 7]\n")
    zipped = zipped.replace("  planner.max_iterations: [1]\n", "  planner.max_iterations: [1, 1]\n")
    zipped = zipped.replace(
        "  planner.goal_tolerance: [0.1]\n", "  planner.goal_tolerance: [0.1, 0.1]\n"
    )
    zipped = (
        zipped.replace("  planner.retry: [[]]\n", "  planner.retry: [[], []]\n") + "zip: true\n"
    )
    assert len(batch.expand_jobs(batch.LoadStudy(data=zipped))) == 2


def text_of(tmp_path) -> str:
    return (tmp_path / "study.yaml").read_text()


# --- running -------------------------------------------------------------------------------


def comparable(value, path=""):
    """value without the times, hosts and pids (which differ between runs)."""
    skip = ("time", "host", "pid", "output_dir")
    if isinstance(value, dict):
        return {k: comparable(v, k) for k, v in value.items() if not any(s in k for s in skip)}
    if isinstance(value, list):
        return [comparable(v, path) for v in value]
    return value


def assert_close(a, b, where="record"):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= 1e-9 * max(1.0, abs(a)), f"{where}: {a} != {b}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def pool_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pool")
    study = batch.LoadStudy(write(folder, tiny()))
    return batch.run_study(study, workers=2, output_dir=folder / "out"), folder


def test_a_pool_study_stores_every_job_and_its_plan(pool_run):
    result, folder = pool_run
    assert result.status == "finished" and result.ran == 4 and len(result.records) == 4
    out = folder / "out"
    lines = (out / "index.jsonl").read_text().splitlines()
    assert len(lines) == 4
    for r in result.records:
        assert r["state"] == "finished" and r["status"] in ("converged", "tolerance_not_met")
        job = out / "jobs" / r["id"]
        data = json.loads((job / "result.json").read_text())
        s = LoadScenario(job / "scenario.yaml")
        npz = np.load(job / "trajectory.npz")
        # The plan starts at q_start and (hard goal constraint) ends at q_goal at T.
        np.testing.assert_allclose(npz["q"][0], s.q_start, atol=1e-9)
        np.testing.assert_allclose(npz["q"][-1], s.q_goal, atol=1e-6)
        assert npz["t"][0] == 0.0 and abs(npz["t"][-1] - s.duration) < 1e-12
        assert r["metrics"]["cost"] == data["cost"] and r["metrics"]["iterations"] == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["jobs"] == 4 and summary["finished"] == 4
    costs = [r["metrics"]["cost"] for r in result.records]
    assert summary["metrics"]["cost"]["median"] == pytest.approx(float(np.median(costs)))
    assert summary["metrics"]["cost"]["max"] == max(costs)
    assert (out / "summary.md").read_text().startswith("# Study tiny (plan)")
    assert all((out / p).is_file() for p in summary["plots"]) and summary["plots"]


def test_resume_runs_nothing_when_complete_and_refuses_a_changed_study(pool_run):
    result, folder = pool_run
    study = batch.LoadStudy(folder / "study.yaml")
    again = batch.run_study(study, output_dir=folder / "out", resume=True)
    assert again.ran == 0 and again.executor.startswith("no workers") and again.success
    with pytest.raises(OutputDirectoryError, match="give --resume"):
        batch.run_study(study, output_dir=folder / "out")
    changed = write(folder, tiny() + "# a comment\n", "changed.yaml")
    with pytest.raises(OutputDirectoryError, match="study file changed"):
        batch.run_study(batch.LoadStudy(changed), output_dir=folder / "out", resume=True)


@pytest.mark.skipif(not batch.dask_available(), reason="dask[distributed] is not installed")
def test_a_dask_local_cluster_gives_the_pool_s_records(pool_run):
    result, folder = pool_run
    study = batch.LoadStudy(folder / "study.yaml")
    dask = batch.run_study(study, dask_local=2, output_dir=folder / "dask")
    assert dask.status == "finished" and "127.0.0.1" in dask.executor
    pool, other = records_by_id(result), records_by_id(dask)
    assert pool.keys() == other.keys()
    for jid in pool:
        assert_close(comparable(pool[jid]), comparable(other[jid]), jid)
        a = json.loads((folder / "out" / "jobs" / jid / "result.json").read_text())
        b = json.loads((folder / "dask" / "jobs" / jid / "result.json").read_text())
        assert_close(comparable(a), comparable(b), jid)


def die_on_job_0(payload):
    """A test-only job: the worker running job 0 dies (os._exit, as a segfault would), every
    other job is the real one. Deterministic, unlike killing a pid at the right moment."""
    if payload["seed"]["spawn_key"] == [0]:
        os._exit(3)
    return run_job(payload)


def test_a_dying_worker_loses_no_record_and_resume_completes_the_study(tmp_path):
    study = batch.LoadStudy(write(tmp_path, tiny(count=5)))
    out = tmp_path / "out"
    first = batch.run_study(study, workers=2, output_dir=out, job_function=die_on_job_0)
    states = {r["index"]: r["state"] for r in first.records}
    assert states[0] == "worker_died" and first.status == "some_failed"
    assert "died" in first.records[0]["error"]
    # It died alone MAX_REQUEUES + 1 times; the jobs in flight with it were re-queued, run
    # alone, and finished (an innocent job is never blamed).
    assert first.records[0]["attempt"] >= batch.MAX_REQUEUES + 1
    assert all(states[i] == "finished" for i in range(1, 5))
    before = (out / "index.jsonl").read_text()
    second = batch.run_study(study, workers=2, output_dir=out, resume=True)
    assert second.ran == 1 and second.success
    assert (out / "index.jsonl").read_text().startswith(before)  # append-only
    assert {r["index"]: r["state"] for r in second.records} == dict.fromkeys(range(5), "finished")
    assert main(["batch", str(tmp_path / "study.yaml"), "--output-dir", str(out), "--resume"]) == 0


def test_a_failing_job_is_recorded_with_its_error_and_the_study_goes_on(tmp_path):
    text = (
        "name: fails\nbase: sphere_on_sphere\ncommand: plan\naxes:\n"
        "  q_goal: [[2.19, -2.3561945, 0.96, 0.7853982, 0.0], null]\n" + FAST
    )
    result = batch.run_study(batch.LoadStudy(write(tmp_path, text)), workers=1,
                             output_dir=tmp_path / "out")  # fmt: skip
    ok, failed = sorted(result.records, key=lambda r: r["index"])
    assert ok["state"] == "finished" and result.status == "some_failed"
    assert failed["state"] == "failed"
    assert failed["error"].startswith("ScenarioError: q_goal:") and "no goal" in failed["error"]
    assert not (tmp_path / "out" / "jobs" / failed["id"]).exists()
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["failed"] == 1 and summary["errors"] == {failed["error"]: 1}


def test_two_workers_compiling_one_new_geometry_at_once_both_succeed(tmp_path, monkeypatch):
    from rolling_drake.compiled import fast_path_available

    if not fast_path_available():
        pytest.skip("no C compiler: nothing is compiled")
    cache = tmp_path / "cache"
    monkeypatch.setenv("ROLLING_DRAKE_CACHE_DIR", str(cache))
    extra = "  pair.object.radius: [2.0]\n"
    text = tiny(count=2, extra=extra).replace("radius: [2.0]", "radius: [2.3456789]")
    result = batch.run_study(batch.LoadStudy(write(tmp_path, text)), workers=2,
                             output_dir=tmp_path / "out")  # fmt: skip
    assert result.success and {r["state"] for r in result.records} == {"finished"}
    assert {r["pid"] for r in result.records} and len(list(cache.rglob("*.so"))) >= 1


def test_an_experiment_study_runs_trials(tmp_path):
    text = "name: d\nbase: planar_station\ncommand: experiment:damping\nseed: 1\nrepeat: 2\n"
    result = batch.run_study(batch.LoadStudy(write(tmp_path, text)), workers=2,
                             output_dir=tmp_path / "out")  # fmt: skip
    assert {r["state"] for r in result.records} == {"finished"}


def test_the_study_yaml_of_a_job_is_valid_yaml_of_the_base_with_the_values(tmp_path):
    study = batch.LoadStudy(write(tmp_path, tiny(count=1)))
    (job,) = batch.expand_jobs(study)
    data = yaml.safe_load(job.scenario_yaml)
    assert data["planner"]["retry"] == [] and data["pair"]["hand"]["radius"] == 10.0


def report_environment(payload):
    """A test-only job: the worker's thread variables."""
    threads = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    out = run_job(payload)
    out["result"] = {"threads": threads}
    return out


@pytest.mark.parametrize("executor", ["workers", "dask_local"])
def test_workers_run_one_blas_and_openmp_thread(tmp_path, executor):
    if executor == "dask_local" and not batch.dask_available():
        pytest.skip("dask[distributed] is not installed")
    study = batch.LoadStudy(write(tmp_path, tiny(count=1)))
    out = tmp_path / "out"
    result = batch.run_study(study, output_dir=out, job_function=report_environment,
                             **{executor: 1})  # fmt: skip
    data = json.loads((out / "jobs" / result.records[0]["id"] / "result.json").read_text())
    assert data["threads"] == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def test_random_perturbations_have_the_norm_and_no_preferred_direction(tmp_path):
    text = (
        "name: p\nbase: ellipsoid_on_ellipsoid\ncommand: stabilize\nseed: 5\naxes:\n"
        "  random_perturbations: {count: 400, norm: 0.158}\n"
    )
    jobs = batch.expand_jobs(batch.LoadStudy(data=text))
    eps = np.array([LoadScenario(data=j.scenario_yaml).perturbation for j in jobs[:400:40]])
    np.testing.assert_allclose(np.linalg.norm(eps, axis=1), 0.158, rtol=1e-12)
    all_eps = batch.random_perturbations(400, 0.158, 5, 5)
    np.testing.assert_array_equal(eps, all_eps[::40])
    # Uniform directions: mean ~ 0 (|mean| ~ 0.158 / sqrt(5 * 400) = 0.0035), E[x_i^2] = n^2/5.
    assert np.abs(all_eps.mean(axis=0)).max() < 5 * 0.158 / math.sqrt(5 * 400)
    np.testing.assert_allclose((all_eps**2).mean(axis=0), 0.158**2 / 5, rtol=0.25)
