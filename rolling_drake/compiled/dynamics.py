"""A compiled float (and AutoDiffXd) fast path for RollingDynamics.

The Python model is traced symbolically once per model: with s (22), u (6) and the solve's
unknowns x (6) as pydrake.symbolic Variables, `RollingDynamics.derivative_and_wrench` runs with
its one numeric step, the solve of A x = b, replaced by a probe (its `linear_solve` argument)
that records A(s, u), b(s, u) and returns x; the result is s'(s, u, x) and the wrench(s, u, x),
exactly the model's own code path.
The expressions are flattened into one SSA program with common subexpressions shared
(rolling_drake.geometry.codegen.ssa_program) and printed as C:

  * values: the x-free nodes (A, b and all geometry), then A x = b by Gaussian elimination with
    partial pivoting (a singular matrix is an error code), then the x-dependent nodes;
  * Jacobian d s'/d(s, u) (22 x 28): forward-mode differentiation of the same program, emitted
    at the source level with static sparsity (a node only carries derivatives w.r.t. the inputs it
    depends on; geometry nodes depend on q only), and implicit differentiation of the solve,
    dx = A^-1 (db - dA x), reusing A's LU factors. No symbolic inverse, no symbolic Jacobian.
  * observables of sampled states (observables_batch): the energy, the contact point in space
    and the constraint residuals, traced from the same model methods.

The C source is compiled, cached and loaded by rolling_drake.compiled.build (CompiledLibrary).
`fast_dynamics(model)` gives the compiled model, or the Python one without a C compiler. The
chart-range, chart-regularity and contact-degeneracy checks of the Python model are compiled as
guards (rolling_drake.compiled.kinematics.contact_guards); when one fails the Python model is
evaluated at that state so the caller sees its named error (OutOfChartError, ...).
"""

from __future__ import annotations

import ctypes
import time

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from rolling_drake.compiled.build import (
    LONG,
    POINTER,
    CompilationError,
    CompiledLibrary,
    CompilerNotFoundError,
    address,
    fast_path_available,
    float_row_pairs,
    float_rows,
    notify_python_fallback,
)
from rolling_drake.compiled.c_code import c_partial, c_reference, c_value
from rolling_drake.compiled.kinematics import contact_guards
from rolling_drake.dynamics.lie import rpy_rotation
from rolling_drake.dynamics.rolling_dynamics import RollingDynamics
from rolling_drake.errors import NonFiniteError, RollingDrakeError
from rolling_drake.geometry.codegen import SsaNode, drake_namespace, ssa_program
from rolling_drake.kinematics.rolling_pair import ContactEvaluation

NS, NU, NX = 22, 6, 6
NJ = NS + NU  # Jacobian columns: d/ds then d/du
# A pivot below this times max |A_ij| makes the 6x6 contact system singular.
PIVOT_TOLERANCE = 1e-13

_OK, _SINGULAR, _BAD_INPUT, _BAD_OUTPUT, _GUARD0 = 0, 1, 2, 3, 10


class SingularContactSystemError(RollingDrakeError, ValueError):
    """The 6x6 contact dynamics system (Eq 5.8/5.9) is singular at the state."""


# ---- tracing -------------------------------------------------------------------------------
def _trace(model: RollingDynamics):
    """Symbolic (A, b, s', wrench, guards) with s, u, x as Variables (see the module docstring)."""
    s = [Variable(f"s{i}") for i in range(NS)]
    u = [Variable(f"u{i}") for i in range(NU)]
    x = [Variable(f"x{i}") for i in range(NX)]
    se, ue, xe = ([Expression(v) for v in vs] for vs in (s, u, x))
    captured = []

    def probe(A, b):
        captured.append((A, b))
        return list(xe)

    # numpy's object loops report stale floating-point flags as warnings: not ours.
    with np.errstate(all="ignore"):
        sdot, wrench = model.derivative_and_wrench(se, ue, linear_solve=probe)
    if len(captured) != 1:
        raise CompilationError(f"tracing expected one linear solve, saw {len(captured)}")
    A, b = captured[0]
    with np.errstate(all="ignore"):
        ranges, others, descriptions = _guards(model, se)
    variables = (
        [(v, f"s[{i}]") for i, v in enumerate(s)]
        + [(v, f"u[{i}]") for i, v in enumerate(u)]
        + [(v, f"x[{i}]") for i, v in enumerate(x)]
    )
    guards = (ranges, others)
    return np.asarray(A).ravel(), np.asarray(b), sdot, wrench, guards, descriptions, variables


