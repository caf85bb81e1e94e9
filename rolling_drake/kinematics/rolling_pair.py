"""First- and second-order rolling kinematics of two surfaces (thesis Ch. 3.4, Ch. 4, App. 5.12).

Conventions (CONVENTIONS.md), settled and verified by the no-slip tests in tests/:
  * q = (u_o, v_o, u_h, v_h, psi): the contact point on the object o (Ch. 3's "object 1") and on
    the hand h ("object 2"), and the spin angle psi between the contact frames.
  * The contact frames share their origin; R_{c_h c_o} = [[c, -s, 0], [-s, -c, 0], [0, 0, -1]]
    with c = cos psi, s = sin psi (its upper block is R_psi; the normals are opposed), so
    X_HO = X_{H C_h}(u_h) X_{C_h C_o}(psi) X_{O C_o}(u_o)^-1.
  * omega_rel = (w_x, w_y, w_z): angular velocity of o relative to h, expressed in {c_h};
    w_z = 0 is pure rolling. q' = K1(q) omega_rel and the psi' row carries -w_z (Eq 5.31).
  * alpha_rel: the derivative of omega_rel taken in a frame fixed to h, expressed in {c_h}.
  * a_rel: acceleration (relative to h) of o's material point at the contact, in {c_h}; only
    (a_x, a_y) enter q''. a_rel=None applies the rolling constraint (Eq 5.41, full form).
  * Second order (Eq 4.4/4.5, 4.8 with -alpha_z): with W_i = (u_i'^2, u_i' v_i', v_i'^2),
      R_psi sqrt(G_o) (u_o'' + Gbar_o W_o) + 2 w_z E1 R_psi sqrt(G_o) u_o' + a_xy
          = sqrt(G_h) (u_h'' + Gbar_h W_h)
      and the curvature rows; psi'' = -(w_y, -w_x) . R_psi E1 sqrt(G_o)^-1 L_o u_o' - alpha_z
          + sigma_o (Gamma_o u_o'' + Gbb_o W_o) + sigma_h (Gamma_h u_h'' + Gbb_h W_h).
    The 4x4 system is solved in closed form: with R_psi E1 = -E1 R_psi and R_psi^2 = I it reduces
    to one 2x2 solve with the relative curvature H_rel (the same matrix as first order).

Every function is scalar-generic: q and omega_rel may hold floats, AutoDiffXd or
pydrake.symbolic expressions; passing arrays of shape (N, 5) / (N, 3) to the *_batch forms
evaluates N states at once with numpy (the float fast path shares this code).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform_, RotationMatrix_
from pydrake.symbolic import Expression

from rolling_drake.errors import DegenerateContactError, NonFiniteError, RollingDrakeError
from rolling_drake.geometry.surface import Surface, float_values, math_namespace, wrap_angle

VARIANTS = ("corrected", "sarkar1996")
# |det H_rel| below this, relative to |H_rel|^2, is a degenerate contact (no unique rolling).
DEGENERATE_TOLERANCE = 1e-12


class RollingPair:
    """Two surfaces in rolling contact: the object (Ch. 3's object 1) on the hand (object 2).

    Args:
        object: the rolling body's surface (chart in the object frame {o}).
        hand: the surface it rolls on (chart in the hand frame {h}).
    """

    def __init__(self, object: Surface, hand: Surface):  # noqa: A002 - the thesis's name
        if not isinstance(object, Surface) or not isinstance(hand, Surface):
            raise TypeError("RollingPair(object=..., hand=...) takes two Surface instances")
        self.object = object
        self.hand = hand

    def __repr__(self) -> str:
        return f"RollingPair(object={self.object.name}, hand={self.hand.name})"

    # ---- coordinates ---------------------------------------------------------------------
    @property
    def periodic(self) -> tuple[bool, bool, bool, bool, bool]:
        """Which of q = (u_o, v_o, u_h, v_h, psi) go around (psi always does)."""
        o, h = self.object, self.hand
        return (o.u_periodic, o.v_periodic, h.u_periodic, h.v_periodic, True)

    def wrap(self, q):
        """q (float array, (5,) or (N, 5)) with the periodic coordinates wrapped into range."""
        q = np.array(q, dtype=float)
        uo, vo = self.object.wrap(q[..., 0], q[..., 1])
        uh, vh = self.hand.wrap(q[..., 2], q[..., 3])
        q[..., 0], q[..., 1], q[..., 2], q[..., 3] = uo, vo, uh, vh
        q[..., 4] = wrap_angle(q[..., 4])
        return q

    def coordinate_error(self, q, q_ref):
        """q - q_ref with the periodic coordinates' differences wrapped to (-pi, pi]."""
        d = np.asarray(q, dtype=float) - np.asarray(q_ref, dtype=float)
        for i, periodic in enumerate(self.periodic):
            if periodic:
                d[..., i] = wrap_angle(d[..., i])
        return d

    def check_state(self, q) -> None:
        """Raises a named error if q is not a valid contact state (range, pole, NaN)."""
        q = _as_list(q, 5, "q")
        self.object.check_point(q[0], q[1], ("u_o", "v_o"))
        self.hand.check_point(q[2], q[3], ("u_h", "v_h"))
        psi = float_values(q[4])
        if psi is not None and not np.all(np.isfinite(psi)):
            raise NonFiniteError(f"contact state: psi is {q[4]}")

    # ---- one evaluation of the contact geometry ----------------------------------------------
    def evaluate(self, q: Sequence, third_order: bool = True) -> ContactEvaluation:
        """The local geometry of both surfaces at q, evaluated once (see ContactEvaluation)."""
        q = _as_list(q, 5, "q")
        return ContactEvaluation(self, q, math_namespace(*q), third_order)

    # ---- first order -----------------------------------------------------------------------
    def first_order(self, q: Sequence, omega_rel: Sequence, *, check_range: bool = True):
        """q' = K1(q) omega_rel (Eq 5.1/5.31); omega_rel = (w_x, w_y) means pure rolling.

        Args:
            q: (u_o, v_o, u_h, v_h, psi).
            omega_rel: (w_x, w_y, w_z) or (w_x, w_y), in {c_h}.
            check_range: False skips the bounded-range check (singular points still raise):
                for integrators whose trial stages may overshoot a chart event's margin.

        Returns:
            q' as a (5,) array (dtype object for AutoDiffXd/symbolic input).
        """
        q, w = _as_list(q, 5, "q"), _omega3(omega_rel)
        m = math_namespace(*q, *w)
        return _pack(ContactEvaluation(self, q, m, False, check_range).first_order(w))

    def first_order_batch(self, Q: np.ndarray, W: np.ndarray) -> np.ndarray:
        """Vectorized first_order: Q (N, 5) and W (N, 3) or (N, 2) float arrays -> (N, 5)."""
        Q, W = np.asarray(Q, dtype=float), np.asarray(W, dtype=float)
        if W.shape[-1] == 2:
            W = np.concatenate([W, np.zeros(W.shape[:-1] + (1,))], axis=-1)
        ev = ContactEvaluation(self, [Q[:, i] for i in range(5)], math_namespace(Q), False)
        cols = ev.first_order([W[:, i] for i in range(3)])
        return np.stack(np.broadcast_arrays(*cols), axis=-1)

    def K1(self, q: Sequence) -> np.ndarray:
        """The (5, 3) matrix of q' = K1(q) omega_rel (Eq 5.31)."""
        q = _as_list(q, 5, "q")
        ev = ContactEvaluation(self, q, math_namespace(*q), False)
        cols = [ev.first_order(e) for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))]
        K = np.array([[cols[0][i], cols[1][i], 0.0] for i in range(5)])
        K[4, 2] = -1.0
        return K

    def F(self, q: Sequence) -> np.ndarray:
        """The (5, 2) pure-rolling control matrix of q' = F(q) Omega (Eq 3.3)."""
        return self.K1(q)[:, :2]

    def omega_from_qdot(self, q: Sequence, qdot: Sequence) -> np.ndarray:
        """omega_rel (3,) from q' using the hand's rows: (w_x, w_y) = -E1 H_rel sqrt(G_h) u_h'."""
        q, qd = _as_list(q, 5, "q"), _as_list(qdot, 5, "qdot")
        return _pack(ContactEvaluation(self, q, math_namespace(*q, *qd), False).omega(qd))

    def rolling_constraint_residual(self, q: Sequence, qdot: Sequence) -> np.ndarray:
        """Eq 5.32 as a velocity: R_psi sqrt(G_o) u_o' - sqrt(G_h) u_h' (2,), zero when rolling.

        This is the difference of the contact point's velocities over the two surfaces expressed in
        {c_h} (m/s), i.e. K1o^-1 u_o' = K1h^-1 u_h' multiplied through by the curvature.
        """
        q, qd = _as_list(q, 5, "q"), _as_list(qdot, 5, "qdot")
        ev = ContactEvaluation(self, q, math_namespace(*q, *qd), False)
        return _pack(ev.rolling_residual(qd))

    def spin_rate(self, q: Sequence, qdot: Sequence):
        """w_z implied by q' (Eq 5.33 residual): zero for pure rolling."""
        return self.omega_from_qdot(q, qdot)[2]

    # ---- second order ----------------------------------------------------------------------
    def second_order(
        self,
        q: Sequence,
        omega_rel: Sequence,
        alpha_rel: Sequence,
        a_rel: Sequence | None = None,
        variant: str = "corrected",
    ) -> np.ndarray:
        """q'' (Eq 4.7/4.8, 5.38) for a rolling contact with q' = K1(q) omega_rel.

        Args:
            q: (u_o, v_o, u_h, v_h, psi).
            omega_rel: (w_x, w_y, w_z) (or (w_x, w_y): pure rolling), in {c_h}.
            alpha_rel: (alpha_x, alpha_y, alpha_z), derivative of omega_rel in a frame fixed to h,
                expressed in {c_h}.
            a_rel: (a_x, a_y[, a_z]) relative acceleration of o's contact point, in {c_h}; None
                applies the rolling constraint (a_x, a_y) = -w_z E1 R_psi sqrt(G_o) u_o' (Eq 5.41).
            variant: "corrected" (the thesis's Ch. 4) or "sarkar1996" (the original equations, with
                the three sign differences of Ch. 4).
        """
        if variant not in VARIANTS:
            raise ValueError(f"second_order: variant must be one of {VARIANTS}, got {variant!r}")
        q, w = _as_list(q, 5, "q"), _omega3(omega_rel)
        alpha = _as_list(alpha_rel, 3, "alpha_rel")
        a_xy = None if a_rel is None else _as_list(a_rel, None, "a_rel")[:2]
        ev = ContactEvaluation(self, q, math_namespace(*q, *w, *alpha), True)
        return _pack(ev.second_order(ev.first_order(w), w, alpha, a_xy, variant))

    def second_order_from_qdot(
        self, q: Sequence, qdot: Sequence, alpha_rel: Sequence, variant: str = "corrected"
    ) -> np.ndarray:
        """q'' from the state (q, q') (omega_rel recovered from q'), rolling constraint applied."""
        q, qd = _as_list(q, 5, "q"), _as_list(qdot, 5, "qdot")
        alpha = _as_list(alpha_rel, 3, "alpha_rel")
        ev = ContactEvaluation(self, q, math_namespace(*q, *qd, *alpha), True)
        return _pack(ev.second_order(qd, ev.omega(qd), alpha, None, variant))

    def second_order_batch(self, Q, W, A) -> np.ndarray:
        """Vectorized second_order (rolling constraint): Q (N, 5), W (N, 3), A (N, 3) -> (N, 5)."""
        Q, W, A = (np.asarray(x, dtype=float) for x in (Q, W, A))
        ev = ContactEvaluation(self, [Q[:, i] for i in range(5)], math_namespace(Q), True)
        w = [W[:, i] for i in range(3)]
        alpha = [A[:, i] for i in range(3)]
        cols = ev.second_order(ev.first_order(w), w, alpha, None, "corrected")
        return np.stack(np.broadcast_arrays(*cols), axis=-1)

    def pure_rolling_alpha_z(self, q: Sequence, omega_rel: Sequence, alpha_xy=None):
        """alpha_z that keeps w_z = 0 (Eq 5.43/5.45): -(w_y, -w_x) . R_psi E1 sqrt(G_o)^-1 L_o u_o'.

        Differentiating w_z = sigma_o Gamma_o u_o' + sigma_h Gamma_h u_h' - psi' and using psi''
        shows d2 = 0 in Eq 5.43 for every geometry: alpha_z does not depend on (alpha_x, alpha_y),
        which are accepted for the API's symmetry with Eq 5.43. omega_rel's w_z must be 0.
        """
        del alpha_xy  # d2(q) == 0, see the docstring
        q, w = _as_list(q, 5, "q"), _omega3(omega_rel)
        ev = ContactEvaluation(self, q, math_namespace(*q, *w), False)
        return ev.pure_rolling_alpha_z(ev.first_order(w), w)

    def a_roll(self, q: Sequence, omega_rel: Sequence, qdot: Sequence | None = None) -> np.ndarray:
        """The rolling acceleration constraint a_roll = (a_x, a_y, a_z) (Eq 5.41, full form).

        q' defaults to K1(q) omega_rel; the dynamics pass their state's q'.
        """
        q, w = _as_list(q, 5, "q"), _omega3(omega_rel)
        ev = ContactEvaluation(self, q, math_namespace(*q, *w), False)
        qd = ev.first_order(w) if qdot is None else _as_list(qdot, 5, "qdot")
        return _pack(ev.a_roll(qd, w))

    # ---- poses -----------------------------------------------------------------------------
    def contact_frames(self, q: Sequence):
        """((p_HC, R_HCh), (p_OC, R_OCo)): contact points and Gauss frames in {h} and {o}."""
        return self.evaluate(q, third_order=False).frames()

    def object_pose_arrays(self, q: Sequence) -> tuple[np.ndarray, np.ndarray]:
        """(R_HO, p_HO) as arrays: the object frame's pose in the hand frame (scalar-generic)."""
        return self.evaluate(q, third_order=False).object_pose()

    def object_pose(self, q: Sequence):
        """X_HO: the object's pose in the hand frame, a RigidTransform of q's scalar type."""
        R, p = self.object_pose_arrays(q)
        T = _scalar_type(R)
        return RigidTransform_[T](RotationMatrix_[T](R), p) if T is not float else _rigid(R, p)

    def contact_point_hand(self, q: Sequence) -> np.ndarray:
        """The contact point in the hand frame, f_h(u_h, v_h) (3,)."""
        q = _as_list(q, 5, "q")
        return self.hand.position(q[2], q[3])


