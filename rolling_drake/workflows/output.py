"""Output directories of the commands: claimed under a lock, cleaned of an earlier run, written
with result.json last and atomically.

Rules (RD-10): an output path that does not exist is created; an existing empty directory is
used; a directory that holds an earlier rolling_drake run (a result.json whose `artifacts` list
every file in it) is cleaned of that run's files first, and the caller is told so; anything else
(a file, a directory with other files, a run in progress in another process) is refused with an
OutputDirectoryError naming the path. result.json is strict JSON: non-finite numbers become
null.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import signal
import tempfile
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError

LOCK_NAME = ".rolling_drake.lock"
RESULT_NAME = "result.json"
DEFAULT_OUTPUT_ROOT = Path("rolling_drake_out")


class OutputDirectoryError(RollingDrakeError, OSError):
    """An output directory cannot be used (a file, someone else's files, another run's lock)."""


def safe_name(name: str) -> str:
    """A file-name component from a scenario or experiment name: no separators, no leading dots
    (so `../x` cannot leave the output root), at most 80 characters."""
    cleaned = re.sub(r"\.{2,}", "_", re.sub(r"[^A-Za-z0-9_.+-]", "_", str(name))).lstrip(".")
    return cleaned[:80] or "unnamed"


def default_output_dir(command: str, name: str) -> Path:
    """./rolling_drake_out/<command>-<name>/ with the name made safe."""
    return DEFAULT_OUTPUT_ROOT / f"{command}-{safe_name(name)}"


def jsonable(value):
    """value with every float made strict-JSON-safe (non-finite -> None), through dicts, lists,
    tuples, numpy arrays and numpy scalars."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        return x if math.isfinite(x) else None
    if isinstance(value, Path):
        return str(value)
    return value


