"""A compiled float fast path for the first-order rolling kinematics q' = F(q) Omega.

The Python kinematics (`ContactEvaluation.first_order`, pure rolling) are traced once per pair
with q (5) and Omega (2) as pydrake.symbolic Variables -- exactly the library's own code path --
and flattened into one SSA program with common subexpressions shared
(rolling_drake.geometry.codegen.ssa_program). It is printed as C:

  * values q' (5), for one state or a batch of N knots;
  * values and the exact Jacobian d q'/d(q, Omega) (5 x 7) by forward-mode differentiation of
    the same program at the source level, with static sparsity (a node carries derivatives only
    with respect to the inputs it depends on: the object's geometry on (u_o, v_o), ...);
  * a DOP853 integrator of q' = F(q) Omega(t) for first-order-hold controls, segment by segment,
    with the Dormand-Prince 8(5,3) tableau (rolling_drake.compiled.dop853) and solve_ivp's
    step-size control (`scipy.integrate.solve_ivp(method="DOP853")` step for step), so a fine
    re-simulation is one C call.

The source is compiled, cached and loaded by rolling_drake.compiled.build (the system C
compiler; the cache directory and the environment variables are described there). The checks
of the Python model -- chart range (where requested), chart regularity and contact degeneracy,
with the same tolerances -- are compiled as guards: when one fails the Python kinematics are
evaluated at that state, so the caller sees the model's own named error
(OutOfChartError, SingularPointError, DegenerateContactError, NonFiniteError).

`compiled_first_order(pair)` returns the cached compiled model, or None when there is no C
compiler (then once per process a FastPathWarning says so), the pair's charts cannot be
compiled, or `ROLLING_DRAKE_COMPILED_KINEMATICS=0`; callers then use the Python kinematics
(rolling_drake.planning.forward_mode for Jacobians).
"""

from __future__ import annotations

import ctypes
import math
import os
import time
import weakref

import numpy as np
from pydrake.symbolic import Expression, Variable

import rolling_drake.compiled.dop853 as dop853
from rolling_drake.compiled.build import (
    LONG,
    POINTER,
    CompilationError,
    CompiledLibrary,
    CompilerNotFoundError,
    address,
    fast_path_available,
    float_row_pairs,
    notify_python_fallback,
)
from rolling_drake.compiled.c_code import c_number, c_partial, c_reference, c_value
from rolling_drake.errors import NonFiniteError, RollingDrakeError
from rolling_drake.geometry.codegen import SsaNode, drake_namespace, ssa_program
from rolling_drake.kinematics.rolling_pair import (
    DEGENERATE_TOLERANCE,
    ContactEvaluation,
    RollingPair,
)

NQ, NW = 5, 2
NJ = NQ + NW  # Jacobian columns: d/dq then d/dOmega
# Same tolerance as Surface._check_regular: |f_u x f_v|^2 <= tol (|f_u|^2 + |f_v|^2)^2 is singular.
_SINGULAR_TOLERANCE = 1e-20
_OK, _BAD_INPUT, _BAD_OUTPUT, _STEP_FAILED, _GUARD0 = 0, 2, 3, 4, 10
ENVIRONMENT_SWITCH = "ROLLING_DRAKE_COMPILED_KINEMATICS"


# ---- tracing -------------------------------------------------------------------------------
def _trace(pair: RollingPair):
    """(q' (5 Expressions), range guards, other guards, descriptions, variables)."""
    q = [Variable(f"q{i}") for i in range(NQ)]
    w = [Variable(f"w{i}") for i in range(NW)]
    qe, we = [Expression(v) for v in q], [Expression(v) for v in w]
    m = drake_namespace()
    # numpy's object loops report stale floating-point flags as warnings: not ours.
    with np.errstate(all="ignore"):
        ev = ContactEvaluation(pair, qe, m, False, check_range=False)
        qdot = ev.first_order([we[0], we[1], 0.0])
        ranges, others, descriptions = contact_guards(pair, qe, ev, m)
    variables = [(v, f"q[{i}]") for i, v in enumerate(q)] + [
        (v, f"w[{i}]") for i, v in enumerate(w)
    ]
    return list(qdot), ranges, others, descriptions, variables


