"""Building generated C into a cached shared library (the compiled kinematics and dynamics).

Sources are compiled with the system compiler (`$CC`, else cc/gcc) with -fPIC -std=c99, the
values translation unit at -O2 and the large Jacobian one at -O1 (which halves its compile
time), in parallel, then linked into one library. Libraries are cached in
`$XDG_CACHE_HOME/rolling_drake` (default ~/.cache/rolling_drake, else a per-user temp directory)
under the hash of sources and flags; a cached library is reused without compiling.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from rolling_drake.errors import RollingDrakeError

CFLAGS = ("-fPIC", "-std=c99")
# Optimization per translation unit: the keys of the sources passed to compile_library.
OPTIMIZATION = {"eval": "-O2", "jacobian": "-O1"}


class CompilerNotFoundError(RollingDrakeError, RuntimeError):
    """No C compiler on PATH: use the Python model instead."""


class CompilationError(RollingDrakeError, RuntimeError):
    """The generated C source did not compile or load: use the Python model instead."""


def find_c_compiler() -> str | None:
    """The C compiler used: `$CC` if set (and found), else cc or gcc on PATH; None if none."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


def cache_directory() -> Path:
    """Per-user cache for compiled models: $XDG_CACHE_HOME/rolling_drake or ~/.cache/...;
    a per-user temp directory when neither is writable."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    for candidate in (Path(base) / "rolling_drake", _temp_cache()):
        try:
            candidate.mkdir(parents=True, exist_ok=True)
            if os.access(candidate, os.W_OK):
                return candidate
        except OSError:
            continue
    raise CompilationError("no writable cache directory for compiled rolling models")


def _temp_cache() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"rolling_drake-{uid}"


def compile_library(sources: dict[str, str], what: str) -> tuple[Path, float]:
    """(path of the shared library, seconds spent compiling: 0 when cached).

    Args:
        sources: translation units keyed as OPTIMIZATION ("eval", "jacobian").
        what: the model's name for error messages (e.g. "CompiledRollingDynamics").
    """
    compiler = find_c_compiler()
    if compiler is None:
        raise CompilerNotFoundError(
            f"{what} needs a C compiler (cc or gcc on PATH, or $CC); none was found: use the "
            "Python model instead"
        )
    text = "\n".join([*sources.values(), *CFLAGS, *OPTIMIZATION.values()])
    key = hashlib.sha256(text.encode()).hexdigest()[:24]
    directory = cache_directory()
    library = directory / f"rolling_{key}.so"
    if library.exists():
        return library, 0.0
    start = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix=f"rolling_{key}_", dir=directory))
    try:
        objects, jobs = [], []
        for name, source in sources.items():
            c_file, o_file = work / f"{name}.c", work / f"{name}.o"
            c_file.write_text(source)
            objects.append(str(o_file))
            command = [compiler, OPTIMIZATION[name], *CFLAGS, "-c", "-o", str(o_file), str(c_file)]
            jobs.append((command, _spawn(command)))
        for command, job in jobs:
            _finish(command, job)
        tmp = work / "model.so"
        _finish(link := [compiler, "-shared", "-o", str(tmp), *objects, "-lm"], _spawn(link))
        os.replace(tmp, library)  # atomic: concurrent builds of the same model are safe
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return library, time.perf_counter() - start


def load_library(sources: dict[str, str], what: str) -> tuple[ctypes.PyDLL, Path, float]:
    """(the loaded library, its path, seconds spent compiling) of compile_library's output.
    The library is loaded with ctypes.PyDLL: calls keep the GIL, so per-object buffers stay
    race-free."""
    library, cc_seconds = compile_library(sources, what)
    try:
        return ctypes.PyDLL(str(library)), library, cc_seconds
    except OSError as err:
        raise CompilationError(
            f"loading the compiled {what} library {library} failed: {err}"
        ) from err


def _spawn(command):
    try:
        return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    except OSError as err:
        raise CompilationError(f"running the C compiler {command[0]} failed: {err}") from err


def _finish(command, job) -> None:
    try:
        _, stderr = job.communicate(timeout=600)
    except subprocess.TimeoutExpired as err:
        job.kill()
        raise CompilationError(f"the C compiler timed out: {' '.join(command)}") from err
    if job.returncode != 0:
        raise CompilationError(
            f"the C compiler failed (exit {job.returncode}) on {' '.join(command)}; use the "
            f"Python model instead. Compiler output:\n{stderr[-2000:]}"
        )
