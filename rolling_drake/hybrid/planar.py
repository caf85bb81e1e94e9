"""Rolling, sliding, free flight and impact of a convex curve on the planar hand's finite plate.

The hybrid extension of dynamics.planar_curve.PlanarRollingModel (same frames, curve, input and
hand kinematics). Motion is in the xz-plane of {s}; R(t) = [[cos t, sin t], [-sin t, cos t]] acts on
(x, z) for a rotation by t about y, and J (x, z) = (z, -x), so w x r = w J r for w along y.

State (16, the superset of the modes; HYBRID_STATE_NAMES):
  hand (6): beta_sh, x_sh, z_sh [rad, m], w_sh_y, v_sh_x, v_sh_z (body twist in {h}), integrated
      from the input u = (alpha_y, a_x, a_z) in every mode, as PlanarRollingModel does;
  object (6): x_o, z_o, theta_o, their rates in {s}: the free body, its position the centre of
      mass G's, which is {o}'s origin (the ellipse's centre) only with a zero com_offset (else
      p_SO = p_SG - R(theta_o) (o_x, -o_z) for the rolling model's p_OG = (o_x, o_z) in {o}),
      theta_o the angle of object_pose_planar; integrated in `flight`, held in the contact modes;
  contact (4): s_o, u_h, ds_o, du_h (as PlanarRollingModel), integrated in the contact modes,
      held in `flight`.
Every reset refreshes the held part from the integrated one, so at a mode's entry both describe
the same object; in between, read the object with object_state(mode, x) (the free body: G's
position and velocity) or object_pose_planar(mode, x) ({o}'s pose, PlanarRollingModel's).

Modes and guards (transition_map; witnesses > 0 inside the domain):
  rolling (PlanarRollingModel, exact): friction_cone_exceeded mu_s^2 f_z^2 - f_x^2 -> sliding
      against the required friction; contact_lost f_z -> flight; off_plate_edge W/2 - |u_h| -> edge.
  sliding_forward / sliding_backward (slip velocity w_s = du_h - g ds_o > 0 / < 0: the velocity
      along x_h of the object's material contact point relative to the plate): Coulomb friction
      f_x = -mu_k f_z sign(w_s). slip_stopped sign(w_s) w_s -> rolling if the rolling wrench
      fits in the mu_s cone (reset: du_h = g ds_o), else the other sliding mode; contact_lost,
      off_plate_edge.
  flight (free body under gravity): touchdown (touchdown_witness: over the plate's top
      surface |x_h| <= W/2 the signed distance; past the edge the height above the corner of the
      curve's lower boundary along z_h) plus a 1 nm touchdown_margin -> impact.
  impact (instantaneous): the impulse (below) at the touch-down point, then, in order: edge_contact
      -> edge if the touch-down point is the plate's corner; bounce -> flight if the normal
      separation speed exceeds capture_speed; stick -> rolling if no slip remains and the rolling
      wrench fits the cone with f_z > 0; slip_forward / slip_backward -> sliding with f_z > 0;
      released -> flight otherwise (the hand accelerates away).
  edge (terminal): the contact reached the plate's edge (rolling on the corner is not modelled).

Sliding dynamics (derived here, checked in tests against maximal-coordinate Newton-Euler). With d
the contact-to-centre-of-mass vector (d0(s_o), the contact-to-{o}-origin vector, plus the offset
p_OG turned with the object, as in PlanarRollingModel) and phi(s_o) the object's angle relative to
the plate, the centre of mass r =
(u_h, 0) + d(s_o) in {h} moves relative to the plate as r' = phi' J d + (w_s, 0), and
    r'' = phi'' J d - phi'^2 d + phi' g ds_o e_z + (w_s', 0)
(d' = phi' J d - (g ds_o, 0) for every ds_o: d0 turns with the object while the contact moves
along the plate by g ds_o, the offset part only turns). With the centre of mass's acceleration
in {h}
A = a + w J v + alpha J r - w^2 r + 2 w J r' + r'' and B = A|_{phi'' = w_s' = 0} - g_h,
Newton-Euler m (A - g_h) = f, I (alpha + phi'') = -(J d) . f + tau_y, with f_x = -mu_k sigma_s f_z
and the rolling resistance tau_y = -mu_r sigma f_z of the rolling model, give
(L = mu_k sigma_s d_z + d_x - mu_r sigma)
    phi'' (I + L m d_x) = L m B_z - I alpha,   f_z = m (B_z - phi'' d_x),
    w_s' = f_x / m - B_x - phi'' d_z,
then s_o'' = (phi'' - k_s ds_o^2) / k, u_h'' = w_s' + g s_o'' + g_s ds_o^2. I + L m d_x <= 0 is
Painleve's paradox (no consistent sliding motion): PainleveError.

Impact (infinitely heavy hand: the hand's velocity does not jump). With the impulse P at the
contact point c, r = c - G (G the centre of mass, I about it), the object's velocity relative to
the hand's rigid motion jumps by P / m and its relative angular rate by (J r) . P / I, so the
relative velocity of the contact point jumps by K P, K = I_2 / m + (J r)(J r)^T / I. Two impact
laws (impact_law):
  * plastic (restitution 0, the default, "algebraic"): the no-slip impulse P* = -K^-1 v_rel (the
    relative contact velocity zeroed: the object's angular momentum about the contact point,
    relative to the hand, conserved) if |P*_t| <= mu_s P*_n, else the sliding impulse on the
    mu_k cone's edge, P = p_n (sign(P*_t) mu_k, 1), with p_n making v_n = 0;
  * Poisson's restitution e > 0 ("routh"): Routh's method, piecewise linear in the normal impulse
    p_n: while slipping dP_t = -mu_k sign(v_t) dp_n; when the slip stops it sticks if the
    sticking ratio -K_tn / K_tt fits in mu_s, else it slips the other way; compression ends at
    v_n = 0 and restitution adds e times the compression's normal impulse. With a slip that keeps
    its direction (or stops and sticks) it gives the plastic law's impulse for e = 0.
Neither law gains relative kinetic energy (tested at random approach states): friction does no
positive work within a Routh phase and the restitution returns at most e^2 of the compression's
normal work. (Poisson's law with friction is energy consistent in the plane; Newton's,
v_n+ = -e v_n-, is not. The algebraic rule's compression followed by a Poisson restitution was
not: it gained energy at e = 1 when sticking cannot hold through the restitution.)

Impact with a movable hand (impact(x, hand_mobility), the arm's plate on the station). The
object's impulse on the plate, -P at c, is the wrench (-(J c) . P, -P) about {h}'s origin = -D^T P
with D = [J c, I_2] (the hand's body twist (w, v) -> the plate's point velocity v + w J c); it
changes the hand's twist by Gamma_h (-D^T P), Gamma_h the hand's inverse effective mass in {h}
(for an arm J M^-1 J^T, mapped to {h}), so the plate's point at c jumps by -D Gamma_h D^T P and
the relative contact velocity by (K + D Gamma_h D^T) P. The same laws then apply with this
compliance (symmetric positive definite, so neither gains the energy of object and arm together:
the work of the impulse is still the integral of the relative contact velocity against dP), and
Gamma_h -> 0 (an infinitely heavy hand) gives the fixed-hand impact.

Zeno policy (capture rule): an impact whose normal separation speed would be <= capture_speed
is taken as plastic (the object is captured into contact), so a bouncing object settles after
finitely many impacts instead of an infinite sequence of ever smaller bounces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rolling_drake.dynamics.guards import (
    CONTACT_LOST,
    FRICTION_CONE_EXCEEDED,
    contact_loss_witness,
    friction_cone_witness,
)
from rolling_drake.dynamics.planar_curve import PlanarRollingModel
from rolling_drake.estimation.planar import planar_contact_coordinates
from rolling_drake.hybrid.framework import Guard, HybridError, Mode, TransitionMap, impact_mode

HYBRID_STATE_NAMES = (
    "beta_sh",
    "x_sh",
    "z_sh",
    "w_sh_y",
    "v_sh_x",
    "v_sh_z",
    "x_o",
    "z_o",
    "theta_o",
    "dx_o",
    "dz_o",
    "dtheta_o",
    "s_o",
    "u_h",
    "ds_o",
    "du_h",
)
HAND = slice(0, 6)
OBJECT = slice(6, 12)
CONTACT = slice(12, 16)

ROLLING = "rolling"
SLIDING_FORWARD = "sliding_forward"
SLIDING_BACKWARD = "sliding_backward"
FLIGHT = "flight"
IMPACT = "impact"
EDGE = "edge"
CONTACT_MODES = (ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD)
SLIDE_DIRECTION = {SLIDING_FORWARD: 1.0, SLIDING_BACKWARD: -1.0}

SLIP_STOPPED = "slip_stopped"
OFF_PLATE_EDGE = "off_plate_edge"
TOUCHDOWN = "touchdown"

# The rolling model's 10-state from the hybrid state's hand and contact parts.
_ROLLING_FROM_HYBRID = (0, 1, 2, 12, 13, 3, 4, 5, 14, 15)


class PainleveError(HybridError):
    """Coulomb sliding has no consistent motion at the state (Painleve's paradox)."""


class Impulse(NamedTuple):
    """An impact's result, in {h} (t = x_h, n = z_h for the plate; the corner's own basis there).

    impulse: (P_t, P_n) [N s] on the object; v_before, v_after: the contact point's velocity
    relative to the hand (v_t, v_n) [m/s]; stuck: no slip at the end; x: the state after it;
    plate_impulse: the impulse the object applies to the plate, (torque about {h}'s origin
    [N m s], P_x, P_z [N s]) in {h} (minus the impulse, carried from the contact point).
    """

    impulse: np.ndarray
    v_before: np.ndarray
    v_after: np.ndarray
    stuck: bool
    x: np.ndarray
    plate_impulse: np.ndarray


class PlateContact(NamedTuple):
    """The curve's nearest approach to the plate's top surface, in {h}.

    distance [m] (< 0: penetrating); on_plate: the nearest point is on the top (else the corner);
    point: the curve's point (x_h, z_h) nearest the plate; normal: the unit normal from the plate
    into the object (+z_h on the top).
    """

    distance: float
    on_plate: bool
    point: np.ndarray
    normal: np.ndarray


def _rot(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, s], [-s, c]])


