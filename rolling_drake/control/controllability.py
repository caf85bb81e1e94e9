"""Controllability of the linearization about a trajectory (thesis Ch. 3.7.2-3.7.3, Eq 3.12).

The Gramian W_c(t1, t0) = int_{t0}^{t1} Phi(t1, tau) B~(tau) B~(tau)^T Phi(t1, tau)^T dtau is
computed without ever forming Phi(t1, tau) for each tau: differentiating Eq 3.12 in t1 gives the
Lyapunov differential equation

    d/dt W(t) = A~(t) W + W A~(t)^T + B~(t) B~(t)^T,   W(t0) = 0,

integrated jointly with the state-transition matrix, d/dt Phi(t, t0) = A~(t) Phi, Phi(t0, t0) = I,
by an error-controlled Runge-Kutta method (scipy's DOP853, 8th order) that evaluates A~, B~ by
automatic differentiation at every stage, so there is no interpolation of the linearization.

Rank tolerance (scale-aware). W is symmetric positive semidefinite; its rank is the number of
singular values sigma_i > tol * sigma_max, with tol = RANK_TOLERANCE_FACTOR * rtol (default
100 * 1e-10 = 1e-8), rtol being the integrator's relative accuracy. Justification: the integrator
bounds the error of every entry of (Phi, W) by about rtol times its size, i.e. by rtol * sigma_max
for W, so singular values below that are indistinguishable from zero. Measured on the exactly
degenerate cases of 3.7.3 (equal spheres, stationary, the Eq 3.13 equator roll) the spurious
singular values sit at 1e-2 * rtol * sigma_max and shrink with rtol (1.8e-10, 1.3e-12, 1.1e-14 for
rtol = 1e-8, 1e-10, 1e-12), while genuine ones do not move; the factor 100 puts the threshold a
factor 100 above the bound and ~1e4 above the observed noise. It is relative to sigma_max, so it
does not depend on the time unit or on the magnitude of the command; for states of mixed units
pass `state_scale` (characteristic magnitudes) to measure D^-1 W D^-1, D = diag(scale). The
generic ellipsoid trajectory in tests/test_control.py has sigma_min / sigma_max = 5e-3.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from scipy.integrate import solve_ivp

from rolling_drake.control.linearization import TrajectoryLinearization, as_trajectory

RANK_TOLERANCE_FACTOR = 100.0
GRAMIAN_RTOL = 1e-10
GRAMIAN_ATOL = 1e-13
RANK_TOLERANCE = RANK_TOLERANCE_FACTOR * GRAMIAN_RTOL


@dc.dataclass
class Gramian:
    """The controllability Gramian W_c(t1, t0) of an LTV system, with its metrics.

    Attributes:
        W: (n, n) the Gramian (symmetrized).
        transition: (n, n) Phi(t1, t0), the state-transition matrix over the interval.
        t0, t1: the interval [s].
        num_evaluations: number of (A~, B~) evaluations the integrator made.
        state_scale: (n,) characteristic state magnitudes used for the rank and metrics.
        rtol: the integrator's relative tolerance (sets the default rank tolerance).
    """

    W: np.ndarray
    transition: np.ndarray
    t0: float
    t1: float
    num_evaluations: int = 0
    state_scale: np.ndarray | None = None
    rtol: float = GRAMIAN_RTOL

    @property
    def rank_tolerance(self) -> float:
        """The default relative rank tolerance, RANK_TOLERANCE_FACTOR * rtol (module docstring)."""
        return max(RANK_TOLERANCE_FACTOR * self.rtol, 1e3 * np.finfo(float).eps)

    @property
    def scaled(self) -> np.ndarray:
        """D^-1 W D^-1 with D = diag(state_scale) (W itself if no scale was given)."""
        if self.state_scale is None:
            return self.W
        d = 1.0 / np.asarray(self.state_scale, dtype=float)
        return self.W * np.outer(d, d)

    @property
    def singular_values(self) -> np.ndarray:
        """Singular values of the (scaled) Gramian, largest first."""
        return np.linalg.svd(self.scaled, compute_uv=False)

    def rank(self, tolerance: float | None = None) -> int:
        """Number of singular values above tolerance * sigma_max (default: rank_tolerance)."""
        tol = self.rank_tolerance if tolerance is None else tolerance
        return _relative_rank(self.singular_values, tol)

    def is_controllable(self, tolerance: float | None = None) -> bool:
        return self.rank(tolerance) == self.W.shape[0]

    @property
    def min_eigenvalue(self) -> float:
        """lambda_min(W_c): the least controllable direction's energy (0 if uncontrollable)."""
        return float(np.linalg.eigvalsh(self.scaled)[0])

    @property
    def max_eigenvalue(self) -> float:
        return float(np.linalg.eigvalsh(self.scaled)[-1])

    @property
    def trace_inverse(self) -> float:
        """tr(W_c^-1) (the average control energy over unit-norm targets); inf if rank < n."""
        if not self.is_controllable():
            return float("inf")
        return float(np.sum(1.0 / np.linalg.eigvalsh(self.scaled)))

    @property
    def determinant(self) -> float:
        return float(np.linalg.det(self.scaled))

    @property
    def condition_number(self) -> float:
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")

    def metrics(self) -> dict:
        """The 3.7.3 metrics as plain floats (for result.json)."""
        return {
            "gramian_rank": self.rank(),
            "gramian_min_eigenvalue": self.min_eigenvalue,
            "gramian_trace_inverse": self.trace_inverse,
            "gramian_determinant": self.determinant,
            "gramian_singular_values": [float(s) for s in self.singular_values],
        }