def _trace_observables(model: RollingDynamics) -> tuple[list, list]:
    """(expressions, variables): the energy, the contact point in space (3) and the constraint
    residuals of RollingDynamics.energy, contact_point_space and constraint_residuals, with the
    state s (22) as Variables (the same formulas, written for symbolic scalars: those methods
    convert their results to float)."""
    s = [Variable(f"s{i}") for i in range(NS)]
    se = [Expression(v) for v in s]
    with np.errstate(all="ignore"):
        V = np.asarray(model.object_twist(se))
        _, p_so = model.object_pose_arrays(se)
        energy = 0.5 * (V @ (model.spatial_inertia @ V)) - model.mass * (model.gravity @ p_so)
        R_sh = rpy_rotation(se[0], se[1], se[2], drake_namespace())
        point = np.array(se[3:6]) + R_sh @ np.array(model.pair.hand.position(se[8], se[9]))
        residuals = list(model.constraint_residuals(se))
    return [energy, *point, *residuals], [(v, f"s[{i}]") for i, v in enumerate(s)]


def _observables_source(expressions, variables) -> str:
    """C of rd_observables_batch: N states -> N rows of the traced observables (values only)."""
    program = ssa_program(expressions, variables, prefix="o")
    n = len(program.outputs)
    return "\n".join(
        [
            "static int rd_observe_one(const double* s, double* out) {",
            "  if (!rd_finite(s, 22)) return 2;",
            *(f"  const double {node.name} = {c_value(node)};" for node in program.nodes),
            *(f"  out[{i}] = {c_reference(a)};" for i, a in enumerate(program.outputs)),
            f"  return rd_finite(out, {n}) ? 0 : 3;",
            "}",
            "",
            "/* N states; returns the first error code and its row in *bad (the rest are not",
            "   computed). */",
            "int rd_observables_batch(long n, const double* S, double* OUT, long* bad) {",
            "  for (long i = 0; i < n; ++i) {",
            f"    int code = rd_observe_one(S + 22 * i, OUT + {n} * i);",
            "    if (code) { *bad = i; return code; }",
            "  }",
            "  return 0;",
            "}",
        ]
    )


def _guards(model: RollingDynamics, se):
    """(range guards, other guards, descriptions) of the state's contact coordinates q = s[6:11]
    (range checks are skipped with check_range=False); see contact_guards."""
    q = se[6:11]
    m = drake_namespace()
    ev = ContactEvaluation(model.pair, q, m, False, check_range=False)
    return contact_guards(model.pair, q, ev, m)


# ---- C printing ----------------------------------------------------------------------------
_C_PRELUDE = f"""/* Generated by rolling_drake.compiled.dynamics: do not edit. */
#include <math.h>
#include <float.h>

static int rd_lu(double* a, int* piv) {{
  double scale = 0.0;
  for (int i = 0; i < 36; ++i) {{
    double v = fabs(a[i]);
    if (!(v <= DBL_MAX)) return 1;
    if (v > scale) scale = v;
  }}
  for (int k = 0; k < 6; ++k) {{
    int p = k;
    double best = fabs(a[k * 6 + k]);
    for (int i = k + 1; i < 6; ++i) {{
      double v = fabs(a[i * 6 + k]);
      if (v > best) {{ best = v; p = i; }}
    }}
    if (!(best > {PIVOT_TOLERANCE!r} * scale)) return 1;
    piv[k] = p;
    if (p != k) {{
      for (int j = 0; j < 6; ++j) {{
        double tmp = a[k * 6 + j]; a[k * 6 + j] = a[p * 6 + j]; a[p * 6 + j] = tmp;
      }}
    }}
    for (int i = k + 1; i < 6; ++i) {{
      double f = a[i * 6 + k] / a[k * 6 + k];
      a[i * 6 + k] = f;
      for (int j = k + 1; j < 6; ++j) a[i * 6 + j] -= f * a[k * 6 + j];
    }}
  }}
  return 0;
}}

/* Solves A X = B in place for B (6 x nc, row-major) with rd_lu's factors. */
static void rd_lu_solve(const double* a, const int* piv, double* b, int nc) {{
  for (int k = 0; k < 6; ++k) {{
    if (piv[k] != k) {{
      for (int c = 0; c < nc; ++c) {{
        double tmp = b[k * nc + c]; b[k * nc + c] = b[piv[k] * nc + c]; b[piv[k] * nc + c] = tmp;
      }}
    }}
  }}
  for (int i = 1; i < 6; ++i)
    for (int j = 0; j < i; ++j)
      for (int c = 0; c < nc; ++c) b[i * nc + c] -= a[i * 6 + j] * b[j * nc + c];
  for (int i = 5; i >= 0; --i) {{
    for (int j = i + 1; j < 6; ++j)
      for (int c = 0; c < nc; ++c) b[i * nc + c] -= a[i * 6 + j] * b[j * nc + c];
    for (int c = 0; c < nc; ++c) b[i * nc + c] /= a[i * 6 + i];
  }}
}}

static int rd_finite(const double* v, int n) {{
  for (int i = 0; i < n; ++i) if (!(fabs(v[i]) <= DBL_MAX)) return 0;
  return 1;
}}
"""


