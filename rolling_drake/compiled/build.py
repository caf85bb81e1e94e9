"""Building generated C into a cached shared library, loading it, and the no-compiler policy.

Compiler: `$ROLLING_DRAKE_CC` when set (and then only it: `ROLLING_DRAKE_CC=/nonexistent`
simulates a machine without a C compiler), else `$CC`, else cc or gcc on PATH. Sources are
compiled with -fPIC -std=c99, the values translation unit at -O2 and the large Jacobian one at
-O1 (which halves its compile time), in parallel, then linked into one library.

Cache: `$ROLLING_DRAKE_CACHE_DIR` when set, else `$XDG_CACHE_HOME/rolling_drake` (default
~/.cache/rolling_drake), else a per-user temp directory; a library is named by the hash of its
sources and flags, so it is built once per geometry and model. Safe when several processes start
at once: the build holds an exclusive lock on the library's lock file (fcntl.flock; the second
process waits, then finds the library built), compiles in a private temp directory and renames
the library into place atomically; a sidecar file records its size and SHA-256, and a cached
library that does not match it (truncated, corrupt) or fails to load is rebuilt.

Policy when no C compiler is present (or compiling fails): the Python models run instead, and
`notify_python_fallback` says so once per process, with how to get the fast path
(FastPathWarning). `fast_path_available()` and `fast_path_reason()` report which path runs.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError

try:
    import fcntl
except ImportError:  # not POSIX: builds are still atomic, only not deduplicated
    fcntl = None

CFLAGS = ("-fPIC", "-std=c99")
# Optimization per translation unit: the keys of the sources passed to compile_library.
OPTIMIZATION = {"eval": "-O2", "jacobian": "-O1"}
COMPILER_VARIABLE = "ROLLING_DRAKE_CC"
CACHE_VARIABLE = "ROLLING_DRAKE_CACHE_DIR"
HOW_TO_GET_THE_FAST_PATH = (
    "install a C compiler (e.g. `apt install gcc`) or point $CC or $ROLLING_DRAKE_CC at one"
)


class CompilerNotFoundError(RollingDrakeError, RuntimeError):
    """No C compiler: use the Python model instead."""


class CompilationError(RollingDrakeError, RuntimeError):
    """The generated C source did not compile or load: use the Python model instead."""


class FastPathWarning(UserWarning):
    """The compiled fast path is unavailable: the (slower) Python models run instead."""


def find_c_compiler() -> str | None:
    """The C compiler used: `$ROLLING_DRAKE_CC` if set (only it), else `$CC` if set and found,
    else cc or gcc on PATH; None if none."""
    forced = os.environ.get(COMPILER_VARIABLE)
    if forced:
        return shutil.which(forced)
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


# A build that failed in this process (the reason): the fast path is then off for the process.
_failure: list[str] = []
_notified: list[str] = []


def fast_path_available() -> bool:
    """True when the compiled kinematics and dynamics can be used: a C compiler is found and
    no compilation has failed in this process."""
    return find_c_compiler() is not None and not _failure


def fast_path_reason() -> str:
    """One line saying which path runs: "compiled with <compiler>", or why the Python
    fallback runs."""
    compiler = find_c_compiler()
    if compiler is None:
        forced = os.environ.get(COMPILER_VARIABLE)
        if forced:
            return f"no C compiler: ${COMPILER_VARIABLE}={forced} is not an executable"
        return "no C compiler found (cc or gcc on PATH, $CC, $ROLLING_DRAKE_CC)"
    if _failure:
        return _failure[0]
    return f"compiled with {compiler}"


def notify_python_fallback(what: str, reason: str | None = None) -> None:
    """Says, once per process (a FastPathWarning), that `what` runs on the Python path and how
    to get the compiled fast path."""
    if _notified:
        return
    _notified.append(what)
    # Attributed to this package, not to a source line: printed as one line.
    warnings.warn_explicit(
        f"{reason or fast_path_reason()}; {what} and every other model run on the slower "
        f"Python path. For the compiled fast path, {HOW_TO_GET_THE_FAST_PATH}.",
        FastPathWarning,
        filename="rolling_drake",
        lineno=0,
        module="rolling_drake.compiled",
    )


def cache_directory() -> Path:
    """The cache for compiled models: $ROLLING_DRAKE_CACHE_DIR, else
    $XDG_CACHE_HOME/rolling_drake or ~/.cache/rolling_drake; a per-user temp directory when
    none of these is writable."""
    forced = os.environ.get(CACHE_VARIABLE)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    candidates = [Path(forced)] if forced else [Path(base) / "rolling_drake", _temp_cache()]
    for candidate in candidates:
        try:
            candidate.mkdir(parents=True, exist_ok=True)
            if os.access(candidate, os.W_OK):
                return candidate
        except OSError:
            continue
    where = f"${CACHE_VARIABLE}={forced}" if forced else "the default cache directories"
    raise CompilationError(f"no writable cache directory for compiled rolling models ({where})")


def _temp_cache() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"rolling_drake-{uid}"


def _digest(path: Path) -> str:
    data = path.read_bytes()
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}"


def _cached(library: Path, sidecar: Path) -> bool:
    """True when the cached library exists and matches its sidecar (size and SHA-256)."""
    try:
        return sidecar.read_text().strip() == _digest(library)
    except OSError:
        return False


@contextlib.contextmanager
def _exclusive(lock_path: Path):
    """Holds an exclusive lock on lock_path (released when the block ends or the process
    dies)."""
    with open(lock_path, "a") as handle:
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(handle, fcntl.LOCK_UN)


def compile_library(sources: dict[str, str], what: str, rebuild: bool = False):
    """(path of the shared library, seconds spent compiling: 0 when cached).

    Args:
        sources: translation units keyed as OPTIMIZATION ("eval", "jacobian").
        what: the model's name for error messages (e.g. "CompiledRollingDynamics").
        rebuild: compile even if a matching library is cached (one that failed to load).
    """
    compiler = find_c_compiler()
    if compiler is None:
        raise CompilerNotFoundError(f"{what}: {fast_path_reason()}; {HOW_TO_GET_THE_FAST_PATH}")
    text = "\n".join([*sources.values(), *CFLAGS, *OPTIMIZATION.values()])
    key = hashlib.sha256(text.encode()).hexdigest()[:24]
    directory = cache_directory()
    library = directory / f"rolling_{key}.so"
    sidecar = directory / f"rolling_{key}.sha256"
    if not rebuild and _cached(library, sidecar):
        return library, 0.0
    with _exclusive(directory / f"rolling_{key}.lock"):
        if not rebuild and _cached(library, sidecar):  # built by another process meanwhile
            return library, 0.0
        start = time.perf_counter()
        work = Path(tempfile.mkdtemp(prefix=f"rolling_{key}_", dir=directory))
        try:
            objects, jobs = [], []
            for name, source in sources.items():
                c_file, o_file = work / f"{name}.c", work / f"{name}.o"
                c_file.write_text(source)
                objects.append(str(o_file))
                command = [
                    compiler, OPTIMIZATION[name], *CFLAGS, "-c", "-o", str(o_file), str(c_file)
                ]  # fmt: skip
                jobs.append((command, _spawn(command)))
            for command, job in jobs:
                _finish(command, job)
            built = work / "model.so"
            _finish(link := [compiler, "-shared", "-o", str(built), *objects, "-lm"], _spawn(link))
            digest = work / "model.sha256"
            digest.write_text(_digest(built) + "\n")
            os.replace(built, library)  # atomic: a reader sees the old file or the new one
            os.replace(digest, sidecar)  # last: the library is complete once this matches it
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return library, time.perf_counter() - start


def load_library(sources: dict[str, str], what: str) -> tuple[ctypes.PyDLL, Path, float]:
    """(the loaded library, its path, seconds spent compiling) of compile_library's output; a
    cached library that fails to load is rebuilt once. Loaded with ctypes.PyDLL: calls keep the
    GIL, so per-object buffers stay race-free.

    Raises:
        CompilerNotFoundError, CompilationError (also recorded: fast_path_available() is then
        False for the rest of the process).
    """
    try:
        library, cc_seconds = compile_library(sources, what)
        try:
            return ctypes.PyDLL(str(library)), library, cc_seconds
        except OSError:
            library, cc_seconds = compile_library(sources, what, rebuild=True)
        try:
            return ctypes.PyDLL(str(library)), library, cc_seconds
        except OSError as err:
            raise CompilationError(
                f"loading the compiled {what} library {library} failed: {err}"
            ) from err
    except CompilationError as err:
        if not _failure:
            _failure.append(f"the C build failed ({str(err).splitlines()[0]})")
        raise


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


# ---- the one wrapper of the generated libraries ------------------------------------------
POINTER = ctypes.c_void_p
LONG = ctypes.c_long


def address(a: np.ndarray) -> int:
    """The data address of a contiguous array, for a ctypes pointer argument."""
    return a.__array_interface__["data"][0]


def float_rows(X, width: int, name: str) -> np.ndarray:
    """X as a contiguous (N, width) float array (ValueError naming `name` otherwise)."""
    X = np.ascontiguousarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != width:
        raise ValueError(f"batch: {name} must be (N, {width}), got shape {X.shape}")
    return X


def float_row_pairs(X, nx: int, x_name: str, U, nu: int, u_name: str):
    """(X (N, nx), U (N, nu)) as contiguous float arrays with as many rows (ValueError)."""
    X, U = float_rows(X, nx, x_name), float_rows(U, nu, u_name)
    if len(U) != len(X):
        raise ValueError(
            f"batch: {x_name} and {u_name} must have as many rows, got {len(X)}, {len(U)}"
        )
    return X, U


class CompiledLibrary:
    """A generated C library (built once, cached) with its functions' signatures.

    Every generated function returns an int status (0: success); batch functions take the
    number of rows first and a `long* bad` (the failing row) before their check_range flag.

    Args:
        sources: translation units keyed as OPTIMIZATION.
        what: the model's name for error messages.
        signatures: function name -> ctypes argtypes.

    Attributes:
        path: the library file. compile_seconds: time spent compiling (0 when cached).
    """

    def __init__(self, sources: dict[str, str], what: str, signatures: dict[str, list]):
        self._lib, self.path, self.compile_seconds = load_library(sources, what)
        self.functions = {}
        for name, argtypes in signatures.items():
            function = getattr(self._lib, name)
            function.argtypes = argtypes
            self.functions[name] = function

    def batch(self, name: str, n: int, arrays, check_range=None) -> tuple[int, int]:
        """(status, failing row) of a batch function called on n rows of `arrays` (the
        contiguous float arrays of its pointer arguments, in order)."""
        bad = ctypes.c_long(-1)
        args = [n, *(address(a) for a in arrays), ctypes.addressof(bad)]
        if check_range is not None:
            args.append(bool(check_range))
        return self.functions[name](*args), bad.value
