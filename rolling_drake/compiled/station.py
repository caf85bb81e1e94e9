"""A compiled fast path for PlanarStationPlant.solve: the coupled arm + object equations in C.

`station_equations` writes the equations of rolling_drake.systems.planar_station_plant (its
module docstring, steps 1-4) once, scalar-generically, on the closed-form arm
(planar_arm.closed_form_arm_terms) and the object's PlanarRollingModel (evaluated at the four
inputs 0, e_1, e_2, e_3, as the plant does). It is traced with pydrake.symbolic with the state x
(10), the saturated torque (3) and the disturbance wrench (3) as Variables, and with the 3x3
solve for vdot replaced by a probe (as rolling_drake.compiled.dynamics does for its 6x6 solve):
the trace records the matrix and right-hand side and returns Variables for vdot. The
expressions become one SSA program with common subexpressions shared
(rolling_drake.geometry.codegen.ssa_program), printed as C:

    clip the torque to +-limits (and the saturation flags), the vdot-free nodes (the matrix and
    right-hand side among them), vdot by Cramer's rule (the plant's own 3x3 rule), then the
    vdot-dependent nodes: xdot (10), the contact wrench (3), the hand acceleration u (3).

Every parameter (the arm's links, masses and gravity, the object's curve, mass, inertia,
gravity, centre-of-mass offset and rolling resistance, the home hand position) is a constant of
the generated source, so a library is built once per truth (the build cache is keyed on the
source; a randomized truth gets its own library on first use).

`CompiledStationDynamics(truth)` loads the library (rolling_drake.compiled.build: compiler,
cache, locking); it raises CompilerNotFoundError / CompilationError when there is no working C
compiler, and the plant then runs its Python path (with the one FastPathWarning per process).
A non-finite result (a singular matrix, a non-finite state) is reported by a status code; the
plant then evaluates its Python path at that state, so the caller sees the same values or
errors as without the fast path.
"""

from __future__ import annotations

import ctypes
import math
import time

import numpy as np
from pydrake import math as drake_math
from pydrake.symbolic import Expression, Variable

from rolling_drake.compiled.build import POINTER, CompilationError, CompiledLibrary, address
from rolling_drake.compiled.c_code import c_number, c_reference, c_value
from rolling_drake.dynamics.planar_arm import ArmTerms, build_planar_arm, closed_form_arm_terms
from rolling_drake.errors import ArmInputError
from rolling_drake.geometry.codegen import ssa_program

NX, NT, ND = 10, 3, 3
NIN = NX + NT + ND
# out: xdot (10), contact wrench (3), applied torque (3), saturation flags (3), u (3).
NOUT = NX + 3 + 3 + 3 + 3
_INPUTS = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _matvec(A, x):
    return [sum(A[i][j] * x[j] for j in range(len(x))) for i in range(len(A))]


def _matmul(A, B):
    return _transpose([_matvec(A, column) for column in _transpose(B)])


def _transpose(A):
    return [list(row) for row in zip(*A, strict=True)]