def contact_guards(pair: RollingPair, q, ev: ContactEvaluation, m):
    """(range guards, other guards, descriptions): symbolic expressions of the contact
    coordinates q that are > 0 exactly where the Python kinematics' checks pass: the bounded
    coordinates' open ranges (checked only with check_range), each chart's regularity
    (Surface._check_regular) and the contact's non-degeneracy (_check_nondegenerate); ev is the
    ContactEvaluation at q in namespace m. Shared by the compiled kinematics and dynamics."""
    ranges, others, descriptions = [], [], []
    names = ("u_o", "v_o", "u_h", "v_h")
    coordinates = ((pair.object, "u"), (pair.object, "v"), (pair.hand, "u"), (pair.hand, "v"))
    for k, (surface, which) in enumerate(coordinates):
        periodic = surface.u_periodic if which == "u" else surface.v_periodic
        lo, hi = surface.u_range if which == "u" else surface.v_range
        where = f"surface '{surface.name}': coordinate {names[k]} outside ({lo:.6g}, {hi:.6g})"
        for bound, guard in ((lo, q[k] - lo), (hi, hi - q[k])):
            if not periodic and np.isfinite(bound):
                ranges.append(guard)
                descriptions.append(where)
    for surface, (u, v) in ((pair.object, q[0:2]), (pair.hand, q[2:4])):
        g11, g22, cc = surface.scalars1(u, v, m)[:3]
        others.append(cc - _SINGULAR_TOLERANCE * (g11 + g22) * (g11 + g22))
        descriptions.append(f"surface '{surface.name}': the chart is singular (f_u x f_v = 0)")
    a, b, d, det = ev.hrel
    others.append(m.abs(det) - DEGENERATE_TOLERANCE * (a * a + 2.0 * b * b + d * d))
    descriptions.append(f"{pair}: the relative curvature H_rel is singular (degenerate contact)")
    return ranges, others, descriptions


# ---- C printing ----------------------------------------------------------------------------
_C_PRELUDE = """/* Generated by rolling_drake.compiled.kinematics: do not edit. */
#include <math.h>
#include <float.h>

static int rk_finite(const double* v, int n) {
  for (int i = 0; i < n; ++i) if (!(fabs(v[i]) <= DBL_MAX)) return 0;
  return 1;
}
"""


