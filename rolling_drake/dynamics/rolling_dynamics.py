"""Dynamic rolling of an object on an acceleration-controlled hand (thesis Ch. 5.5-5.6).

State s = (Phi_sh, r_sh, q, V_sh, q') in R^22 (CONVENTIONS.md):
  Phi_sh = (theta, beta, gamma), R_sh = Rot(z, gamma) Rot(y, beta) Rot(x, theta); r_sh the hand
  origin in {s}; q = (u_o, v_o, u_h, v_h, psi); V_sh = (w_h, v_h) the hand's body twist in {h};
  q' the contact velocities. Input u = V_sh' = (alpha_h, a_h), the component-wise derivative of the
  hand body twist.

Dynamics (derived here, checked against Newton-Euler in maximal coordinates in the tests):
  object body twist        V_o  = Ad_{T_oh} V_sh + Ad_{T_oc} (omega_rel, 0)           (Eq 5.2)
  object body acceleration V_o' = Ad_{T_oh} u + Ad_{T_oc} (alpha_rel, a_roll)
                                  + ad_{Ad_{T_oh} V_sh} (Ad_{T_oc} (omega_rel, 0))     (Eq 5.5)
  (the last term is K4 with the two terms the printed Eq 5.46 misses, CONVENTIONS erratum 7),
  Newton-Euler             G_o V_o' = ad_{V_o}^T G_o V_o + F_gravity + Ad_{T_co}^T F_c (Eq 5.6)
  with F_c = (0, 0, tau_z, f_x, f_y, f_z) the wrench of the hand on the object in {c_h}, torque
  about the contact point (tau_z = 0 for "rolling"; for "pure_rolling" alpha_z is fixed by the
  no-spin constraint, Eq 5.45, and tau_z is unknown). The six linear equations in
  (alpha_x, alpha_y, alpha_z | tau_z, f_x, f_y, f_z) are solved numerically at each evaluation
  (Eq 5.8/5.9); q'' then follows from the second-order kinematics (Eq 5.3).

For AutoDiffXd states the solve is differentiated implicitly, dx = A^-1 (db - dA x).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform, RotationMatrix

from rolling_drake.dynamics.guards import (
    contact_loss_witness,
    friction_cone_witness,
    spin_friction_witness,
)
from rolling_drake.dynamics.lie import adjoint, rpy_rates, rpy_rotation
from rolling_drake.errors import InconsistentStateError, NonFiniteError
from rolling_drake.geometry.surface import math_namespace
from rolling_drake.kinematics import RollingPair
from rolling_drake.kinematics.rolling_pair import ContactEvaluation

FRICTION_MODELS = ("rolling", "pure_rolling")
STATE_NAMES = (
    "theta_sh",
    "beta_sh",
    "gamma_sh",
    "x_sh",
    "y_sh",
    "z_sh",
    "u_o",
    "v_o",
    "u_h",
    "v_h",
    "psi",
    "w_sh_x",
    "w_sh_y",
    "w_sh_z",
    "v_sh_x",
    "v_sh_y",
    "v_sh_z",
    "du_o",
    "dv_o",
    "du_h",
    "dv_h",
    "dpsi",
)
INPUT_NAMES = ("alpha_x", "alpha_y", "alpha_z", "a_x", "a_y", "a_z")
WRENCH_NAMES = ("tau_x", "tau_y", "tau_z", "f_x", "f_y", "f_z")


@dataclasses.dataclass(frozen=True)
class FrictionMargins:
    """Margins that are >= 0 when the contact holds (Eq 5.10 limits).

    normal_force: f_z. friction_cone: mu_s^2 f_z^2 - f_x^2 - f_y^2. spin_torque: mu_spin^2 f_z^2 -
    tau_z^2 (pure rolling; +inf for the rolling model). friction_ratio: |f_t| / (mu_s f_z).
    """

    normal_force: float
    friction_cone: float
    spin_torque: float
    friction_ratio: float


class RollingDynamics:
    """The 22-state dynamic rolling model of an object on a 6-DoF acceleration-controlled hand.

    Args:
        pair: the object and hand surfaces (RollingPair).
        mass: object mass [kg] (> 0).
        inertia: rotational inertia about the centre of mass in {o} [kg m^2]: 3 principal values or
            a symmetric positive-definite 3x3 matrix. {o}'s origin is the centre of mass.
        friction_model: "rolling" (free spin, tau_z = 0) or "pure_rolling" (no spin, w_z = 0).
        gravity: gravity in the space frame [m/s^2].
        mu_s: static friction coefficient (for margins). mu_spin: spin friction coefficient [m].
    """

    def __init__(
        self,
        pair: RollingPair,
        mass: float,
        inertia,
        friction_model: str = "rolling",
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        mu_s: float = 1.0,
        mu_spin: float = 1.0,
    ):
        if not isinstance(pair, RollingPair):
            raise TypeError("RollingDynamics: pair must be a RollingPair")
        if friction_model not in FRICTION_MODELS:
            raise ValueError(
                f"RollingDynamics: unknown friction_model {friction_model!r}; "
                f"use one of {FRICTION_MODELS}"
            )
        if not (np.isfinite(mass) and mass > 0):
            raise ValueError(f"RollingDynamics: mass must be positive and finite, got {mass!r}")
        J = np.asarray(inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        if J.shape != (3, 3) or not np.all(np.isfinite(J)):
            raise ValueError(
                f"RollingDynamics: inertia must be 3 principal values or a 3x3 matrix, got {J}"
            )
        if not np.allclose(J, J.T, atol=1e-12 * max(1.0, np.abs(J).max())):
            raise ValueError(f"RollingDynamics: inertia must be symmetric, got\n{J}")
        if np.linalg.eigvalsh(J).min() <= 0:
            raise ValueError(
                f"RollingDynamics: inertia must be positive definite, eigenvalues "
                f"{np.linalg.eigvalsh(J)}"
            )
        for label, value in (("mu_s", mu_s), ("mu_spin", mu_spin)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"RollingDynamics: {label} must be >= 0, got {value!r}")
        self.pair = pair
        self.mass = float(mass)
        self.inertia = J
        self.friction_model = friction_model
        self.gravity = np.asarray(gravity, dtype=float)
        self.mu_s, self.mu_spin = float(mu_s), float(mu_spin)
        self.spatial_inertia = np.block(
            [[J, np.zeros((3, 3))], [np.zeros((3, 3)), mass * np.eye(3)]]
        )

    num_states = 22
    num_inputs = 6
    state_names = STATE_NAMES
    input_names = INPUT_NAMES

    # ---- kinematic quantities -------------------------------------------------------------
    def _frames(self, s, third_order=False, check_range=True):
        """Frames and twists needed by every quantity below (scalar-generic)."""
        m = math_namespace(*s)
        q, qd = list(s[6:11]), list(s[17:22])
        ev = ContactEvaluation(self.pair, q, m, third_order, check_range)
        R_sh = rpy_rotation(s[0], s[1], s[2], m)
        R_ho, p_ho = ev.object_pose()
        (p_hc, R_hc), _ = ev.frames()
        R_oh = R_ho.T
        R_oc = R_oh @ R_hc
        p_oc = R_oh @ (p_hc - p_ho)
        return ev, m, q, qd, R_sh, R_ho, p_ho, R_oh, R_oc, p_oc, list(ev.omega(qd))

    def _linear_system(self, s, u, check_range=True):
        """(A, b, extras) of A x = b with x = (alpha_x, alpha_y, alpha_z | tau_z, f_x, f_y, f_z).

        Written with 3-vectors: Ad_T (w, v) = (R w, p x R w + R v), ad_V1 V2 = (w1 x w2,
        v1 x w2 + w1 x v2), ad_V^T G V = (-w x J w, -w x m v) for G = diag(J, m I).
        """
        ev, m, q, qd, R_sh, R_ho, p_ho, R_oh, R_oc, p_oc, omega = self._frames(s, True, check_range)
        mass, J = self.mass, self.inertia
        p_oh = -(R_oh @ p_ho)
        w_ho = R_oh @ np.array(s[11:14])  # hand twist expressed in {o}
        v_ho = _cross(p_oh, w_ho) + R_oh @ np.array(s[14:17])
        w_r = R_oc @ np.array(omega)  # relative twist expressed in {o}
        v_r = _cross(p_oc, w_r)
        w_o, v_o = w_ho + w_r, v_ho + v_r
        k4_w = _cross(w_ho, w_r)  # K4 = ad_{Ad_oh V_sh} (Ad_oc V_rel), CONVENTIONS erratum 7
        k4_v = _cross(v_ho, w_r) + _cross(w_ho, v_r)
        a_roll = ev.a_roll(qd, omega)
        alpha_h = R_oh @ np.array(u[0:3])
        acc_w = alpha_h + k4_w
        acc_v = _cross(p_oh, alpha_h) + R_oh @ np.array(u[3:6]) + R_oc @ np.array(a_roll) + k4_v
        g_o = (R_sh @ R_ho).T @ self.gravity
        rhs_w = -_cross(w_o, J @ w_o) - J @ acc_w
        rhs_v = -mass * _cross(w_o, v_o) + mass * g_o - mass * acc_v
        cols = []
        for i in range(3):  # alpha_i: G Ad_oc (e_i, 0)
            r = R_oc[:, i]
            cols.append(np.concatenate([J @ r, mass * _cross(p_oc, r)]))
        alpha_z = None
        if self.friction_model == "pure_rolling":
            alpha_z = ev.pure_rolling_alpha_z(qd, omega)
            az_col = cols.pop()
            rhs_w, rhs_v = rhs_w - az_col[:3] * alpha_z, rhs_v - az_col[3:] * alpha_z
            r = R_oc[:, 2]  # tau_z: the contact wrench's spin torque, -Ad_co^T (e_z, 0)
            cols.append(np.concatenate([-r, 0.0 * r]))
        for i in range(3):  # f_i: -Ad_co^T (0, e_i) = -(p_oc x r_i, r_i)
            r = R_oc[:, i]
            cols.append(np.concatenate([-_cross(p_oc, r), -r]))
        A = np.column_stack(cols)
        return A, np.concatenate([rhs_w, rhs_v]), (ev, m, q, qd, omega, alpha_z, R_sh, None)

    def _solve(self, s, u, check_range=True, linear_solve=None):
        """alpha_rel (3), contact wrench (6) and context, solving Eq 5.8/5.9."""
        A, b, (ev, m, q, qd, omega, alpha_z, R_sh, V_o) = self._linear_system(s, u, check_range)
        x = (linear_solve or _linear_solve)(A, b)
        zero = 0.0 * x[0]
        if self.friction_model == "rolling":
            alpha = [x[0], x[1], x[2]]
            wrench = [zero, zero, zero, x[3], x[4], x[5]]
        else:
            alpha = [x[0], x[1], alpha_z]
            wrench = [zero, zero, x[2], x[3], x[4], x[5]]
        return alpha, wrench, (ev, m, q, qd, omega, R_sh)

    def derivative_and_wrench(
        self,
        s: Sequence,
        hand_acceleration: Sequence,
        check_range: bool = True,
        *,
        linear_solve=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(s', contact wrench) from one solve of Eq 5.8/5.9.

        check_range=False lets integrator trial stages step a little past a bounded chart
        coordinate's range (the plant's chart witness stops the simulation before that).
        linear_solve(A, b) -> x replaces the numeric solve of the 6x6 system (the compiled
        model's tracer passes one that records A and b and returns symbolic unknowns).
        """
        s, u = _as_vector(s, 22, "state"), _as_vector(hand_acceleration, 6, "hand_acceleration")
        alpha, wrench, (ev, m, q, qd, omega, R_sh) = self._solve(s, u, check_range, linear_solve)
        qdd = ev.second_order(qd, omega, alpha, None, "corrected")
        phi_dot = rpy_rates(s[0], s[1], s[11:14], m)
        r_dot = R_sh @ np.array(s[14:17])
        return pack_values([*phi_dot, *r_dot, *qd, *u, *qdd]), pack_values(wrench)

    def state_derivative(self, s: Sequence, hand_acceleration: Sequence) -> np.ndarray:
        """s' (Eq 5.12) for the 22-state model and the hand's body acceleration (6)."""
        return self.derivative_and_wrench(s, hand_acceleration)[0]

    def contact_wrench(self, s: Sequence, hand_acceleration: Sequence) -> np.ndarray:
        """(tau_x, tau_y, tau_z, f_x, f_y, f_z) of the hand on the object in {c_h} (Eq 5.10)."""
        s, u = _as_vector(s, 22, "state"), _as_vector(hand_acceleration, 6, "hand_acceleration")
        return pack_values(self._solve(s, u)[1])

    def relative_acceleration(self, s: Sequence, hand_acceleration: Sequence) -> np.ndarray:
        """alpha_rel (3) in {c_h} from the dynamics."""
        s, u = _as_vector(s, 22, "state"), _as_vector(hand_acceleration, 6, "hand_acceleration")
        return pack_values(self._solve(s, u)[0])

    def friction_margins(self, s: Sequence, hand_acceleration: Sequence) -> FrictionMargins:
        """Normal-force, friction-cone and spin-torque margins (>= 0 while the contact holds)."""
        w = np.asarray(self.contact_wrench(s, hand_acceleration), dtype=float)
        fz = contact_loss_witness(w).value
        spin = (
            spin_friction_witness(w, self.mu_spin).value
            if self.friction_model == "pure_rolling"
            else np.inf
        )
        ft = np.hypot(w[3], w[4])
        ratio = ft / (self.mu_s * fz) if fz > 0 and self.mu_s > 0 else np.inf
        return FrictionMargins(
            normal_force=fz,
            friction_cone=friction_cone_witness(w, self.mu_s).value,
            spin_torque=spin,
            friction_ratio=ratio,
        )

    def control_affine(self, s: Sequence) -> tuple[np.ndarray, np.ndarray]:
        """(f0(s), B(s)) with s' = f0(s) + B(s) u: s' is affine in u, so B's columns are exact
        differences s'(s, e_i) - f0(s)."""
        f0 = self.state_derivative(s, np.zeros(6))
        B = np.column_stack([self.state_derivative(s, e) - f0 for e in np.eye(6)])
        return f0, B

    # ---- poses, twists, energy -------------------------------------------------------------
    def hand_pose(self, s: Sequence) -> RigidTransform:
        """X_SH (float states)."""
        s = _as_vector(s, 22, "state")
        R = rpy_rotation(s[0], s[1], s[2], math_namespace(*s[:3]))
        return RigidTransform(RotationMatrix(np.asarray(R, dtype=float)), np.asarray(s[3:6]))

    def object_pose_arrays(self, s: Sequence):
        """(R_SO, p_SO): the object's pose in space (scalar-generic arrays)."""
        s = _as_vector(s, 22, "state")
        R_sh = rpy_rotation(s[0], s[1], s[2], math_namespace(*s[:3]))
        R_ho, p_ho = self.pair.object_pose_arrays(list(s[6:11]))
        return R_sh @ R_ho, np.array(s[3:6]) + R_sh @ p_ho

    def object_pose(self, s: Sequence) -> RigidTransform:
        """X_SO (float states)."""
        R, p = self.object_pose_arrays(s)
        return RigidTransform(
            RotationMatrix(np.asarray(R, dtype=float)), np.asarray(p, dtype=float)
        )

    def object_twist(self, s: Sequence) -> np.ndarray:
        """The object's body twist V_o = (w_o, v_o) in {o} (Eq 5.2)."""
        s = _as_vector(s, 22, "state")
        _, m, q, qd, R_sh, R_ho, p_ho, R_oh, R_oc, p_oc, omega = self._frames(s)
        zero = 0.0 * omega[0]
        V = adjoint(R_oh, -(R_oh @ p_ho)) @ np.array(s[11:17]) + adjoint(R_oc, p_oc) @ np.array(
            [*omega, zero, zero, zero]
        )
        return pack_values(list(V))

    def K4(self, s: Sequence) -> np.ndarray:
        """The velocity-product terms of the object's body acceleration (Eq 5.5/5.46, corrected):
        K4 = ad_{Ad_{T_oh} V_sh} (Ad_{T_oc} (omega_rel, 0)), in {o} (CONVENTIONS erratum 7)."""
        s = _as_vector(s, 22, "state")
        _, m, q, qd, R_sh, R_ho, p_ho, R_oh, R_oc, p_oc, omega = self._frames(s)
        w_ho = R_oh @ np.array(s[11:14])
        v_ho = _cross(-(R_oh @ p_ho), w_ho) + R_oh @ np.array(s[14:17])
        w_r = R_oc @ np.array(omega)
        v_r = _cross(p_oc, w_r)
        return pack_values([*_cross(w_ho, w_r), *(_cross(v_ho, w_r) + _cross(w_ho, v_r))])

    def contact_point_space(self, s: Sequence) -> np.ndarray:
        """The contact point in the space frame (3,)."""
        s = _as_vector(s, 22, "state")
        R_sh = rpy_rotation(s[0], s[1], s[2], math_namespace(*s[:3]))
        p_hc = self.pair.hand.position(s[8], s[9])
        return np.asarray(np.array(s[3:6]) + R_sh @ p_hc, dtype=float)

    def kinetic_energy(self, s: Sequence) -> float:
        V = np.asarray(self.object_twist(s), dtype=float)
        return 0.5 * float(V @ self.spatial_inertia @ V)

    def potential_energy(self, s: Sequence) -> float:
        _, p = self.object_pose_arrays(s)
        return -self.mass * float(self.gravity @ np.asarray(p, dtype=float))

    def energy(self, s: Sequence) -> float:
        """Kinetic plus gravitational potential energy of the object [J]."""
        return self.kinetic_energy(s) + self.potential_energy(s)

    def constraint_residuals(self, s: Sequence) -> np.ndarray:
        """Eq 5.32 (2, m/s) and, for pure rolling, Eq 5.33's spin rate w_z (rad/s)."""
        s = _as_vector(s, 22, "state")
        q, qd = list(s[6:11]), list(s[17:22])
        roll = list(self.pair.rolling_constraint_residual(q, qd))
        if self.friction_model == "pure_rolling":
            roll.append(self.pair.spin_rate(q, qd))
        return pack_values(roll)

    def initial_state(self, Phi_sh, r_sh, q, V_sh, omega_rel) -> np.ndarray:
        """A consistent state s0: q' = K1(q) omega_rel (Eq 5.1).

        Raises:
            InconsistentStateError: pure rolling with omega_rel's w_z != 0.
        """
        omega = np.asarray(omega_rel, dtype=float)
        if self.friction_model == "pure_rolling" and len(omega) == 3 and abs(omega[2]) > 1e-12:
            raise InconsistentStateError(
                f"initial_state: pure rolling needs w_z = 0, got omega_rel = {omega.tolist()}"
            )
        self.pair.check_state(q)
        qd = self.pair.first_order(q, omega)
        s = np.concatenate([Phi_sh, r_sh, q, V_sh, qd]).astype(float)
        if not np.all(np.isfinite(s)):
            raise NonFiniteError(f"initial_state: non-finite entries in {s}")
        return s

    def check_consistent(self, s: Sequence, tolerance: float = 1e-9) -> None:
        """Raises InconsistentStateError naming the residual if s violates Eq 5.32/5.33."""
        r = self.constraint_residuals(s)
        names = ["rolling (Eq 5.32) x", "rolling (Eq 5.32) y", "pure-rolling spin (Eq 5.33)"]
        for name, value in zip(names, r, strict=False):
            if not abs(value) <= tolerance:
                raise InconsistentStateError(
                    f"inconsistent initial velocities: {name} residual is {value:.3g} "
                    f"(tolerance {tolerance:g}); build the state with initial_state(...)"
                )