def _jay(v) -> np.ndarray:
    return np.array([v[1], -v[0]])


class PlanarHybridModel:
    """The planar object on the plate, through rolling, sliding, flight and impacts.

    Args:
        rolling: the rolling model (curve, mass, inertia about the centre of mass, gravity,
            mu_s, rolling resistance, com_offset: the free body's position is the centre of
            mass's, object_pose_planar gives {o}'s).
        mu_k: the kinetic friction coefficient (default rolling.mu_s).
        restitution: Poisson's coefficient e in [0, 1] (default 0: plastic).
        capture_speed: normal separation speeds <= this after an impact become contact [m/s].
        plate_width: the plate's width W along x_h, centred on {h}'s origin [m].
        slip_tolerance: a slip speed below this after an impact counts as none [m/s].
        impact_law: "algebraic" (plastic only: plastic_impulse, the no-slip impulse if it is in
            the mu_s cone, else on the mu_k cone's edge), "routh" (Routh's method: Coulomb's law
            at every instant of the impact, with Poisson's restitution), or "auto" (default:
            "algebraic" when restitution is 0, else "routh").
        touchdown_margin: the touchdown witness is the signed distance plus this [m], so that a
            flight starting in contact (after a bounce or a release, at distance 0) starts with a
            positive witness, and an integration step spanning a whole short flight still sees
            the crossing; touchdown is detected at a penetration of this margin, and the impact
            puts the object back at distance 0.

    Raises:
        HybridError: a bad argument (named).
    """

    num_states = 16
    num_inputs = 3
    state_names = HYBRID_STATE_NAMES

    def __init__(
        self,
        rolling: PlanarRollingModel,
        *,
        mu_k: float | None = None,
        restitution: float = 0.0,
        capture_speed: float = 0.05,
        plate_width: float = 0.4,
        slip_tolerance: float = 1e-9,
        touchdown_margin: float = 1e-9,
        impact_law: str = "auto",
    ):
        if not isinstance(rolling, PlanarRollingModel):
            raise HybridError(
                f"PlanarHybridModel: rolling must be a PlanarRollingModel, got {rolling!r}"
            )
        mu_k = rolling.mu_s if mu_k is None else mu_k
        for label, value, ok in (
            ("mu_k", mu_k, lambda v: v >= 0),
            ("restitution", restitution, lambda v: 0 <= v <= 1),
            ("capture_speed", capture_speed, lambda v: v >= 0),
            ("plate_width", plate_width, lambda v: v > 0),
            ("slip_tolerance", slip_tolerance, lambda v: v > 0),
            ("touchdown_margin", touchdown_margin, lambda v: v > 0),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok(value)):
                raise HybridError(f"PlanarHybridModel: bad {label} {value!r}")
        self.rolling = rolling
        self.curve = rolling.curve
        # p_OG in a frame turned by theta is R(theta) (o_x, -o_z) (R_SO = R_y(theta) Rot_x(pi)).
        self._com_flipped = np.array([rolling.com_offset[0], -rolling.com_offset[1]], dtype=float)
        self.mass, self.inertia = rolling.mass, rolling.inertia
        self.gravity = np.array([rolling.gravity[0], rolling.gravity[2]])
        self.mu_s, self.mu_k = rolling.mu_s, float(mu_k)
        self.restitution = float(restitution)
        self.capture_speed = float(capture_speed)
        self.plate_width = float(plate_width)
        self.slip_tolerance = float(slip_tolerance)
        self.touchdown_margin = float(touchdown_margin)
        self.impact_law = resolve_impact_law("PlanarHybridModel", impact_law, self.restitution)
        self.transition_map = self._build_map()

    def __repr__(self) -> str:
        return (
            f"PlanarHybridModel({self.rolling}, mu_k={self.mu_k:g}, e={self.restitution:g}, "
            f"capture_speed={self.capture_speed:g}, plate_width={self.plate_width:g})"
        )

    # ---- state conversions ---------------------------------------------------------------------
    def check_state(self, x) -> np.ndarray:
        """x as a float array of 16 finite numbers (HybridError otherwise)."""
        try:
            x = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError) as err:
            raise HybridError(f"hybrid state must be 16 numbers, got {x!r}") from err
        if x.size != 16 or not np.all(np.isfinite(x)):
            raise HybridError(f"hybrid state must be 16 finite numbers, got {x.tolist()}")
        return x

    @staticmethod
    def rolling_state(x) -> np.ndarray:
        """The PlanarRollingModel 10-state (hand and contact parts) of a hybrid state."""
        return np.asarray(x, dtype=float)[list(_ROLLING_FROM_HYBRID)]

    def from_rolling_state(self, x10) -> np.ndarray:
        """The hybrid state of a PlanarRollingModel 10-state (the free body filled in)."""
        x10 = np.asarray(x10, dtype=float)
        x = np.zeros(16)
        x[list(_ROLLING_FROM_HYBRID)] = x10
        return self.free_body_from_contact(x)

    def from_free_body(self, hand: Sequence, body: Sequence) -> np.ndarray:
        """The hybrid state of a hand (beta, x, z, w, v_x, v_z) and a free body (x, z, theta and
        rates: the centre of mass's position and velocity in {s}); the contact part zero (held
        in flight). free_body_from_object_pose converts {o}'s pose and velocity."""
        x = np.zeros(16)
        x[HAND], x[OBJECT] = np.asarray(hand, float), np.asarray(body, float)
        return self.check_state(x)

    def com_arm(self, theta: float) -> np.ndarray:
        """p_OG, {o}'s origin to the centre of mass, (x, z) in {s} for the object angle theta
        (in {h} for the angle relative to the hand) [m]; zero without com_offset."""
        return _rot(theta) @ self._com_flipped

    def contact_to_com(self, terms) -> np.ndarray:
        """d, the contact point to the centre of mass in {h} [m], from the curve's terms at the
        contact (PlanarRollingModel's: d0 plus (p_OG . t_o, -p_OG . n_o))."""
        ox, oz = self.rolling.com_offset
        return np.array(
            [
                terms.offset_x + ox * terms.tangent_x + oz * terms.tangent_z,
                terms.offset_z - (ox * terms.normal_x + oz * terms.normal_z),
            ]
        )

    def free_body_from_object_pose(self, pose, velocity) -> np.ndarray:
        """The free body (x_G, z_G, theta, x_G', z_G', theta') in {s} of {o}'s pose (x, z, theta)
        and velocity (x', z' of {o}'s origin, theta') in {s}."""
        pose, velocity = np.asarray(pose, float), np.asarray(velocity, float)
        arm = self.com_arm(pose[2])
        v = velocity[0:2] + velocity[2] * _jay(arm)
        return np.array([*(pose[0:2] + arm), pose[2], v[0], v[1], velocity[2]])

    def slip_velocity(self, x) -> float:
        """w_s = du_h - g(s_o) ds_o [m/s]: the object's contact point's velocity along x_h
        relative to the plate (zero when rolling)."""
        return float(x[15] - self.curve.terms(x[12], math).speed * x[14])

    def free_body_from_contact(self, x) -> np.ndarray:
        """x with its object part set from its contact part (pose and velocity in {s})."""
        x = np.array(x, dtype=float)
        beta, w, vh = x[0], x[3], x[4:6]
        s, uh, ds = x[12], x[13], x[14]
        t = self.curve.terms(s, math)
        d = self.contact_to_com(t)
        r = np.array([uh, 0.0]) + d
        p = x[1:3] + _rot(beta) @ r
        theta = beta + self.curve.relative_angle(s, math)
        dphi = t.turn * ds
        rdot = dphi * _jay(d) + np.array([self.slip_velocity(x), 0.0])
        v = _rot(beta) @ (vh + w * _jay(r) + rdot)
        x[OBJECT] = [p[0], p[1], theta, v[0], v[1], w + dphi]
        return x

    def relative_motion(self, x):
        """(r, u, Omega) of the free body in {h}: its centre of mass, its velocity relative to
        the hand's rigid motion, and its angular rate relative to the hand."""
        beta, xh, zh, w = x[0], x[1], x[2], x[3]
        R = _rot(beta)
        r = R.T @ (np.array([x[6], x[7]]) - np.array([xh, zh]))
        u = R.T @ np.array([x[9], x[10]]) - (x[4:6] + w * _jay(r))
        return r, u, x[11] - w

    def contact_from_free_body(self, x, *, gap_tolerance: float = 1e-3) -> np.ndarray:
        """x with its contact part from its free body touching the plate (planar_contact_
        coordinates at the pose; the rates from the relative velocity, whose normal component at
        the contact is dropped), then the free body re-placed exactly in contact."""
        x = np.array(x, dtype=float)
        (s, uh), _ = planar_contact_coordinates(
            self.curve, self.body_pose(x), x[0:3], gap_tolerance=gap_tolerance
        )
        t = self.curve.terms(s, math)
        _, u, omega = self.relative_motion(x)
        ds = omega / t.turn
        d = self.contact_to_com(t)
        slip = u[0] - omega * _jay(d)[0]  # the contact point's velocity along x_h
        if abs(slip) <= self.slip_tolerance:
            slip = 0.0
        x[12:16] = [s, uh, ds, slip + t.speed * ds]
        return self.free_body_from_contact(x)

    # ---- continuous dynamics -------------------------------------------------------------------
    def hand_derivative(self, x, u) -> np.ndarray:
        """The hand part's derivative (6): beta' = w, p' = R(beta) v, twist' = u."""
        cb, sb = math.cos(x[0]), math.sin(x[0])
        vx, vz = x[4], x[5]
        return np.array([x[3], cb * vx + sb * vz, -sb * vx + cb * vz, u[0], u[1], u[2]])

    def sliding_derivative_and_wrench(self, x10, u, direction: float):
        """(x', (tau_y, f_x, f_z)) of the rolling model's 10-state while sliding with
        sign(w_s) = direction (module docstring); the wrench in {h} about the contact point.

        Raises:
            PainleveError: I + L m d_x <= 0 (no consistent sliding motion).
        """
        x10 = [float(v) for v in x10]
        u = [float(v) for v in u]
        beta, _, _, s, _, w, vx, vz, ds, duh = x10
        alpha, ax, az = u
        mass, inertia, model = self.mass, self.inertia, self.rolling
        slip = duh - self.curve.terms(s, math).speed * ds
        t, dx, dz, dphi, bx, bz = model.contact_acceleration_terms(x10, u, math, slip)
        cb, sb = math.cos(beta), math.sin(beta)
        mu_sigma = 0.0
        if model.rolling_resistance > 0.0:
            mu_sigma = model.rolling_resistance * math.tanh(dphi / model.rolling_resistance_rate)
        lever = self.mu_k * direction * dz + dx - mu_sigma
        denominator = inertia + lever * mass * dx
        if denominator <= 1e-12 * inertia:
            raise PainleveError(
                f"sliding: I + L m d_x = {denominator:.4g} <= 0 at s_o = {s:.6g} "
                f"(Painleve's paradox: mu_k = {self.mu_k:g} too large for this contact)"
            )
        ddphi = (lever * mass * bz - inertia * alpha) / denominator
        fz = mass * (bz - ddphi * dx)
        fx = -self.mu_k * direction * fz
        dslip = fx / mass - bx - ddphi * dz
        dds = (ddphi - t.dturn * ds * ds) / t.turn
        dduh = dslip + t.speed * dds + t.dspeed * ds * ds
        xdot = [w, cb * vx + sb * vz, -sb * vx + cb * vz, ds, duh, alpha, ax, az, dds, dduh]
        return np.array(xdot), np.array([-mu_sigma * fz, fx, fz])

    def contact_derivative_and_wrench(self, mode: str, x, u):
        """(x' (16), (tau_y, f_x, f_z)) in a contact mode; the free body's part of x' is zero."""
        x10 = self.rolling_state(x)
        if mode == ROLLING:
            xdot10, wrench = self.rolling.derivative_and_wrench(x10, u)
        elif mode in SLIDE_DIRECTION:
            xdot10, wrench = self.sliding_derivative_and_wrench(x10, u, SLIDE_DIRECTION[mode])
        else:
            raise HybridError(f"contact_derivative_and_wrench: {mode!r} is not a contact mode")
        xdot = np.zeros(16)
        xdot[list(_ROLLING_FROM_HYBRID)] = np.asarray(xdot10, dtype=float)
        return xdot, np.asarray(wrench, dtype=float)

    def contact_wrench(self, mode: str, x, u) -> np.ndarray:
        """(tau_y, f_x, f_z) of the plate on the object in {h} [N m, N] in a contact mode."""
        return self.contact_derivative_and_wrench(mode, x, u)[1]

    def flight_derivative(self, x, u) -> np.ndarray:
        """x' in flight: the hand integrated, the free body under gravity, the contact held."""
        xdot = np.zeros(16)
        xdot[HAND] = self.hand_derivative(x, u)
        xdot[6:9] = x[9:12]
        xdot[9:11] = self.gravity
        return xdot

    def derivative(self, mode: str, x, u) -> np.ndarray:
        """x' (16) in the continuous mode `mode`."""
        if mode == FLIGHT:
            return self.flight_derivative(x, u)
        return self.contact_derivative_and_wrench(mode, x, u)[0]

    # ---- poses and energy -----------------------------------------------------------------------
    def object_state(self, mode: str, x) -> np.ndarray:
        """(x, z, theta, x', z', theta') of the free body in {s} (the centre of mass's position
        and velocity), from the part `mode` integrates."""
        if mode in CONTACT_MODES:
            return self.free_body_from_contact(x)[OBJECT]
        return np.asarray(x, dtype=float)[OBJECT]

    def body_pose(self, x) -> np.ndarray:
        """(x, z, theta) of {o} (the ellipse's centre) in {s} from the free body part of x."""
        x = np.asarray(x, dtype=float)
        return np.array([*(x[6:8] - self.com_arm(x[8])), x[8]])

    def object_pose_planar(self, mode: str, x) -> np.ndarray:
        """(x, z, theta) of {o} (the ellipse's centre, not the centre of mass) in {s} [m, m,
        rad], as PlanarRollingModel.object_pose_planar."""
        return self.body_pose(self.free_body_from_contact(x) if mode in CONTACT_MODES else x)

    def energy(self, mode: str, x) -> float:
        """The object's kinetic plus gravitational potential energy [J] (the centre of mass's,
        as PlanarRollingModel.energy)."""
        b = self.object_state(mode, x)
        kinetic = 0.5 * self.mass * (b[3] ** 2 + b[4] ** 2) + 0.5 * self.inertia * b[5] ** 2
        return float(kinetic - self.mass * (self.gravity @ b[0:2]))

    def relative_kinetic_energy(self, x) -> float:
        """The free body's kinetic energy relative to the hand's rigid motion [J] (the object's
        kinetic energy when the hand is at rest); impacts never increase it."""
        _, u, omega = self.relative_motion(x)
        return float(0.5 * self.mass * (u @ u) + 0.5 * self.inertia * omega**2)

    # ---- the plate and impacts ------------------------------------------------------------------
    def plate_contact(self, x) -> PlateContact:
        """The free body's nearest approach to the plate's top surface (edges included)."""
        x = np.asarray(x, dtype=float)
        r, lowest = self._lowest_point(x)
        half = 0.5 * self.plate_width
        if abs(lowest[0]) <= half:
            return PlateContact(float(lowest[1]), True, lowest, np.array([0.0, 1.0]))
        corner = np.array([math.copysign(half, lowest[0]), 0.0])
        # The corner in {o}'s (x_o, z_o): p_h = r + R(phi) (x_o, -z_o), phi = theta - beta.
        local = _rot(x[8] - x[0]).T @ (corner - r)
        q = np.array([local[0], -local[1]])
        distance, nearest = _ellipse_distance(self.curve.a, self.curve.c, q)
        point = r + _rot(x[8] - x[0]) @ np.array([nearest[0], -nearest[1]])
        gap = point - corner
        normal = gap / np.linalg.norm(gap) if np.linalg.norm(gap) > 1e-12 else None
        if normal is None or distance < 0.0:
            # At or inside the corner: the normal is the curve's inward normal at `point`.
            tn = np.array([nearest[0] / self.curve.a**2, nearest[1] / self.curve.c**2])
            out = _rot(x[8] - x[0]) @ np.array([tn[0], -tn[1]])
            normal = -out / np.linalg.norm(out)
        return PlateContact(distance, False, point, normal)

    def _lowest_point(self, x):
        """(r_O, the curve's lowest point) in {h}: {o}'s origin (the ellipse's centre) and the
        point whose outward normal is -z_h."""
        r, _, _ = self.relative_motion(x)
        phi = x[8] - x[0]
        r = r - self.com_arm(phi)
        t = self.curve.terms(self.curve.parameter_from_angle(phi), math)
        return r, r - np.array([t.offset_x, t.offset_z])

    def signed_distance(self, x) -> float:
        """The curve's signed distance to the plate's top surface [m] (plate_contact)."""
        return self.plate_contact(x).distance

    def touchdown_witness(self, x) -> float:
        """The flight mode's touchdown witness [m], zero exactly where the curve touches the
        plate's top surface or its corner, negative past it (minus touchdown_margin).

        Over the plate it is the signed distance (the lowest point's height). Past the edge it
        is the height of the curve's lower boundary above the corner along z_h, where the
        corner's vertical line meets the curve (negative once the corner is inside or above the
        curve, so a step that carries the object past the corner still sees the crossing, as
        the Euclidean distance, positive again after, would not); the Euclidean distance where
        the line misses the curve.
        """
        x = np.asarray(x, dtype=float)
        contact = self.plate_contact(x)
        if contact.on_plate:
            return contact.distance + self.touchdown_margin
        r, lowest = self._lowest_point(x)
        corner = np.array([math.copysign(0.5 * self.plate_width, lowest[0]), 0.0])
        R = _rot(x[8] - x[0])
        q0, d = R.T @ (corner - r), R.T @ np.array([0.0, 1.0])  # in (x_o, -z_o)
        a2, c2 = self.curve.a**2, self.curve.c**2
        qa = d[0] ** 2 / a2 + d[1] ** 2 / c2
        qb = 2.0 * (q0[0] * d[0] / a2 + q0[1] * d[1] / c2)
        qc = q0[0] ** 2 / a2 + q0[1] ** 2 / c2 - 1.0
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return contact.distance + self.touchdown_margin
        return (-qb - math.sqrt(disc)) / (2.0 * qa) + self.touchdown_margin

    def impact(self, x, hand_mobility=None) -> Impulse:
        """The impact of the free body at its nearest point to the plate (module docstring):
        Routh's method with Coulomb friction and Poisson's restitution, then the capture rule.

        Args:
            x: the hybrid state (16) at the touch-down.
            hand_mobility: None for an infinitely heavy hand (its velocity does not jump), or
                the hand's inverse effective mass Gamma_h (3x3, symmetric positive
                semidefinite) in {h}'s body coordinates: an impulse wrench (torque about {h}'s
                origin, P_x, P_z) on the plate changes the hand's body twist (w_y, v_x, v_z) by
                Gamma_h times it (for an arm, Q^T J M^-1 J^T Q with Q = diag(-1, R_TH) taking
                {h}'s wrench to T's). The plate's point at the contact c then jumps by
                -D Gamma_h D^T P (D = [J c, I_2]), the contact's compliance is
                K = I_2 / m + (J r)(J r)^T / I + D Gamma_h D^T, and the hand's twist in x jumps
                by -Gamma_h D^T P.

        Returns:
            Impulse with the free body's velocities (and, with hand_mobility, the hand's twist)
            after the impact (contact part untouched).
        """
        x = np.array(x, dtype=float)
        contact = self.plate_contact(x)
        # Back to distance 0 along the normal (the touchdown is detected within a margin).
        x[6:8] -= _rot(x[0]) @ (contact.distance * contact.normal)
        contact = contact._replace(
            distance=0.0, point=contact.point - contact.distance * contact.normal
        )
        r_h, u, omega = self.relative_motion(x)
        n = contact.normal
        tangent = _jay(n)  # (n_z, -n_x): t = +x_h for n = +z_h
        basis = np.column_stack([tangent, n])
        arm = contact.point - r_h
        jr = _jay(arm)
        K = np.eye(2) / self.mass + np.outer(jr, jr) / self.inertia
        # D: the hand's twist -> the velocity of the plate's point at the contact, v + w J c.
        D = np.column_stack([_jay(contact.point), np.eye(2)])
        if hand_mobility is not None:
            mobility = np.asarray(hand_mobility, dtype=float)
            if mobility.shape != (3, 3) or not np.all(np.isfinite(mobility)):
                raise HybridError(
                    f"impact: hand_mobility must be a finite 3x3 matrix, got {hand_mobility!r}"
                )
            K = K + D @ mobility @ D.T
        v_rel = u + omega * _jay(contact.point - r_h)
        Ktn = basis.T @ K @ basis
        v0 = basis.T @ v_rel
        P, v1, stuck = self.impulse(Ktn, v0, self.restitution)
        if 0.0 < v1[1] <= self.capture_speed:
            # Capture rule: a slow bounce becomes contact, the impact taken as plastic.
            P, v1, stuck = self.impulse(Ktn, v0, 0.0)
        P_h = basis @ P
        plate_impulse = -D.T @ P_h
        u_new = u + P_h / self.mass
        omega_new = omega + (jr @ P_h) / self.inertia
        beta, w = x[0], x[3]
        # The object's velocity in {s}: relative to the hand's motion before the impact.
        v_s = _rot(beta) @ (u_new + x[4:6] + w * _jay(r_h))
        x[9:11] = v_s
        x[11] = omega_new + w
        if hand_mobility is not None:
            x[3:6] = x[3:6] + mobility @ plate_impulse
        stuck = stuck and abs(v1[0]) <= self.slip_tolerance
        return Impulse(P, v0, v1, bool(stuck), x, plate_impulse)

    def relative_contact_velocity(self, x) -> np.ndarray:
        """The velocity (along x_h, along z_h) [m/s] in {h} of the free body's point nearest the
        plate (plate_contact) relative to the plate's point there."""
        contact = self.plate_contact(x)
        r_h, v, omega = self.relative_motion(x)
        return v + omega * _jay(contact.point - r_h)

    def impulse(self, K, v0, restitution: float):
        """(P, v after, stuck) by the model's impact_law for the compliance K and the approach
        v0 in (t, n)."""
        if self.impact_law == "routh":
            return routh_impulse(K, v0, self.mu_s, self.mu_k, restitution)
        return plastic_impulse(K, v0, self.mu_s, self.mu_k)

    # ---- the transition map --------------------------------------------------------------------
    def _rolling_fits(self, x, u) -> bool:
        _, fx, fz = self.contact_wrench(ROLLING, x, u)
        return fz > 0.0 and abs(fx) <= self.mu_s * fz

    def _edge_witness(self, x, u) -> float:
        return 0.5 * self.plate_width - abs(x[13])

    def _witness_fz(self, mode):
        def witness(x, u):
            tau, fx, fz = self.contact_wrench(mode, x, u)
            return float(contact_loss_witness((0.0, tau, 0.0, fx, 0.0, fz)).value)

        return witness

    def _witness_cone(self, x, u) -> float:
        tau, fx, fz = self.contact_wrench(ROLLING, x, u)
        return float(friction_cone_witness((0.0, tau, 0.0, fx, 0.0, fz), self.mu_s).value)

    def _to_flight(self, x, u):
        return self.free_body_from_contact(x)

    def _stick(self, x, u):
        x = np.array(x, dtype=float)
        x[15] = self.curve.terms(x[12], math).speed * x[14]
        return self.free_body_from_contact(x)

    def _to_contact(self, x, u):
        return self.contact_from_free_body(x)

    def _impact_reset(self, x, u):
        return self.impact(x).x

    def _normal_speed(self, x) -> float:
        return float(self.plate_contact(x).normal @ self.relative_contact_velocity(x))

    def _captured(self, x) -> bool:
        return self.plate_contact(x).on_plate and self._normal_speed(x) <= self.capture_speed

    def _entry_fz(self, mode, x, u) -> float:
        try:
            return float(self.contact_wrench(mode, self.contact_from_free_body(x), u)[2])
        except PainleveError:
            return -math.inf

    def _slip_after(self, x) -> float:
        return float(self.relative_contact_velocity(x)[0])

    def _impact_stick(self, x, u) -> bool:
        if not self._captured(x) or abs(self._slip_after(x)) > self.slip_tolerance:
            return False
        return self._rolling_fits(self.contact_from_free_body(x), u)

    def _impact_slip(self, direction):
        def condition(x, u):
            if not self._captured(x):
                return False
            slip = self._slip_after(x)
            if abs(slip) <= self.slip_tolerance:
                # No slip but the rolling friction leaves the cone: slip against it.
                _, fx, _ = self.contact_wrench(ROLLING, self.contact_from_free_body(x), u)
                slip = -fx
            mode = SLIDING_FORWARD if direction > 0 else SLIDING_BACKWARD
            return slip * direction > 0.0 and self._entry_fz(mode, x, u) > 0.0

        return condition

    def _slide_from_roll(self, direction):
        def condition(x, u):
            return -self.contact_wrench(ROLLING, x, u)[1] * direction > 0.0

        return condition

    def _slip_witness(self, direction):
        def witness(x, u):
            return direction * self.slip_velocity(x)

        return witness

    def _build_map(self) -> TransitionMap:
        edge = Guard(OFF_PLATE_EDGE, self._edge_witness, EDGE, self._to_flight)
        roll_guards = (
            Guard(
                FRICTION_CONE_EXCEEDED,
                self._witness_cone,
                SLIDING_FORWARD,
                kind="partially_controlled",
                condition=self._slide_from_roll(1.0),
            ),
            Guard(
                FRICTION_CONE_EXCEEDED,
                self._witness_cone,
                SLIDING_BACKWARD,
                kind="partially_controlled",
                condition=self._slide_from_roll(-1.0),
            ),
            Guard(CONTACT_LOST, self._witness_fz(ROLLING), FLIGHT, self._to_flight, "controlled"),
            edge,
        )
        modes = [
            Mode(
                ROLLING,
                lambda x, u: self.derivative(ROLLING, x, u),
                roll_guards,
                description="rolling without slip (PlanarRollingModel)",
            )
        ]
        for mode, other, direction in (
            (SLIDING_FORWARD, SLIDING_BACKWARD, 1.0),
            (SLIDING_BACKWARD, SLIDING_FORWARD, -1.0),
        ):
            slip = self._slip_witness(direction)
            modes.append(
                Mode(
                    mode,
                    (lambda m: lambda x, u: self.derivative(m, x, u))(mode),
                    (
                        Guard(
                            SLIP_STOPPED,
                            slip,
                            ROLLING,
                            self._stick,
                            condition=lambda x, u: self._rolling_fits(self._stick(x, u), u),
                        ),
                        Guard(SLIP_STOPPED, slip, other, self._stick),
                        Guard(
                            CONTACT_LOST,
                            self._witness_fz(mode),
                            FLIGHT,
                            self._to_flight,
                            "controlled",
                        ),  # fmt: skip
                        edge,
                    ),
                    description=f"Coulomb sliding, slip velocity sign {direction:+g}",
                )
            )
        modes.append(
            Mode(
                FLIGHT,
                self.flight_derivative,
                (
                    Guard(
                        TOUCHDOWN,
                        lambda x, u: self.touchdown_witness(x),
                        IMPACT,
                        self._impact_reset,
                        transition="impact",
                    ),
                ),
                description="free rigid body under gravity",
            )
        )
        modes.append(
            impact_mode(
                IMPACT,
                off_plate=lambda x, u: not self.plate_contact(x).on_plate,
                edge=EDGE,
                bounces=lambda x, u: self._normal_speed(x) > self.capture_speed,
                flight=FLIGHT,
                to_contact=self._to_contact,
                stick=self._impact_stick,
                rolling=ROLLING,
                slips=(
                    ("slip_forward", SLIDING_FORWARD, self._to_contact, self._impact_slip(1.0)),
                    ("slip_backward", SLIDING_BACKWARD, self._to_contact, self._impact_slip(-1.0)),
                ),
                description="impulse at the touch-down point (Routh, Poisson, capture rule)",
            )
        )
        modes.append(Mode(EDGE, None, description="the contact reached the plate's edge"))
        return TransitionMap(modes, initial=(ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD, FLIGHT))