class ContactEvaluation:
    """Both surfaces' local geometry at one contact state q, evaluated once and shared.

    Every method is scalar-generic and returns tuples of scalars (or arrays for batches). Built by
    RollingPair.evaluate(q); third_order=True is needed for second_order only.
    """

    def __init__(self, pair: RollingPair, q, m, third_order: bool, check_range: bool = True):
        uo, vo, uh, vh, psi = q
        self.pair, self.q, self.m = pair, q, m
        self.to, self.so = pair.object.evaluate(uo, vo, third_order, check_range, m)
        self.th, self.sh = pair.hand.evaluate(uh, vh, third_order, check_range, m)
        to, th = self.to, self.th
        c, s = m.cos(psi), m.sin(psi)
        self.c, self.s = c, s
        ho11 = to.L11 / (to.sqrt_g11 * to.sqrt_g11)
        ho12 = to.L12 / (to.sqrt_g11 * to.sqrt_g22)
        ho22 = to.L22 / (to.sqrt_g22 * to.sqrt_g22)
        self.ho = (ho11, ho12, ho22)
        self.hh = (
            th.L11 / (th.sqrt_g11 * th.sqrt_g11),
            th.L12 / (th.sqrt_g11 * th.sqrt_g22),
            th.L22 / (th.sqrt_g22 * th.sqrt_g22),
        )
        # H_rel = R_psi H_o R_psi + H_h (R_psi is symmetric and squares to the identity).
        a = c * c * ho11 - 2.0 * c * s * ho12 + s * s * ho22 + self.hh[0]
        b = -c * s * ho11 + (s * s - c * c) * ho12 + c * s * ho22 + self.hh[1]
        d = s * s * ho11 + 2.0 * c * s * ho12 + c * c * ho22 + self.hh[2]
        det = a * d - b * b
        _check_nondegenerate(pair, det, a, b, d, q)
        self.hrel = (a, b, d, det)

    def rpsi(self, x1, x2):
        """R_psi (x1, x2)."""
        return self.c * x1 - self.s * x2, -self.s * x1 - self.c * x2

    def first_order(self, w):
        """q' = K1(q) w (5-tuple)."""
        to, th = self.to, self.th
        a, b, d, det = self.hrel
        e1, e2 = -w[1], w[0]  # E1 (w_x, w_y)
        k1 = (d * e1 - b * e2) / det  # H_rel^-1 E1 (w_x, w_y)
        k2 = (a * e2 - b * e1) / det
        duh, dvh = k1 / th.sqrt_g11, k2 / th.sqrt_g22
        ro = self.rpsi(k1, k2)
        duo, dvo = ro[0] / to.sqrt_g11, ro[1] / to.sqrt_g22
        dpsi = (
            to.sigma * (to.c2_11 * duo + to.c2_12 * dvo)
            + th.sigma * (th.c2_11 * duh + th.c2_12 * dvh)
            - w[2]
        )
        return duo, dvo, duh, dvh, dpsi

    def omega(self, qd):
        """omega_rel from q' (hand rows for (w_x, w_y), Eq 5.31's last row for w_z)."""
        to, th = self.to, self.th
        a, b, d, _ = self.hrel
        zh1, zh2 = th.sqrt_g11 * qd[2], th.sqrt_g22 * qd[3]
        r1, r2 = a * zh1 + b * zh2, b * zh1 + d * zh2  # H_rel sqrt(G_h) u_h'
        wz = (
            to.sigma * (to.c2_11 * qd[0] + to.c2_12 * qd[1])
            + th.sigma * (th.c2_11 * qd[2] + th.c2_12 * qd[3])
            - qd[4]
        )
        return r2, -r1, wz  # -E1 r

    def rolling_residual(self, qd):
        to, th = self.to, self.th
        zo = self.rpsi(to.sqrt_g11 * qd[0], to.sqrt_g22 * qd[1])
        return zo[0] - th.sqrt_g11 * qd[2], zo[1] - th.sqrt_g22 * qd[3]

    def a_roll(self, qd, w):
        """(a_x, a_y, a_z) of Eq 5.41 (full form, CONVENTIONS erratum 3)."""
        to, th = self.to, self.th
        duo, dvo, duh, dvh = qd[0], qd[1], qd[2], qd[3]
        zo = self.rpsi(to.sqrt_g11 * duo, to.sqrt_g22 * dvo)
        lbo = to.L11 * duo * duo + 2.0 * to.L12 * duo * dvo + to.L22 * dvo * dvo
        lbh = th.L11 * duh * duh + 2.0 * th.L12 * duh * dvh + th.L22 * dvh * dvh
        return (
            w[2] * zo[1],
            -w[2] * zo[0],
            lbo + lbh + 2.0 * (w[1] * zo[0] - w[0] * zo[1]),
        )

    def pure_rolling_alpha_z(self, qd, w):
        """Eq 5.45: -(w_y, -w_x) . R_psi E1 sqrt(G_o)^-1 L_o u_o'."""
        to = self.to
        x1 = (to.L11 * qd[0] + to.L12 * qd[1]) / to.sqrt_g11
        x2 = (to.L12 * qd[0] + to.L22 * qd[1]) / to.sqrt_g22
        t = self.rpsi(-x2, x1)
        return -(w[1] * t[0] - w[0] * t[1])

    def second_order(self, qd, w, alpha, a_xy, variant):
        """q'' from q', omega_rel, alpha_rel and (a_x, a_y) (None: the rolling constraint)."""
        to, th, so, sh = self.to, self.th, self.so, self.sh
        a, b, d, det = self.hrel
        ho11, ho12, ho22 = self.ho
        hh11, hh12, hh22 = self.hh
        rpsi = self.rpsi
        duo, dvo, duh, dvh, dpsi = qd
        wx, wy, wz = w
        Wo = (duo * duo, duo * dvo, dvo * dvo)
        Wh = (duh * duh, duh * dvh, dvh * dvh)
        flip = -1.0 if variant == "sarkar1996" else 1.0

        def e1(x1, x2):  # E1 (x1, x2)
            return -x2, x1

        # Contact-point velocity over o in {c_h}: R_psi sqrt(G_o) u_o'.
        zo = rpsi(to.sqrt_g11 * duo, to.sqrt_g22 * dvo)
        ez = e1(*zo)
        if a_xy is None:  # rolling: (a_x, a_y) = -w_z E1 R_psi sqrt(G_o) u_o'
            a_xy = (-wz * ez[0], -wz * ez[1])
        gbo = (
            to.c1_11 * Wo[0] + 2.0 * to.c1_12 * Wo[1] + to.c1_22 * Wo[2],
            to.c2_11 * Wo[0] + 2.0 * to.c2_12 * Wo[1] + to.c2_22 * Wo[2],
        )
        gbh = (
            th.c1_11 * Wh[0] + 2.0 * th.c1_12 * Wh[1] + th.c1_22 * Wh[2],
            th.c2_11 * Wh[0] + 2.0 * th.c2_12 * Wh[1] + th.c2_22 * Wh[2],
        )
        rg = rpsi(to.sqrt_g11 * gbo[0], to.sqrt_g22 * gbo[1])
        b_top = (
            -flip * rg[0] + th.sqrt_g11 * gbh[0] - 2.0 * wz * ez[0] - a_xy[0],
            -flip * rg[1] + th.sqrt_g22 * gbh[1] - 2.0 * wz * ez[1] - a_xy[1],
        )
        lbo = (_dot3(so.Lbb1, Wo) / to.sqrt_g11, _dot3(so.Lbb2, Wo) / to.sqrt_g22)
        lbh = (_dot3(sh.Lbb1, Wh) / th.sqrt_g11, _dot3(sh.Lbb2, Wh) / th.sqrt_g22)
        t1 = rpsi(*e1(*lbo))  # R_psi E1 sqrt(G_o)^-1 Lbb_o W_o
        t2 = e1(*lbh)  # E1 sqrt(G_h)^-1 Lbb_h W_h
        yo = (to.sqrt_g11 * duo, to.sqrt_g22 * dvo)
        t3 = rpsi(ho11 * yo[0] + ho12 * yo[1], ho12 * yo[0] + ho22 * yo[1])  # R H_o sqrt(G_o) u_o'
        yh = (th.sqrt_g11 * duh, th.sqrt_g22 * dvh)
        t4 = (hh11 * yh[0] + hh12 * yh[1], hh12 * yh[0] + hh22 * yh[1])  # H_h sqrt(G_h) u_h'
        gamma_o_du = to.c2_11 * duo + to.c2_12 * dvo
        b_bot = (
            t1[0]
            - flip * t2[0]
            - wz * t3[0]
            - dpsi * t4[0]
            - to.sigma * gamma_o_du * wy
            + alpha[0],
            t1[1]
            - flip * t2[1]
            - wz * t3[1]
            - dpsi * t4[1]
            + to.sigma * gamma_o_du * wx
            + alpha[1],
        )
        # Solve [[R_psi sqrt(G_o), -sqrt(G_h)], [R_psi E1 H_o sqrt(G_o), -E1 H_h sqrt(G_h)]] x = b:
        # with z = R_psi sqrt(G_o) u_o'': H_rel z = E1 (b_bot - E1 H_h b_top) and
        # sqrt(G_h) u_h'' = z - b_top.
        hb = (hh11 * b_top[0] + hh12 * b_top[1], hh12 * b_top[0] + hh22 * b_top[1])
        ehb = e1(*hb)
        r = e1(b_bot[0] - ehb[0], b_bot[1] - ehb[1])
        z1 = (d * r[0] - b * r[1]) / det
        z2 = (a * r[1] - b * r[0]) / det
        yo2 = rpsi(z1, z2)
        dduo, ddvo = yo2[0] / to.sqrt_g11, yo2[1] / to.sqrt_g22
        dduh, ddvh = (z1 - b_top[0]) / th.sqrt_g11, (z2 - b_top[1]) / th.sqrt_g22
        # psi'' (Eq 4.8 with -alpha_z; sarkar1996 flips the curvature-rate term).
        lo1 = (to.L11 * duo + to.L12 * dvo) / to.sqrt_g11
        lo2 = (to.L12 * duo + to.L22 * dvo) / to.sqrt_g22
        t5 = rpsi(-lo2, lo1)
        spin_term = -(wy * t5[0] - wx * t5[1])
        ddpsi = (
            flip * spin_term
            - alpha[2]
            + to.sigma * (to.c2_11 * dduo + to.c2_12 * ddvo + _dot3(so.Gbb, Wo))
            + th.sigma * (th.c2_11 * dduh + th.c2_12 * ddvh + _dot3(sh.Gbb, Wh))
        )
        return dduo, ddvo, dduh, ddvh, ddpsi

    def frames(self):
        """((p_h, R_h), (p_o, R_o)): contact points and Gauss frames in {h} and {o}."""
        uo, vo, uh, vh, _ = self.q
        # The range was checked (or deliberately skipped) when this evaluation was built.
        return (
            self.pair.hand.frame(uh, vh, check_range=False),
            self.pair.object.frame(uo, vo, check_range=False),
        )

    def object_pose(self):
        """(R_HO, p_HO) = X_{H C_h} X_{C_h C_o}(psi) X_{O C_o}^-1 as arrays."""
        (p_h, R_h), (p_o, R_o) = self.frames()
        c, s = self.c, self.s
        zero = 0.0 * c
        R_cc = np.array([[c, -s, zero], [-s, -c, zero], [zero, zero, zero - 1.0]])
        R_HO = R_h @ R_cc @ R_o.T
        return R_HO, p_h - R_HO @ p_o