def station_equations(truth, model, home, x, tau, disturbance, solve, m=math):
    """The coupled station equations (PlanarStationPlant's module docstring), scalar-generic.

    Args:
        truth: the PlanarStationTruth (its arm parameters). model: its PlanarRollingModel.
        home: the home hand position (x, y) in T [m] (the origin of {s}).
        x: the plant state (10). tau: the applied (already saturated) torque (3) [N m].
        disturbance: the wrench on the object (3): (tau_d [N m], F_x, F_z [N] in {s}).
        solve: (A (3x3 nested lists), b (3)) -> vdot, the 3x3 solve.
        m: the math namespace of the scalars (math, or pydrake.math for symbolic).
    Returns:
        (xdot (10), contact wrench (tau_y, f_x, f_z) (3), hand acceleration u (3)), lists.
    """
    terms = closed_form_arm_terms(truth.arm, list(x[:3]), list(x[3:6]), m)
    M, bias, J = terms.M.tolist(), terms.bias.tolist(), terms.J.tolist()
    jdot_v = terms.Jdot_v.tolist()
    phi, px, py = terms.pose.tolist()
    phidot, xdot_T, ydot_T = terms.velocity.tolist()
    co, si = m.cos(phi), m.sin(phi)
    twist = [-phidot, co * xdot_T + si * ydot_T, -si * xdot_T + co * ydot_T]
    s_o, u_h, ds_o, du_h = x[6:10]
    xo = [-phi, px - home[0], py - home[1], s_o, u_h, *twist, ds_o, du_h]
    # The object's affine terms from its model at u = 0, e_1, e_2, e_3.
    rows = []
    for u in _INPUTS:
        d, w = model.derivative_and_wrench(xo, list(u))
        rows.append([d[8], d[9], *w])
    f0, w0 = rows[0][:2], rows[0][2:]
    B = [[rows[j + 1][i] - f0[i] for j in range(3)] for i in range(2)]
    W = [[rows[j + 1][2 + i] - w0[i] for j in range(3)] for i in range(3)]
    # conversion_maps: u = P a_T + c, w_T = K w_c.
    omega, v_x, v_z = twist
    P = [[-1.0, 0.0, 0.0], [0.0, co, si], [0.0, -si, co]]
    c = [0.0, -omega * v_z, omega * v_x]
    K = [[1.0, 0.0, -u_h], [0.0, -co, si], [0.0, -si, -co]]
    du = _disturbance_input(model, xo, disturbance, m)
    Jt = _transpose(J)
    KW = _matmul(K, W)
    G = _matmul(Jt, _matmul(_matmul(KW, P), J))
    lhs = [[M[i][j] - G[i][j] for j in range(3)] for i in range(3)]
    shift = [a + b + e for a, b, e in zip(_matvec(P, jdot_v), c, du, strict=True)]
    wrench_T = [a + b for a, b in zip(_matvec(K, w0), _matvec(KW, shift), strict=True)]
    rhs = [t - b + f for t, b, f in zip(tau, bias, _matvec(Jt, wrench_T), strict=True)]
    vdot = solve(lhs, rhs)
    a_T = [a + b for a, b in zip(_matvec(J, vdot), jdot_v, strict=True)]
    u = [a + b for a, b in zip(_matvec(P, a_T), c, strict=True)]
    u_object = [a + b for a, b in zip(u, du, strict=True)]
    obj_acc = [a + b for a, b in zip(f0, _matvec(B, u_object), strict=True)]
    wrench = [a + b for a, b in zip(w0, _matvec(W, u_object), strict=True)]
    xdot = [*x[3:6], *vdot, x[8], x[9], *obj_acc]
    return xdot, wrench, u


def _disturbance_input(model, xo, disturbance, m):
    """du, as PlanarStationPlant's disturbance input (its module docstring)."""
    tau_d, fx, fz = disturbance
    beta, xh, zh = xo[0], xo[1], xo[2]
    cb, sb = m.cos(beta), m.sin(beta)
    gx, gz = model.com_position_planar(xo).tolist()
    rx, rz = cb * (gx - xh) - sb * (gz - zh), sb * (gx - xh) + cb * (gz - zh)
    fhx, fhz = cb * fx - sb * fz, sb * fx + cb * fz
    d_alpha = -tau_d / model.inertia
    return [d_alpha, -fhx / model.mass - d_alpha * rz, -fhz / model.mass + d_alpha * rx]


def station_pose_equations(truth, model, home, x, m=math):
    """The station's kinematic outputs at the plant state x (10), scalar-generic: the object's
    planar state in {s} (10; PlanarStationPlant.kinematics' object_state, with phi wrapped by
    atan2 as hand_pose's) and its pose (x_T, y_T, theta_T) in T (object_pose_T)."""
    terms = closed_form_arm_terms(truth.arm, list(x[:3]), list(x[3:6]), m)
    raw, px, py = terms.pose.tolist()
    phi = m.atan2(m.sin(raw), m.cos(raw))
    phidot, xdot_T, ydot_T = terms.velocity.tolist()
    co, si = m.cos(phi), m.sin(phi)
    twist = [-phidot, co * xdot_T + si * ydot_T, -si * xdot_T + co * ydot_T]
    xo = [-phi, px - home[0], py - home[1], *x[6:8], *twist, *x[8:10]]
    ox, oz, theta = model.object_pose_planar(xo).tolist()
    return xo, [home[0] + ox, home[1] + oz, -theta]