def resolve_impact_law(owner: str, impact_law: str, restitution: float) -> str:
    """The impact law a model uses: "auto" is "algebraic" when restitution is 0, else "routh".

    Raises:
        HybridError: an unknown law, or "algebraic" (plastic only) with restitution > 0.
    """
    if impact_law == "auto":
        impact_law = "algebraic" if restitution == 0.0 else "routh"
    if impact_law not in ("algebraic", "routh"):
        raise HybridError(
            f"{owner}: impact_law must be 'auto', 'algebraic' or 'routh', got {impact_law!r}"
        )
    if impact_law == "algebraic" and restitution != 0.0:
        raise HybridError(
            f"{owner}: impact_law 'algebraic' is plastic: restitution must be 0 "
            f"(got {restitution:g}; use 'routh')"
        )
    return impact_law


def plastic_impulse(K, v0, mu_s: float, mu_k: float):
    """The algebraic plastic impulse (P_t, P_n) that ends the approach (v_n = 0), for the contact
    compliance K (2x2, in (t, n)) and the approach velocity v0 (v0_n < 0): the no-slip impulse
    P* = -K^-1 v0 (the relative contact velocity zeroed: angular momentum about the contact
    conserved) if it is in the mu_s cone, else the sliding impulse on the mu_k cone's edge,
    P = p_n (sign(P*_t) mu_k, 1) with p_n from v_n = 0.

    Returns:
        (P, v after, stuck).

    Raises:
        HybridError: the sliding impulse cannot stop the approach (K_nn + mu_k K_nt sign <= 0).
    """
    K, v0 = np.asarray(K, dtype=float), np.asarray(v0, dtype=float)
    if v0[1] >= 0.0:
        return np.zeros(2), v0.copy(), v0[0] == 0.0
    P = -np.linalg.solve(K, v0)
    if P[1] >= 0.0 and abs(P[0]) <= mu_s * P[1]:
        return P, np.zeros(2), True
    q = np.array([math.copysign(mu_k, P[0]), 1.0])
    rate = K[1] @ q
    if rate <= 0.0:
        raise HybridError(
            f"impact: the sliding impulse does not stop the approach (dv_n/dp_n = {rate:.4g})"
        )
    P = q * (-v0[1] / rate)
    v = v0 + K @ P
    v[1] = 0.0
    return P, v, False