def _relative_rank(singular_values: np.ndarray, tolerance: float) -> int:
    s = np.asarray(singular_values, dtype=float)
    if s.size == 0 or s[0] <= 0.0:
        return 0
    return int(np.sum(s > tolerance * s[0]))


def controllability_gramian(
    system_or_linearization,
    q_nom=None,
    omega_nom=None,
    *,
    t0: float | None = None,
    t1: float | None = None,
    rtol: float = GRAMIAN_RTOL,
    atol: float = GRAMIAN_ATOL,
    state_scale=None,
    input_port_name: str | None = None,
) -> Gramian:
    """W_c(t1, t0) of the linearization about (q_nom, omega_nom) (Eq 3.12).

    Args:
        system_or_linearization: a TrajectoryLinearization, or a plant / RollingPair to linearize
            about (q_nom, omega_nom) (see linearize_along).
        q_nom, omega_nom: the nominal (Drake Trajectories) when a plant or pair is given.
        t0, t1: the interval (default: the nominal's whole time span) [s].
        rtol, atol: the integrator's relative and absolute tolerances on (Phi, W).
        state_scale: characteristic state magnitudes for the rank and metrics (default: none).
        input_port_name: the plant's command input if it has several vector inputs.

    Returns:
        The Gramian with Phi(t1, t0) and the 3.7.3 metrics.
    """
    if isinstance(system_or_linearization, TrajectoryLinearization):
        lin = system_or_linearization
    else:
        lin = TrajectoryLinearization(
            system_or_linearization,
            as_trajectory(q_nom, None, "q_nom"),
            as_trajectory(omega_nom, None, "omega_nom"),
            input_port_name=input_port_name,
        )
    t0 = lin.start_time if t0 is None else float(t0)
    t1 = lin.end_time if t1 is None else float(t1)
    n = lin.num_states
    count = [0]

    def rhs(t, y):
        count[0] += 1
        A, B = lin(t)
        Phi = y[: n * n].reshape(n, n)
        W = y[n * n :].reshape(n, n)
        AW = A @ W
        return np.concatenate([(A @ Phi).ravel(), (AW + AW.T + B @ B.T).ravel()])

    y0 = np.concatenate([np.eye(n).ravel(), np.zeros(n * n)])
    if t1 > t0:
        sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"controllability_gramian: integration failed: {sol.message}")
        y1 = sol.y[:, -1]
    else:
        y1 = y0
    Phi = y1[: n * n].reshape(n, n)
    W = y1[n * n :].reshape(n, n)
    return Gramian(
        W=0.5 * (W + W.T),
        transition=Phi,
        t0=t0,
        t1=t1,
        num_evaluations=count[0],
        state_scale=None if state_scale is None else np.asarray(state_scale, dtype=float),
        rtol=rtol,
    )


