"""Surface geometry: analytic values, exact-derivative identities, scalar types, bad input."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Variable

from rolling_drake.errors import (
    ChartError,
    NonFiniteError,
    NonOrthogonalChartError,
    OutOfChartError,
    SingularPointError,
)
from rolling_drake.geometry import Ellipsoid, EllipticCylinder, Plane, Sphere, Surface, Torus


def _user_surface():
    """A surface of revolution z = cosh-profile, written by a user with numpy operations."""

    def f(u, v):
        r = 1.5 + 0.5 * np.cos(u)
        return np.array([r * np.cos(v), r * np.sin(v), 2.0 * u + 0.3 * np.sin(u)])

    return Surface.from_function(f, (-1.0, 1.0), (-math.pi, math.pi), name="user")


SURFACES = {
    "sphere": (Sphere(2.0), (1.1, 0.4)),
    "ellipsoid": (Ellipsoid(1.0, 1.0, 1.5), (0.9, -0.7)),
    "torus": (Torus(3.0, 1.0), (0.4, 2.2)),
    "cylinder": (EllipticCylinder(1.0, 2.0), (0.7, 0.3)),
    "plane": (Plane(), (0.3, -0.2)),
    "user": (_user_surface(), (0.2, 1.0)),
    "rotated_inward": (
        Ellipsoid(4.0, 4.0, 8.0, inward=True, rotation_rpy=(0, math.pi / 2, 0)),
        (1.3, 0.2),
    ),
}


def test_sphere_matches_analytic_geometry():
    rho, u, v = 2.0, 1.1, 0.4
    g = Sphere(rho).local_geometry(u, v)
    np.testing.assert_allclose(g.H, -np.eye(2) / rho, atol=1e-14)
    np.testing.assert_allclose(g.G, np.diag([rho**2, rho**2 * math.sin(u) ** 2]), atol=1e-13)
    np.testing.assert_allclose(g.Gamma, [0.0, 1.0 / math.tan(u)], atol=1e-14)
    assert g.sigma == pytest.approx(math.sin(u))
    np.testing.assert_allclose(g.normal, g.position / rho, atol=1e-14)  # outward
    np.testing.assert_allclose(g.christoffel[0, 1, 1], -math.sin(u) * math.cos(u), atol=1e-14)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_gauss_frame_is_a_rotation(name):
    surface, (u, v) = SURFACES[name]
    g = surface.local_geometry(u, v)
    np.testing.assert_allclose(g.R.T @ g.R, np.eye(3), atol=1e-13)
    assert np.linalg.det(g.R) == pytest.approx(1.0)
    np.testing.assert_allclose(g.R[:, 2], g.normal, atol=1e-15)


def test_inward_reverses_normal_and_curvature():
    outer, inner = Sphere(2.0), Sphere(2.0, inward=True)
    g_out, g_in = outer.local_geometry(1.0, 0.5), inner.local_geometry(1.0, -0.5)
    np.testing.assert_allclose(g_in.position, g_out.position, atol=1e-14)  # same point set
    np.testing.assert_allclose(g_in.normal, -g_out.normal, atol=1e-14)
    np.testing.assert_allclose(g_in.H, np.eye(2) / 2.0, atol=1e-14)


def test_rotation_rotates_vectors_and_keeps_scalars():
    rpy = (0.3, -0.5, 1.1)
    plain, turned = Torus(3.0, 1.0), Torus(3.0, 1.0, rotation_rpy=rpy)
    a, b = plain.local_geometry(0.4, 2.2), turned.local_geometry(0.4, 2.2)
    R0 = turned.rotation
    np.testing.assert_allclose(b.position, R0 @ a.position, atol=1e-14)
    np.testing.assert_allclose(b.R, R0 @ a.R, atol=1e-14)
    for field in ("G", "L", "H", "Gamma_bar", "L_bbar", "Gamma_bbar"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=1e-14)


def _path_autodiff(surface, u0, v0, du, dv, ddu, ddv):
    """(u(t), v(t)) at t = 0 as AutoDiffXd in t with first derivative only."""
    return AutoDiffXd(u0, [du]), AutoDiffXd(v0, [dv])


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_second_order_terms_satisfy_their_defining_identities(name):
    """Along u(t) = u0 + du t + ddu t^2/2, check with exact time derivatives (AutoDiffXd):
    f'' = R [sqrt(G)(u'' + Gbar W); Lbar W] (Eq 5.34/5.35), d/dt(sigma Gamma u') =
    sigma (Gamma u'' + Gbb W) and d/dt(sqrt(G)^-1 L u') = sqrt(G)^-1 (L u'' - Lbb W) (Eq 5.36)."""
    surface, (u0, v0) = SURFACES[name]
    ud = np.array([0.7, -0.4])
    udd = np.array([0.3, 0.5])
    W = np.array([ud[0] ** 2, ud[0] * ud[1], ud[1] ** 2])
    g = surface.local_geometry(u0, v0)

    def at(t_ad):
        uu = u0 + ud[0] * t_ad + 0.5 * udd[0] * t_ad * t_ad
        vv = v0 + ud[1] * t_ad + 0.5 * udd[1] * t_ad * t_ad
        return surface.local_geometry(uu, vv), (ud[0] + udd[0] * t_ad, ud[1] + udd[1] * t_ad)

    t = AutoDiffXd(0.0, [1.0])
    gt, (dut, dvt) = at(t)
    # d/dt of the surface velocity f_u u' + f_v v' (exact first derivative in t).
    vel = gt.x * dut + gt.y * dvt
    acc = np.array([e.derivatives()[0] for e in vel])
    tangential = g.sqrt_G @ (udd + g.Gamma_bar @ W)
    np.testing.assert_allclose(g.R.T @ acc, [*tangential, g.L_bar @ W], atol=1e-11)
    spin = gt.sigma * (gt.Gamma[0] * dut + gt.Gamma[1] * dvt)
    assert spin.derivatives()[0] == pytest.approx(
        g.sigma * (g.Gamma @ udd + g.Gamma_bbar @ W), abs=1e-11
    )
    sg_inv = np.diag([1.0 / gt.sqrt_G[0, 0], 1.0 / gt.sqrt_G[1, 1]])
    curv = sg_inv @ gt.L @ np.array([dut, dvt])
    d_curv = np.array([e.derivatives()[0] for e in curv])
    expected = np.linalg.inv(g.sqrt_G) @ (g.L @ udd - g.L_bbar @ W)
    np.testing.assert_allclose(d_curv, expected, atol=1e-11)


def test_scalar_types_agree():
    surface = Ellipsoid(1.0, 1.0, 1.5)
    u, v = 0.9, -0.7
    g = surface.local_geometry(u, v)
    ad = surface.local_geometry(AutoDiffXd(u, [1.0, 0.0]), AutoDiffXd(v, [0.0, 1.0]))
    values = np.vectorize(lambda e: e.value())(ad.H)
    np.testing.assert_allclose(values, g.H, rtol=1e-14)
    # d H11/du from AutoDiffXd against the symbolic derivative of the same chart.
    su, sv = Variable("su"), Variable("sv")
    sym = surface.local_geometry(Expression(su), Expression(sv))
    dH11 = sym.H[0, 0].Differentiate(su).Evaluate({su: u, sv: v})
    assert ad.H[0, 0].derivatives()[0] == pytest.approx(dH11, rel=1e-10)
    assert sym.H[0, 0].Evaluate({su: u, sv: v}) == pytest.approx(g.H[0, 0], rel=1e-14)


def test_vectorized_matches_scalar():
    surface = Torus(3.0, 1.0)
    U, V = np.linspace(-3, 3, 7), np.linspace(-2, 2.5, 7)
    batch = surface.local_geometry(U, V)
    for i in range(7):
        one = surface.local_geometry(float(U[i]), float(V[i]))
        np.testing.assert_allclose(batch.L_bbar[i], one.L_bbar, atol=1e-14)
        np.testing.assert_allclose(batch.R[i], one.R, atol=1e-14)


def test_periodic_coordinates_wrap_and_never_raise():
    sphere, torus = Sphere(1.0), Torus(3.0, 1.0)
    assert sphere.v_periodic and not sphere.u_periodic
    assert torus.u_periodic and torus.v_periodic
    assert EllipticCylinder(1.0, 2.0).u_periodic
    np.testing.assert_allclose(
        sphere.local_geometry(1.0, 10.0).R,
        sphere.local_geometry(1.0, 10.0 - 4 * math.pi).R,
        atol=1e-13,
    )
    torus.local_geometry(17.0, -40.0)
    assert sphere.wrap(1.0, 3 * math.pi)[1] == pytest.approx(-math.pi)


def test_non_orthogonal_charts_are_rejected_by_an_identity_check():
    with pytest.raises(NonOrthogonalChartError, match="not orthogonal"):
        Ellipsoid(1.0, 2.0, 3.0)
    # f_u . f_v = u v vanishes on both axes: a check at (0, 0) alone would wrongly pass.
    with pytest.raises(NonOrthogonalChartError, match="user_saddle"):
        Surface.from_function(
            lambda u, v: np.array([u, v, u * v]), (-1, 1), (-1, 1), name="user_saddle"
        )


def test_singular_and_out_of_range_points_raise():
    sphere = Sphere(1.0)
    with pytest.raises(SingularPointError, match=r"Sphere.*u = 0 is the chart's singular point"):
        sphere.local_geometry(0.0, 0.2)  # the pole itself: singular, not "out of range"
    with pytest.raises(SingularPointError, match=r"u = 3.14159 is the chart's singular point"):
        sphere.local_geometry(np.pi, 0.2)
    with pytest.raises(OutOfChartError, match="outside"):
        sphere.local_geometry(3.5, 0.2)
    with pytest.raises(SingularPointError, match="pole"):
        sphere.local_geometry(1e-12, 0.2)
    with pytest.raises(OutOfChartError):
        Surface.from_function(
            lambda u, v: np.array([u, v, 0 * u]), (0, 1), (0, 1), name="patch"
        ).local_geometry(0.5, 1.5)


def test_non_finite_input_raises_for_float_and_autodiff():
    sphere = Sphere(1.0)
    with pytest.raises(NonFiniteError):
        sphere.local_geometry(1.0, float("nan"))
    with pytest.raises(NonFiniteError):
        sphere.local_geometry(AutoDiffXd(float("nan"), [1.0]), 0.3)
    # symbolic inputs skip value checks
    sphere.local_geometry(Expression(Variable("u")), 0.3)


def test_bad_constructor_arguments():
    with pytest.raises(ChartError, match="radius"):
        Sphere(-1.0)
    with pytest.raises(ChartError, match="R > r"):
        Torus(1.0, 2.0)
    with pytest.raises(ChartError, match="3 values"):
        Surface.from_function(lambda u, v: np.array([u, v]), (0, 1), (0, 1))
    with pytest.raises(ChartError, match="symbolic"):
        Surface.from_function(lambda u, v: [float(u), v, 0.0], (0, 1), (0, 1))