class _CProgram:
    """Prints the traced model as C functions (values; values + Jacobian)."""

    def __init__(self, A, b, sdot, wrench, guards, variables):
        ranges, others = guards
        self.num_range_guards = len(ranges)
        outputs = [*A, *b, *sdot, *wrench, *ranges, *others]
        program = ssa_program(outputs, variables)
        out = list(program.outputs)
        self.A, self.b = out[:36], out[36:42]
        self.sdot, self.wrench = out[42:64], out[64:70]
        self.guards = out[70:]
        # Static sparsity: the Jacobian columns (0..27) each node depends on; x is dense.
        self.deps: dict[str, tuple[int, ...]] = {}
        for i in range(NS):
            self.deps[f"s[{i}]"] = (i,)
        for i in range(NU):
            self.deps[f"u[{i}]"] = (NS + i,)
        for i in range(NX):
            self.deps[f"x[{i}]"] = tuple(range(NJ))
        uses_x: dict[str, bool] = {f"x[{i}]": True for i in range(NX)}
        self.pre: list[SsaNode] = []
        self.post: list[SsaNode] = []
        for node in program.nodes:
            names = [a for a in node.args if type(a) is str]
            cols = sorted({k for a in names for k in self.deps.get(a, ())})
            self.deps[node.name] = tuple(cols)
            post = any(uses_x.get(a, False) for a in names)
            uses_x[node.name] = post
            (self.post if post else self.pre).append(node)
        if any(uses_x.get(g, False) for g in self.guards + self.A + self.b if type(g) is str):
            raise CompilationError("A, b or a guard depends on the solve's unknowns")
        self.num_nodes = len(program.nodes)
        self.num_derivative_terms = 0
        self.slots: dict = {}
        self.workspace_size = 0

    # -- helpers
    def _d(self, name, k: int) -> str | None:
        """The C reference to d name / d column k (Jacobian workspace), or None when zero."""
        if type(name) is not str or k not in self.deps.get(name, ()):
            return None
        if name.startswith("s[") or name.startswith("u["):
            return "1.0"
        if name.startswith("x["):
            return f"dx[{int(name[2:-1]) * NJ + k}]"
        return f"w[{self.slots[(name, 'd')] + k - self.deps[name][0]}]"

    def _v(self, a) -> str:
        """The C reference to a value: a constant, an input, a local (values) or a slot."""
        if type(a) is float:
            return c_reference(a)
        return f"w[{self.slots[a]}]" if self.slots and a in self.slots else a

    def _renamed(self, n: SsaNode) -> SsaNode:
        args = tuple(a if type(a) is float else self._v(a) for a in n.args)
        return SsaNode(self._v(n.name), n.op, args)

    def _range(self, name) -> tuple[int, int]:
        cols = self.deps[name]
        return cols[0], cols[-1] + 1

    def _derivative_lines(self, n: SsaNode) -> list[str]:
        """d n / d columns lo..hi-1 (a contiguous row in w): partial * d argument, summed as
        short loops over each argument's column range (compact code that compiles fast)."""
        lo, hi = self._range(n.name)
        base = self.slots[(n.name, "d")]
        r = self._renamed(n)
        lines, first = [], True
        for i, a in enumerate(n.args):
            if type(a) is not str or not self.deps.get(a):
                continue
            p = "1.0" if n.op == "add" else c_partial(r, i)
            if n.op != "add":
                lines.append(f"    const double p{i} = {p};")
                p = f"p{i}"
            self.num_derivative_terms += len(self.deps[a])
            if a.startswith("s[") or a.startswith("u["):
                k = self.deps[a][0]
                if first:
                    lines.append(f"    for (int k = 0; k < {hi - lo}; ++k) w[{base} + k] = 0.0;")
                    first = False
                lines.append(f"    w[{base + k - lo}] += {p};")
                continue
            if a.startswith("x["):
                alo, ahi, src = 0, NJ, f"dx[{int(a[2:-1]) * NJ} + k]"
            else:
                alo, ahi = self._range(a)
                src = f"w[{self.slots[(a, 'd')]} + k]"
            term = src if p == "1.0" else f"{p} * {src}"
            if first and (alo, ahi) == (lo, hi):
                lines.append(f"    for (int k = 0; k < {hi - lo}; ++k) w[{base} + k] = {term};")
            else:
                if first:
                    lines.append(f"    for (int k = 0; k < {hi - lo}; ++k) w[{base} + k] = 0.0;")
                lines.append(
                    f"    for (int k = 0; k < {ahi - alo}; ++k) w[{base + alo - lo} + k] += {term};"
                )
            first = False
        return ["  {", *lines, "  }"]

    def _store(self, target: str, values) -> list[str]:
        return [f"  {target}[{i}] = {self._v(v)};" for i, v in enumerate(values)]

    def _guard_checks(self) -> list[str]:
        lines = []
        for i, g in enumerate(self.guards):
            check = "check_range && " if i < self.num_range_guards else ""
            lines.append(f"  if ({check}!({self._v(g)} > 0.0)) return {_GUARD0 + i};")
        return lines

    def _solve_lines(self) -> list[str]:
        return [
            *self._guard_checks(),
            "  double A[36], x[6];",
            "  int piv[6];",
            *self._store("A", self.A),
            *self._store("x", self.b),
            "  if (rd_lu(A, piv)) return 1;",
            "  rd_lu_solve(A, piv, x, 1);",
        ]

    def _eval_source(self) -> list[str]:
        """Values only, all nodes as locals (small: compiles fast, runs from registers)."""
        self.slots = {}
        return [
            "static int rd_eval_one(const double* s, const double* u, double* sdot, "
            "double* wrench, int check_range) {",
            "  if (!rd_finite(s, 22) || !rd_finite(u, 6)) return 2;",
            *(f"  const double {n.name} = {c_value(n)};" for n in self.pre),
            *self._solve_lines(),
            *(f"  const double {n.name} = {c_value(n)};" for n in self.post),
            *self._store("sdot", self.sdot),
            *self._store("wrench", self.wrench),
            "  return (rd_finite(sdot, 22) && rd_finite(wrench, 6)) ? 0 : 3;",
            "}",
        ]

    def _jacobian_source(self) -> list[str]:
        """Values and forward-mode derivatives in a workspace w, in chunk functions of bounded
        size: one huge straight-line function makes the register allocator (and so the C
        compiler) superlinearly slow."""
        self.slots = {}
        size = 0
        for n in self.pre + self.post:
            self.slots[n.name], size = size, size + 1
            if self.deps[n.name]:
                lo, hi = self._range(n.name)
                self.slots[(n.name, "d")], size = size, size + hi - lo
        self.workspace_size = size
        functions, calls = [], {"pre": [], "post": []}
        for stage, nodes in (("pre", self.pre), ("post", self.post)):
            body: list[str] = []
            for i, n in enumerate(nodes):
                r = self._renamed(n)
                body.append(f"  {r.name} = {c_value(r)};")
                if self.deps[n.name]:
                    body += self._derivative_lines(n)
                if len(body) > _CHUNK_LINES or i == len(nodes) - 1:
                    name = f"rd_{stage}{len(calls[stage])}"
                    functions += [
                        f"static __attribute__((noinline)) void {name}(const double* s, "
                        "const double* u, const double* x, const double* dx, double* w) {",
                        "  (void)s; (void)u; (void)x; (void)dx;",
                        *body,
                        "}",
                        "",
                    ]
                    calls[stage].append(f"  {name}(s, u, x_in, dx, w);")
                    body = []
        # rhs = db - dA x (6 x 28), then dx = A^-1 rhs with the same LU factors.
        rhs = []
        for i in range(6):
            for k in range(NJ):
                terms = [] if self._d(self.b[i], k) is None else [self._d(self.b[i], k)]
                for j in range(6):
                    dA = self._d(self.A[i * 6 + j], k)
                    if dA is not None:
                        terms.append(f"-{dA} * x[{j}]")
                rhs.append(f"  dx[{i * NJ + k}] = {' + '.join(terms) or '0.0'};")
        body = [
            "static int rd_jacobian_one(const double* s, const double* u, double* sdot, "
            "double* wrench, double* J, double* JW, int check_range) {",
            f"  double w[{max(self.workspace_size, 1)}], dx[{6 * NJ}];",
            "  const double* x_in = 0;",
            "  if (!rd_finite(s, 22) || !rd_finite(u, 6)) return 2;",
            *calls["pre"],
            *self._solve_lines(),
            "  x_in = x;",
            *rhs,
            f"  rd_lu_solve(A, piv, dx, {NJ});",
            *calls["post"],
            *self._store("sdot", self.sdot),
            *self._store("wrench", self.wrench),
        ]
        for target, outputs in (("J", self.sdot), ("JW", self.wrench)):
            for i, name in enumerate(outputs):
                for k in range(NJ):
                    body.append(f"  {target}[{i * NJ + k}] = {self._d(name, k) or '0.0'};")
        body += ["  return (rd_finite(sdot, 22) && rd_finite(J, 22 * 28)) ? 0 : 3;", "}"]
        return functions + body

    def sources(self, observables: str) -> dict[str, str]:
        """Two translation units, compiled in parallel: values (-O2, with the `observables`
        source) and Jacobian (-O1)."""
        return {
            "eval": "\n".join([_C_PRELUDE, *self._eval_source(), _C_API_EVAL, observables]),
            "jacobian": "\n".join([_C_PRELUDE, *self._jacobian_source(), _C_API_JACOBIAN]),
        }