def _check_nondegenerate(pair, det, a, b, d, q) -> None:
    if type(det) is float:
        scale = a * a + 2.0 * b * b + d * d
        if abs(det) > DEGENERATE_TOLERANCE * scale:
            return
    det_v = float_values(det)
    if det_v is None:
        return
    scale = np.asarray(float_values(a * a + 2.0 * b * b + d * d))
    if not np.all(np.isfinite(det_v)):
        raise NonFiniteError(
            f"{pair}: the relative curvature is not finite at q = {_describe_q(q)}"
        )
    if np.any(np.abs(det_v) <= DEGENERATE_TOLERANCE * scale):
        raise DegenerateContactError(
            f"{pair}: the relative curvature H_rel = R_psi H_o R_psi + H_h is singular at "
            f"q = {_describe_q(q)} (the surfaces osculate: e.g. a ball in a socket of its own "
            "radius, or two planes); rolling kinematics are undefined there"
        )


def _rigid(R: np.ndarray, p: np.ndarray):
    from pydrake.math import RigidTransform, RotationMatrix

    # Gauss frames are orthonormal to round-off; project to be safe against accumulated error.
    return RigidTransform(RotationMatrix(R.astype(float)), p.astype(float))


def _scalar_type(arr: np.ndarray):
    if arr.dtype != object:
        return float
    for e in arr.ravel():
        if isinstance(e, AutoDiffXd):
            return AutoDiffXd
        if isinstance(e, Expression):
            return Expression
    return float


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _pack(values) -> np.ndarray:
    """A (5,) float array, or dtype object when any entry is AutoDiffXd/symbolic."""
    if all(isinstance(v, (float, np.floating)) for v in values):
        return np.array(values, dtype=float)
    return np.array(values, dtype=object)