def floats(x) -> list[float]:
    """A flat list of floats (for JSON fields holding vectors)."""
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def _listed_files(result_path: Path) -> set[str] | None:
    """The `artifacts` of an earlier run's result.json, or None if it is not one."""
    try:
        data = json.loads(result_path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    artifacts = data.get("artifacts") if isinstance(data, dict) else None
    if not isinstance(artifacts, list) or not all(isinstance(a, str) for a in artifacts):
        return None
    return set(artifacts)


def _files_under(root: Path) -> set[str]:
    return {
        str(p.relative_to(root))
        for p in root.rglob("*")
        if (p.is_file() or p.is_symlink()) and p.name != LOCK_NAME
    }


class OutputDirectory:
    """A claimed output directory: `with OutputDirectory(path) as out: ...`.

    On entry the directory is created or checked (see the module docstring) and an exclusive
    lock is taken (fcntl on DIR/.rolling_drake.lock), so a second run into the same directory is
    refused instead of interleaving its files. An earlier run's files are removed by `clean()`,
    which the writers call before the first file; `cleaned` lists them.

    Args:
        path: the directory.
        protect: paths that must not lie inside the directory or contain it (e.g. the saved
            plan a stabilization reads: writing there would destroy it).
    """

    def __init__(self, path, *, protect=()):
        self.path = Path(path)
        self.protect = [Path(p) for p in protect if p is not None]
        self.cleaned: list[str] = []
        self._earlier: set[str] = set()
        self._lock_file = None

    def __enter__(self) -> OutputDirectory:
        path = self.path
        for other in self.protect:
            a, b = path.resolve(), other.resolve()
            if a == b or a in b.parents or b in a.parents:
                raise OutputDirectoryError(
                    f"--output-dir {path}: overlaps {other}, which this run reads "
                    "(writing there would destroy it); choose another directory"
                )
        if path.exists() and not path.is_dir():
            raise OutputDirectoryError(f"--output-dir {path}: exists and is not a directory")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputDirectoryError(f"--output-dir {path}: cannot create it: {e}") from e
        try:
            self._lock_file = open(path / LOCK_NAME, "a")  # noqa: SIM115 - held until __exit__
            fcntl.flock(self._lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as e:
            self._lock_file.close()
            self._lock_file = None
            raise OutputDirectoryError(
                f"--output-dir {path}: another rolling-drake run is writing there"
            ) from e
        except OSError as e:
            raise OutputDirectoryError(f"--output-dir {path}: cannot lock it: {e}") from e
        try:
            self._earlier = self._earlier_run()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _earlier_run(self) -> set[str]:
        """The files of the earlier run in the directory (empty if none); refuses others."""
        present = _files_under(self.path)
        if not present:
            return set()
        listed = _listed_files(self.path / RESULT_NAME)
        if listed is None:
            raise OutputDirectoryError(
                f"--output-dir {self.path}: not empty and holds no earlier rolling-drake run "
                f"({len(present)} file(s), e.g. {sorted(present)[0]}); choose an empty or new "
                "directory"
            )
        foreign = present - listed
        if foreign:
            raise OutputDirectoryError(
                f"--output-dir {self.path}: holds files that are not the earlier run's "
                f"({', '.join(sorted(foreign)[:3])}); choose an empty or new directory"
            )
        return present

    def clean(self) -> None:
        """Removes the earlier run's files (once; the writers call it before writing), so a
        run that fails before writing leaves the earlier run intact."""
        present, self._earlier = self._earlier, set()
        # result.json first: a crash part-way leaves a directory without a result, not a
        # result that lists deleted files.
        for name in [RESULT_NAME, *sorted(present - {RESULT_NAME})] if present else []:
            (self.path / name).unlink(missing_ok=True)
            self.cleaned.append(name)
        for d in sorted((p for p in self.path.rglob("*") if p.is_dir()), reverse=True):
            with contextlib.suppress(OSError):
                d.rmdir()  # only the earlier run's now-empty subdirectories

    def __exit__(self, *exc) -> None:
        if self._lock_file is not None:
            with contextlib.suppress(OSError):
                (self.path / LOCK_NAME).unlink()
            self._lock_file.close()
            self._lock_file = None


def write_json_atomic(path, data: dict) -> Path:
    """Writes strict JSON to path through a temporary file and a rename, with Ctrl-C held off
    for the rename, so a reader sees either the old file or the whole new one."""
    path = Path(path)
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with _sigint_deferred():
        try:
            # mkstemp creates the file 0600; result.json gets the mode any other file would.
            os.fchmod(fd, 0o666 & ~_umask())
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _sigint_deferred():
    """Holds SIGINT until the block ends (main thread only), then re-raises it."""
    try:
        previous = signal.getsignal(signal.SIGINT)
        received = []
        signal.signal(signal.SIGINT, lambda *_: received.append(True))
    except ValueError:  # not the main thread: signals cannot be handled here anyway
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            raise KeyboardInterrupt


class ArtifactWriter:
    """Writes a run's files one by one into a claimed directory, recording each in `artifacts`.

    A Ctrl-C while a file is written stops the remaining files (the one being written is
    removed); `finish()` then still writes result.json, listing exactly the files present, with
    `interrupted_while_writing` set. A file whose writer fails (e.g. a plot of unusual data) is
    removed and named with its one-line error in result.json's `artifacts_failed`; the other
    files and result.json are still written, so a run's numbers are never lost to a figure.
    """

    def __init__(self, out: OutputDirectory):
        out.clean()
        self.out = out
        self.path = out.path
        self.artifacts: list[str] = []
        self.interrupted = False
        self.skipped: list[str] = []
        self.failed: dict[str, str] = {}

    def add(self, name: str, write) -> bool:
        """Runs write(path) for DIR/name unless an earlier file was interrupted; records it.
        write may return False to say it wrote nothing (e.g. Meshcat could not start)."""
        if self.interrupted:
            self.skipped.append(name)
            return False
        target = self.path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            written = write(target)
        except KeyboardInterrupt:
            self.interrupted = True
            self.skipped.append(name)
            with contextlib.suppress(OSError):
                target.unlink()
            return False
        except Exception as e:  # noqa: BLE001 - one file's failure must not lose the run
            message = str(e).splitlines()[0][:300] if str(e) else ""
            self.failed[name] = f"{type(e).__name__}: {message}"
            with contextlib.suppress(OSError):
                target.unlink()
            return False
        if written is False:
            return False
        self.artifacts.append(name)
        return True

    def add_existing(self, names) -> None:
        """Records files already written into the directory by another writer."""
        self.artifacts.extend(n for n in names if n not in self.artifacts)

    def finish(self, result: dict) -> dict:
        """Adds `artifacts`, `output_dir` (and the interruption) to result and writes
        result.json last. Returns the dictionary written."""
        result = dict(result)
        if self.out.cleaned:
            result["cleaned_earlier_run"] = len(self.out.cleaned)
        if self.interrupted:
            result["interrupted_while_writing"] = True
            result["not_written"] = list(self.skipped)
        if self.failed:
            result["artifacts_failed"] = dict(self.failed)
        result["artifacts"] = [*self.artifacts, RESULT_NAME]
        result["output_dir"] = str(self.path)
        write_json_atomic(self.path / RESULT_NAME, result)
        return jsonable(result)