def _trace(truth, model, home):
    """(the vdot-free outputs A (9), b (3); the rest: xdot, wrench, u; variables)."""
    x = [Variable(f"x{i}") for i in range(NX)]
    t = [Variable(f"t{i}") for i in range(NT)]
    d = [Variable(f"d{i}") for i in range(ND)]
    y = [Variable(f"y{i}") for i in range(3)]
    captured = []

    def probe(A, b):
        captured.append((A, b))
        return [Expression(v) for v in y]

    xe, te, de = ([Expression(v) for v in vs] for vs in (x, t, d))
    xdot, wrench, u = station_equations(truth, model, home, xe, te, de, probe, drake_math)
    (A, b), = captured  # fmt: skip
    variables = [
        *((v, f"in[{i}]") for i, v in enumerate(x)),
        *((v, f"tau[{i}]") for i, v in enumerate(t)),
        *((v, f"in[{NX + NT + i}]") for i, v in enumerate(d)),
        *((v, f"y[{i}]") for i, v in enumerate(y)),
    ]
    return [e for row in A for e in row], list(b), [*xdot, *wrench, *u], variables


_SOLVE3 = """\
  {
    const double a = A[0], b_ = A[1], c = A[2], d = A[3], e = A[4], f = A[5];
    const double g = A[6], h = A[7], i = A[8];
    const double c0 = e * i - f * h, c1 = f * g - d * i, c2 = d * h - e * g;
    const double det = a * c0 + b_ * c1 + c * c2;
    y[0] = (c0 * r[0] + (c * h - b_ * i) * r[1] + (b_ * f - c * e) * r[2]) / det;
    y[1] = (c1 * r[0] + (a * i - c * g) * r[1] + (c * d - a * f) * r[2]) / det;
    y[2] = (c2 * r[0] + (b_ * g - a * h) * r[1] + (a * e - b_ * d) * r[2]) / det;
  }
"""


def _source(truth, model, home, limits) -> str:
    A, b, outputs, variables = _trace(truth, model, home)
    program = ssa_program([*A, *b, *outputs], variables)
    out = list(program.outputs)
    A_ref, b_ref, results = out[:9], out[9:12], out[12:]
    uses_y = {f"y[{i}]": True for i in range(3)}
    pre, post = [], []
    for node in program.nodes:
        dependent = any(uses_y.get(a, False) for a in node.args if type(a) is str)
        uses_y[node.name] = dependent
        (post if dependent else pre).append(node)
    if any(uses_y.get(r, False) for r in A_ref + b_ref if type(r) is str):
        raise CompilationError("CompiledStationDynamics: the 3x3 system depends on vdot")
    lines = [
        "#include <math.h>",
        "#include <float.h>",
        "",
        "int rd_station(const double* in, double* out) {",
        "  double tau[3], y[3], A[9], r[3];",
        "  for (int k = 0; k < 16; ++k) if (!(fabs(in[k]) <= DBL_MAX)) return 2;",
    ]
    for i, limit in enumerate(limits):
        lim = c_number(float(limit))
        t = f"in[{NX + i}]"
        lines.append(f"  tau[{i}] = {t} > {lim} ? {lim} : ({t} < -{lim} ? -{lim} : {t});")
        lines.append(f"  out[{NX + 3 + i}] = tau[{i}];")
        lines.append(f"  out[{NX + 6 + i}] = (tau[{i}] != {t}) ? 1.0 : 0.0;")
    lines += [f"  const double {n.name} = {c_value(n)};" for n in pre]
    lines += [f"  A[{i}] = {c_reference(a)};" for i, a in enumerate(A_ref)]
    lines += [f"  r[{i}] = {c_reference(a)};" for i, a in enumerate(b_ref)]
    lines.append(_SOLVE3)
    lines += [f"  const double {n.name} = {c_value(n)};" for n in post]
    # results: xdot (10), wrench (3), u (3) -> out[0:13] and out[19:22].
    slots = [*range(NX + 3), *range(NX + 9, NOUT)]
    lines += [f"  out[{k}] = {c_reference(a)};" for k, a in zip(slots, results, strict=True)]
    lines += [
        f"  for (int k = 0; k < {NOUT}; ++k) if (!(fabs(out[k]) <= DBL_MAX)) return 3;",
        "  return 0;",
        "}",
        "",
    ]
    x = [Variable(f"x{i}") for i in range(NX)]
    xo, pose = station_pose_equations(truth, model, home, [Expression(v) for v in x], drake_math)
    variables = [(v, f"in[{i}]") for i, v in enumerate(x)]
    pose_source = _straight_line_source("rd_station_pose", [*xo, *pose], variables, NX)
    return "\n".join(lines) + "\n" + pose_source