def kalman_controllability_matrix(A, B) -> np.ndarray:
    """[B, A B, ..., A^(n-1) B] of a time-invariant pair (A, B) (Eq 3.13's test)."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    blocks, M = [], B
    for _ in range(A.shape[0]):
        blocks.append(M)
        M = A @ M
    return np.hstack(blocks)


def kalman_rank(A, B, tolerance: float = 1e-10) -> int:
    """Rank of the Kalman matrix: singular values above tolerance * sigma_max.

    The matrix is exact (no integration), so the tolerance only has to clear round-off, which
    grows with |A|^(n-1); 1e-10 leaves a wide margin for |A| ~ 1-10 and n = 5.
    """
    C = kalman_controllability_matrix(A, B)
    return _relative_rank(np.linalg.svd(C, compute_uv=False), tolerance)


def discrete_gramian_metrics(A, B, dt) -> Gramian:
    """A cheap Gramian of a discretized trajectory, e.g. a planner's knots (Beyond the thesis).

    With A_k, B_k the linearization at the knots t_k and steps dt_k, W is accumulated by the
    zero-order-hold recursion W_{k+1} = Phi_k W_k Phi_k^T + Phi_k B_k B_k^T Phi_k^T dt_k with
    Phi_k = expm(A_k dt_k) (second-order accurate in dt, no ODE solve): O(N n^3) work.

    Args:
        A: (N, n, n) linearization at the knots (e.g. linearize_along(...).A).
        B: (N, n, m).
        dt: (N,) step after each knot [s], or a scalar.

    Returns:
        A Gramian (metrics: min_eigenvalue, trace_inverse, determinant, rank).
    """
    from scipy.linalg import expm

    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    N, n = A.shape[0], A.shape[1]
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (N,))
    W, Phi = np.zeros((n, n)), np.eye(n)
    for k in range(N):
        Ek = expm(A[k] * dt[k])
        half = expm(A[k] * (0.5 * dt[k]))  # midpoint rule for the input's contribution
        HB = half @ B[k]
        W = Ek @ W @ Ek.T + HB @ HB.T * dt[k]
        Phi = Ek @ Phi
    # The recursion is exact to round-off for its own (discretized) system: the round-off floor.
    return Gramian(W=0.5 * (W + W.T), transition=Phi, t0=0.0, t1=float(np.sum(dt)), rtol=1e-12)


def piecewise_controllability_gramian(plant, nominal, **kwargs) -> Gramian:
    """W_c(T, 0) about a nominal whose command is piecewise polynomial (Eq 3.12), integrated
    interval by interval between the command's breakpoints and composed,
    W(t2, t0) = Phi(t2, t1) W(t1, t0) Phi(t2, t1)^T + W(t2, t1): one error-controlled
    integration across a planned command's ~100 kinks takes ~4x the evaluations.

    Args:
        plant: the plant (AutoDiffXd-convertible) or a TrajectoryLinearization.
        nominal: NominalTrajectory (state, command).
        kwargs: passed to controllability_gramian (rtol, atol, ...).
    """
    lin = (
        plant
        if isinstance(plant, TrajectoryLinearization)
        else TrajectoryLinearization(plant, nominal.state, nominal.command)
    )
    t0, t1 = lin.start_time, lin.end_time
    inner = [t for t in nominal.command.get_segment_times() if t0 < t < t1]
    breaks = [t0, *inner, t1]
    n = nominal.num_states
    W, Phi, evaluations = np.zeros((n, n)), np.eye(n), 0
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        g = controllability_gramian(lin, t0=a, t1=b, **kwargs)
        W = g.transition @ W @ g.transition.T + g.W
        Phi = g.transition @ Phi
        evaluations += g.num_evaluations
    return Gramian(W=0.5 * (W + W.T), transition=Phi, t0=t0, t1=t1, num_evaluations=evaluations)
