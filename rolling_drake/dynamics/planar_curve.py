"""Native planar rolling: a convex curve rolls without slip on the flat plate of a planar hand.

The planar counterpart of the 22-state model's `PlanarView` (thesis Ch. 5.9.2) written directly
in the plane, with the object's curve parameter s_o in place of the spheroid chart's u_o: the same
10 states and 3 inputs, no pole (s_o goes around), scalar-generic (float, AutoDiffXd, symbolic).

Frames and conventions (CONVENTIONS.md). Motion is in the xz-plane of {s}; every rotation is about
y, R_y(t) = [[cos t, 0, sin t], [0, 1, 0], [-sin t, 0, cos t]], which acts on (x, z) as
[[c, s], [-s, c]] = exp(t J) with J (x, z) = (z, -x) (so w x r = w J r for w along y).
  * State x = (beta_sh, x_sh, z_sh, s_o, u_h, w_sh_y, v_sh_x, v_sh_z, ds_o, du_h): the hand's
    angle and origin in {s}, the contact's curve parameter on the object and arc length along the
    plate's x_h axis, the hand's body twist (w, v) in {h}, and the two contact rates.
  * Input u = (alpha_y, a_x, a_z), the component-wise derivative of the hand's body twist.
  * The object curve in {o}: x = a sin s_o, z = c cos s_o (the spheroid Ellipsoid(a, a, c)'s
    v_o = 0 meridian, so s_o = u_o for s_o in (0, pi)). The plate is {h}'s line z_h = 0, outward
    normal +z_h, u_h its x_h coordinate.
  * Contact placement as the 3D chart's with psi = 0: the contact tangents (increasing s_o and
    increasing u_h) are aligned, the normals opposed, and the object's y axis is -y_s:
    R_SO = R_y(theta) Rot_x(pi), theta = beta_sh + phi(s_o) the object's angle about y_s, with
    phi(s) = s + atan((c - a) sin s cos s / (a cos^2 s + c sin^2 s)) (continuous, phi - s in
    (-pi/2, pi/2)). The ellipse's centre (the origin of {o}) is at p_HO = (u_h, 0) + d0(s_o) in
    {h}, d0 = (g_s, a c / g) the vector from the contact to the centre,
    g = |d(curve)/ds| = sqrt(a^2 cos^2 s + c^2 sin^2 s). The centre of mass is at p_OG in {o}
    (com_offset, default 0), at d = d0 + (p_OG . t_o, -p_OG . n_o) from the contact (t_o, n_o the
    curve's unit tangent and outward normal in {o}); the dynamics below use d.
  * Rolling without slip: equal arc lengths, du_h = g(s_o) ds_o. The constraint is holonomic,
    u_h - S(s_o) = const with S the ellipse's arc length, so the configuration has one degree of
    freedom relative to the hand (8 minimal states: drop u_h and du_h).

Dynamics (Newton-Euler in the plane, derived here; tests compare them with PlanarView). The
object's angle relative to the hand is phi(s_o), phi' = k s_o' with k = a c / g^2 = -(the contact
tangent's turning rate). Rolling makes the velocity of the centre of mass r (in {h}) relative to
the hand a rotation about the contact, r' = phi' J d, and differentiating once more
(r = (u_h, 0) + d, du_h = g ds_o)
    r'' = phi'' J d - phi'^2 d + phi' g ds_o e_z.
Its acceleration in {h} is A = a + w J v + alpha J r - w^2 r + 2 w J r' + r'' (from
p_SG'' = R_sh (v' + w J v + ...)). With f the plate's force on the object in {h} (= {c_h}) and
tau_y the contact torque, m (A - g_h) = f and I (alpha + phi'') = -(J d) . f + tau_y give
    phi'' (I + m |d|^2 - mu_r sigma m d_x) = -I alpha - m (J d) . B - mu_r sigma m B_z,
B = A|_{phi''=0} - g_h, for the rolling-resistance torque tau_y = -mu_r f_z sigma,
sigma = tanh(phi' / omega_r) (a smooth sign; tau_y = 0 when mu_r = 0). Then
s_o'' = (phi'' - k_s ds_o^2) / k and u_h'' = g s_o'' + g_s ds_o^2 (so du_h - g ds_o stays
constant along solutions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform_, RotationMatrix_
from pydrake.symbolic import Expression

from rolling_drake.errors import RollingDrakeError
from rolling_drake.geometry.surface import math_namespace, wrap_angle

PLANAR_STATE_NAMES = (
    "beta_sh",
    "x_sh",
    "z_sh",
    "s_o",
    "u_h",
    "w_sh_y",
    "v_sh_x",
    "v_sh_z",
    "ds_o",
    "du_h",
)
PLANAR_INPUT_NAMES = ("alpha_y", "a_x", "a_z")
PLANAR_WRENCH_NAMES = ("tau_y", "f_x", "f_z")


class PlanarModelError(RollingDrakeError, ValueError):
    """A planar rolling model's parameter or argument is invalid (the message names it)."""


