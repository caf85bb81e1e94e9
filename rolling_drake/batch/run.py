"""Running a study: the jobs through an executor, each stored as it finishes, then the summary.

Rules: a job that raises is recorded `failed` with its error and the study goes on; a plan that
does not converge is a finished job with its status. A worker that dies breaks a process pool:
the pool is recreated and the jobs that were in flight are re-queued, each then run alone (so
that an innocent job is never blamed); a job whose worker dies while it runs alone is re-queued
at most MAX_REQUEUES times, then recorded `worker_died` (on Dask, which re-runs such tasks
itself, KilledWorker is recorded `worker_died`). `resume` skips finished jobs, runs each
failed, interrupted or dead one once more, and starts no workers when nothing is left (it only
rewrites the summary). Ctrl-C stops submitting; the jobs in flight are interrupted (recorded
`interrupted`, run again by a resume) and the finished records stay.
"""

from __future__ import annotations

import dataclasses as dc
import sys
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

from rolling_drake.batch.jobs import expand_jobs
from rolling_drake.batch.store import StudyStore, default_study_dir
from rolling_drake.batch.summary import write_summary
from rolling_drake.batch.worker import run_job

MAX_REQUEUES = 2
# Jobs submitted ahead of the free workers (keeps every worker busy without queueing a whole
# study in the executor, so Ctrl-C has little to cancel).
QUEUE_AHEAD = 2


@dc.dataclass
class BatchResult:
    """A study run: the latest record of every job, what this run did, and where."""

    study: object
    output_dir: Path
    records: list[dict]
    ran: int
    executor: str
    interrupted: bool = False
    wall_time_s: float = 0.0

    @property
    def finished(self) -> int:
        return sum(r["state"] == "finished" for r in self.records)

    @property
    def success(self) -> bool:
        """Every job finished (whatever its status) and none was interrupted."""
        return not self.interrupted and self.finished == len(self.records)

    @property
    def status(self) -> str:
        if self.interrupted:
            return "interrupted"
        return "finished" if self.success else "some_failed"

    def summary(self) -> str:
        n = len(self.records)
        ok = sum(bool(r.get("success")) for r in self.records)
        states: dict[str, int] = {}
        for r in self.records:
            if r["state"] != "finished":
                states[r["state"]] = states.get(r["state"], 0) + 1
        others = "".join(f", {k} {states[k]}" for k in sorted(states))
        text = (
            f"batch {self.study.name}: {self.finished}/{n} jobs finished ({ok} successful"
            f"{others}), {self.ran} run now on {self.executor} in {self.wall_time_s:.1f} s"
        )
        if self.interrupted:
            text += "; interrupted: the finished jobs are kept, --resume runs the rest"
        return text


def make_executor(workers: int | None = None, dask_local: int | None = None, scheduler=None):
    """The executor: Dask at `scheduler`, a Dask LocalCluster of `dask_local` workers, else a
    process pool of `workers` (default: the cores)."""
    from rolling_drake.batch.executors import DaskExecutor, ProcessPool, default_workers

    if scheduler is not None:
        return DaskExecutor(address=scheduler)
    if dask_local is not None:
        return DaskExecutor(workers=dask_local)
    return ProcessPool(workers or default_workers())


def run_study(
    study,
    *,
    workers: int | None = None,
    dask_local: int | None = None,
    scheduler: str | None = None,
    output_dir=None,
    resume: bool = False,
    progress=None,
    job_function=run_job,
) -> BatchResult:
    """Runs a study (see the module for the rules) and writes its summary.

    Args:
        study: a Study (batch.LoadStudy).
        workers, dask_local, scheduler: the executor (see make_executor).
        output_dir: default ./rolling_drake_out/batch-<name>/.
        resume: continue the run stored in output_dir.
        progress: called as progress(event, record, counts) after each stored record (event
            "record") and once per note (event "note", record None): see batch.progress.
        job_function: what a worker runs per job (a picklable module-level function of the
            job's payload, like worker.run_job; benchmarks pass worker.empty_job).

    Returns:
        The BatchResult.

    Raises:
        StudyError: a job's scenario is invalid. OutputDirectoryError: the directory holds
        something else, another run, or (resume) a run of a changed study. ExecutorError: the
        executor cannot start.
    """
    jobs = expand_jobs(study)
    out = Path(output_dir) if output_dir is not None else default_study_dir(study.name)
    start = time.perf_counter()
    with StudyStore(out, study, jobs, resume=resume) as store:
        latest = store.latest()
        todo = [j for j in jobs if latest.get(j.id, {}).get("state") != "finished"]
        counts = {"total": len(jobs), "done": len(jobs) - len(todo), "failed": 0, "running": 0}
        ran, interrupted, describe = 0, False, "no workers (nothing to run)"
        if todo:
            executor = make_executor(workers, dask_local, scheduler)
            describe = executor.describe()
            if progress:
                progress("note", None, counts | {"note": f"{len(todo)} job(s) on {describe}"})
            try:
                ran, interrupted = _run_jobs(executor, todo, store, study, counts, progress,
                                             job_function)  # fmt: skip
            finally:
                executor.close()
        latest = store.latest()
        records = [latest[j.id] for j in jobs if j.id in latest]
        records += [_missing(j) for j in jobs if j.id not in latest]
        write_summary(store.path, study, jobs, records)
    return BatchResult(study, out, records, ran, describe, interrupted, time.perf_counter() - start)


