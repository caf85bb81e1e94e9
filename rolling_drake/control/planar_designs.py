"""The planar station's two controller designs (RD-6 item 7, thesis Ch. 5.9.3-5.9.4) on the native
planar model (rolling_drake.dynamics.planar_curve) with an ideal hand: the hand's body
acceleration (alpha_y, a_x, a_z) is the input.

Minimal coordinates. Planar rolling is holonomic (u_h - S(s_o) is constant, S the ellipse's arc
length), so the 10-state linearization has an uncontrollable constraint direction. Every LQR here
is designed in the 8 minimal coordinates z = (beta_sh, x_sh, z_sh, s_o, w_sh_y, v_sh_x, v_sh_z,
ds_o) (u_h and du_h dropped; s_o is the object's coordinate): a perturbation dz of the minimal
state is embedded as dx = E dz with du_h = g(s_o) ds_o and d(du_h) = g d(ds_o) + g' ds_o d(s_o)
(the constraint's first variation), and z' reads the rows of x' that z keeps, so
A_z = P A E, B_z = P B (P selects z from x). The gains returned are 3x10 with zero columns on
u_h and du_h: the law never reads them (they follow from s_o along a rolling motion).

World angle. The object's angle about y_s is theta = beta_sh + phi(s_o), phi(s) = s +
atan((c - a) sin s cos s / (a cos^2 s + c sin^2 s)) the object's angle relative to the plate when
s touches it (EllipseCurve.relative_angle): at rest theta = phi(pi/2) = pi/2; upright on the end
of the major axis theta = phi(pi) = pi.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.controllers import LinearQuadraticRegulator

from rolling_drake.control.planar_design import PlanarControllerDesign
from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.errors import RollingDrakeError

# The minimal coordinates' indices into the 10-state (u_h = 4 and du_h = 9 dropped).
MINIMAL_STATE_INDICES = (0, 1, 2, 3, 5, 6, 7, 8)
REST_STATE = (0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# Damping LQR weights on the minimal coordinates (beta, x, z, s_o, w, v_x, v_z, ds_o) and on
# (alpha_y, a_x, a_z).
DAMPING_Q = (1.0, 100.0, 100.0, 10.0, 0.01, 1.0, 1.0, 1.0)
DAMPING_R = (0.01, 1.0, 1.0)


class PlanarDesignError(RollingDrakeError, ValueError):
    """A planar design's argument is invalid or its computation failed (names which)."""


def station_model(scenario) -> PlanarRollingModel:
    """The native planar model of a station scenario's object (ideal-hand design model).

    The ellipse x = a sin s_o, z = c cos s_o from pair.object (a, c), the station's mass, mu_s
    and rolling resistance, the inertia of a uniform elliptical disk m (a^2 + c^2) / 4, and the
    in-plane gravity in {s} (z_s = y_T): (0, 0, -g sin(incline)).
    """
    station = getattr(scenario, "station", None)
    if station is None:
        raise PlanarDesignError("scenario: not a station scenario (no station block)")
    obj = scenario.pair.object
    if obj.shape != "ellipsoid" or obj.a != obj.b:
        raise PlanarDesignError(
            f"scenario.pair.object: needs an ellipsoid of revolution (a = b), got {obj}"
        )
    mass = station.object.mass
    g_table = station.arm.gravity_vector()
    return PlanarRollingModel(
        EllipseCurve(obj.a, obj.c),
        mass=mass,
        inertia=mass * (obj.a**2 + obj.c**2) / 4.0,
        gravity=(0.0, 0.0, float(g_table[1])),
        mu_s=station.object.mu_s,
        rolling_resistance=station.object.rolling_resistance,
    )


def world_angle(model: PlanarRollingModel, x: Sequence[float]) -> float:
    """theta = beta_sh + phi(s_o): the object's angle about y_s [rad] (floats)."""
    return float(x[0]) + float(model.curve.relative_angle(float(x[3])))


def rest_state_at_angle(model: PlanarRollingModel, theta: float, x_rest=REST_STATE) -> np.ndarray:
    """The state at rest with the hand at x_rest's pose and the object tilted to world angle
    theta, rolled (without slip) from x_rest's contact: s_o from phi^-1(theta - beta_sh),
    u_h = u_h,rest + S(s_o) - S(s_o,rest)."""
    x_rest = np.asarray(x_rest, dtype=float)
    s = model.curve.parameter_from_angle(theta - x_rest[0])
    u_h = x_rest[4] + float(model.curve.arc_length(s) - model.curve.arc_length(x_rest[3]))
    return model.consistent_state(x_rest[0:3], s, u_h)