_LOADED: dict = {}
_LOADED_LIMIT = 32


def compiled_station_dynamics(truth, home, torque_limits) -> CompiledStationDynamics:
    """A CompiledStationDynamics for (truth, home, torque_limits), shared within the process
    (a station built again for the same truth skips the trace; the library is cached on disk
    anyway). Raises as CompiledStationDynamics."""
    home = tuple(float(h) for h in home)
    limits = tuple(float(t) for t in torque_limits)
    key = (repr(truth), home, limits)
    loaded = _LOADED.get(key)
    if loaded is None:
        loaded = CompiledStationDynamics(truth, home, limits)
        if len(_LOADED) >= _LOADED_LIMIT:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = loaded
    return loaded


class CompiledStationDynamics:
    """PlanarStationPlant.solve's equations compiled to C for one truth (module docstring).

    Args:
        truth: the PlanarStationTruth (arm and object parameters).
        home: the home hand position (x, y) in T [m] (default: from the truth's arm).
        torque_limits: per joint [N m] (default: the arm's).

    Raises:
        CompilerNotFoundError, CompilationError: no working C compiler.

    Attributes:
        compile_time_s: trace + codegen + C compile (the compile is skipped when cached).
        timings: its breakdown (seconds).
    """

    def __init__(self, truth, home=None, torque_limits=None):
        start = time.perf_counter()
        model = truth.object_model()
        if home is None or torque_limits is None:
            arm = build_planar_arm(truth.arm)
            home = arm.home_hand_position if home is None else home
            torque_limits = arm.torque_limits if torque_limits is None else torque_limits
        home = [float(h) for h in home]
        source = _source(truth, model, home, [float(t) for t in torque_limits])
        generated = time.perf_counter()
        self.library = CompiledLibrary(
            {"eval": source},
            "CompiledStationDynamics",
            {"rd_station": [ctypes.c_char_p, POINTER], "rd_station_pose": [POINTER, POINTER]},
        )
        self._function = self.library.functions["rd_station"]
        self._pose_function = self.library.functions["rd_station_pose"]
        self._out = np.empty(NOUT)
        self._out_pointer = address(self._out)
        self._pose_in, self._pose_out = np.empty(NX), np.empty(NX + 3)
        self._pose_pointers = (address(self._pose_in), address(self._pose_out))
        self.compile_time_s = time.perf_counter() - start
        self.timings = {
            "trace+codegen": generated - start,
            "cc": self.library.compile_seconds,
            "total": self.compile_time_s,
        }

    def evaluate_packed(self, key: bytes):
        """(status, out) for key = x.tobytes() + torque.tobytes() + disturbance.tobytes()
        (16 float64). out (22, a fresh array): xdot (10), contact wrench (3), applied torque
        (3), saturation flags (3), hand acceleration u (3). status 0: success; 2: a non-finite
        input; 3: a non-finite result (e.g. a singular system)."""
        if len(key) != 8 * NIN:
            raise ArmInputError(f"evaluate_packed: key must hold {NIN} float64 values")
        status = self._function(key, self._out_pointer)
        return status, self._out.copy()

    def pose(self, x):
        """(status, out) at the plant state x (10): out (13, a fresh array) = the object's
        planar state in {s} (10) and its pose (x_T, y_T, theta_T) in T (3)
        (station_pose_equations); status 0: success, 2: a non-finite state."""
        self._pose_in[:] = x
        status = self._pose_function(*self._pose_pointers)
        return status, self._pose_out.copy()

    def solve(self, x, torque, disturbance=None):
        """(status, out) at state x (10), commanded torque (3), disturbance (3; default 0)."""
        disturbance = np.zeros(ND) if disturbance is None else disturbance
        parts = [np.asarray(p, dtype=float) for p in (x, torque, disturbance)]
        shapes = [p.shape for p in parts]
        if shapes != [(NX,), (NT,), (ND,)]:
            raise ArmInputError(f"solve: expected x (10), torque (3), disturbance (3): {shapes}")
        return self.evaluate_packed(b"".join(p.tobytes() for p in parts))