def routh_impulse(K, v0, mu_s: float, mu_k: float, restitution: float):
    """Routh's planar impact: the impulse (P_t, P_n), the final relative velocity (v_t, v_n) and
    whether it ends stuck, for the contact compliance K (2x2, in (t, n)) and the approach
    velocity v0 (v0_n < 0), with Coulomb friction at every instant (stick test mu_s, sliding
    mu_k) and Poisson's restitution (the restitution phase's normal impulse is e times the
    compression's).

    Raises:
        HybridError: the normal impulse does not reduce the approach speed (K's response).
    """
    K = np.asarray(K, dtype=float)
    v = np.array(v0, dtype=float)
    P = np.zeros(2)
    if v[1] >= 0.0:
        return P, v, v[0] == 0.0
    compression_end = None
    stuck = False
    for _ in range(8):
        if abs(v[0]) <= 1e-14:
            v[0] = 0.0
            ratio = -K[0, 1] / K[0, 0]
            if abs(ratio) <= mu_s:
                stuck, tau = True, ratio
            else:
                stuck, tau = False, math.copysign(mu_k, ratio)
        else:
            stuck, tau = False, -math.copysign(mu_k, v[0])
        rate = K @ np.array([tau, 1.0])
        steps = []
        if not stuck and v[0] * rate[0] < 0.0:
            steps.append((-v[0] / rate[0], "slip_stops"))
        if compression_end is None:
            # While slipping the approach can even speed up (dv_n/dp_n < 0, mu K_tn > K_nn):
            # then the slip stops first (K is positive definite), and compression goes on.
            if rate[1] > 0.0:
                steps.append((-v[1] / rate[1], "compression"))
        else:
            steps.append(((1.0 + restitution) * compression_end - P[1], "restitution"))
        if not steps:
            raise HybridError(
                f"impact: the normal impulse does not stop the approach (dv_n/dp_n = {rate[1]:.4g})"
            )
        dp, event = min(steps)
        dp = max(dp, 0.0)
        v = v + dp * rate
        P = P + dp * np.array([tau, 1.0])
        if event == "slip_stops":
            v[0] = 0.0
            continue
        if event == "compression":
            v[1] = 0.0
            compression_end = P[1]
            if restitution == 0.0:
                break
            continue
        break
    return P, v, stuck and abs(v[0]) <= 1e-12


