"""What runs in a batch worker: the initializer (one BLAS/OpenMP thread, Ctrl-C only during a
job) and the job functions. A job receives plain data (the scenario as YAML text) and returns
plain data (result.json's fields, the trajectory .npz as bytes, times, host and pid): Drake
objects are built inside the worker and never pickled.

This module imports nothing heavy at its top, so that the initializer's environment is set
before numpy, the BLAS or the OpenMP runtime of IPOPT/SPRAL load in a fresh (spawned) worker.
"""

import os
import signal
import socket
import time

# One thread per worker process: N workers on N cores, no oversubscription.
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
# The variables passed on from the study's process to its workers.
PASSED_VARIABLES = ("ROLLING_DRAKE_CACHE_DIR", "ROLLING_DRAKE_CC", "XDG_CACHE_HOME")
# Designs of experiment jobs, kept per worker: (experiment, scenario YAML) -> design.
_DESIGNS: dict = {}


def worker_environment() -> dict[str, str]:
    """The environment a worker starts with: one thread per library, and this process's
    rolling_drake variables (the compiled-model cache, the compiler)."""
    env = dict.fromkeys(THREAD_VARIABLES, "1")
    env |= {k: os.environ[k] for k in PASSED_VARIABLES if k in os.environ}
    return env


def initialize(env: dict[str, str]) -> None:
    """The worker initializer: sets env (before the numerical libraries load) and ignores
    Ctrl-C between jobs (the study's process decides what an interrupt does; a job in flight
    is interrupted and returns status `interrupted`)."""
    os.environ.update(env)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def set_environment(env: dict[str, str]) -> None:
    """Sets env in this process (on the workers of a Dask cluster started elsewhere)."""
    os.environ.update(env)


def empty_job(payload: dict) -> dict:
    """A job that does nothing (the per-job overhead of an executor: benchmarks/batch.py)."""
    return {"id": payload["id"], "state": "finished", "status": "empty", "success": True,
            "result": {}, "npz": None, "wall_time_s": 0.0, "cpu_time_s": 0.0,
            "host": socket.gethostname(), "pid": os.getpid()}  # fmt: skip


def run_job(payload: dict) -> dict:
    """Runs one job: payload `command` (plan | stabilize | simulate | experiment:<name>),
    `scenario_yaml`, `seed` ({entropy, spawn_key}) and `id`.

    Returns:
        {id, state: finished | failed | interrupted, status, success, result (result.json's
        fields), npz (bytes or None), error (a one-line "Type: message" when failed),
        wall_time_s, cpu_time_s, host, pid}. A job that raises is returned as failed; it never
        raises (but a dying process cannot return).
    """
    wall, cpu = time.perf_counter(), time.process_time()
    out = {"id": payload["id"], "host": socket.gethostname(), "pid": os.getpid()}
    in_main_thread = _allow_interrupts(True)
    try:
        status, success, result, npz = _run(payload)
        state = "interrupted" if status == "interrupted" else "finished"
        out |= {"state": state, "status": status, "success": success, "result": result}
        out |= {"npz": npz, "error": None}
    except KeyboardInterrupt:
        out |= {"state": "interrupted", "status": "interrupted", "success": False}
        out |= {"result": {}, "npz": None, "error": "interrupted"}
    except Exception as e:  # noqa: BLE001 - a job's failure is data, recorded with its error
        message = str(e).splitlines()[0] if str(e) else ""
        out |= {"state": "failed", "status": "failed", "success": False, "result": {}}
        out |= {"npz": None, "error": f"{type(e).__name__}: {message}".rstrip(": ")}
    finally:
        if in_main_thread:
            _allow_interrupts(False)
    out["wall_time_s"] = time.perf_counter() - wall
    out["cpu_time_s"] = time.process_time() - cpu
    return out


def _allow_interrupts(allow: bool) -> bool:
    """Ctrl-C raises KeyboardInterrupt during a job, is ignored between jobs (main thread only;
    a Dask worker runs jobs in a thread, where signals cannot be set)."""
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler if allow else signal.SIG_IGN)
    except ValueError:
        return False
    return True


def _run(payload: dict):
    import tempfile
    from pathlib import Path

    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.output import jsonable

    scenario = LoadScenario(data=payload["scenario_yaml"])
    command = payload["command"]
    if command.startswith("experiment:"):
        return _run_trial(command.split(":", 1)[1], scenario, payload)
    from rolling_drake import workflows

    if command == "plan":
        report = workflows.plan(scenario)
        with tempfile.TemporaryDirectory(prefix="rolling_drake_job_") as tmp:
            npz = report.plan.save_trajectory(Path(tmp) / "trajectory.npz").read_bytes()
        return report.status, report.success, jsonable(report.to_json_dict()), npz
    if command == "stabilize":
        result = workflows.stabilize(scenario)
    elif command == "simulate":
        result = workflows.simulate(scenario)
    else:
        raise ValueError(f"unknown command {command!r}")
    return result.status, result.success, jsonable(result.to_json_dict()), _npz_of(result)


def _npz_of(result) -> bytes | None:
    """The trajectory.npz the result's own write() makes (written into a scratch directory with
    animation=False; its figures are written there too and discarded)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix="rolling_drake_job_") as tmp:
        result.write(Path(tmp) / "out", animation=False)
        npz = Path(tmp) / "out" / "trajectory.npz"
        return npz.read_bytes() if npz.is_file() else None


def _run_trial(name: str, scenario, payload: dict):
    """One experiment trial (experiments.run_single_trial), closed and open loop with the same
    draw, which comes from the job's seed (experiments.trial_draws' scheme)."""
    import dataclasses as dc
    import io

    import numpy as np

    from rolling_drake.config.station import TrialDraw
    from rolling_drake.experiments import experiment_spec, run_single_trial
    from rolling_drake.workflows.output import jsonable

    key = (name, payload["scenario_yaml"])
    if key not in _DESIGNS:
        _DESIGNS.clear()  # one design at a time per worker
        _DESIGNS[key] = experiment_spec(name).design(scenario)
    design = _DESIGNS[key]
    seed = np.random.SeedSequence(
        payload["seed"]["entropy"], spawn_key=tuple(payload["seed"]["spawn_key"])
    )
    draw = TrialDraw.sample(scenario.station.randomization, np.random.default_rng(seed))
    closed, log = run_single_trial(name, scenario, design, draw, closed_loop=True)
    opened, open_log = run_single_trial(name, scenario, design, draw, closed_loop=False)
    result = {
        "command": payload["command"],
        "experiment": name,
        "scenario": scenario.name,
        "draw": dc.asdict(draw),
        **closed,
        "open_loop": opened,
    }
    buffer = io.BytesIO()
    arrays = {f"closed_{k}": v for k, v in vars(log).items() if isinstance(v, np.ndarray)}
    arrays |= {f"open_{k}": v for k, v in vars(open_log).items() if isinstance(v, np.ndarray)}
    np.savez(buffer, **arrays)
    status = "success" if closed["success"] else (closed.get("failure_reason") or "failure")
    return status, bool(closed["success"]), jsonable(result), buffer.getvalue()
