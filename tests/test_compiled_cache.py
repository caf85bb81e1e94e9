"""The compiled-library cache: built once when processes start at once, a corrupt library is
rebuilt (fresh caches via ROLLING_DRAKE_CACHE_DIR, in subprocesses)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rolling_drake.compiled import find_c_compiler
from rolling_drake.compiled.build import CACHE_VARIABLE

if find_c_compiler() is None:
    pytest.skip("no C compiler (cc/gcc/$CC) on PATH", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
# Builds the compiled kinematics of a sphere on a plane and reports the build and one value.
SCRIPT = """
import json, sys
from rolling_drake.compiled import CompiledFirstOrder
from rolling_drake.geometry import Plane, Sphere
from rolling_drake.kinematics import RollingPair

pair = RollingPair(object=Sphere(1.25), hand=Plane())
model = CompiledFirstOrder(pair)
q = [1.2, 0.3, 0.1, -0.2, 0.4]
print(json.dumps({
    "cc": model.timings["cc"],
    "library": str(model.library_path),
    "qdot": model.first_order(q, [0.3, -0.7]).tolist(),
    "python": pair.first_order(q, [0.3, -0.7, 0.0]).tolist(),
}))
"""


def _start(cache: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{CACHE_VARIABLE: str(cache)})
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def _result(process: subprocess.Popen) -> dict:
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_two_processes_building_one_new_library_at_once_compile_it_once(tmp_path):
    cache = tmp_path / "cache"
    first, second = _start(cache), _start(cache)
    a, b = _result(first), _result(second)
    assert a["library"] == b["library"]
    compiled = [r["cc"] > 0 for r in (a, b)]
    assert sorted(compiled) == [False, True]  # one compiled, the other waited and loaded it
    for r in (a, b):
        assert r["qdot"] == pytest.approx(r["python"], rel=1e-12, abs=1e-14)
    # Only the library, its size/SHA-256 sidecar and its lock file: no temporary build left.
    assert sorted(p.suffix for p in cache.iterdir()) == [".lock", ".sha256", ".so"]


def test_a_truncated_cached_library_is_rebuilt_not_loaded(tmp_path):
    cache = tmp_path / "cache"
    built = _result(_start(cache))
    library = Path(built["library"])
    size = library.stat().st_size
    library.write_bytes(library.read_bytes()[: size // 3])  # e.g. a disk that filled up
    again = _result(_start(cache))
    assert again["cc"] > 0 and again["library"] == built["library"]
    assert library.stat().st_size == size
    assert again["qdot"] == pytest.approx(built["qdot"], rel=0, abs=0)
    # Garbage in place of the library (its sidecar no longer matches) is rebuilt as well.
    library.write_bytes(b"\0" * size)
    assert _result(_start(cache))["cc"] > 0
