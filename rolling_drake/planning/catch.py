"""Catching to balance (thesis 5.9.5, after Brescianini et al.'s pole): where to meet a flying
ellipse with the flat, stationary hand so that the plastic impact leaves it just the energy to
roll up to its balance point (upright on the end of its major axis) with zero final velocity.

Derivation (the planar free body: mass m, inertia I about its centre G, velocity v, angular rate
w about y_s; the plate flat and at rest; J (x, z) = (z, -x), so w x r = w J r).

1. The impact. The object touches the plate at its lowest point c, the curve parameter s_i with
   the world angle theta = phi(s_i); rho = G - c = (d_x, d_z)(s_i) (PlanarRollingModel's
   contact-to-centre vector). A plastic impact without slip (the impulse P acts at c, inside the
   friction cone) conserves the angular momentum about c:
       H_c = I w + m (J rho) . v   (the impulse's moment about c is zero),
   and leaves the object rotating about c: v+ = w+ J rho, so H_c = (I + m |rho|^2) w+ and
       w+ = H_c / (I + m |rho|^2),   KE+ = H_c^2 / (2 (I + m |rho|^2)).
2. The roll up. Rolling without slip does no work (the contact point is at rest), so with a
   lossless contact kinetic plus potential energy is conserved. On the flat plate the centre is
   d_z(s) = a c / |gamma'(s)| above the plate; upright (the end of the major axis, s* a multiple
   of pi) it is c. Rolling in the direction of w+ (s' = w+ / k, k > 0) the object reaches the
   next upright s* (in that direction) with zero velocity iff
       KE+ = m g (c - d_z(s_i))                                         (the catch condition)
   (Brescianini et al.'s Eq. 42 for a pole pivoting on its end: (1/2) (I + m l^2) w+^2 =
   m g l (1 - cos theta_i), l the half-length; for the ellipse the contact rolls, but the energy
   balance depends only on the end states.) More energy rolls it over the top, less lets it fall
   back.

balance_residual evaluates KE+ - m g (c - d_z(s_i)) [J]; balance_catches finds the catch times
along a ballistic flight where it vanishes (balance_catch the latest), and the hand pose that
puts the upright contact at the plate's centre: rolling from s_i to s* moves the contact by
S(s*) - S(s_i) along x_h (S the arc length), so the contact at the impact is u_h = S(s_i) - S(s*).

3. Energy shaping after the catch. The condition is sensitive (KE+ changes by ~5 % per 2 ms of
   catch time), so a closed loop corrects the energy while the ellipse rolls. In the frame of a
   hand that translates without turning, with E_h the object's kinetic energy relative to the
   hand plus its potential, rolling does no work and the frame's inertial force -m a on the
   centre of mass does:  dE_h/dt = -m a . r',  r' = phi' J d  (the cart-pole's energy rate with
   the hand as the cart). roll_energy_error is E_h less the energy of reaching upright;
   energy_shaping_acceleration the hand's a_x that makes it decay (Astrom and Furuta's swing-up).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from scipy.optimize import brentq

from rolling_drake.errors import RollingDrakeError
from rolling_drake.planning.throw import ballistic_flight, flat_landing


class BalanceCatchError(RollingDrakeError, ValueError):
    """No catch on the flight meets the balance condition (or a bad argument)."""


@dc.dataclass(frozen=True)
class ImpactToBalance:
    """The catch condition's terms at a touch-down on the flat plate (module docstring).

    Attributes:
        s_impact: the touching curve parameter s_i. s_upright: the upright s* it rolls to.
        omega_after: w+ [rad/s]. kinetic_after: KE+ [J]. needed: m g (c - d_z(s_i)) [J].
        residual: KE+ - needed [J]. friction_ratio: |P_t| / P_n of the no-slip impulse.
    """

    s_impact: float
    s_upright: float
    omega_after: float
    kinetic_after: float
    needed: float
    residual: float
    friction_ratio: float


def balance_residual(rolling, body, gravity: float) -> ImpactToBalance:
    """The catch condition for the free body `body` (x, z, theta, x', z', theta') touching a flat
    plate at rest (beta = 0), the rolling model's curve, mass and inertia; gravity = g > 0."""
    curve = rolling.curve
    m, inertia = rolling.mass, rolling.inertia
    b = np.asarray(body, dtype=float)
    s = curve.parameter_from_angle(b[2])
    t = curve.terms(s, math)
    rho = np.array([t.offset_x, t.offset_z])
    j_rho = np.array([rho[1], -rho[0]])
    h_c = inertia * b[5] + m * (j_rho @ b[3:5])
    i_c = inertia + m * (rho @ rho)
    omega = h_c / i_c
    kinetic = h_c * h_c / (2.0 * i_c)
    needed = m * gravity * (curve.c - t.offset_z)
    upright = (math.floor(s / math.pi) + (1.0 if omega > 0 else 0.0)) * math.pi
    if abs(s - upright) < 1e-12:
        upright += math.copysign(math.pi, omega)
    # The no-slip impulse: m (v+ - v) with v+ = w+ J rho (the contact point at rest after).
    impulse = m * (omega * j_rho - b[3:5])
    ratio = abs(impulse[0]) / impulse[1] if impulse[1] > 0 else math.inf
    return ImpactToBalance(
        float(s), float(upright), float(omega), float(kinetic), float(needed),
        float(kinetic - needed), float(ratio),
    )  # fmt: skip


@dc.dataclass(frozen=True)
class BalanceCatch:
    """A catch that leaves the object just the energy to roll up to upright.

    Attributes:
        t_catch: the touch-down's time after the flight's start [s]. body: the free body then.
        catch_pose: the flat, stationary hand's (beta = 0, x, z) in {s}.
        u_h: the contact on the plate at the touch-down [m] (the upright one at 0).
        condition: the ImpactToBalance terms there.
    """

    t_catch: float
    body: np.ndarray
    catch_pose: np.ndarray
    u_h: float
    condition: ImpactToBalance


def balance_catch(
    rolling, body0, gravity_vector, *, plate_z_floor: float, mu_s: float, t_min: float = 0.0
):
    """The catch along the ballistic flight from `body0` (the free body at the flight's start)
    that meets the balance condition: the latest of balance_catches.

    Raises:
        BalanceCatchError: no such catch.
    """
    return balance_catches(
        rolling, body0, gravity_vector, plate_z_floor=plate_z_floor, mu_s=mu_s, t_min=t_min
    )[-1]


def balance_catches(
    rolling, body0, gravity_vector, *, plate_z_floor: float, mu_s: float, t_min: float = 0.0
) -> list[BalanceCatch]:
    """Every catch along the ballistic flight from `body0` that meets the balance condition, in
    time order: the roots of balance_residual over the descent, before the flight reaches the
    height plate_z_floor (the lowest hand height allowed) and not before t_min, with the
    no-slip impulse inside the mu_s cone.

    Raises:
        BalanceCatchError: no such catch.
    """
    g = -float(gravity_vector[1])
    curve = rolling.curve
    t_apex = max(0.0, float(body0[4]) / g, float(t_min))
    t_floor = flat_landing(curve, body0, gravity_vector, plate_z_floor, 0.0)
    if not math.isfinite(t_floor):
        raise BalanceCatchError("balance_catch: the flight never descends to the floor height")

    def residual(t):
        return balance_residual(rolling, ballistic_flight(body0, gravity_vector, t), g).residual

    if t_floor <= t_apex:
        raise BalanceCatchError("balance_catch: the flight is below the floor height by t_min")
    grid = np.linspace(t_apex, t_floor, 400)
    values = np.array([residual(t) for t in grid])
    roots = []
    for k in range(len(grid) - 1):
        if values[k] == 0.0 or values[k] * values[k + 1] < 0.0:
            roots.append(brentq(residual, grid[k], grid[k + 1], xtol=1e-13))
    catches = []
    for t_c in roots:
        body = ballistic_flight(body0, gravity_vector, t_c)
        cond = balance_residual(rolling, body, g)
        if cond.friction_ratio > mu_s or body[4] >= 0.0:
            continue
        t = curve.terms(cond.s_impact, math)
        u_h = float(curve.arc_length(cond.s_impact) - curve.arc_length(cond.s_upright))
        contact_x = body[0] - t.offset_x
        pose = np.array([0.0, contact_x - u_h, body[1] - t.offset_z])
        catches.append(BalanceCatch(float(t_c), body, pose, u_h, cond))
    if not catches:
        raise BalanceCatchError(
            f"balance_catch: no catch on the descent meets the condition within the "
            f"mu_s = {mu_s:g} cone ({len(roots)} root(s) of the energy residual)"
        )
    return catches


def roll_energy_error(rolling, x, s_upright: float, upright_rate: float = 0.0) -> float:
    """E_h(x) - E_target [J]: the object's energy in the hand's frame (kinetic with the hand's
    twist set to zero, plus the potential in the hand's pose) less the energy with which it
    reaches upright at s_upright on the same hand at the rate upright_rate (rolling from the
    contact (s_o, u_h) of x to s_upright moves the contact by the arc length between them).

    On a hand that translates without turning, E_h changes only by the work of the frame's
    inertial force -m a on the centre of mass (rolling does no work):
        dE_h/dt = -m a . r',  r' = phi' J d the centre of mass's velocity relative to the hand
    (energy_shaping_acceleration); at rest upright on a level hand it is zero when
    upright_rate = 0."""
    x = np.asarray(x, dtype=float)
    curve = rolling.curve
    still = x.copy()
    still[5:8] = 0.0
    u_up = float(x[4] + curve.arc_length(s_upright) - curve.arc_length(x[3]))
    k_up = curve.terms(s_upright, math).turn
    up = rolling.consistent_state(x[0:3], s_upright, u_up, ds_o=upright_rate / k_up)
    return float(rolling.energy(still)) - float(rolling.energy(up))


def relative_com_velocity(rolling, x) -> np.ndarray:
    """r' (2): the centre of mass's velocity relative to the hand, in {h} [m/s]."""
    x = np.asarray(x, dtype=float)
    still = x.copy()
    still[5:8] = 0.0
    vx, vz, _ = (float(v) for v in rolling.object_velocity(still))
    cb, sb = math.cos(x[0]), math.sin(x[0])
    return np.array([cb * vx - sb * vz, sb * vx + cb * vz])


def energy_shaping_acceleration(
    rolling,
    x,
    s_upright: float,
    *,
    rate: float,
    speed_floor: float,
    limit: float,
    upright_rate: float = 0.0,
) -> float:
    """The hand's acceleration along x_h that drives roll_energy_error to zero (the energy
    shaping of a cart-pole swing-up, Astrom and Furuta: the hand is the cart, the rolling
    ellipse the pendulum). With dE_h/dt = -m a_x r'_x (roll_energy_error; a_z = alpha = 0),
        a_x = rate e r'_x / (m (r'_x^2 + speed_floor^2)),   e = E_h - E_target,
    gives de/dt = -rate e r'_x^2 / (r'_x^2 + speed_floor^2): e decays at up to `rate` [1/s]
    while the centre of mass moves along the plate, and the command fades where it cannot act
    (r'_x -> 0, the roll's turning points) instead of switching on noise. Saturated at +-limit
    [m/s^2]."""
    if not (rate > 0.0 and speed_floor > 0.0 and limit > 0.0):
        raise BalanceCatchError(
            "energy_shaping_acceleration: rate, speed_floor and limit must be positive, got "
            f"{rate!r}, {speed_floor!r}, {limit!r}"
        )
    error = roll_energy_error(rolling, x, s_upright, upright_rate)
    v = relative_com_velocity(rolling, x)[0]
    a = rate * error * v / (rolling.mass * (v * v + speed_floor * speed_floor))
    return float(min(max(a, -limit), limit))