def linearization(model: PlanarRollingModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """(A, B): d x'/dx (10x10) and d x'/du (10x3) at (x, u), exact (AutoDiffXd)."""
    values = np.concatenate([np.asarray(x, float), np.asarray(u, float)])
    eye = np.eye(13)
    ad = [AutoDiffXd(v, eye[i]) for i, v in enumerate(values)]
    xdot = model.state_derivative(ad[:10], ad[10:])
    J = np.array([np.asarray(v.derivatives()).reshape(-1) for v in xdot])
    J = np.array([row if row.size == 13 else np.zeros(13) for row in J])
    return J[:, :10], J[:, 10:]


def constraint_embedding(model: PlanarRollingModel, x) -> np.ndarray:
    """E (10x8): the 10-state perturbation of a minimal-coordinate perturbation at x, along the
    rolling constraint (du_h = g ds_o and its variation)."""
    x = np.asarray(x, dtype=float)
    terms = model.curve.terms(float(x[3]), math)
    E = np.zeros((10, 8))
    for j, i in enumerate(MINIMAL_STATE_INDICES):
        E[i, j] = 1.0
    E[4, 3] = terms.speed
    E[9, 7] = terms.speed
    E[9, 3] = terms.dspeed * x[8]
    return E


def minimal_linearization(model: PlanarRollingModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """(A_z 8x8, B_z 8x3): the linearization in the minimal coordinates, A_z = P A E, B_z = P B."""
    A, B = linearization(model, x, u)
    rows = list(MINIMAL_STATE_INDICES)
    return A[rows] @ constraint_embedding(model, x), B[rows]


def full_gain(K_minimal: np.ndarray) -> np.ndarray:
    """The 3x10 gain of a 3x8 minimal-coordinate gain (zero columns on u_h and du_h)."""
    K = np.zeros((3, 10))
    K[:, list(MINIMAL_STATE_INDICES)] = K_minimal
    return K


def _weights(values, n: int, label: str) -> np.ndarray:
    w = np.asarray(values, dtype=float).ravel()
    if w.size == 1:
        w = np.full(n, w[0])
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise PlanarDesignError(f"{label}: needs {n} finite non-negative weights, got {values!r}")
    return w


def equilibrium_lqr(model: PlanarRollingModel, x_eq, u_eq, Q, R) -> dict:
    """The infinite-horizon LQR about an equilibrium (x_eq, u_eq) in the minimal coordinates.

    Returns a dict: K (3x10, zero columns on u_h, du_h), K_minimal (3x8), S (8x8 cost-to-go),
    open_loop_eigenvalues and closed_loop_eigenvalues (8 each, of A_z and A_z - B_z K).
    """
    Qd, Rd = np.diag(_weights(Q, 8, "Q")), np.diag(_weights(R, 3, "R"))
    if np.any(np.diag(Rd) <= 0):
        raise PlanarDesignError(f"R: weights must be positive, got {R!r}")
    A, B = minimal_linearization(model, x_eq, u_eq)
    xdot = np.asarray(model.state_derivative(x_eq, u_eq), dtype=float)
    if np.max(np.abs(xdot)) > 1e-9:
        worst = float(np.max(np.abs(xdot)))
        raise PlanarDesignError(f"x_eq, u_eq: not an equilibrium (|x'| = {worst:.3g})")
    try:
        K, S = LinearQuadraticRegulator(A, B, Qd, Rd)
    except RuntimeError as err:
        raise PlanarDesignError(f"LQR about {list(x_eq)}: {err}") from err
    return {
        "K": full_gain(K),
        "K_minimal": K,
        "S": S,
        "open_loop_eigenvalues": np.linalg.eigvals(A),
        "closed_loop_eigenvalues": np.linalg.eigvals(A - B @ K),
    }


def _eigen_info(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in sorted(values, key=lambda v: (v.real, v.imag))]


def design_damping(
    scenario, *, Q: Sequence[float] = DAMPING_Q, R: Sequence[float] = DAMPING_R
) -> PlanarControllerDesign:
    """The damping LQR about rest (thesis 5.9.3, Eq 5.18-5.19 with a constant nominal).

    Rest: x_rest = (0, 0, 0, pi/2, 0, 0, 0, 0, 0, 0) (hand at home, the ellipse lying on its
    side, the end of its minor axis on the plate centre), u = 0. Designed in the minimal
    coordinates (see the module docstring); the rest state is a stable but undamped equilibrium
    (a lossless rocker: the open-loop eigenvalues of the object's mode are +-i w, w ~ 10 rad/s,
    and the hand's are zero) and the LQR damps it.

    Args:
        scenario: a station scenario (LoadScenario("planar_station")).
        Q: diagonal weights of the minimal coordinates (beta_sh, x_sh, z_sh, s_o, w_sh_y,
            v_sh_x, v_sh_z, ds_o) [per unit^2] (default DAMPING_Q).
        R: diagonal weights of (alpha_y, a_x, a_z) (default DAMPING_R).

    Returns:
        PlanarControllerDesign "damping": one knot at t = 0 (the rest state and its gain, also
        the final LQR); info holds the weights, the gain's norm and the eigenvalues.
    """
    start = time.perf_counter()
    model = station_model(scenario)
    x_rest, u_rest = np.array(REST_STATE), np.zeros(3)
    lqr = equilibrium_lqr(model, x_rest, u_rest, Q, R)
    K = lqr["K"]
    info = {
        "method": "infinite-horizon LQR in minimal coordinates (u_h, du_h dropped)",
        "Q": [float(v) for v in _weights(Q, 8, "Q")],
        "R": [float(v) for v in _weights(R, 3, "R")],
        "gain_norm": float(np.linalg.norm(K, 2)),
        "gain_max": float(np.max(np.abs(K))),
        "open_loop_eigenvalues": _eigen_info(lqr["open_loop_eigenvalues"]),
        "closed_loop_eigenvalues": _eigen_info(lqr["closed_loop_eigenvalues"]),
        "design_time_s": time.perf_counter() - start,
    }
    return PlanarControllerDesign(
        name="damping",
        t=[0.0],
        x_nominal=x_rest[None, :],
        u_nominal=u_rest[None, :],
        gains=K[None, :, :],
        x_final=x_rest,
        u_final=u_rest,
        gain_final=K,
        info=info,
    )