def _as_list(x, n: int | None, name: str) -> list:
    if type(x) is list and (n is None or len(x) == n) and all(type(v) is float for v in x):
        return x  # fast path: read-only use below
    if isinstance(x, np.ndarray):
        if x.ndim != 1:
            raise ValueError(f"{name} must be a vector, got shape {x.shape}")
        values = x.tolist() if x.dtype != object else list(x)
    else:
        try:
            values = list(x)
        except TypeError as err:
            raise ValueError(f"{name} must be a sequence of numbers, got {x!r}") from err
    if n is not None and len(values) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(values)}")
    return [float(v) if isinstance(v, (int, np.floating, np.integer)) else v for v in values]


def _omega3(omega_rel) -> list:
    w = _as_list(omega_rel, None, "omega_rel")
    if len(w) == 2:
        return [w[0], w[1], 0.0]
    if len(w) != 3:
        raise ValueError(
            f"omega_rel must have 3 entries (w_x, w_y, w_z) or 2 (pure rolling), got {len(w)}"
        )
    return w


def _describe_q(q) -> str:
    vals = [float_values(e) for e in q]
    if any(v is None or v.ndim > 0 for v in vals):
        return "(batch or symbolic)"
    return "(" + ", ".join(f"{float(v):.6g}" for v in vals) + ")"


__all__ = ["RollingDrakeError", "RollingPair", "VARIANTS"]