def _ellipse_distance(a: float, c: float, q) -> tuple[float, np.ndarray]:
    """(signed distance, nearest point) from q = (x, z) to the ellipse x = a sin s, z = c cos s
    (negative inside): a coarse scan of s, then Newton on (p(s) - q) . p'(s) = 0."""
    s = np.linspace(-math.pi, math.pi, 73)
    gaps = (a * np.sin(s) - q[0]) ** 2 + (c * np.cos(s) - q[1]) ** 2
    sk = float(s[int(np.argmin(gaps))])
    for _ in range(30):
        sn, cs = math.sin(sk), math.cos(sk)
        ex, ez = a * sn - q[0], c * cs - q[1]
        f = ex * a * cs - ez * c * sn
        df = (a * cs) ** 2 + (c * sn) ** 2 - ex * a * sn - ez * c * cs
        if df <= 0.0:
            break
        step = f / df
        sk -= step
        if abs(step) < 1e-14:
            break
    point = np.array([a * math.sin(sk), c * math.cos(sk)])
    distance = float(np.linalg.norm(point - q))
    inside = (q[0] / a) ** 2 + (q[1] / c) ** 2 < 1.0
    return (-distance if inside else distance), point


__all__ = [
    "CONTACT_MODES",
    "EDGE",
    "FLIGHT",
    "HYBRID_STATE_NAMES",
    "IMPACT",
    "OFF_PLATE_EDGE",
    "ROLLING",
    "SLIDING_BACKWARD",
    "SLIDING_FORWARD",
    "SLIP_STOPPED",
    "TOUCHDOWN",
    "Impulse",
    "PainleveError",
    "PlanarHybridModel",
    "PlateContact",
    "plastic_impulse",
    "routh_impulse",
]