_CHUNK_LINES = 300
_C_API_EVAL = """
int rd_eval(const double* s, const double* u, double* sdot, double* wrench, int check_range) {
  return rd_eval_one(s, u, sdot, wrench, check_range);
}

/* su = (s (22), u (6)) in one array (the bytes of a memo key); out = (s' (22), wrench (6)). */
int rd_eval_packed(const double* su, double* out, int check_range) {
  return rd_eval_one(su, su + 22, out, out + 22, check_range);
}

/* N knots; returns the first error code and its knot in *bad (the rest are not computed). */
int rd_eval_batch(long n, const double* S, const double* U, double* SD, double* W, long* bad,
                  int check_range) {
  for (long i = 0; i < n; ++i) {
    int code = rd_eval_one(S + 22 * i, U + 6 * i, SD + 22 * i, W + 6 * i, check_range);
    if (code) { *bad = i; return code; }
  }
  return 0;
}
"""
_C_API_JACOBIAN = """
int rd_jacobian(const double* s, const double* u, double* sdot, double* wrench, double* J,
                double* JW, int check_range) {
  return rd_jacobian_one(s, u, sdot, wrench, J, JW, check_range);
}

int rd_jacobian_batch(long n, const double* S, const double* U, double* SD, double* W,
                      double* J, double* JW, long* bad, int check_range) {
  for (long i = 0; i < n; ++i) {
    int code = rd_jacobian_one(S + 22 * i, U + 6 * i, SD + 22 * i, W + 6 * i,
                               J + 22 * 28 * i, JW + 6 * 28 * i, check_range);
    if (code) { *bad = i; return code; }
  }
  return 0;
}
"""