class _CProgram:
    """Prints the traced first-order kinematics as C (values; values + Jacobian)."""

    def __init__(self, qdot, ranges, others, variables):
        self.num_range_guards = len(ranges)
        program = ssa_program([*qdot, *ranges, *others], variables)
        self.nodes = program.nodes
        self.qdot = list(program.outputs[:NQ])
        self.guards = list(program.outputs[NQ:])
        self.deps: dict[str, tuple[int, ...]] = {f"q[{i}]": (i,) for i in range(NQ)}
        self.deps |= {f"w[{i}]": (NQ + i,) for i in range(NW)}
        for node in self.nodes:
            cols = {k for a in node.args if type(a) is str for k in self.deps[a]}
            self.deps[node.name] = tuple(sorted(cols))

    @staticmethod
    def _v(a) -> str:
        return c_reference(a)

    def _d(self, a, k: int) -> str | None:
        """The C reference to d a / d column k, or None when structurally zero."""
        if type(a) is not str or k not in self.deps[a]:
            return None
        if a.startswith("q[") or a.startswith("w["):
            return "1.0"
        return f"{a}_d{k}"

    def _guard_lines(self) -> list[str]:
        lines = []
        for i, g in enumerate(self.guards):
            check = "check_range && " if i < self.num_range_guards else ""
            lines.append(f"  if ({check}!({self._v(g)} > 0.0)) return {_GUARD0 + i};")
        return lines

    def _derivative_lines(self, n: SsaNode) -> list[str]:
        lines = []
        partials = {}
        for i, a in enumerate(n.args):
            if type(a) is str and self.deps[a]:
                if n.op == "add":
                    partials[i] = "1.0"
                else:
                    partials[i] = f"{n.name}_p{i}"
                    lines.append(f"  const double {n.name}_p{i} = {c_partial(n, i)};")
        for k in self.deps[n.name]:
            terms = []
            for i, p in partials.items():
                d = self._d(n.args[i], k)
                if d is None:
                    continue
                terms.append(d if p == "1.0" else (p if d == "1.0" else f"{p} * {d}"))
            lines.append(f"  const double {n.name}_d{k} = {' + '.join(terms) or '0.0'};")
        return lines

    def values_function(self) -> list[str]:
        return [
            "static int rk_eval_one(const double* q, const double* w, double* qd, "
            "int check_range) {",
            "  if (!rk_finite(q, 5) || !rk_finite(w, 2)) return 2;",
            *(f"  const double {n.name} = {c_value(n)};" for n in self.nodes),
            *self._guard_lines(),
            *(f"  qd[{i}] = {self._v(v)};" for i, v in enumerate(self.qdot)),
            "  return rk_finite(qd, 5) ? 0 : 3;",
            "}",
        ]

    def jacobian_function(self) -> list[str]:
        body = []
        for n in self.nodes:
            body.append(f"  const double {n.name} = {c_value(n)};")
            body += self._derivative_lines(n)
        out = []
        for i, v in enumerate(self.qdot):
            out.append(f"  qd[{i}] = {self._v(v)};")
            for k in range(NJ):
                out.append(f"  J[{i * NJ + k}] = {self._d(v, k) or '0.0'};")
        return [
            "static int rk_jacobian_one(const double* q, const double* w, double* qd, double* J, "
            "int check_range) {",
            "  if (!rk_finite(q, 5) || !rk_finite(w, 2)) return 2;",
            *body,
            *self._guard_lines(),
            *out,
            "  return (rk_finite(qd, 5) && rk_finite(J, 35)) ? 0 : 3;",
            "}",
        ]

    def sources(self) -> dict[str, str]:
        """Two translation units (keyed as rolling_drake.compiled.build.OPTIMIZATION)."""
        return {
            "eval": "\n".join([_C_PRELUDE, *self.values_function(), _C_API_EVAL, _dop853_source()]),
            "jacobian": "\n".join([_C_PRELUDE, *self.jacobian_function(), _C_API_JACOBIAN]),
        }


_C_API_EVAL = """
int rk_eval(const double* q, const double* w, double* qd, int check_range) {
  return rk_eval_one(q, w, qd, check_range);
}

/* N knots; returns the first error code and its knot in *bad (the rest are not computed). */
int rk_eval_batch(long n, const double* Q, const double* W, double* QD, long* bad,
                  int check_range) {
  for (long i = 0; i < n; ++i) {
    int code = rk_eval_one(Q + 5 * i, W + 2 * i, QD + 5 * i, check_range);
    if (code) { *bad = i; return code; }
  }
  return 0;
}
"""
_C_API_JACOBIAN = """
int rk_jacobian_batch(long n, const double* Q, const double* W, double* QD, double* J, long* bad,
                      int check_range) {
  for (long i = 0; i < n; ++i) {
    int code = rk_jacobian_one(Q + 5 * i, W + 2 * i, QD + 5 * i, J + 35 * i, check_range);
    if (code) { *bad = i; return code; }
  }
  return 0;
}
"""


def _c_array(name: str, values) -> str:
    flat = [c_number(float(x)) for x in np.asarray(values, dtype=float).ravel()]
    return f"static const double {name}[{len(flat)}] = {{{', '.join(flat)}}};"