def _cross(a, b) -> np.ndarray:
    """a x b for 3-vectors of any scalar type (np.cross is slow on tiny and object arrays)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _linear_solve(A: np.ndarray, b: np.ndarray) -> list:
    """Solves A x = b for float or AutoDiffXd entries (implicit differentiation for the latter)."""
    if A.dtype != object and b.dtype != object:
        return list(np.linalg.solve(A, b))
    Av = np.vectorize(_value, otypes=[float])(A)
    bv = np.vectorize(_value, otypes=[float])(b)
    x = np.linalg.solve(Av, bv)
    n = _num_derivatives(A, b)
    if n == 0:
        return [AutoDiffXd(v) for v in x]
    dA = np.array([[_derivs(e, n) for e in row] for row in A])  # (6, 6, n)
    db = np.array([_derivs(e, n) for e in b])  # (6, n)
    dx = np.linalg.solve(Av, db - np.einsum("ijk,j->ik", dA, x))
    return [AutoDiffXd(x[i], dx[i]) for i in range(len(x))]


def _value(e) -> float:
    return e.value() if isinstance(e, AutoDiffXd) else float(e)


def _num_derivatives(*arrays) -> int:
    n = 0
    for arr in arrays:
        for e in np.ravel(arr):
            if isinstance(e, AutoDiffXd):
                n = max(n, e.derivatives().size)
    return n


def _derivs(e, n: int) -> np.ndarray:
    if isinstance(e, AutoDiffXd):
        d = e.derivatives()
        return d if d.size == n else np.zeros(n)
    return np.zeros(n)


def _as_vector(x, n: int, name: str) -> list:
    arr = np.asarray(x) if not isinstance(x, list) else x
    values = list(arr)
    if len(values) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(values)}")
    return [float(v) if isinstance(v, (int, np.floating, np.integer)) else v for v in values]


def pack_values(values) -> np.ndarray:
    """A list of scalars as an array: float dtype when all are floats, else object (AutoDiffXd
    or symbolic entries keep their type)."""
    if all(isinstance(v, (float, np.floating)) for v in values):
        return np.array(values, dtype=float)
    return np.array(values, dtype=object)