def _missing(job) -> dict:
    return {
        "id": job.id,
        "index": job.index,
        "axes": job.axes,
        "state": "not_run",
        "status": None,
        "success": False,
        "metrics": {},
        "error": "not run (interrupted)",
    }


def _run_jobs(executor, todo, store, study, counts, progress, job_function) -> tuple[int, bool]:
    queue = list(reversed(todo))  # pop() takes the next job
    attempts = {j.id: 0 for j in todo}
    deaths = dict.fromkeys(attempts, 0)  # deaths of a worker running this job alone
    suspects: set[str] = set()  # in flight when a pool broke: run alone until cleared
    in_flight: dict = {}
    capacity = executor.workers * QUEUE_AHEAD
    ran, interrupted = 0, False

    def record(job, outcome):
        nonlocal ran
        rec = store.store(job, outcome, attempts[job.id], study.metrics)
        ran += 1
        suspects.discard(job.id)
        counts["done" if rec["state"] == "finished" else "failed"] += 1
        counts["running"] = len(in_flight)
        if progress:
            progress("record", rec, counts)

    def submit(job):
        attempts[job.id] += 1
        in_flight[executor.executor.submit(job_function, job.payload())] = job

    try:
        while queue or in_flight:
            solo = any(j.id in suspects for j in in_flight.values())
            while queue and len(in_flight) < capacity and not solo:
                if queue[-1].id in suspects:
                    if not in_flight:  # a suspect runs alone, so that a death is its own
                        submit(queue.pop())
                    break
                submit(queue.pop())
            counts["running"] = min(len(in_flight), executor.workers)
            done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            broken = []
            for future in done:
                job = in_flight.pop(future)
                try:
                    outcome = future.result()
                except executor.broken_errors as e:
                    if executor.kind == "process pool":
                        broken.append(job)
                        continue
                    outcome = _died(e)
                except Exception as e:  # noqa: BLE001 - e.g. a result that does not pickle
                    outcome = {"state": "failed", "status": "failed", "success": False,
                               "error": f"{type(e).__name__}: {e}".splitlines()[0]}  # fmt: skip
                record(job, outcome)
            if broken:
                # A dead worker breaks the whole pool: every job in flight failed with it.
                broken += [in_flight.pop(f) for f in list(in_flight)]
                if len(broken) == 1:  # it ran alone: the death is its own
                    (job,) = broken
                    deaths[job.id] += 1
                    if deaths[job.id] > MAX_REQUEUES:
                        record(job, _died(None))
                    else:
                        suspects.add(job.id)
                        queue.append(job)
                else:  # which one killed it is unknown: run each alone next
                    suspects.update(j.id for j in broken)
                    queue.extend(reversed(broken))
                if progress:
                    progress("note", None, counts | {"note": "a worker died: pool restarted"})
                executor.restart()
    except KeyboardInterrupt:
        interrupted = True
        for future in list(in_flight):
            if future.cancel():
                in_flight.pop(future)
        for future, job in list(in_flight.items()):  # interrupted in the workers: their records
            try:
                outcome = future.result()
            except BaseException as e:  # noqa: BLE001 - whatever it was, it did not finish
                outcome = {"state": "interrupted", "status": "interrupted", "success": False,
                           "error": f"interrupted ({type(e).__name__})"}  # fmt: skip
            in_flight.pop(future)
            if outcome.get("state") == "finished":
                record(job, outcome)
            else:
                record(job, outcome | {"state": "interrupted", "status": "interrupted"})
        print("rolling-drake batch: interrupted; finished jobs are kept", file=sys.stderr)
    return ran, interrupted


def _died(error) -> dict:
    why = f" ({type(error).__name__})" if error is not None else ""
    return {
        "state": "worker_died",
        "status": "worker_died",
        "success": False,
        "error": f"the worker running this job died{why}, {MAX_REQUEUES + 1} times",
    }