_INT = ctypes.c_int
SIGNATURES = {
    "rd_eval": [POINTER] * 4 + [_INT],
    "rd_jacobian": [POINTER] * 6 + [_INT],
    "rd_eval_packed": [ctypes.c_char_p, POINTER, _INT],
    "rd_eval_batch": [LONG] + [POINTER] * 5 + [_INT],
    "rd_jacobian_batch": [LONG] + [POINTER] * 7 + [_INT],
    "rd_observables_batch": [LONG] + [POINTER] * 3,
}


class CompiledRollingDynamics:
    """RollingDynamics evaluated by generated C: s', wrench and d s'/d(s, u).

    Args:
        model: the Python RollingDynamics (either friction model). Its parameters (mass,
            inertia, gravity) are compiled in; build a new CompiledRollingDynamics after changing
            them.

    Raises:
        CompilerNotFoundError, CompilationError: no working C compiler; use `model` instead.

    Attributes:
        model: the Python model (every attribute not defined here is delegated to it, so the
            DynamicRollingPlant takes this object in place of the model).
        compile_time_s: wall time to make the model ready (trace + codegen + C compile; the C
            compile is skipped when cached). timings: the breakdown (seconds).
    """

    def __init__(self, model: RollingDynamics):
        if not isinstance(model, RollingDynamics):
            raise TypeError("CompiledRollingDynamics takes a RollingDynamics")
        self.model = model
        start = time.perf_counter()
        A, b, sdot, wrench, guards, self._guard_descriptions, variables = _trace(model)
        traced = time.perf_counter()
        program = _CProgram(A, b, sdot, wrench, guards, variables)
        observables, observed_variables = _trace_observables(model)
        self.num_observables = len(observables)
        self.sources = program.sources(_observables_source(observables, observed_variables))
        generated = time.perf_counter()
        self.library = CompiledLibrary(self.sources, "CompiledRollingDynamics", SIGNATURES)
        self.library_path, cc_seconds = self.library.path, self.library.compile_seconds
        functions = self.library.functions
        self._eval, self._jac = functions["rd_eval"], functions["rd_jacobian"]
        self._eval_packed = functions["rd_eval_packed"]
        # Single calls copy through fixed buffers (their addresses are computed once).
        self._buffers = [np.empty(n) for n in (NS, NU, NS, NU)]
        self._pointers = [address(a) for a in self._buffers]
        # evaluate_packed's memo: the last key, its check_range, and (s', wrench) views of out.
        self._packed_out = np.empty(NS + NU)
        self._packed_pointer = address(self._packed_out)
        self._packed_views = (self._packed_out[:NS], self._packed_out[NS:])
        for view in self._packed_views:
            view.flags.writeable = False
        self._packed_key, self._packed_check = None, None
        self.compile_time_s = time.perf_counter() - start
        self.timings = {
            "trace": traced - start,
            "codegen": generated - traced,
            "cc": cc_seconds,
            "total": self.compile_time_s,
        }
        self.num_nodes = program.num_nodes
        self.num_derivative_terms = program.num_derivative_terms

    num_states = NS
    num_inputs = NU

    @property
    def friction_model(self) -> str:
        return self.model.friction_model

    @property
    def pair(self):
        return self.model.pair

    def __getattr__(self, name):
        if name == "model":  # not yet set (during construction or unpickling)
            raise AttributeError(name)
        return getattr(self.model, name)

    def __repr__(self) -> str:
        return f"CompiledRollingDynamics({self.model.pair}, {self.friction_model!r})"

    # ---- single evaluations ------------------------------------------------------------------
    def derivative_and_wrench(
        self, s, hand_acceleration, check_range: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(s' (22,), contact wrench (6,)), as RollingDynamics.derivative_and_wrench.

        AutoDiffXd inputs get exact derivatives through the compiled Jacobian; symbolic inputs
        are passed to the Python model. check_range=False skips the bounded-range checks.
        """
        bs, bu, bsd, bw = self._buffers
        try:
            bs[:] = s
            bu[:] = hand_acceleration
        except (TypeError, ValueError, RuntimeError):  # wrong size, AutoDiffXd or symbolic
            sv, uv = _floats(s, NS, "state"), _floats(hand_acceleration, NU, "hand_acceleration")
            if sv is None or uv is None:
                return self._derivative_and_wrench_autodiff(s, hand_acceleration, check_range)
            bs[:], bu[:] = sv, uv
        code = self._eval(*self._pointers, 1 if check_range else 0)
        if code:
            self._raise(code, bs.copy(), bu.copy(), check_range)
        return bsd.copy(), bw.copy()

    def evaluate_packed(self, key: bytes, check_range: bool = True):
        """(s' (22,), wrench (6,)) for key = s.tobytes() + u.tobytes() (float64, 28 values).

        The fast path of a simulation's inner loop: the key's bytes are passed to C without a
        copy, and the result is memoized on (key, check_range) (an integrator evaluates the same
        state several times: its last stage, the next step's first, the witnesses). The arrays
        returned are read-only views of one internal buffer, overwritten by the next call with
        another key: copy them to keep them.
        """
        if key == self._packed_key and check_range == self._packed_check:
            return self._packed_views
        if len(key) != 8 * (NS + NU):
            raise ValueError(f"evaluate_packed: key must hold {NS} + {NU} float64 values")
        self._packed_key = None
        code = self._eval_packed(key, self._packed_pointer, 1 if check_range else 0)
        if code:
            su = np.frombuffer(key, dtype=np.float64)
            self._raise(code, su[:NS].copy(), su[NS:].copy(), check_range)
        self._packed_key, self._packed_check = key, check_range
        return self._packed_views

    def state_derivative(self, s, hand_acceleration) -> np.ndarray:
        """s' (22,)."""
        return self.derivative_and_wrench(s, hand_acceleration)[0]

    def contact_wrench(self, s, hand_acceleration) -> np.ndarray:
        """(tau_x, tau_y, tau_z, f_x, f_y, f_z) of the hand on the object in {c_h}."""
        return self.derivative_and_wrench(s, hand_acceleration)[1]

    def jacobian(
        self, s, hand_acceleration, check_range: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s' (22,), d s'/ds (22, 22), d s'/du (22, 6)) at float (s, u)."""
        sdot, J, _, _ = self._jacobian_full(s, hand_acceleration, check_range)
        return sdot, J[:, :NS], J[:, NS:]

    def _jacobian_full(self, s, u, check_range=True):
        sv, uv = _floats(s, NS, "state"), _floats(u, NU, "hand_acceleration")
        if sv is None or uv is None:
            raise TypeError("jacobian: s and u must be float vectors")
        sdot, wrench = np.empty(NS), np.empty(NU)
        J, JW = np.empty((NS, NJ)), np.empty((NU, NJ))
        code = self._jac(*(address(a) for a in (sv, uv, sdot, wrench, J, JW)), bool(check_range))
        if code:
            self._raise(code, sv, uv, check_range)
        return sdot, J, wrench, JW

    def _derivative_and_wrench_autodiff(self, s, u, check_range):
        values = list(s) + list(u)
        if len(values) != NJ:
            raise ValueError(f"state and hand_acceleration must have {NS} + {NU} entries")
        if not all(isinstance(v, (AutoDiffXd, float, int, np.floating)) for v in values):
            return self.model.derivative_and_wrench(s, u, check_range)  # symbolic
        n = max((v.derivatives().size for v in values if isinstance(v, AutoDiffXd)), default=0)
        D = np.zeros((NJ, n))
        for i, v in enumerate(values):
            if isinstance(v, AutoDiffXd) and v.derivatives().size:
                D[i] = v.derivatives()
        flat = [v.value() if isinstance(v, AutoDiffXd) else float(v) for v in values]
        sdot, J, wrench, JW = self._jacobian_full(
            np.array(flat[:NS]), np.array(flat[NS:]), check_range
        )
        dsdot, dwrench = J @ D, JW @ D
        return (
            np.array([AutoDiffXd(sdot[i], dsdot[i]) for i in range(NS)], dtype=object),
            np.array([AutoDiffXd(wrench[i], dwrench[i]) for i in range(NU)], dtype=object),
        )

    # ---- batches -------------------------------------------------------------------------------
    def derivative_and_wrench_batch(
        self, S, U, check_range: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """S (N, 22), U (N, 6) -> (s' (N, 22), wrench (N, 6))."""
        S, U = _batch(S, U)
        n = S.shape[0]
        SD, W = np.empty((n, NS)), np.empty((n, NU))
        code, bad = self.library.batch("rd_eval_batch", n, (S, U, SD, W), check_range)
        if code:
            self._raise(code, S[bad], U[bad], check_range, knot=bad)
        return SD, W

    def state_derivative_batch(self, S, U, check_range: bool = True) -> np.ndarray:
        """S (N, 22), U (N, 6) -> s' (N, 22)."""
        return self.derivative_and_wrench_batch(S, U, check_range)[0]

    def jacobian_batch(self, S, U, check_range: bool = True, with_wrench: bool = False):
        """S (N, 22), U (N, 6) -> (s' (N, 22), d s'/d(s, u) (N, 22, 28): columns 0..21 are
        d/ds, 22..27 d/du); with_wrench=True also returns (wrench (N, 6), its (N, 6, 28))."""
        S, U = _batch(S, U)
        n = S.shape[0]
        SD, W = np.empty((n, NS)), np.empty((n, NU))
        J, JW = np.empty((n, NS, NJ)), np.empty((n, NU, NJ))
        code, bad = self.library.batch("rd_jacobian_batch", n, (S, U, SD, W, J, JW), check_range)
        if code:
            self._raise(code, S[bad], U[bad], check_range, knot=bad)
        return (SD, J, W, JW) if with_wrench else (SD, J)

    def observables_batch(self, S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """S (N, 22) -> (contact points in space (N, 3), energies (N,) [J], max |constraint
        residual| (N,)): RollingDynamics.contact_point_space, energy and the largest
        |constraint_residuals| state by state, in one C call. A state the C code cannot
        evaluate is evaluated by the Python model (which raises its named error, if any)."""
        S = float_rows(S, NS, "S")
        out = np.empty((S.shape[0], self.num_observables))
        start = 0
        while start < S.shape[0]:
            rows = S[start:]
            code, bad = self.library.batch("rd_observables_batch", len(rows), (rows, out[start:]))
            if not code:
                break
            k = start + bad
            model = self.model
            out[k, 0] = model.energy(S[k])
            out[k, 1:4] = model.contact_point_space(S[k])
            out[k, 4:] = model.constraint_residuals(S[k])
            start = k + 1
        return out[:, 1:4], out[:, 0], np.max(np.abs(out[:, 4:]), axis=1)

    # ---- errors --------------------------------------------------------------------------------
    def _raise(self, code: int, s, u, check_range: bool, knot: int | None = None):
        where = "" if knot is None else f"knot {knot}: "
        if code == _SINGULAR:
            raise SingularContactSystemError(
                f"{where}{self.model.pair}: the 6x6 contact dynamics system (Eq 5.8/5.9) is "
                f"singular at s = {np.array2string(np.asarray(s), precision=6)}"
            )
        # The Python model names the problem exactly (same checks, same tolerances).
        try:
            self.model.derivative_and_wrench(np.asarray(s), np.asarray(u), check_range)
        except RollingDrakeError as err:
            if knot is None:
                raise
            raise type(err)(f"{where}{err}") from err
        if code == _BAD_INPUT:
            raise NonFiniteError(f"{where}non-finite state or hand acceleration")
        if code == _BAD_OUTPUT:
            raise NonFiniteError(f"{where}the compiled dynamics produced non-finite values")
        raise RollingDrakeError(f"{where}{self._guard_descriptions[code - _GUARD0]}")


def _floats(x, n: int, name: str) -> np.ndarray | None:
    """x as a contiguous float array of n entries; None for AutoDiffXd/symbolic entries."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
        a = x
    else:
        try:
            a = np.ascontiguousarray(x, dtype=float)
        except (TypeError, ValueError, RuntimeError):
            return None
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {a.shape}")
    return a


def _batch(S, U) -> tuple[np.ndarray, np.ndarray]:
    return float_row_pairs(S, NS, "S", U, NU, "U")


def fast_dynamics(model):
    """The fastest dynamics of a RollingDynamics available here: a new CompiledRollingDynamics
    of it (the C library is cached on disk), or, without a working C compiler, the Python model
    itself (with the one FastPathWarning of the process). Anything else (a compiled model, a
    view) is returned as is."""
    if not isinstance(model, RollingDynamics):
        return model
    if fast_path_available():
        try:
            return CompiledRollingDynamics(model)
        except (CompilerNotFoundError, CompilationError):
            pass
    notify_python_fallback("the dynamics")
    return model
