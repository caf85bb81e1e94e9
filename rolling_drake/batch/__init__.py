"""Batch studies: many plan / stabilize / simulate jobs or experiment trials from one study file,
on a local process pool or a Dask cluster, stored as each job finishes, resumable, summarized.

    from rolling_drake import batch

    study = batch.LoadStudy("table_3_3")                 # a built-in study, or a path
    result = batch.run_study(study, workers=2)           # or dask_local=2, scheduler="tcp://..."
    print(result.summary(), result.status)               # DIR/index.jsonl, jobs/, summary.md

Modules: `study` (the strict study file), `jobs` (expansion, seeds, ids, the Table 3.3
sampler), `worker` (what runs in a worker: light imports, so its initializer pins the threads
before numpy loads), `executors` (process pool, Dask), `store` (the directory), `summary`,
`progress`, `run` (run_study). Names are loaded on first use, so that a spawned worker imports
only `worker`.
"""

import importlib

_EXPORTS = {
    "BatchResult": "run",
    "run_study": "run",
    "make_executor": "run",
    "MAX_REQUEUES": "run",
    "Job": "jobs",
    "expand_jobs": "jobs",
    "table_3_3_goals": "jobs",
    "random_perturbations": "jobs",
    "LoadStudy": "study",
    "BuiltinStudyNames": "study",
    "Study": "study",
    "StudyError": "study",
    "StudyStore": "store",
    "default_study_dir": "store",
    "StudyProgress": "progress",
    "ExecutorError": "executors",
    "dask_available": "executors",
    "empty_job": "worker",
    "run_job": "worker",
    "write_summary": "summary",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'rolling_drake.batch' has no attribute {name!r}")
    return getattr(importlib.import_module(f"rolling_drake.batch.{_EXPORTS[name]}"), name)
