"""Rigid-body algebra (Modern Robotics conventions: twists (w, v), wrenches (tau, f)).

Scalar-generic: entries may be floats, AutoDiffXd or symbolic expressions (numpy object arrays).
"""

from __future__ import annotations

import numpy as np


def skew(w) -> np.ndarray:
    """[w]: the 3x3 skew-symmetric matrix with [w] x = w cross x (Eq 5.20)."""
    zero = 0.0 * w[0]
    return np.array([[zero, -w[2], w[1]], [w[2], zero, -w[0]], [-w[1], w[0], zero]])


def adjoint(R: np.ndarray, p) -> np.ndarray:
    """[Ad_T] for T = (R, p) (Eq 5.21): maps twists in the child frame to the parent frame."""
    zero = 0.0 * R
    return np.block([[R, zero], [skew(p) @ R, R]])


def ad(V) -> np.ndarray:
    """[ad_V] (Eq 5.22): [ad_V1] V2 is the Lie bracket of twists V1 and V2."""
    W, Vs = skew(V[:3]), skew(V[3:])
    return np.block([[W, 0.0 * W], [Vs, W]])


def rpy_rotation(theta, beta, gamma, m) -> np.ndarray:
    """R = Rot(z, gamma) Rot(y, beta) Rot(x, theta) with math namespace m (scalar-generic)."""
    ct, st = m.cos(theta), m.sin(theta)
    cb, sb = m.cos(beta), m.sin(beta)
    cg, sg = m.cos(gamma), m.sin(gamma)
    return np.array(
        [
            [cg * cb, cg * sb * st - sg * ct, cg * sb * ct + sg * st],
            [sg * cb, sg * sb * st + cg * ct, sg * sb * ct - cg * st],
            [-sb, cb * st, cb * ct],
        ]
    )


def rpy_rates(theta, beta, omega_body, m):
    """Phi' from the body angular velocity: omega_b = K_b(Phi) Phi' (singular at beta = +-pi/2).

    K_b = [[1, 0, -sin b], [0, cos t, sin t cos b], [0, -sin t, cos t cos b]].
    """
    ct, st = m.cos(theta), m.sin(theta)
    cb, sb = m.cos(beta), m.sin(beta)
    wx, wy, wz = omega_body
    gamma_dot = (st * wy + ct * wz) / cb
    beta_dot = ct * wy - st * wz
    theta_dot = wx + sb * gamma_dot
    return theta_dot, beta_dot, gamma_dot