# ---- the controllers' fast paths: the object's model and the arm's terms ------------------------
def _straight_line_source(name: str, expressions, variables, n_in: int, post: str = "") -> str:
    """C `int name(const double* in, double* out)` computing the expressions (an SSA program
    of `variables`, named in[i]); status 2 for a non-finite input, 3 for a non-finite output.
    `post`: C statements run after out is filled."""
    program = ssa_program(expressions, variables)
    n_out = len(program.outputs)
    return "\n".join(
        [
            "#include <math.h>",
            "#include <float.h>",
            "",
            f"int {name}(const double* in, double* out) {{",
            f"  for (int k = 0; k < {n_in}; ++k) if (!(fabs(in[k]) <= DBL_MAX)) return 2;",
            *(f"  const double {n.name} = {c_value(n)};" for n in program.nodes),
            *(f"  out[{k}] = {c_reference(a)};" for k, a in enumerate(program.outputs)),
            post,
            f"  for (int k = 0; k < {n_out}; ++k) if (!(fabs(out[k]) <= DBL_MAX)) return 3;",
            "  return 0;",
            "}",
            "",
        ]
    )


_LIBRARIES: dict = {}


def _shared_library(key, make_source, function: str) -> CompiledLibrary:
    """The library of one straight-line function, traced and loaded once per process and key
    (a diagram built again for the same parameters skips the trace)."""
    library = _LIBRARIES.get(key)
    if library is None:
        library = CompiledLibrary({"eval": make_source()}, function, {function: [POINTER] * 2})
        if len(_LIBRARIES) >= _LOADED_LIMIT:
            _LIBRARIES.pop(next(iter(_LIBRARIES)))
        _LIBRARIES[key] = library
    return library


def _planar_source(model) -> str:
    """C of model.derivative_and_wrench: in = (x (10), u (3)), out = (x' (10), wrench (3))."""
    x = [Variable(f"x{i}") for i in range(10)]
    u = [Variable(f"u{i}") for i in range(3)]
    d, w = model.derivative_and_wrench([Expression(v) for v in x], [Expression(v) for v in u])
    variables = [(v, f"in[{i}]") for i, v in enumerate([*x, *u])]
    return _straight_line_source("rd_planar", [*d, *w], variables, 13)