class CurveTerms(NamedTuple):
    """The object curve's local geometry at s (scalars of the state's type).

    speed g = |dp/ds| [m/rad], dspeed dg/ds; turn k = dphi/ds (> 0), dturn dk/ds;
    offset_x, offset_z: d, the contact-to-centre vector in the contact-aligned frame (= {h}) [m];
    tangent_x, tangent_z and normal_x, normal_z: the unit tangent (increasing s) and the outward
    unit normal in {o}.
    """

    speed: object
    dspeed: object
    turn: object
    dturn: object
    offset_x: object
    offset_z: object
    tangent_x: object
    tangent_z: object
    normal_x: object
    normal_z: object


class EllipseCurve:
    """The ellipse x = a sin s, z = c cos s in the object frame {o} (semi-axes a on x, c on z).

    Args:
        a: semi-axis along x_o [m]. c: semi-axis along z_o [m].
    """

    def __init__(self, a: float, c: float):
        for label, value in (("a", a), ("c", c)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise PlanarModelError(f"EllipseCurve: {label} must be positive, got {value!r}")
        self.a, self.c = float(a), float(c)

    def __repr__(self) -> str:
        return f"EllipseCurve(a={self.a:g}, c={self.c:g})"

    def point(self, s, m=None):
        """The curve point (x, z) in {o} at s."""
        m = m or math_namespace(s)
        return self.a * m.sin(s), self.c * m.cos(s)

    def terms(self, s, m) -> CurveTerms:
        a, c = self.a, self.c
        sn, cs = m.sin(s), m.cos(s)
        g2 = a * a * cs * cs + c * c * sn * sn
        g = m.sqrt(g2)
        e = (c * c - a * a) * sn * cs
        k = a * c / g2
        return CurveTerms(
            speed=g,
            dspeed=e / g,
            turn=k,
            dturn=-2.0 * k * e / g2,
            offset_x=e / g,
            offset_z=a * c / g,
            tangent_x=a * cs / g,
            tangent_z=-c * sn / g,
            normal_x=c * sn / g,
            normal_z=a * cs / g,
        )

    def relative_angle(self, s, m=None):
        """phi(s): the object's angle about y relative to the hand when s touches the plate."""
        m = m or math_namespace(s)
        sn, cs = m.sin(s), m.cos(s)
        a, c = self.a, self.c
        return s + m.atan((c - a) * sn * cs / (a * cs * cs + c * sn * sn))

    def parameter_from_angle(self, phi: float) -> float:
        """The inverse of relative_angle (floats): s with phi(s) = phi, continuous in phi."""
        s = math.atan2(math.sin(phi) / self.c, math.cos(phi) / self.a)
        return phi + float(wrap_angle(s - phi))

    def arc_length(self, s: float) -> float:
        """S(s) = integral_0^s g: the curve's arc length from s = 0 [m] (floats or arrays)."""
        from scipy.special import ellipeinc

        return self.a * ellipeinc(np.asarray(s, dtype=float), 1.0 - (self.c / self.a) ** 2)


class PlanarRollingModel:
    """A convex curve rolling without slip on an acceleration-controlled planar plate (10 states).

    Args:
        curve: the object's curve (EllipseCurve) in {o}, whose origin is the ellipse's centre.
        mass: object mass [kg]. inertia: moment of inertia about the centre of mass and the axis
            normal to the plane [kg m^2] (a uniform elliptical disk: m (a^2 + c^2) / 4).
        com_offset: (x, z) of the centre of mass in {o} [m] (default the centre: a model mismatch
            to randomize; poses are {o}'s, energies the centre of mass's).
        gravity: gravity in {s} [m/s^2], (g_x, 0, g_z) (motion is in the xz-plane).
        mu_s: static friction coefficient (for friction_ratio).
        rolling_resistance: mu_r [m], the contact torque's lever: tau_y = -mu_r f_z sigma.
        rolling_resistance_rate: omega_r [rad/s] of sigma = tanh(phi' / omega_r), the smooth sign
            of the object's rotation relative to the plate.
    """

    num_states = 10
    num_inputs = 3
    state_names = PLANAR_STATE_NAMES
    input_names = PLANAR_INPUT_NAMES
    wrench_names = PLANAR_WRENCH_NAMES

    def __init__(
        self,
        curve: EllipseCurve,
        mass: float,
        inertia: float,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        mu_s: float = 1.0,
        rolling_resistance: float = 0.0,
        rolling_resistance_rate: float = 1e-2,
        com_offset: Sequence[float] = (0.0, 0.0),
    ):
        if not isinstance(curve, EllipseCurve):
            raise PlanarModelError(
                f"PlanarRollingModel: curve must be an EllipseCurve, got {curve!r}"
            )
        for label, value, low in (
            ("mass", mass, 0.0),
            ("inertia", inertia, 0.0),
            ("rolling_resistance_rate", rolling_resistance_rate, 0.0),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > low):
                raise PlanarModelError(
                    f"PlanarRollingModel: {label} must be positive, got {value!r}"
                )
        for label, value in (("mu_s", mu_s), ("rolling_resistance", rolling_resistance)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise PlanarModelError(f"PlanarRollingModel: {label} must be >= 0, got {value!r}")
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)) or g[1] != 0.0:
            raise PlanarModelError(
                f"PlanarRollingModel: gravity must be a finite (g_x, 0, g_z), got {list(gravity)}"
            )
        offset = np.asarray(com_offset, dtype=float)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise PlanarModelError(
                f"PlanarRollingModel: com_offset must be a finite (x, z) in {{o}}, got {com_offset}"
            )
        self.curve = curve
        self.com_offset = offset
        self._ox, self._oz = float(offset[0]), float(offset[1])
        self.mass, self.inertia = float(mass), float(inertia)
        self.gravity = g
        self._gx, self._gz = float(g[0]), float(g[2])  # Python floats: safe with any scalar
        self.mu_s = float(mu_s)
        self.rolling_resistance = float(rolling_resistance)
        self.rolling_resistance_rate = float(rolling_resistance_rate)

    def __repr__(self) -> str:
        return f"PlanarRollingModel({self.curve}, mass={self.mass:g}, inertia={self.inertia:g})"

    # ---- dynamics ----------------------------------------------------------------------------
    def contact_acceleration_terms(self, x: Sequence, u: Sequence, m=None, slip=0.0):
        """(curve terms, d_x, d_z, phi', B_x, B_z): the contact-to-centre-of-mass vector d in
        {h}, the relative turn rate, and B, the centre of mass's acceleration in {h} less gravity
        and less its phi'' J d part (scalar-generic). `slip` is the contact point's slip velocity
        along x_h, du_h - g ds_o (0 when rolling; the sliding mode of rolling_drake.hybrid)."""
        beta, _, _, s, uh, w, vx, vz, ds, _ = x
        alpha, ax, az = u
        m = m or math_namespace(*x, *u)
        t = self.curve.terms(s, m)
        cb, sb = m.cos(beta), m.sin(beta)
        dx, dz = self._contact_to_com(t)
        rx, rz = uh + dx, dz  # centre of mass in {h}
        dphi = t.turn * ds
        rdx, rdz = dphi * dz + slip, -dphi * dx  # r' = phi' J d + (slip, 0)
        ghx = cb * self._gx - sb * self._gz  # R_y(beta)^T g
        ghz = sb * self._gx + cb * self._gz
        bx = ax + w * vz + alpha * rz - w * w * rx + 2.0 * w * rdz - dphi * dphi * dx - ghx
        bz = (
            az
            - w * vx
            - alpha * rx
            - w * w * rz
            - 2.0 * w * rdx
            - dphi * dphi * dz
            + dphi * t.speed * ds
            - ghz
        )
        return t, dx, dz, dphi, bx, bz

    def derivative_and_wrench(self, x: Sequence, u: Sequence) -> tuple[np.ndarray, np.ndarray]:
        """(x', (tau_y, f_x, f_z)): the state derivative and the plate's wrench on the object in
        {c_h} = {h} (torque about the contact point) [N m, N].

        The object's motion is computed from ds_o; du_h enters only as u_h's rate, so a state off
        the rolling constraint keeps its residual du_h - g ds_o constant (PlanarView, which reads
        the relative rotation from du_h, agrees with this model on consistent states).
        """
        x, u = _as_list(x, 10, "state"), _as_list(u, 3, "hand_acceleration")
        beta, _, _, s, uh, w, vx, vz, ds, duh = x
        alpha, ax, az = u
        m = math_namespace(*x, *u)
        t, dx, dz, dphi, bx, bz = self.contact_acceleration_terms(x, u, m)
        mass, inertia = self.mass, self.inertia
        cb, sb = m.cos(beta), m.sin(beta)
        jd_b = dz * bx - dx * bz  # (J d) . B
        numerator = -inertia * alpha - mass * jd_b
        denominator = inertia + mass * (dx * dx + dz * dz)
        if self.rolling_resistance > 0.0:
            mu_sigma = self.rolling_resistance * m.tanh(dphi / self.rolling_resistance_rate)
            numerator = numerator - mu_sigma * mass * bz
            denominator = denominator - mu_sigma * mass * dx
        ddphi = numerator / denominator
        fx = mass * (bx + ddphi * dz)
        fz = mass * (bz - ddphi * dx)
        tau = -mu_sigma * fz if self.rolling_resistance > 0.0 else 0.0 * fz
        dds = (ddphi - t.dturn * ds * ds) / t.turn
        dduh = t.speed * dds + t.dspeed * ds * ds
        xdot = [w, cb * vx + sb * vz, -sb * vx + cb * vz, ds, duh, alpha, ax, az, dds, dduh]
        return _pack(xdot), _pack([tau, fx, fz])

    def state_derivative(self, x: Sequence, u: Sequence) -> np.ndarray:
        """x' for the state x and the hand's body acceleration u = (alpha_y, a_x, a_z)."""
        return self.derivative_and_wrench(x, u)[0]

    def contact_wrench(self, x: Sequence, u: Sequence) -> np.ndarray:
        """(tau_y, f_x, f_z): the plate's wrench on the object in {c_h} [N m, N]."""
        return self.derivative_and_wrench(x, u)[1]

    def contact_wrench_spatial(self, x: Sequence, u: Sequence) -> np.ndarray:
        """The same wrench as the 6-vector (0, tau_y, 0, f_x, 0, f_z) of RollingDynamics."""
        tau, fx, fz = self.contact_wrench(x, u)
        zero = 0.0 * fz
        return _pack([zero, tau, zero, fx, zero, fz])

    def control_affine(self, x: Sequence) -> tuple[np.ndarray, np.ndarray]:
        """(f0(x), B(x)) with x' = f0 + B u (floats). x' is affine in u: B, A and phi'' are, and
        the denominator of phi'' and sigma do not depend on u (so B's columns are exact
        differences x'(x, e_i) - f0)."""
        return self._affine(x, self.state_derivative)

    def wrench_affine(self, x: Sequence) -> tuple[np.ndarray, np.ndarray]:
        """(w0(x), W(x)) with (tau_y, f_x, f_z) = w0 + W u (floats): the contact wrench is affine
        in the hand acceleration, as x' is (for coupling the object to an arm without a lag)."""
        return self._affine(x, self.contact_wrench)

    def _affine(self, x, fn):
        f0 = np.asarray(fn(x, np.zeros(3)), dtype=float)
        return f0, np.column_stack([np.asarray(fn(x, e), dtype=float) - f0 for e in np.eye(3)])

    def wrench_on_hand(self, x: Sequence, u: Sequence) -> np.ndarray:
        """(tau_y, f_x, f_z): the object's wrench on the plate in {h}, torque about {h}'s origin
        [N m, N] (scalar-generic): minus the contact wrench, carried from the contact point
        (u_h, 0) to the origin, tau = -tau_c - (p_HC x f)_y = -tau_c - (J p_HC) . f."""
        x = _as_list(x, 10, "state")
        tau, fx, fz = self.contact_wrench(x, u)
        return _pack([-tau + x[4] * fz, -fx, -fz])

    def friction_ratio(self, x: Sequence, u: Sequence) -> float:
        """|f_x| / (mu_s f_z) (floats): < 1 while static friction holds; inf when f_z <= 0."""
        _, fx, fz = (float(v) for v in self.contact_wrench(x, u))
        return abs(fx) / (self.mu_s * fz) if fz > 0.0 and self.mu_s > 0.0 else math.inf

    # ---- constraint ----------------------------------------------------------------------------
    def rolling_constraint_residual(self, x: Sequence):
        """du_h - g(s_o) ds_o [m/s]: the no-slip (equal arc-length rate) condition, zero when
        rolling. Its integral, arc_length_residual, is the holonomic form."""
        x = _as_list(x, 10, "state")
        return x[9] - self.curve.terms(x[3], math_namespace(*x)).speed * x[8]

    def arc_length_residual(self, x: Sequence, x_ref: Sequence) -> float:
        """(u_h - u_h,ref) - (S(s_o) - S(s_o,ref)) [m] (floats): the holonomic rolling constraint
        (equal arc lengths on the object and the plate) between two states of one motion."""
        x, x_ref = np.asarray(x, dtype=float), np.asarray(x_ref, dtype=float)
        S = self.curve.arc_length
        return float((x[4] - x_ref[4]) - (S(x[3]) - S(x_ref[3])))

    def consistent_state(
        self, hand: Sequence, s_o, u_h, hand_twist: Sequence = (0.0, 0.0, 0.0), ds_o=0.0
    ) -> np.ndarray:
        """The 10-state with du_h = g(s_o) ds_o, from the hand pose (beta_sh, x_sh, z_sh), the
        contact (s_o, u_h), the hand body twist (w_sh_y, v_sh_x, v_sh_z) and ds_o."""
        hand, twist = _as_list(hand, 3, "hand"), _as_list(hand_twist, 3, "hand_twist")
        g = self.curve.terms(s_o, math_namespace(s_o)).speed
        return _pack([*hand, s_o, u_h, *twist, ds_o, g * ds_o])

    # ---- poses and energy ----------------------------------------------------------------------
    def object_pose_planar(self, x: Sequence) -> np.ndarray:
        """(x, z, theta) of the object's centre and angle about y_s in {s} (scalar-generic)."""
        x = _as_list(x, 10, "state")
        return object_pose_from_contact(self.curve, x[0:3], x[3], x[4])

    def object_pose(self, x: Sequence):
        """X_SO (RigidTransform of the state's scalar type): R_SO = R_y(theta) Rot_x(pi)."""
        px, pz, theta = self.object_pose_planar(x)
        return planar_to_rigid_transform(px, pz, theta)

    def hand_pose(self, x: Sequence):
        """X_SH (RigidTransform of the state's scalar type): R_SH = R_y(beta_sh)."""
        x = _as_list(x, 10, "state")
        m = math_namespace(*x[0:3])
        c, s = m.cos(x[0]), m.sin(x[0])
        zero = 0.0 * c
        R = np.array([[c, zero, s], [zero, zero + 1.0, zero], [-s, zero, c]])
        return _rigid(R, np.array([x[1], zero, x[2]]))

    def _contact_to_com(self, t: CurveTerms):
        """d: the contact-to-centre-of-mass vector in {h}. {o} maps onto {h} taking the tangent
        to x_h and the outward normal to -z_h, so the offset p_OG adds (p_OG . t, -p_OG . n)."""
        if self._ox == 0.0 and self._oz == 0.0:
            return t.offset_x, t.offset_z
        return (
            t.offset_x + self._ox * t.tangent_x + self._oz * t.tangent_z,
            t.offset_z - (self._ox * t.normal_x + self._oz * t.normal_z),
        )

    def com_position_planar(self, x: Sequence) -> np.ndarray:
        """(x, z) of the object's centre of mass in {s} (scalar-generic)."""
        x = _as_list(x, 10, "state")
        beta, xh, zh, s, uh = x[0:5]
        m = math_namespace(*x[0:5])
        dx, dz = self._contact_to_com(self.curve.terms(s, m))
        cb, sb = m.cos(beta), m.sin(beta)
        return _pack([xh + cb * (uh + dx) + sb * dz, zh - sb * (uh + dx) + cb * dz])

    def object_velocity(self, x: Sequence) -> tuple:
        """(v_x, v_z, theta'): the centre of mass's velocity in {s} and the object's angular rate
        about y_s (from ds_o: the object rotates about the contact relative to the plate)."""
        x = _as_list(x, 10, "state")
        beta, _, _, s, uh, w, vx, vz, ds, _ = x
        m = math_namespace(*x)
        t = self.curve.terms(s, m)
        dphi = t.turn * ds
        dx, dz = self._contact_to_com(t)
        rx, rz = uh + dx, dz
        hx = vx + w * rz + dphi * dz  # v + w J r + phi' J d, in {h}
        hz = vz - w * rx - dphi * dx
        cb, sb = m.cos(beta), m.sin(beta)
        return cb * hx + sb * hz, -sb * hx + cb * hz, w + dphi

    def kinetic_energy(self, x: Sequence):
        vx, vz, dtheta = self.object_velocity(x)
        return 0.5 * self.mass * (vx * vx + vz * vz) + 0.5 * self.inertia * dtheta * dtheta

    def potential_energy(self, x: Sequence):
        px, pz = self.com_position_planar(x)
        return -self.mass * (self._gx * px + self._gz * pz)

    def energy(self, x: Sequence):
        """Kinetic plus gravitational potential energy of the object [J] (scalar-generic)."""
        return self.kinetic_energy(x) + self.potential_energy(x)