def _dop853_source() -> str:
    """C of DOP853 (rolling_drake.compiled.dop853) with solve_ivp's step-size control, dense
    output and t_eval handling, specialized to q' = F(q) Omega(t) with Omega piecewise linear."""
    n_stages = dop853.N_STAGES
    tables = "\n".join(
        [
            _c_array("RK_A", dop853.A),
            _c_array("RK_B", dop853.B),
            _c_array("RK_C", dop853.C),
            _c_array("RK_E3", dop853.E3),
            _c_array("RK_E5", dop853.E5),
            _c_array("RK_AX", dop853.A_EXTRA),
            _c_array("RK_CX", dop853.C_EXTRA),
            _c_array("RK_D", dop853.D),
        ]
    )
    n_extended = dop853.N_STAGES_EXTENDED
    n_power = dop853.INTERPOLATOR_POWER
    return f"""
#define RK_S {n_stages}
#define RK_SX {n_extended}
#define RK_P {n_power}
{tables}

typedef struct {{ double t0, h, w0[2], w1[2]; int check_range; int calls; }} rk_ctx;

/* q' at time t of a segment: Omega linear between w0 (t0) and w1 (t0 + h). */
static int rk_rhs(rk_ctx* c, double t, const double* y, double* f) {{
  double s = (t - c->t0) / c->h, w[2];
  w[0] = (1.0 - s) * c->w0[0] + s * c->w1[0];
  w[1] = (1.0 - s) * c->w0[1] + s * c->w1[1];
  c->calls += 1;
  return rk_eval_one(y, w, f, c->check_range);
}}

static double rk_rms(const double* v) {{
  double s = 0.0;
  for (int i = 0; i < 5; ++i) s += v[i] * v[i];
  return sqrt(s / 5.0);
}}

/* One segment [t0, t1] from y (overwritten by the end state), at rtol/atol: scipy's
   select_initial_step, RungeKutta._step_impl (SAFETY 0.9, factors 0.2..10, exponent -1/8) and
   DOP853._estimate_error_norm. With ns > 0, writes the dense output at ns equally spaced times
   t0..t1 (solve_ivp's t_eval) to dense (ns x 5). Returns an error code (guards: >= 10). */
static int rk_segment(rk_ctx* c, double t0, double t1, double* y, double rtol, double atol,
                      long ns, double* dense) {{
  double K[RK_SX][5], f[5], y_new[5], f_new[5], scale[5], tmp[5], t = t0;
  int code = rk_rhs(c, t, y, f);
  if (code) return code;
  double span = t1 - t0;
  if (!(span > 0.0)) return 0;
  /* select_initial_step (order 7) */
  for (int i = 0; i < 5; ++i) scale[i] = atol + fabs(y[i]) * rtol;
  for (int i = 0; i < 5; ++i) tmp[i] = y[i] / scale[i];
  double d0 = rk_rms(tmp);
  for (int i = 0; i < 5; ++i) tmp[i] = f[i] / scale[i];
  double d1 = rk_rms(tmp), h0;
  if (d0 < 1e-5 || d1 < 1e-5) h0 = 1e-6; else h0 = 0.01 * d0 / d1;
  if (h0 > span) h0 = span;
  double y1[5], f1[5];
  for (int i = 0; i < 5; ++i) y1[i] = y[i] + h0 * f[i];
  code = rk_rhs(c, t0 + h0, y1, f1);
  if (code) return code;
  for (int i = 0; i < 5; ++i) tmp[i] = (f1[i] - f[i]) / scale[i];
  double d2 = rk_rms(tmp) / h0, h1;
  if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
  else h1 = pow(0.01 / fmax(d1, d2), 1.0 / 8.0);
  double h_abs = fmin(fmin(100.0 * h0, h1), span);
  long next = 0;  /* next dense sample */
  while (t < t1) {{
    double min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
    if (h_abs < min_step) h_abs = min_step;
    int accepted = 0, rejected = 0;
    double h = 0.0, t_new = t;
    while (!accepted) {{
      if (h_abs < min_step) return {_STEP_FAILED};
      h = h_abs;
      t_new = t + h;
      if (t_new - t1 > 0.0) t_new = t1;
      h = t_new - t;
      h_abs = fabs(h);
      /* rk_step */
      for (int i = 0; i < 5; ++i) K[0][i] = f[i];
      for (int s = 1; s < RK_S; ++s) {{
        double ys[5];
        for (int i = 0; i < 5; ++i) {{
          double dy = 0.0;
          for (int j = 0; j < s; ++j) dy += K[j][i] * RK_A[s * RK_S + j];
          ys[i] = y[i] + dy * h;
        }}
        code = rk_rhs(c, t + RK_C[s] * h, ys, K[s]);
        if (code) return code;
      }}
      for (int i = 0; i < 5; ++i) {{
        double dy = 0.0;
        for (int j = 0; j < RK_S; ++j) dy += K[j][i] * RK_B[j];
        y_new[i] = y[i] + h * dy;
      }}
      code = rk_rhs(c, t + h, y_new, f_new);
      if (code) return code;
      for (int i = 0; i < 5; ++i) K[RK_S][i] = f_new[i];
      /* _estimate_error_norm */
      double e5 = 0.0, e3 = 0.0;
      for (int i = 0; i < 5; ++i) {{
        double sc = atol + fmax(fabs(y[i]), fabs(y_new[i])) * rtol, a5 = 0.0, a3 = 0.0;
        for (int j = 0; j <= RK_S; ++j) {{ a5 += K[j][i] * RK_E5[j]; a3 += K[j][i] * RK_E3[j]; }}
        a5 /= sc; a3 /= sc;
        e5 += a5 * a5; e3 += a3 * a3;
      }}
      double error_norm;
      if (e5 == 0.0 && e3 == 0.0) error_norm = 0.0;
      else error_norm = h_abs * e5 / sqrt((e5 + 0.01 * e3) * 5.0);
      if (error_norm < 1.0) {{
        double factor = error_norm == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(error_norm, -1.0 / 8.0));
        if (rejected) factor = fmin(1.0, factor);
        h_abs *= factor;
        accepted = 1;
      }} else {{
        h_abs *= fmax(0.2, 0.9 * pow(error_norm, -1.0 / 8.0));
        rejected = 1;
      }}
    }}
    if (ns > 0) {{
      /* solve_ivp's t_eval points in (t_old, t_new] (the first step also takes t0), from
         DOP853's dense output (3 extra stages). */
      double step = ns > 1 ? (t1 - t0) / (double)(ns - 1) : 0.0;
      int have_F = 0;
      double F[RK_P][5];
      while (next < ns) {{
        double te = next == ns - 1 ? t1 : t0 + step * (double)next;
        if (te > t_new) break;
        if (!have_F) {{
          for (int s = RK_S + 1; s < RK_SX; ++s) {{
            double ys[5];
            for (int i = 0; i < 5; ++i) {{
              double dy = 0.0;
              for (int j = 0; j < s; ++j) dy += K[j][i] * RK_AX[(s - RK_S - 1) * RK_SX + j];
              ys[i] = y[i] + dy * h;
            }}
            code = rk_rhs(c, t + RK_CX[s - RK_S - 1] * h, ys, K[s]);
            if (code) return code;
          }}
          for (int i = 0; i < 5; ++i) {{
            double dy = y_new[i] - y[i];
            F[0][i] = dy;
            F[1][i] = h * K[0][i] - dy;
            F[2][i] = 2.0 * dy - h * (f_new[i] + K[0][i]);
            for (int p = 3; p < RK_P; ++p) {{
              double acc = 0.0;
              for (int j = 0; j < RK_SX; ++j) acc += RK_D[(p - 3) * RK_SX + j] * K[j][i];
              F[p][i] = h * acc;
            }}
          }}
          have_F = 1;
        }}
        double x = (te - t) / h;
        for (int i = 0; i < 5; ++i) {{
          double v = 0.0;
          for (int p = RK_P - 1, r = 0; p >= 0; --p, ++r) {{
            v += F[p][i];
            v *= (r % 2 == 0) ? x : 1.0 - x;
          }}
          dense[next * 5 + i] = v + y[i];
        }}
        ++next;
      }}
    }}
    t = t_new;
    for (int i = 0; i < 5; ++i) {{ y[i] = y_new[i]; f[i] = f_new[i]; }}
  }}
  return 0;
}}

/* Integrates K - 1 segments of first-order-hold controls from q0: Q (K x 5) gets the knot
   states; with ns > 0, dense (K - 1) x ns x 5 gets each segment's t_eval samples. *bad is the
   failing segment. *calls counts right-hand-side evaluations. */
int rk_integrate(long K, const double* T, const double* Wk, const double* q0, double rtol,
                 double atol, long ns, double* Q, double* dense, long* bad, long* calls,
                 int check_range) {{
  rk_ctx c;
  double y[5];
  for (int i = 0; i < 5; ++i) {{ y[i] = q0[i]; Q[i] = y[i]; }}
  c.check_range = check_range;
  c.calls = 0;
  *calls = 0;
  for (long k = 0; k + 1 < K; ++k) {{
    c.t0 = T[k]; c.h = T[k + 1] - T[k];
    c.w0[0] = Wk[2 * k]; c.w0[1] = Wk[2 * k + 1];
    c.w1[0] = Wk[2 * k + 2]; c.w1[1] = Wk[2 * k + 3];
    int code = rk_segment(&c, T[k], T[k + 1], y, rtol, atol, ns, ns > 0 ? dense + k * ns * 5 : 0);
    *calls += c.calls;
    c.calls = 0;
    if (code) {{
      *bad = k;
      return code;
    }}
    for (int i = 0; i < 5; ++i) Q[(k + 1) * 5 + i] = y[i];
  }}
  return 0;
}}
"""


