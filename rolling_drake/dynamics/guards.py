"""Guards of the rolling contact mode: witness values that are > 0 while the mode holds and cross
zero where it ends.

Each function returns a Witness (value, name): the contact is lost (f_z), the friction cone
(Eq 5.10) or the spin-friction limit (pure rolling) is exceeded, or a chart coordinate reaches
its boundary band (e.g. a sphere's pole). They are plain scalar-generic functions (float,
AutoDiffXd, symbolic::Expression; no branches on the state) of the contact wrench
(tau_x, tau_y, tau_z, f_x, f_y, f_z) of the hand on the object in {c_h} [N m, N] (WRENCH_NAMES)
or of one chart coordinate, so the DynamicRollingPlant's witness functions and hybrid contact
modes share one definition.
"""

from __future__ import annotations

import math
from typing import NamedTuple

CONTACT_LOST = "contact_lost"
FRICTION_CONE_EXCEEDED = "friction_cone_exceeded"
SPIN_FRICTION_EXCEEDED = "spin_friction_exceeded"
CHART_BOUNDARY = "chart_boundary"


class Witness(NamedTuple):
    """A guard's witness value (> 0 while the mode holds) and the name of the event it ends in."""

    value: object
    name: str


def contact_loss_witness(wrench) -> Witness:
    """f_z [N]: the normal force of the hand on the object; <= 0 is a lost contact.

    Args:
        wrench: (tau_x, tau_y, tau_z, f_x, f_y, f_z) in {c_h} [N m, N].
    """
    return Witness(wrench[5], CONTACT_LOST)


def friction_cone_witness(wrench, mu_s) -> Witness:
    """mu_s^2 f_z^2 - f_x^2 - f_y^2 [N^2]: < 0 outside the Coulomb cone (slip).

    Args:
        wrench: (tau_x, tau_y, tau_z, f_x, f_y, f_z) in {c_h} [N m, N].
        mu_s: the static friction coefficient.
    """
    fz = wrench[5]
    return Witness(mu_s * mu_s * fz * fz - wrench[3] * wrench[3] - wrench[4] * wrench[4],
                   FRICTION_CONE_EXCEEDED)  # fmt: skip


def spin_friction_witness(wrench, mu_spin) -> Witness:
    """mu_spin^2 f_z^2 - tau_z^2 [N^2 m^2]: < 0 where pure rolling's spin torque exceeds the
    spin-friction limit (the no-spin constraint breaks).

    Args:
        wrench: (tau_x, tau_y, tau_z, f_x, f_y, f_z) in {c_h} [N m, N].
        mu_spin: the spin friction coefficient [m].
    """
    fz = wrench[5]
    return Witness(mu_spin * mu_spin * fz * fz - wrench[2] * wrench[2], SPIN_FRICTION_EXCEEDED)


def chart_boundary_witness(coordinate, lower: float, upper: float, margin: float,
                           name: str) -> Witness:  # fmt: skip
    """The distance of a chart coordinate from the nearer end of its range, less `margin`:
    <= 0 within `margin` of the boundary (the event `chart_boundary:<name>`).

    Both ends finite: (upper - lower) / 2 - |coordinate - (lower + upper) / 2| - margin (the
    smaller of the two distances, without a branch on the state); one end infinite: the
    distance to the other.

    Args:
        coordinate: the chart coordinate's value [rad or m].
        lower, upper: its range (at least one finite).
        margin: the band kept clear of the boundary [same units] (>= 0).
        name: the coordinate's name (e.g. "u_o").

    Raises:
        ValueError: both ends infinite (the coordinate has no boundary).
    """
    lower, upper = float(lower), float(upper)
    if math.isinf(lower) and math.isinf(upper):
        raise ValueError(f"chart_boundary_witness: {name} has no finite boundary")
    if math.isinf(lower):
        distance = upper - coordinate
    elif math.isinf(upper):
        distance = coordinate - lower
    else:
        distance = 0.5 * (upper - lower) - abs(coordinate - 0.5 * (lower + upper))
    return Witness(distance - margin, f"{CHART_BOUNDARY}:{name}")
