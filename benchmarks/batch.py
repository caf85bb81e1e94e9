"""Batch-study benchmarks (rolling_drake.batch): per-job overhead of the process pool and of a
local Dask cluster, the speedup of 2 workers over 1 on the 100-goal Table 3.3 spheres study, and
a paper estimate of 100 000 goals on a 64-worker cluster from the measured numbers.

Run: python benchmarks/batch.py [--count 100] [--overhead-jobs 200] [--skip-speedup]

Per-job overhead: an empty job (batch.empty_job) through run_study, including the study's own
per-job storage (result.json, the index line with its fsync): (T(n2) - T(n1)) / (n2 - n1), so
that starting the workers cancels out. Speedup: wall time of the same study on 1 and on 2
workers; the CPU time per job is reported too, since wall numbers on a shared host (other
processes on the same cores) understate what 2 free cores give.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import yaml

from rolling_drake import batch
from rolling_drake.batch.study import BUILTIN_STUDY_DIR

SPHERES = {
    "object": {"shape": "sphere", "radius": 2.0},
    "hand": {"shape": "sphere", "radius": 10.0},
}


def spheres_study(count: int, name: str = "table_3_3_spheres") -> batch.Study:
    """The built-in table_3_3 study restricted to the spheres (count goals)."""
    data = yaml.safe_load((BUILTIN_STUDY_DIR / "table_3_3.yaml").read_text())
    data["name"] = name
    data["axes"]["pair"] = [SPHERES]
    data["axes"]["random_goals"]["count"] = count
    return batch.LoadStudy(data=yaml.safe_dump(data, sort_keys=False))


def timed_run(study, root: Path, tag: str, **executor) -> tuple[float, object]:
    start = time.perf_counter()
    result = batch.run_study(study, output_dir=root / tag, **executor)
    return time.perf_counter() - start, result


def overhead(root: Path, n1: int, n2: int, **executor) -> dict:
    times = {}
    for n in (n1, n2):
        study = spheres_study(n, name=f"empty_{n}")
        tag = f"empty-{n}-" + "-".join(f"{k}{v}" for k, v in executor.items())
        wall, _ = timed_run(study, root, tag, job_function=batch.empty_job, **executor)
        times[n] = wall
    return {"per_job_ms": 1e3 * (times[n2] - times[n1]) / (n2 - n1), "start_s": times[n1]}


def job_sizes(result, root: Path, tag: str) -> dict:
    """Bytes sent (scenario YAML) and stored (result.json + trajectory.npz) per job."""
    jobs = batch.expand_jobs(result.study)
    sent = statistics.fmean(len(j.scenario_yaml.encode()) for j in jobs)
    stored = []
    for r in result.records:
        folder = root / tag / "jobs" / r["id"]
        stored.append(sum(p.stat().st_size for p in folder.iterdir()))
    return {"sent_bytes": sent, "stored_bytes": statistics.fmean(stored)}


def fsync_ms(root: Path, n: int = 200) -> float:
    """The cost of one index append (write + flush + fsync) on this file system."""
    path = root / "fsync_probe.jsonl"
    start = time.perf_counter()
    with open(path, "a") as f:
        for i in range(n):
            f.write(json.dumps({"i": i, "pad": "x" * 300}) + "\n")
            f.flush()
            os.fsync(f.fileno())
    return 1e3 * (time.perf_counter() - start) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--count", type=int, default=100, help="goals of the speedup study")
    parser.add_argument("--overhead-jobs", type=int, default=200)
    parser.add_argument("--skip-speedup", action="store_true")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="rolling_drake_batch_bench_"))
    n1, n2 = 20, 20 + args.overhead_jobs
    print(f"per-job overhead, empty jobs ({n1} and {n2} jobs, 2 workers; includes storage):")
    pool = overhead(root, n1, n2, workers=2)
    print(f"  process pool: {pool['per_job_ms']:.2f} ms/job (first {n1} jobs incl. start: "
          f"{pool['start_s']:.1f} s)")  # fmt: skip
    dask = None
    if batch.dask_available():
        dask = overhead(root, n1, n2, dask_local=2)
        print(f"  Dask local:   {dask['per_job_ms']:.2f} ms/job (first {n1} jobs incl. start: "
              f"{dask['start_s']:.1f} s)")  # fmt: skip
    else:
        print("  Dask local:   not installed (pip install 'rolling_drake[dask]')")
    sync = fsync_ms(root)
    print(f"  index append + fsync: {sync:.2f} ms")
    if args.skip_speedup:
        return
    study = spheres_study(args.count)
    print(f"\nspeedup: table_3_3 spheres, {args.count} goals (seed 20240, eta 0.1)")
    wall1, r1 = timed_run(study, root, "w1", workers=1)
    wall2, r2 = timed_run(study, root, "w2", workers=2)
    for label, wall, r in (("1 worker ", wall1, r1), ("2 workers", wall2, r2)):
        cpu = [x["cpu_time_s"] for x in r.records if x.get("cpu_time_s") is not None]
        jw = [x["wall_time_s"] for x in r.records if x.get("wall_time_s") is not None]
        ok = sum(bool(x["success"]) for x in r.records)
        print(f"  {label}: {wall:7.1f} s wall, per job {statistics.fmean(jw):.2f} s wall / "
              f"{statistics.fmean(cpu):.2f} s CPU, {ok}/{len(r.records)} converged; cores "
              f"used {sum(cpu) / wall:.2f} (CPU of the jobs / wall)")  # fmt: skip
    print(f"  speedup 2 over 1: {wall1 / wall2:.2f}x (target >= 1.8x; a shared, loaded host)")
    cpu = statistics.fmean(x["cpu_time_s"] for x in r2.records)
    sizes = job_sizes(r2, root, "w2")
    print(
        f"  per job: sent {sizes['sent_bytes']:.0f} B (scenario YAML), stored "
        f"{sizes['stored_bytes'] / 1e3:.1f} kB (result.json, trajectory.npz, scenario.yaml)"
    )
    goals, workers = 100_000, 64
    compute = goals * cpu / workers
    per_task = (dask or pool)["per_job_ms"] / 1e3
    rate_cap = 1 / per_task  # jobs/s the single client + scheduler path sustains, as measured
    print(f"\npaper estimate: {goals} goals on {workers} single-threaded workers")
    print(f"  compute: {goals} x {cpu:.2f} s CPU / {workers} = {compute / 60:.0f} min")
    print(f"  demand: {workers / cpu:.0f} jobs/s; the client path (measured {per_task * 1e3:.1f} "
          f"ms/job, storage included) sustains {rate_cap:.0f} jobs/s: "
          f"{'not ' if rate_cap > workers / cpu else ''}saturated")  # fmt: skip
    stored = goals * sizes["stored_bytes"]
    print(f"  storage: {stored / 1e9:.2f} GB in {goals} job folders; index fsyncs "
          f"{goals * sync / 1e3:.0f} s in total ({1e3 / sync:.0f} jobs/s max)")  # fmt: skip
    print(f"  jobs shorter than {workers * per_task * 1e3:.0f} ms would saturate the client path "
          f"at {workers} workers")  # fmt: skip


if __name__ == "__main__":
    main()
