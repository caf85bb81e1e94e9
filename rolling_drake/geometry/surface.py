"""Smooth surfaces given by orthogonal charts, and their exact local geometry.

Conventions (see CONVENTIONS.md and thesis App. 3.11 / 5.12.1):
  * A chart f(u, v) -> R^3 is written in the body frame. Natural basis x = f_u, y = f_v; the chart
    must be orthogonal (x . y == 0 identically).
  * Unit normal n = (x cross y) / |x cross y|; for the built-in closed surfaces it points outward,
    so L_jk = f_{u_j u_k} . n is negative on convex bodies (a sphere of radius rho has H = -I/rho).
  * Gauss frame R = [x/|x|, y/|y|, n] (columns, body frame), Eq 3.17.
  * `inward=True` reverses the orientation by reparameterizing (u, v) -> f(u, -v) (the v range is
    mirrored): the point set is the same, the Gauss frame stays right-handed and n points inward.
  * `rotation_rpy` applies a fixed rotation R0 (roll-pitch-yaw, Drake's RollPitchYaw) to the chart
    in the body frame: every vector quantity is R0 times the unrotated one; G, L, H and the
    Christoffel symbols are unchanged.

The chart is differentiated symbolically (pydrake.symbolic) once, when the surface is built, up to
third order; the derivatives are compiled into one function reused by every evaluation. Everything
else (G, L, H, Christoffel symbols, Gamma-bar, L-bar, Gamma-double-bar, L-double-bar) is computed
from those exact derivatives with differential-geometry identities (the Weingarten equations for
the normal's derivatives), never by finite differences.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RollPitchYaw
from pydrake.symbolic import Expression, Variable

from rolling_drake.errors import (
    ChartError,
    NonFiniteError,
    NonOrthogonalChartError,
    OutOfChartError,
    SingularPointError,
)
from rolling_drake.geometry.codegen import (
    FLOAT_NAMESPACE,
    compile_expressions,
    drake_namespace,
    numpy_namespace,
)

_NUMPY = numpy_namespace()
_DRAKE = drake_namespace()
_TWO_PI = 2.0 * math.pi
# |x cross y|^2 / (|x|^2 + |y|^2)^2 below this is a singular point of the chart.
_SINGULAR_TOLERANCE = 1e-20
# Relative orthogonality tolerance for the sampled check of charts the simplifier cannot decide.
_ORTHOGONALITY_TOLERANCE = 1e-9


def math_namespace(*values):
    """The math namespace for the scalar type of `values`: math, numpy, or pydrake.math."""
    if all(type(x) is float for x in values):  # the common case, first
        return FLOAT_NAMESPACE
    kind = FLOAT_NAMESPACE
    for x in values:
        if isinstance(x, (float, int, np.floating, np.integer)):
            continue
        if isinstance(x, np.ndarray) and x.dtype != object:
            kind = _NUMPY
            continue
        return _DRAKE
    return kind


def float_values(x) -> np.ndarray | None:
    """Float values of x (float, array, AutoDiffXd or arrays of it); None for symbolic input
    (used to check ranges and singular points without breaking scalar-generic code)."""
    if isinstance(x, (float, int, np.floating, np.integer)):
        return np.asarray(float(x))
    if isinstance(x, AutoDiffXd):
        return np.asarray(x.value())
    if isinstance(x, Expression | Variable):
        return None
    arr = np.asarray(x)
    if arr.dtype != object:
        return arr.astype(float)
    flat = arr.ravel()
    if any(isinstance(e, Expression | Variable) for e in flat):
        return None
    return np.array([e.value() if isinstance(e, AutoDiffXd) else float(e) for e in flat]).reshape(
        arr.shape
    )


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _stack(values, shape):
    """Stacks scalar-or-array entries into an array of `shape` (trailing), broadcasting arrays."""
    if any(isinstance(e, np.ndarray) and e.ndim > 0 for e in values):
        arrays = np.broadcast_arrays(*[np.asarray(e) for e in values])
        return np.stack(arrays, axis=-1).reshape(arrays[0].shape + shape)
    return np.array(values).reshape(shape)


class FirstOrderTerms(NamedTuple):
    """The scalar first-order geometry of an orthogonal chart at one point (or many: arrays).

    sqrt_g11, sqrt_g22: sqrt of the metric's diagonal; L11, L12, L22: second fundamental form;
    c1_11, c1_12, c1_22, c2_11, c2_12, c2_22: Christoffel symbols of the second kind Gamma^l_jk;
    sigma = sqrt(g22/g11); unit_normal: n (body frame, after rotation).
    """

    sqrt_g11: object
    sqrt_g22: object
    L11: object
    L12: object
    L22: object
    c1_11: object
    c1_12: object
    c1_22: object
    c2_11: object
    c2_12: object
    c2_22: object
    sigma: object


class SecondOrderTerms(NamedTuple):
    """Gamma-double-bar (1x3) and L-double-bar (2x3) entries (Eq 5.36, corrected layout)."""

    Gbb: tuple
    Lbb1: tuple
    Lbb2: tuple


@dataclasses.dataclass(frozen=True)
class LocalGeometry:
    """Exact local geometry of a surface at (u, v), as arrays (thesis App. 3.11, 5.12.1).

    Attributes:
        position: f(u, v) in the body frame, (3,).
        x, y: natural basis f_u, f_v (body frame), (3,) each.
        normal: unit normal n (body frame), (3,).
        R: Gauss frame [x/|x|, y/|y|, n] (Eq 3.17), (3, 3).
        G: metric tensor (Eq 3.18), (2, 2). L: second fundamental form (Eq 3.19), (2, 2).
        H: sqrt(G)^-1 L sqrt(G)^-1 (Eq 3.20), (2, 2). sqrt_G: diag(|x|, |y|), (2, 2).
        christoffel: Gamma^l_jk as christoffel[l-1, j-1, k-1] (Eq 5.29), (2, 2, 2).
        Gamma: [Gamma^2_11, Gamma^2_12] (Eq 3.21), (2,). sigma: sqrt(g22/g11).
        Gamma_bar (2, 3), L_bar (3,), Gamma_bbar (3,), L_bbar (2, 3): Eq 5.34-5.36, so that along a
        path with W = (u'^2, u'v', v'^2): d/dt(sqrt(G) u') projected on the Gauss frame is
        sqrt(G)(u'' + Gamma_bar W), the normal acceleration is L_bar W,
        d/dt(sigma Gamma u') = sigma (Gamma u'' + Gamma_bbar W) and
        d/dt(sqrt(G)^-1 L u') = sqrt(G)^-1 (L u'' - L_bbar W).
    Arrays gain leading dimensions when (u, v) are arrays.
    """

    position: np.ndarray
    x: np.ndarray
    y: np.ndarray
    normal: np.ndarray
    R: np.ndarray
    G: np.ndarray
    L: np.ndarray
    H: np.ndarray
    sqrt_G: np.ndarray
    christoffel: np.ndarray
    Gamma: np.ndarray
    sigma: object
    Gamma_bar: np.ndarray
    L_bar: np.ndarray
    Gamma_bbar: np.ndarray
    L_bbar: np.ndarray


class Surface:
    """A smooth surface given by one orthogonal chart f(u, v) in its body frame.

    Use `Surface.from_function` for your own chart or the built-ins (`Sphere`, `Ellipsoid`,
    `Plane`, `Torus`, `EllipticCylinder`).
    """

    def __init__(
        self,
        f: Callable,
        u_range: Sequence[float],
        v_range: Sequence[float],
        *,
        name: str = "surface",
        u_periodic: bool | None = None,
        v_periodic: bool | None = None,
        inward: bool = False,
        rotation_rpy: Sequence[float] | None = None,
    ):
        self.name = name
        u_range = (float(u_range[0]), float(u_range[1]))
        v_range = (float(v_range[0]), float(v_range[1]))
        for label, (lo, hi) in (("u_range", u_range), ("v_range", v_range)):
            if not (lo < hi) or math.isnan(lo) or math.isnan(hi):
                raise ChartError(f"surface '{name}': {label} must satisfy lo < hi, got {lo, hi}")
        self.inward = bool(inward)
        self.rotation_rpy = None if rotation_rpy is None else tuple(float(a) for a in rotation_rpy)
        self.R0 = (
            None
            if self.rotation_rpy is None
            else RollPitchYaw(np.array(self.rotation_rpy)).ToRotationMatrix().matrix()
        )
        user_f = f
        if self.inward:
            v_range = (-v_range[1], -v_range[0])

            def f(u, v):  # same point set, opposite orientation
                return user_f(u, -v)

        self.u_range, self.v_range = u_range, v_range
        self._u, self._v = Variable("u"), Variable("v")
        F = self._symbolic_chart(f)
        self.symbolic_chart = F
        d = self._symbolic_derivatives(F)
        self._check_orthogonal(d)
        self.u_periodic = self._detect_period(u_periodic, "u")
        self.v_periodic = self._detect_period(v_periodic, "v")
        variables = (self._u, self._v)
        f0, fu, fv, fuu, fuv, fvv, fuuu, fuuv, fuvv, fvvv = d
        c = _cross(fu, fv)
        # Every scalar the geometry needs is a dot product of chart derivatives: generate them
        # symbolically once so an evaluation is a short straight-line program (Drake folds the
        # structural zeros of each chart away).
        first = [
            _dot(fu, fu), _dot(fv, fv), _dot(c, c),
            _dot(fuu, c), _dot(fuv, c), _dot(fvv, c),
            _dot(fuu, fu), _dot(fuv, fu), _dot(fvv, fu),
            _dot(fuu, fv), _dot(fuv, fv), _dot(fvv, fv),
        ]  # fmt: skip
        third = [
            _dot(fuuu, fv), _dot(fuu, fuv), _dot(fuuv, fv), _dot(fuu, fvv), _dot(fuv, fuv),
            _dot(fuvv, fv), _dot(fuv, fvv),
            _dot(fuuu, c), _dot(fuuv, c), _dot(fuvv, c), _dot(fvvv, c),
        ]  # fmt: skip
        self.scalars1 = compile_expressions(first, variables, "chartscalars1")
        self._scalars3 = compile_expressions(first + third, variables, "chart_scalars3")
        self.chart_vectors = compile_expressions([*f0, *fu, *fv, *c], variables, "chart_vectors")

    @classmethod
    def from_function(
        cls,
        f: Callable,
        u_range: Sequence[float],
        v_range: Sequence[float],
        *,
        name: str = "surface",
        u_periodic: bool | None = None,
        v_periodic: bool | None = None,
        inward: bool = False,
        rotation_rpy: Sequence[float] | None = None,
    ) -> Surface:
        """A surface from a chart f(u, v) -> 3-vector written once with numpy operations.

        f must work on pydrake.symbolic.Expression arguments (np.sin, np.cos, np.sqrt, ** ...): it
        is evaluated symbolically once and differentiated exactly.

        Args:
            f: the chart, body frame.
            u_range, v_range: the coordinates' ranges; open bounds for bounded coordinates.
            name: used in error messages.
            u_periodic, v_periodic: whether a coordinate goes around (wraps, never leaves the
                chart). None detects it: a range of width 2 pi on which f repeats.
            inward: reverse the orientation so the normal points inward (dishes, bowls).
            rotation_rpy: a fixed rotation of the chart in the body frame.

        Raises:
            NonOrthogonalChartError: f_u . f_v is not identically zero.
            ChartError: malformed ranges or a function that cannot be evaluated symbolically.
        """
        return cls(
            f,
            u_range,
            v_range,
            name=name,
            u_periodic=u_periodic,
            v_periodic=v_periodic,
            inward=inward,
            rotation_rpy=rotation_rpy,
        )

    def __repr__(self) -> str:
        extras = (", inward" if self.inward else "") + (
            f", rotation_rpy={self.rotation_rpy}" if self.rotation_rpy else ""
        )
        return f"<Surface {self.name}{extras}>"

    # ---- construction helpers -------------------------------------------------------------
    def _symbolic_chart(self, f) -> list[Expression]:
        try:
            # numpy's object loops report stale floating-point flags as warnings: not ours.
            with np.errstate(all="ignore"):
                F = f(Expression(self._u), Expression(self._v))
            F = [e if isinstance(e, Expression) else Expression(float(e)) for e in F]
        except Exception as err:  # user code: report which surface and why
            raise ChartError(
                f"surface '{self.name}': the chart function could not be evaluated on symbolic "
                f"arguments (write it with numpy operations such as np.sin): {err}"
            ) from err
        if len(F) != 3:
            raise ChartError(f"surface '{self.name}': the chart must return 3 values, got {len(F)}")
        return F

    def _symbolic_derivatives(self, F):
        u, v = self._u, self._v

        def D(vec, var):
            return [e.Differentiate(var) for e in vec]

        fu, fv = D(F, u), D(F, v)
        fuu, fuv, fvv = D(fu, u), D(fu, v), D(fv, v)
        fuuu, fuuv, fuvv, fvvv = D(fuu, u), D(fuu, v), D(fuv, v), D(fvv, v)
        return [F, fu, fv, fuu, fuv, fvv, fuuu, fuuv, fuvv, fvvv]

    def _sample_points(self, count: int) -> np.ndarray:
        rng = np.random.default_rng(12345)

        def sample(lo, hi):
            lo, hi = max(lo, -10.0), min(hi, 10.0)
            margin = 1e-3 * (hi - lo)
            return rng.uniform(lo + margin, hi - margin, count)

        return np.stack([sample(*self.u_range), sample(*self.v_range)], axis=1)

    def _check_orthogonal(self, d) -> None:
        fu, fv = d[1], d[2]
        dot = (fu[0] * fv[0] + fu[1] * fv[1] + fu[2] * fv[2]).Expand()
        if dot.EqualTo(Expression(0.0)):
            return
        # The simplifier cannot prove every trigonometric identity: test the identity on many
        # random points (a polynomial-identity style test, not a single pointwise check).
        fn = compile_expressions([dot, *fu, *fv], (self._u, self._v), "orthogonality")
        worst, where = 0.0, None
        for u, v in self._sample_points(200):
            vals = fn(u, v, FLOAT_NAMESPACE)
            scale = math.sqrt(_dot(vals[1:4], vals[1:4]) * _dot(vals[4:7], vals[4:7]))
            if scale == 0.0:
                continue
            ratio = abs(vals[0]) / scale
            if ratio > worst:
                worst, where = ratio, (u, v)
        if worst > _ORTHOGONALITY_TOLERANCE:
            raise NonOrthogonalChartError(
                f"surface '{self.name}': the chart is not orthogonal: f_u . f_v = {dot} is not "
                f"identically zero (cos of the angle between f_u and f_v is {worst:.3g} at "
                f"(u, v) = ({where[0]:.4g}, {where[1]:.4g})); rolling kinematics need an "
                "orthogonal parameterization"
            )

    def _detect_period(self, flag: bool | None, which: str) -> bool:
        lo, hi = self.u_range if which == "u" else self.v_range
        width_is_turn = abs((hi - lo) - _TWO_PI) < 1e-9
        if flag is not None:
            if flag and not width_is_turn:
                raise ChartError(
                    f"surface '{self.name}': periodic coordinate {which} needs a range of width "
                    f"2 pi, got ({lo}, {hi})"
                )
            return bool(flag)
        if not width_is_turn:
            return False
        fn = compile_expressions(self.symbolic_chart, (self._u, self._v), "period")
        for a, b in self._sample_points(8):
            p0 = fn(lo if which == "u" else a, lo if which == "v" else b, FLOAT_NAMESPACE)
            p1 = fn(hi if which == "u" else a, hi if which == "v" else b, FLOAT_NAMESPACE)
            if max(abs(x - y) for x, y in zip(p0, p1, strict=True)) > 1e-9 * (
                1.0 + max(abs(x) for x in p0)
            ):
                return False
        return True

    # ---- evaluation ------------------------------------------------------------------------
    def wrap(self, u, v):
        """(u, v) with periodic coordinates wrapped into their range (floats or arrays)."""
        if self.u_periodic:
            u = _wrap_into(u, self.u_range[0])
        if self.v_periodic:
            v = _wrap_into(v, self.v_range[0])
        return u, v

    def check_point(self, u, v, labels: tuple[str, str] = ("u", "v")) -> None:
        """Raises if (u, v) is outside a bounded coordinate's range or not finite.

        Args:
            u, v: the coordinates (floats, arrays, AutoDiffXd or symbolic).
            labels: the coordinates' names in messages (e.g. ("u_o", "v_o")).

        Raises:
            NonFiniteError: a coordinate is NaN or infinite.
            SingularPointError: a coordinate is at a bound where the chart degenerates (a
                sphere's or ellipsoid's pole u = 0 or pi).
            OutOfChartError: a bounded coordinate is outside its open range.
        """
        if type(u) is float and type(v) is float:  # fast path for the common scalar case
            lo_u, hi_u = self.u_range
            lo_v, hi_v = self.v_range
            if (
                (self.u_periodic or lo_u < u < hi_u)
                and (self.v_periodic or lo_v < v < hi_v)
                and math.isfinite(u)
                and math.isfinite(v)
            ):
                return
        for is_u, label, value, periodic, (lo, hi) in (
            (True, labels[0], u, self.u_periodic, self.u_range),
            (False, labels[1], v, self.v_periodic, self.v_range),
        ):
            x = float_values(value)
            if x is None:
                continue
            if not np.all(np.isfinite(x)):
                raise NonFiniteError(f"surface '{self.name}': coordinate {label} is {value}")
            if periodic:
                continue
            bad = (x <= lo) | (x >= hi)
            if np.any(bad):
                first = float(np.ravel(x)[np.argmax(np.ravel(bad))])
                if first in (lo, hi) and self.collapses_at(is_u, first):
                    raise SingularPointError(
                        f"surface '{self.name}': {label} = {first:.6g} is the chart's singular "
                        "point (a pole: f_u x f_v = 0 there); turn the chart (rotation_rpy) so "
                        "the motion stays away from it"
                    )
                crossed = lo if first <= lo else hi
                past = (
                    f": past its singular point {label} = {crossed:.6g} (a pole)"
                    if math.isfinite(crossed) and self.collapses_at(is_u, crossed)
                    else ""
                )
                raise OutOfChartError(
                    f"surface '{self.name}': coordinate {label} = {first:.6g} is outside the "
                    f"chart's open range ({lo:.6g}, {hi:.6g}){past}"
                )

    def collapses_at(self, is_u: bool, bound: float) -> bool:
        """True when the coordinate line at a finite bound of u (is_u) or v is singular,
        f_u x f_v = 0 along it (a pole), judged at the other coordinate's mid-range."""
        other = self.v_range if is_u else self.u_range
        mid = 0.5 * (other[0] + other[1]) if all(map(math.isfinite, other)) else 0.0
        u, v = (bound, mid) if is_u else (mid, bound)
        vals = self.chart_vectors(u, v, math_namespace(u, v))
        fu, fv, c = vals[3:6], vals[6:9], vals[9:12]
        scale = (_dot(fu, fu) + _dot(fv, fv)) ** 2
        return not _dot(c, c) > _SINGULAR_TOLERANCE * scale

    def position(self, u, v):
        """f(u, v) in the body frame: (3,), or (..., 3) for arrays of coordinates."""
        self.check_point(u, v)
        flat = self.chart_vectors(u, v, math_namespace(u, v))
        return self._rotate(_stack(flat[0:3], (3,)))

    def _rotate(self, vec: np.ndarray) -> np.ndarray:
        return vec if self.R0 is None else vec @ self.R0.T

    def first_order_terms(self, u, v) -> FirstOrderTerms:
        """The scalar first-order geometry at (u, v); for the kinematics' inner loops."""
        return self.evaluate(u, v, third_order=False)[0]

    def evaluate(self, u, v, third_order: bool, check_range: bool = True, m=None):
        """(FirstOrderTerms, SecondOrderTerms or None): one evaluation of the chart's scalar
        local geometry at (u, v), shared by every kinematic quantity.

        check_range=False skips the bounded-range check (singular points still raise): for
        integrator trial stages a little past a chart margin that a witness function guards.
        """
        if check_range:
            self.check_point(u, v)
        if m is None:
            m = math_namespace(u, v)
        if not third_order:
            sc = self.scalars1(u, v, m)
            return self._terms(m, sc, u, v)[0], None
        sc = self._scalars3(u, v, m)
        t, norm = self._terms(m, sc, u, v)
        fuuu_y, fuu_fuv, fuuv_y, fuu_fvv, fuv_fuv, fuvv_y, fuv_fvv = sc[12:19]
        nuuu, nuuv, nuvv, nvvv = (x / norm for x in sc[19:23])  # f_jkm . n
        y_fuv, y_fvv = sc[10], sc[11]
        g22 = t.sqrt_g22 * t.sqrt_g22
        # Derivatives of Gamma^2_11 = (f_uu . y)/g22 and Gamma^2_12 = (f_uv . y)/g22.
        d_u_c2_11 = (fuuu_y + fuu_fuv - 2.0 * t.c2_11 * y_fuv) / g22
        d_v_c2_11 = (fuuv_y + fuu_fvv - 2.0 * t.c2_11 * y_fvv) / g22
        d_u_c2_12 = (fuuv_y + fuv_fuv - 2.0 * t.c2_12 * y_fuv) / g22
        d_v_c2_12 = (fuvv_y + fuv_fvv - 2.0 * t.c2_12 * y_fvv) / g22
        # dL_jk/du_m = f_jkm . n + f_jk . n_m, with the Weingarten equations
        #   f_jk . n_u = -(L11 Gamma^1_jk + L12 Gamma^2_jk),
        #   f_jk . n_v = -(L12 Gamma^1_jk + L22 Gamma^2_jk).
        L11, L12, L22 = t.L11, t.L12, t.L22
        d_u_L11 = nuuu - (L11 * t.c1_11 + L12 * t.c2_11)
        d_v_L11 = nuuv - (L12 * t.c1_11 + L22 * t.c2_11)
        d_u_L12 = nuuv - (L11 * t.c1_12 + L12 * t.c2_12)
        d_v_L12 = nuvv - (L12 * t.c1_12 + L22 * t.c2_12)
        d_u_L22 = nuvv - (L11 * t.c1_22 + L12 * t.c2_22)
        d_v_L22 = nvvv - (L12 * t.c1_22 + L22 * t.c2_22)
        # sigma_u/sigma = Gamma^2_21 - Gamma^1_11, sigma_v/sigma = Gamma^2_22 - Gamma^1_12.
        su, sv = t.c2_12 - t.c1_11, t.c2_22 - t.c1_12
        Gbb = (
            su * t.c2_11 + d_u_c2_11,
            su * t.c2_12 + sv * t.c2_11 + d_u_c2_12 + d_v_c2_11,
            sv * t.c2_12 + d_v_c2_12,
        )
        Lbb1 = (
            t.c1_11 * L11 - d_u_L11,
            t.c1_11 * L12 + t.c1_12 * L11 - d_u_L12 - d_v_L11,
            t.c1_12 * L12 - d_v_L12,
        )
        Lbb2 = (
            t.c2_12 * L12 - d_u_L12,
            t.c2_12 * L22 + t.c2_22 * L12 - d_u_L22 - d_v_L12,
            t.c2_22 * L22 - d_v_L22,
        )
        return t, SecondOrderTerms(Gbb=Gbb, Lbb1=Lbb1, Lbb2=Lbb2)

    def second_order_terms(self, u, v, check_range: bool = True):
        """(FirstOrderTerms, SecondOrderTerms) at (u, v)."""
        return self.evaluate(u, v, third_order=True, check_range=check_range)

    def frame(self, u, v, check_range: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(p, R): contact point f(u, v) and Gauss frame [x/|x|, y/|y|, n], body frame.

        Scalar-generic (float, AutoDiffXd, symbolic); p is (3,) and R is (3, 3).
        """
        if check_range:
            self.check_point(u, v)
        m = math_namespace(u, v)
        vals = self.chart_vectors(u, v, m)
        p, x, y, c = vals[0:3], vals[3:6], vals[6:9], vals[9:12]
        nx, ny, nc = m.sqrt(_dot(x, x)), m.sqrt(_dot(y, y)), m.sqrt(_dot(c, c))
        R = np.array(
            [
                [x[0] / nx, y[0] / ny, c[0] / nc],
                [x[1] / nx, y[1] / ny, c[1] / nc],
                [x[2] / nx, y[2] / ny, c[2] / nc],
            ]
        )
        p = np.array(p)
        if self.R0 is not None:
            return self.R0 @ p, self.R0 @ R
        return p, R

    def _terms(self, m, sc, u, v):
        """FirstOrderTerms and |f_u x f_v| from the generated scalar products."""
        g11, g22, cc, nuu, nuv, nvv, x11, x12, x22, y11, y12, y22 = sc[:12]
        self._check_regular(cc, (g11 + g22) * (g11 + g22), u, v)
        norm = m.sqrt(cc)
        # Positional, in FirstOrderTerms' field order (this runs in every inner loop).
        terms = FirstOrderTerms(
            m.sqrt(g11), m.sqrt(g22), nuu / norm, nuv / norm, nvv / norm,
            x11 / g11, x12 / g11, x22 / g11, y11 / g22, y12 / g22, y22 / g22,
            m.sqrt(g22 / g11),
        )  # fmt: skip
        return terms, norm

    def _check_regular(self, cross_sq, scale, u, v) -> None:
        if (
            type(cross_sq) is float
            and math.isfinite(scale)
            and cross_sq > _SINGULAR_TOLERANCE * scale
        ):
            return
        cs, sc = float_values(cross_sq), float_values(scale)
        if cs is None:
            return
        if not (np.all(np.isfinite(cs)) and np.all(np.isfinite(sc))):
            raise NonFiniteError(
                f"surface '{self.name}': the chart's derivatives are not finite at "
                f"(u, v) = ({_describe(u)}, {_describe(v)})"
            )
        bad = ~(cs > _SINGULAR_TOLERANCE * sc) | ~(sc > 0)
        if np.any(bad):
            raise SingularPointError(
                f"surface '{self.name}': the chart is singular (f_u x f_v = 0) at "
                f"(u, v) = ({_describe(u)}, {_describe(v)}); for a sphere or ellipsoid this is a "
                "pole u = 0 or pi: turn the chart (rotation_rpy) so the motion stays away from it"
            )

    def local_geometry(self, u, v) -> LocalGeometry:
        """The exact local geometry at (u, v) (float, AutoDiffXd, symbolic, or arrays of floats).

        Raises:
            OutOfChartError: a bounded coordinate is outside its open range.
            SingularPointError: f_u x f_v = 0 at the point (e.g. a sphere's pole).
            NonFiniteError: NaN/inf input or derivatives (float and AutoDiffXd inputs).
        """
        t, s = self.evaluate(u, v, third_order=True)
        m = math_namespace(u, v)
        vals = self.chart_vectors(u, v, m)
        p, x, y, c = vals[0:3], vals[3:6], vals[6:9], vals[9:12]
        sg1, sg2 = t.sqrt_g11, t.sqrt_g22
        nc = m.sqrt(_dot(c, c))
        n = tuple(e / nc for e in c)
        zero = 0.0 * sg1
        ex = tuple(e / sg1 for e in x)
        ey = tuple(e / sg2 for e in y)
        R = _stack([ex[0], ey[0], n[0], ex[1], ey[1], n[1], ex[2], ey[2], n[2]], (3, 3))
        rot = self._rotate
        if self.R0 is not None:
            R = self.R0 @ R if R.ndim == 2 else np.einsum("ij,...jk->...ik", self.R0, R)
        H12 = t.L12 / (sg1 * sg2)
        return LocalGeometry(
            position=rot(_stack(list(p), (3,))),
            x=rot(_stack(list(x), (3,))),
            y=rot(_stack(list(y), (3,))),
            normal=rot(_stack(list(n), (3,))),
            R=R,
            G=_stack([sg1 * sg1, zero, zero, sg2 * sg2], (2, 2)),
            L=_stack([t.L11, t.L12, t.L12, t.L22], (2, 2)),
            H=_stack([t.L11 / (sg1 * sg1), H12, H12, t.L22 / (sg2 * sg2)], (2, 2)),
            sqrt_G=_stack([sg1, zero, zero, sg2], (2, 2)),
            christoffel=_stack(
                [t.c1_11, t.c1_12, t.c1_12, t.c1_22, t.c2_11, t.c2_12, t.c2_12, t.c2_22], (2, 2, 2)
            ),
            Gamma=_stack([t.c2_11, t.c2_12], (2,)),
            sigma=t.sigma,
            Gamma_bar=_stack(
                [t.c1_11, 2.0 * t.c1_12, t.c1_22, t.c2_11, 2.0 * t.c2_12, t.c2_22], (2, 3)
            ),
            L_bar=_stack([t.L11, 2.0 * t.L12, t.L22], (3,)),
            Gamma_bbar=_stack(list(s.Gbb), (3,)),
            L_bbar=_stack([*s.Lbb1, *s.Lbb2], (2, 3)),
        )

    @property
    def rotation(self) -> np.ndarray:
        """The fixed chart rotation R0 (identity when none was given), (3, 3)."""
        return np.eye(3) if self.R0 is None else self.R0.copy()


def _wrap_into(x, lo):
    """x wrapped into [lo, lo + 2 pi) (float/array); other scalar types are returned unchanged."""
    if isinstance(x, (float, int, np.floating, np.integer)):
        return lo + (float(x) - lo) % _TWO_PI
    if isinstance(x, np.ndarray) and x.dtype != object:
        return lo + np.mod(x - lo, _TWO_PI)
    return x


def wrap_angle(x):
    """Angle difference wrapped to (-pi, pi] (float or float array)."""
    y = np.pi - np.mod(np.pi - np.asarray(x, dtype=float), _TWO_PI)
    return float(y) if np.ndim(y) == 0 else y


def _describe(x) -> str:
    vals = float_values(x)
    if vals is None:
        return str(x)
    if vals.ndim == 0:
        return f"{float(vals):.6g}"
    return f"array of {vals.size}"