# ---- the compiled model --------------------------------------------------------------------
_INT, _DOUBLE = ctypes.c_int, ctypes.c_double
SIGNATURES = {
    "rk_eval": [POINTER] * 3 + [_INT],
    "rk_eval_batch": [LONG] + [POINTER] * 4 + [_INT],
    "rk_jacobian_batch": [LONG] + [POINTER] * 5 + [_INT],
    "rk_integrate": [LONG, POINTER, POINTER, POINTER, _DOUBLE, _DOUBLE, LONG]
    + [POINTER] * 4
    + [_INT],
}


class CompiledFirstOrder:
    """q' = F(q) Omega of a RollingPair, its Jacobian and its integration, by generated C.

    Args:
        pair: the rolling pair (its charts are compiled in).

    Raises:
        CompilerNotFoundError, CompilationError (rolling_drake.compiled.build): no working C
            compiler; use the Python kinematics instead. ValueError/TypeError from tracing a
            chart that pydrake.symbolic cannot represent.

    Attributes:
        pair: the Python model (the reference for every value and every error).
        compile_time_s: wall time to make the model ready (trace + codegen + C compile; the C
            compile is skipped when cached). timings: the breakdown (seconds).
    """

    def __init__(self, pair: RollingPair):
        if not isinstance(pair, RollingPair):
            raise TypeError("CompiledFirstOrder takes a RollingPair")
        self.pair = pair
        start = time.perf_counter()
        key = _structure_key(pair)
        if key in _LIBRARIES:  # e.g. a sphere's turned chart: the same scalar geometry
            library, self.sources, self._guard_descriptions, nodes = _LIBRARIES[key]
            traced = generated = time.perf_counter()
            cc_seconds = 0.0
        else:
            qdot, ranges, others, self._guard_descriptions, variables = _trace(pair)
            traced = time.perf_counter()
            program = _CProgram(qdot, ranges, others, variables)
            self.sources = program.sources()
            generated = time.perf_counter()
            library = CompiledLibrary(self.sources, "CompiledFirstOrder", SIGNATURES)
            cc_seconds = library.compile_seconds
            nodes = len(program.nodes)
            _LIBRARIES[key] = (library, self.sources, self._guard_descriptions, nodes)
        self.library = library
        self.library_path = library.path
        self._eval, self._integrate = (
            library.functions["rk_eval"],
            library.functions["rk_integrate"],
        )
        self._buffers = [np.empty(n) for n in (NQ, NW, NQ)]
        self._pointers = [address(a) for a in self._buffers]
        self.compile_time_s = time.perf_counter() - start
        self.timings = {
            "trace": traced - start,
            "codegen": generated - traced,
            "cc": cc_seconds,
            "total": self.compile_time_s,
        }
        self.num_nodes = nodes

    def __repr__(self) -> str:
        return f"CompiledFirstOrder({self.pair})"

    def first_order(self, q, omega, check_range: bool = True) -> np.ndarray:
        """q' (5,) at one float state q (5,) for pure-rolling controls omega = (w_x, w_y)."""
        bq, bw, bqd = self._buffers
        bq[:] = q
        bw[:] = omega
        code = self._eval(*self._pointers, 1 if check_range else 0)
        if code:
            self._raise(code, bq.copy(), bw.copy(), check_range)
        return bqd.copy()

    def F(self, q, check_range: bool = True) -> np.ndarray:
        """The (5, 2) pure-rolling control matrix of q' = F(q) Omega at one float state (as
        RollingPair.F: q' is linear in Omega, so its columns are q' for Omega = e_x, e_y)."""
        return np.column_stack(
            [self.first_order(q, e, check_range) for e in ((1.0, 0.0), (0.0, 1.0))]
        )

    def values_batch(self, Q, W, check_range: bool = False) -> np.ndarray:
        """Q (N, 5), W (N, 2) -> q' (N, 5); without the chart-range check by default (as
        rolling_drake.planning.forward_mode.first_order_values_batch)."""
        Q, W = _batch(Q, W)
        n = Q.shape[0]
        QD = np.empty((n, NQ))
        code, bad = self.library.batch("rk_eval_batch", n, (Q, W, QD), check_range)
        if code:
            self._raise(code, Q[bad], W[bad], check_range, knot=bad)
        return QD

    def jacobian_batch(self, Q, W, check_range: bool = False):
        """Q (N, 5), W (N, 2) -> (q' (N, 5), J (N, 5, 7)) with J[k, i, j] = d q'_i/d (q, Omega)_j
        (as rolling_drake.planning.forward_mode.first_order_jacobian_batch)."""
        Q, W = _batch(Q, W)
        n = Q.shape[0]
        QD, J = np.empty((n, NQ)), np.empty((n, NQ, NJ))
        code, bad = self.library.batch("rk_jacobian_batch", n, (Q, W, QD, J), check_range)
        if code:
            self._raise(code, Q[bad], W[bad], check_range, knot=bad)
        return QD, J

    def integrate(self, q0, t_knots, omega, *, rtol: float, atol: float, samples: int = 0):
        """q' = F(q) Omega(t) for first-order-hold Omega through the knots, segment by segment
        (the chart range checked at every stage, as pair.first_order).

        Returns:
            (q at the knots (K, 5), dense samples (K - 1, samples, 5) or None, rhs calls).

        Raises:
            RollingDrakeError (the Python model's named error where a stage leaves the chart or
            meets a singularity; "re-simulation failed" when the step size underflows).
        """
        T = np.ascontiguousarray(t_knots, dtype=float)
        Wk = np.ascontiguousarray(omega, dtype=float)
        q0 = np.ascontiguousarray(q0, dtype=float)
        K = T.shape[0]
        if Wk.shape != (K, NW) or q0.shape != (NQ,):
            raise ValueError(
                f"integrate: t (K,), omega (K, 2), q0 (5,); got {Wk.shape}, {q0.shape}"
            )
        Q = np.empty((K, NQ))
        dense = np.empty((max(K - 1, 0), samples, NQ)) if samples > 0 else np.empty(0)
        bad, calls = ctypes.c_long(-1), ctypes.c_long(0)
        code = self._integrate(
            K, address(T), address(Wk), address(q0), rtol, atol, max(samples, 0),
            address(Q), address(dense), ctypes.addressof(bad), ctypes.addressof(calls), 1,
        )  # fmt: skip
        self.last_calls = calls.value
        if code == _STEP_FAILED:
            raise RollingDrakeError(
                f"re-simulation failed on segment {bad.value}: Required step size is less than "
                "spacing between numbers."
            )
        if code:
            # Re-run the failed segment with the Python kinematics (same integrator, same
            # tolerances) so the error is the model's own.
            k = bad.value
            raise self._segment_error(code, Q[k], T[k], T[k + 1], Wk[k], Wk[k + 1], k, rtol, atol)
        return Q, (dense if samples > 0 else None), calls.value

    # ---- errors --------------------------------------------------------------------------------
    def _raise(self, code: int, q, w, check_range: bool, knot: int | None = None):
        where = "" if knot is None else f"knot {knot}: "
        # The Python kinematics name the problem exactly (same checks, same tolerances).
        try:
            ev = ContactEvaluation(self.pair, list(map(float, q)), math, False, check_range)
            ev.first_order([float(w[0]), float(w[1]), 0.0])
        except RollingDrakeError as err:
            if knot is None:
                raise
            raise type(err)(f"{where}{err}") from err
        if code == _BAD_INPUT:
            raise NonFiniteError(f"{where}non-finite state or control")
        if code == _BAD_OUTPUT:
            raise NonFiniteError(f"{where}the compiled kinematics produced non-finite values")
        raise RollingDrakeError(f"{where}{self._guard_descriptions[code - _GUARD0]}")

    def _segment_error(self, code, y, t0, t1, w0, w1, k, rtol, atol) -> RollingDrakeError:
        """The Python model's error for a failed segment: scipy's DOP853 on the Python rhs."""
        from scipy.integrate import solve_ivp

        def rhs(t, x):
            s = (t - t0) / (t1 - t0)
            return self.pair.first_order(
                x, ((1 - s) * w0[0] + s * w1[0], (1 - s) * w0[1] + s * w1[1])
            )

        try:
            rhs(t0, y)
            solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=rtol, atol=atol)
        except RollingDrakeError as err:
            return type(err)(f"re-simulation, segment {k}: {err}")
        if code == _BAD_OUTPUT or code == _BAD_INPUT:
            return NonFiniteError(f"re-simulation, segment {k}: non-finite state")
        return RollingDrakeError(
            f"re-simulation, segment {k}: {self._guard_descriptions[code - _GUARD0]}"
        )