def _arm_source(params) -> str:
    """C of closed_form_arm_terms: in = (q, v), out = (M (9, rows), bias, J (9), Jdot_v, pose,
    velocity), phi wrapped as hand_pose's."""
    q = [Variable(f"q{i}") for i in range(3)]
    v = [Variable(f"v{i}") for i in range(3)]
    t = closed_form_arm_terms(
        params, [Expression(a) for a in q], [Expression(a) for a in v], drake_math
    )
    expressions = [*t.M.ravel(), *t.bias, *t.J.ravel(), *t.Jdot_v, *t.pose, *t.velocity]
    variables = [(a, f"in[{i}]") for i, a in enumerate([*q, *v])]
    wrap = "  out[24] = atan2(sin(out[24]), cos(out[24]));"  # phi, as hand_pose
    return _straight_line_source("rd_arm_terms", expressions, variables, 6, wrap)


class CompiledPlanarModel:
    """A PlanarRollingModel's derivative_and_wrench compiled to C (float inputs; other scalar
    types and non-finite results go to the Python model, so errors and NaN behave as there).

    Every other attribute is the model's. Raises CompilerNotFoundError / CompilationError.
    """

    def __init__(self, model):
        self.model = model
        key = ("planar", model.curve.a, model.curve.c, model.mass, model.inertia,
               tuple(model.gravity.tolist()), tuple(model.com_offset.tolist()),
               model.rolling_resistance, model.rolling_resistance_rate)  # fmt: skip
        self.library = _shared_library(key, lambda: _planar_source(model), "rd_planar")
        self._function = self.library.functions["rd_planar"]
        self._in, self._out = np.empty(13), np.empty(13)
        self._pointers = (address(self._in), address(self._out))

    def __getattr__(self, name):
        if name == "model":
            raise AttributeError(name)
        return getattr(self.model, name)

    def __repr__(self) -> str:
        return f"CompiledPlanarModel({self.model!r})"

    def derivative_and_wrench(self, x, u):
        """(x' (10), (tau_y, f_x, f_z)) as PlanarRollingModel.derivative_and_wrench."""
        try:
            self._in[:10] = x
            self._in[10:] = u
        except (TypeError, ValueError, RuntimeError):  # symbolic, AutoDiffXd, wrong size
            return self.model.derivative_and_wrench(x, u)
        if self._function(*self._pointers):
            return self.model.derivative_and_wrench(x, u)
        out = self._out.copy()
        return out[:10], out[10:]

    def state_derivative(self, x, u):
        """x' (10) as PlanarRollingModel.state_derivative."""
        return self.derivative_and_wrench(x, u)[0]

    def contact_wrench(self, x, u):
        """(tau_y, f_x, f_z) as PlanarRollingModel.contact_wrench."""
        return self.derivative_and_wrench(x, u)[1]

    def wrench_on_hand(self, x, u):
        """The object's wrench on the plate in {h} as PlanarRollingModel.wrench_on_hand."""
        wrench = self.derivative_and_wrench(x, u)[1]
        if wrench.dtype != float:
            return self.model.wrench_on_hand(x, u)
        tau, fx, fz = wrench.tolist()
        return np.array([-tau + float(x[4]) * fz, -fx, -fz])


class CompiledArmTerms:
    """planar_arm.closed_form_arm_terms compiled to C for one PlanarArmParams: `terms(q, v)`
    gives the ArmTerms (float; phi wrapped to (-pi, pi] as hand_pose's), or None for a
    non-finite state or result (the caller then uses its own path). Raises
    CompilerNotFoundError / CompilationError."""

    def __init__(self, params):
        key = ("arm", repr(params))
        self.library = _shared_library(key, lambda: _arm_source(params), "rd_arm_terms")
        self._function = self.library.functions["rd_arm_terms"]
        self._in, self._out = np.empty(6), np.empty(30)
        self._pointers = (address(self._in), address(self._out))

    def terms(self, q, v):
        """ArmTerms at joint angles q [rad] and velocities v [rad/s] (3 each), or None."""
        self._in[:3] = q
        self._in[3:] = v
        if self._function(*self._pointers):
            return None
        o = self._out.copy()
        return ArmTerms(
            M=o[0:9].reshape(3, 3),
            bias=o[9:12],
            J=o[12:21].reshape(3, 3),
            Jdot_v=o[21:24],
            pose=o[24:27],
            velocity=o[27:30],
        )
