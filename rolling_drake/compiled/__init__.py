"""Generated C for the rolling kinematics and dynamics: code generation, build, cache, loading.

Modules: `c_code` (SSA programs printed as C), `build` (compiler, cache, the library wrapper,
the no-compiler policy), `kinematics` (CompiledFirstOrder: q' = F(q) Omega, its Jacobian and a
DOP853 integrator), `dynamics` (CompiledRollingDynamics: s', the contact wrench, d s'/d(s, u)
and the sampled observables), `batch` (BatchDynamics over knots, for the planners) and `dop853`
(the Dormand-Prince 8(5,3) coefficients), `station` (the planar station's fast paths:
CompiledStationDynamics, the coupled arm + object equations of PlanarStationPlant;
CompiledArmTerms, the closed-form 3R arm; CompiledPlanarModel, a PlanarRollingModel).

Without a C compiler the Python models run instead, with one FastPathWarning per process saying
how to get the fast path; `fast_path_available()` and `fast_path_reason()` report which path
runs. `ROLLING_DRAKE_CC` names the compiler (`ROLLING_DRAKE_CC=/nonexistent` simulates a machine
without one) and `ROLLING_DRAKE_CACHE_DIR` the cache directory.
"""

from rolling_drake.compiled.batch import BatchDynamics, PythonBatchDynamics
from rolling_drake.compiled.build import (
    CompilationError,
    CompilerNotFoundError,
    FastPathWarning,
    cache_directory,
    fast_path_available,
    fast_path_reason,
    find_c_compiler,
)
from rolling_drake.compiled.dynamics import (
    CompiledRollingDynamics,
    SingularContactSystemError,
    fast_dynamics,
)
from rolling_drake.compiled.kinematics import CompiledFirstOrder, compiled_first_order
from rolling_drake.compiled.station import (
    CompiledArmTerms,
    CompiledPlanarModel,
    CompiledStationDynamics,
)

__all__ = [
    "BatchDynamics",
    "CompiledArmTerms",
    "CompiledPlanarModel",
    "CompiledStationDynamics",
    "CompilationError",
    "CompiledFirstOrder",
    "CompiledRollingDynamics",
    "CompilerNotFoundError",
    "FastPathWarning",
    "PythonBatchDynamics",
    "SingularContactSystemError",
    "cache_directory",
    "compiled_first_order",
    "fast_dynamics",
    "fast_path_available",
    "fast_path_reason",
    "find_c_compiler",
]