def _batch(Q, W) -> tuple[np.ndarray, np.ndarray]:
    return float_row_pairs(Q, NQ, "Q", W, NW, "W")


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Loaded libraries by _structure_key: pairs with the same scalar geometry share one.
_LIBRARIES: dict = {}


def _structure_key(pair: RollingPair) -> tuple:
    """What the traced first-order kinematics depend on: each chart's generated first-order
    scalars (rotation_rpy turns vectors only, so a turned chart has the same ones), its ranges,
    periodicity and name (the guards' descriptions), and the pair's name."""
    return (repr(pair),) + tuple(
        (s.name, s.scalars1.source, s.u_range, s.v_range, s.u_periodic, s.v_periodic)
        for s in (pair.object, pair.hand)
    )


def compiled_first_order(pair: RollingPair) -> CompiledFirstOrder | None:
    """The pair's compiled first-order kinematics (built once per pair, C library cached on
    disk), or None when unavailable: no C compiler or a failed build (then the one
    FastPathWarning of the process says so), a chart that cannot be compiled, or the
    environment variable ROLLING_DRAKE_COMPILED_KINEMATICS=0."""
    if os.environ.get(ENVIRONMENT_SWITCH, "1") == "0":
        return None
    try:
        return _CACHE[pair]
    except (KeyError, TypeError):
        pass
    if not fast_path_available():
        notify_python_fallback("the kinematics")
        return None
    try:
        model = CompiledFirstOrder(pair)
    except (CompilerNotFoundError, CompilationError):
        notify_python_fallback("the kinematics")
        model = None
    except (RollingDrakeError, RuntimeError, ValueError, TypeError, OSError):
        model = None  # a chart that pydrake.symbolic or the C printer cannot represent
    try:
        _CACHE[pair] = model
    except TypeError:
        pass
    return model