def object_pose_from_contact(curve: EllipseCurve, hand_pose: Sequence, s_o, u_h) -> np.ndarray:
    """(x, z, theta) of the object in {s} touching the plate at (s_o, u_h) (scalar-generic).

    Args:
        curve: the object's curve. hand_pose: (beta_sh, x_sh, z_sh) of the plate in {s}.
        s_o: the contact's curve parameter. u_h: its arc length along x_h [m].
    """
    beta, xh, zh = _as_list(hand_pose, 3, "hand_pose")
    m = math_namespace(beta, xh, zh, s_o, u_h)
    t = curve.terms(s_o, m)
    rx, rz = u_h + t.offset_x, t.offset_z
    cb, sb = m.cos(beta), m.sin(beta)
    theta = beta + curve.relative_angle(s_o, m)
    return _pack([xh + cb * rx + sb * rz, zh - sb * rx + cb * rz, theta])


def planar_to_rigid_transform(x, z, theta):
    """X_SO for a planar object pose (x, z, theta): R_y(theta) Rot_x(pi), p = (x, 0, z)."""
    m = math_namespace(x, z, theta)
    c, s = m.cos(theta), m.sin(theta)
    zero = 0.0 * c
    R = np.array([[c, zero, -s], [zero, zero - 1.0, zero], [-s, zero, -c]])
    return _rigid(R, np.array([x, zero, z]))


def _rigid(R: np.ndarray, p: np.ndarray):
    T = _scalar_type(list(R.ravel()) + list(p))
    if T is float:
        R, p = R.astype(float), p.astype(float)
    return RigidTransform_[T](RotationMatrix_[T](R), p)


def _scalar_type(values):
    for v in values:
        if isinstance(v, AutoDiffXd):
            return AutoDiffXd
        if isinstance(v, Expression):
            return Expression
    return float


def _as_list(x, n: int, name: str) -> list:
    try:
        values = list(x)
    except TypeError as err:
        raise PlanarModelError(f"{name} must be a sequence of {n} numbers, got {x!r}") from err
    if len(values) != n:
        raise PlanarModelError(f"{name} must have {n} entries, got {len(values)}")
    return [float(v) if isinstance(v, (int, np.floating, np.integer)) else v for v in values]


def _pack(values) -> np.ndarray:
    if all(isinstance(v, (float, np.floating)) for v in values):
        return np.array(values, dtype=float)
    return np.array(values, dtype=object)
