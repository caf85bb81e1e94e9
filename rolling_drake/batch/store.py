"""A study's output directory: study.json (the study's hash and jobs), the append-only
index.jsonl (one record per finished attempt, written as each job finishes) and
jobs/<id>/result.json + trajectory.npz. A record is appended only after its job's files are
in place, so every record's files exist; a crash loses at most the jobs in flight.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from pathlib import Path

from rolling_drake.workflows.output import (
    DEFAULT_OUTPUT_ROOT,
    OutputDirectoryError,
    jsonable,
    safe_name,
    write_json_atomic,
)

INDEX_NAME = "index.jsonl"
STUDY_NAME = "study.json"
LOCK_NAME = ".rolling_drake.lock"
# The index records a job's own metrics only when they are plain scalars.
SCALAR = (bool, int, float, str, type(None))


def default_study_dir(name: str) -> Path:
    """./rolling_drake_out/batch-<name>/."""
    return DEFAULT_OUTPUT_ROOT / f"batch-{safe_name(name)}"


class StudyStore:
    """The claimed directory of one study (`with StudyStore(path, study, jobs, resume) as s`).

    On entry: an exclusive lock (a second run into it is refused); a new or empty directory
    gets study.json; an existing study run is refused unless `resume`, and with `resume` the
    stored study hash must equal this study's (a changed study file is refused).
    """

    def __init__(self, path, study, jobs, *, resume: bool):
        self.path = Path(path)
        self.study, self.jobs, self.resume = study, jobs, resume
        self._lock = None

    def __enter__(self) -> StudyStore:
        path = self.path
        if path.exists() and not path.is_dir():
            raise OutputDirectoryError(f"--output-dir {path}: exists and is not a directory")
        try:
            path.mkdir(parents=True, exist_ok=True)
            self._lock = open(path / LOCK_NAME, "a")  # noqa: SIM115 - held until __exit__
        except OSError as e:
            raise OutputDirectoryError(f"--output-dir {path}: cannot use it: {e}") from e
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as e:
            self._lock.close()
            self._lock = None
            raise OutputDirectoryError(
                f"--output-dir {path}: another rolling-drake batch is writing there"
            ) from e
        try:
            self._check()
        except BaseException:
            self.__exit__()
            raise
        return self

    def _check(self) -> None:
        stored = self.path / STUDY_NAME
        others = [p.name for p in self.path.iterdir() if p.name != LOCK_NAME]
        if stored.is_file() and not (self.path / INDEX_NAME).exists():
            others = []  # a run that recorded no job (e.g. its executor did not start): redo it
            stored.unlink()
        if stored.is_file():
            data = json.loads(stored.read_text())
            if not self.resume:
                raise OutputDirectoryError(
                    f"--output-dir {self.path}: holds a run of study {data.get('name')!r}; "
                    "give --resume to continue it, or another --output-dir"
                )
            if data.get("text_hash") != self.study.text_hash:
                raise OutputDirectoryError(
                    f"--resume: the study file changed since the run in {self.path} (sha256 "
                    f"{data.get('text_hash', '?')[:12]}... then, {self.study.text_hash[:12]}... "
                    "now); run it into another --output-dir"
                )
            return
        if others:
            raise OutputDirectoryError(
                f"--output-dir {self.path}: not empty and holds no study run "
                f"(e.g. {sorted(others)[0]}); choose an empty or new directory"
            )
        write_json_atomic(
            stored,
            {
                "name": self.study.name,
                "source": self.study.source,
                "command": self.study.command,
                "text_hash": self.study.text_hash,
                "jobs": [{"index": j.index, "id": j.id, "axes": j.axes} for j in self.jobs],
            },
        )

    def __exit__(self, *exc) -> None:
        if self._lock is not None:
            with contextlib.suppress(OSError):
                (self.path / LOCK_NAME).unlink()
            self._lock.close()
            self._lock = None

    def records(self) -> list[dict]:
        """Every record of index.jsonl in order (a torn last line, from a crash, is skipped)."""
        index = self.path / INDEX_NAME
        if not index.is_file():
            return []
        out = []
        for line in index.read_text().splitlines():
            with contextlib.suppress(ValueError):
                out.append(json.loads(line))
        return out

    def latest(self) -> dict[str, dict]:
        """The last record of each job id."""
        return {r["id"]: r for r in self.records()}

    def store(self, job, outcome: dict, attempt: int, metrics: list[str]) -> dict:
        """Writes a finished job's files (when it finished) and appends its record."""
        record = {
            "id": job.id,
            "index": job.index,
            "axes": job.axes,
            "state": outcome["state"],
            "status": outcome.get("status"),
            "success": bool(outcome.get("success", False)),
            "metrics": key_metrics(outcome, metrics),
            "error": outcome.get("error"),
            "attempt": attempt,
            "wall_time_s": outcome.get("wall_time_s"),
            "cpu_time_s": outcome.get("cpu_time_s"),
            "host": outcome.get("host"),
            "pid": outcome.get("pid"),
        }
        if outcome["state"] == "finished":
            folder = self.path / "jobs" / job.id
            folder.mkdir(parents=True, exist_ok=True)
            artifacts = []
            if outcome.get("npz"):
                tmp = folder / ".trajectory.npz.tmp"
                tmp.write_bytes(outcome["npz"])
                os.replace(tmp, folder / "trajectory.npz")
                artifacts.append("trajectory.npz")
            (folder / "scenario.yaml").write_text(job.scenario_yaml)
            result = dict(outcome.get("result") or {})
            result |= {"job": {"id": job.id, "index": job.index, "axes": job.axes}}
            result |= {"seed": job.seed, "artifacts": [*artifacts, "scenario.yaml", "result.json"]}
            write_json_atomic(folder / "result.json", result)
        line = json.dumps(jsonable(record), allow_nan=False) + "\n"
        with open(self.path / INDEX_NAME, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        return jsonable(record)


def key_metrics(outcome: dict, metrics: list[str]) -> dict:
    """The study's metrics of a job (its result.json's fields of those names, plus the job's
    wall and CPU time); the plan's `iterations` list counts as its length."""
    result = outcome.get("result") or {}
    out = {}
    for name in metrics:
        value = result.get(name, outcome.get(name))
        if isinstance(value, list) and name == "iterations":
            value = len(value)
        if isinstance(value, SCALAR):
            out[name] = value
    out["wall_time_s"] = outcome.get("wall_time_s")
    out["cpu_time_s"] = outcome.get("cpu_time_s")
    return out
