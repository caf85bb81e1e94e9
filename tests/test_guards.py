"""Guard witness values of the rolling contact (dynamics/guards.py): each changes sign exactly
where its condition flips, on hand-checked wrenches and coordinates, for float, AutoDiffXd and
symbolic scalars."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Variable

from rolling_drake.dynamics.guards import (
    chart_boundary_witness,
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
)


def _wrench(tau_z=0.0, f_x=0.0, f_y=0.0, f_z=10.0):
    return [0.1, -0.2, tau_z, f_x, f_y, f_z]


@pytest.mark.parametrize("f_z, sign", [(0.5, 1), (0.0, 0), (-1e-12, -1)])
def test_contact_loss_is_the_normal_force(f_z, sign):
    witness = contact_loss_witness(_wrench(f_z=f_z))
    assert witness.name == "contact_lost"
    assert witness.value == f_z and np.sign(witness.value) == sign


def test_friction_cone_changes_sign_at_the_cone():
    """mu_s = 0.5, f_z = 10: the cone's edge is |f_t| = 5, here f_t = s (3, 4)."""
    for s, expected in ((0.5, 18.75), (1.0, 0.0), (1.0 + 1e-9, None), (2.0, -75.0)):
        witness = friction_cone_witness(_wrench(f_x=3 * s, f_y=4 * s), 0.5)
        assert witness.name == "friction_cone_exceeded"
        assert witness.value == pytest.approx(25.0 * (1.0 - s * s), abs=1e-12)
        if expected is not None:
            assert witness.value == expected
    assert friction_cone_witness(_wrench(f_x=3 * (1 - 1e-9), f_y=4.0), 0.5).value > 0
    assert friction_cone_witness(_wrench(f_x=3 * (1 + 1e-9), f_y=4.0), 0.5).value < 0


def test_spin_friction_changes_sign_at_the_limit():
    """mu_spin = 0.25 m, f_z = 8 N: |tau_z| <= 2 N m."""
    at = spin_friction_witness(_wrench(tau_z=2.0, f_z=8.0), 0.25)
    assert at.name == "spin_friction_exceeded" and at.value == 0.0
    assert spin_friction_witness(_wrench(tau_z=-1.0, f_z=8.0), 0.25).value == 3.0
    assert spin_friction_witness(_wrench(tau_z=2.0 + 1e-9, f_z=8.0), 0.25).value < 0
    assert spin_friction_witness(_wrench(tau_z=-2.0 - 1e-9, f_z=8.0), 0.25).value < 0


def test_chart_boundary_is_the_distance_to_the_nearer_end_less_the_margin():
    """Range (0, 4), margin 0.5: zero at 0.5 and 3.5, 1.5 in the middle, negative beyond."""
    for u, value in ((0.5, 0.0), (3.5, 0.0), (2.0, 1.5), (1.0, 0.5), (3.75, -0.25), (0.0, -0.5)):
        witness = chart_boundary_witness(u, 0.0, 4.0, 0.5, "u_o")
        assert witness.value == value and witness.name == "chart_boundary:u_o"
    assert chart_boundary_witness(0.5 + 1e-12, 0.0, 4.0, 0.5, "u_o").value > 0
    assert chart_boundary_witness(0.5 - 1e-12, 0.0, 4.0, 0.5, "u_o").value < 0
    # A sphere's colatitude (0, pi): zero exactly at margin from a pole (rounding aside).
    pole = chart_boundary_witness(0.1, 0.0, math.pi, 0.1, "u_h").value
    assert pole == pytest.approx(0.0, abs=1e-15)
    # One finite end: the distance to it.
    assert chart_boundary_witness(0.25, -math.inf, 1.0, 0.25, "v").value == 0.5
    assert chart_boundary_witness(3.0, 1.0, math.inf, 0.5, "v").value == 1.5
    with pytest.raises(ValueError, match="no finite boundary"):
        chart_boundary_witness(0.0, -math.inf, math.inf, 0.1, "x")


def test_guards_are_scalar_generic():
    """AutoDiffXd gives the derivatives by hand; symbolic gives the expression itself."""
    f_x = AutoDiffXd(3.0, np.array([1.0, 0.0]))
    f_z = AutoDiffXd(10.0, np.array([0.0, 1.0]))
    cone = friction_cone_witness([0, 0, 0, f_x, 4.0, f_z], 0.5).value
    assert cone.value() == 0.0
    np.testing.assert_allclose(cone.derivatives(), [-2 * 3.0, 2 * 0.25 * 10.0])
    u = AutoDiffXd(3.75, np.array([1.0]))
    boundary = chart_boundary_witness(u, 0.0, 4.0, 0.5, "u_o").value
    assert boundary.value() == -0.25 and boundary.derivatives()[0] == -1.0  # nearer the upper end
    tau, fz = Variable("tau_z"), Variable("f_z")
    spin = spin_friction_witness([0, 0, tau, 0, 0, fz], 0.25).value
    assert spin.Evaluate({tau: 2.0, fz: 8.0}) == 0.0
    assert spin.Evaluate({tau: 1.0, fz: 8.0}) == 3.0
    x = Variable("u")
    chart = chart_boundary_witness(x, 0.0, 4.0, 0.5, "u_o").value
    assert [chart.Evaluate({x: v}) for v in (0.5, 2.0, 3.75)] == [0.0, 1.5, -0.25]
