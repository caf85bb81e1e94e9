"""Linearization of a plant about a nominal trajectory (thesis Eq 3.8-3.11).

With q~ = q - q_nom and Omega~ = Omega - Omega_nom, the first-order expansion of q' = F(q) Omega
about xi_nom(t) = (q_nom(t), Omega_nom(t)) is q~' = A~(t) q~ + B~(t) Omega~ with
A~ = d(F(q) Omega)/dq and B~ = F(q), evaluated along the nominal. Both come from forward-mode
automatic differentiation (AutoDiffXd) of the *same* model the plant integrates: either the
plant's ToAutoDiffXd() conversion (any plant with continuous state and one vector input, e.g.
KinematicRollingPlant or a DynamicRollingPlant) or RollingPair.first_order on AutoDiffXd.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.systems.framework import InputPort, OutputPort, PortDataType, System
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from rolling_drake.kinematics import RollingPair

# Every plant's output port carrying its full continuous state (the one port contract).
STATE_PORT_NAME = "state"


def plant_ports(
    plant: System, input_port_name: str | None = None, state_port_name: str | None = None
) -> tuple[InputPort, OutputPort | None]:
    """The plant's (command input, state output) ports.

    Args:
        plant: a System (e.g. KinematicRollingPlant, DynamicRollingPlant).
        input_port_name: the command input; None: the plant's only vector input port.
        state_port_name: the state output; None: the port named STATE_PORT_NAME if the plant
            has one.

    Returns:
        (input port, state output port or None when the plant has no `state` output and
        state_port_name is None).

    Raises:
        ValueError: no unique vector input (and no input_port_name), or no output named
            state_port_name.
    """
    if input_port_name is not None:
        input_port = plant.GetInputPort(input_port_name)
    else:
        vector_inputs = [
            plant.get_input_port(i)
            for i in range(plant.num_input_ports())
            if plant.get_input_port(i).get_data_type() == PortDataType.kVectorValued
        ]
        if len(vector_inputs) != 1:
            raise ValueError(
                f"{plant.get_name() or type(plant).__name__}: expected exactly one vector input "
                f"port (the command), found {len(vector_inputs)}; name it with input_port_name"
            )
        input_port = vector_inputs[0]
    name = STATE_PORT_NAME if state_port_name is None else state_port_name
    if plant.HasOutputPort(name):
        return input_port, plant.GetOutputPort(name)
    if state_port_name is not None:
        raise ValueError(f"plant has no output port named {state_port_name!r}")
    return input_port, None


def as_trajectory(x, times=None, name: str = "trajectory") -> Trajectory:
    """x as a Drake Trajectory: a Trajectory unchanged; samples (n, N) or (N, n) at `times` as a
    first-order hold; a constant vector (n,) as a constant over [min(times), max(times)].

    Args:
        x: a Trajectory, samples, or a constant vector.
        times: sample times [s] (needed unless x is a Trajectory).
        name: the argument's name in error messages.

    Raises:
        ValueError: samples without times.
    """
    if isinstance(x, Trajectory):
        return x
    values = np.asarray(x, dtype=float)
    if times is None:
        raise ValueError(f"{name}: sampled values need `times`")
    if values.ndim == 1:  # a constant
        values = np.repeat(values[:, None], 2, axis=1)
        times = [float(np.min(times)), float(np.max(times))]
    elif values.shape[1] != len(times):
        values = values.T  # accept (N, n) as well as (n, N)
    return PiecewisePolynomial.FirstOrderHold(np.asarray(times, dtype=float), values)


class TrajectoryLinearization:
    """A~(t), B~(t) of a model along a nominal (x_nom(t), u_nom(t)), evaluated on demand.

    Args:
        system_or_model: a plant (System with continuous state and one vector input; converted
            with ToAutoDiffXd()), or a RollingPair (its first_order on AutoDiffXd).
        x_nom: the nominal state, a Drake Trajectory (e.g. PiecewisePolynomial).
        u_nom: the nominal input, a Drake Trajectory.
        input_port_name: the plant's command input if it has several vector inputs.
    """

    def __init__(
        self,
        system_or_model,
        x_nom: Trajectory,
        u_nom: Trajectory,
        *,
        input_port_name: str | None = None,
    ):
        self.x_nom, self.u_nom = x_nom, u_nom
        self.num_states, self.num_inputs = x_nom.rows(), u_nom.rows()
        if isinstance(system_or_model, RollingPair):
            pair = system_or_model
            self._model = system_or_model
            self._f = lambda t, x, u: pair.first_order(x, u)
            return
        if not isinstance(system_or_model, System):
            raise TypeError(
                "linearize_along: system_or_model must be a Drake System or a RollingPair, got "
                f"{type(system_or_model).__name__}"
            )
        plant = system_or_model
        port, _ = plant_ports(plant, input_port_name)
        # Keep the AutoDiffXd plant (and the float plant it came from) alive with this object.
        self._model = plant
        self._ad_plant = plant.ToAutoDiffXd()
        self._ad_context = self._ad_plant.CreateDefaultContext()
        self._ad_port = self._ad_plant.get_input_port(port.get_index())
        if self._ad_context.num_continuous_states() != self.num_states:
            raise ValueError(
                f"x_nom has {self.num_states} rows but the plant has "
                f"{self._ad_context.num_continuous_states()} continuous states"
            )
        if self._ad_port.size() != self.num_inputs:
            raise ValueError(
                f"u_nom has {self.num_inputs} rows but the plant's input "
                f"{port.get_name()!r} has {self._ad_port.size()}"
            )

        def f(t, x, u):
            self._ad_context.SetTime(t)
            self._ad_context.SetContinuousState(x)
            self._ad_port.FixValue(self._ad_context, u)
            return self._ad_plant.EvalTimeDerivatives(self._ad_context).CopyToVector()

        self._f = f

    @property
    def start_time(self) -> float:
        return max(self.x_nom.start_time(), self.u_nom.start_time())

    @property
    def end_time(self) -> float:
        return min(self.x_nom.end_time(), self.u_nom.end_time())

    def nominal(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_nom(t), u_nom(t)) as float vectors."""
        return self.x_nom.value(t).ravel(), self.u_nom.value(t).ravel()

    def at_point(self, x, u, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) = (df/dx, df/du) at the state x and input u (float arrays)."""
        n = self.num_states
        xu = InitializeAutoDiff(np.concatenate([np.ravel(x), np.ravel(u)])).ravel()
        xdot = self._f(AutoDiffXd(float(t)), xu[:n], xu[n:])
        J = np.array([_gradient(e, xu.size) for e in xdot])
        return J[:, :n], J[:, n:]

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(A~(t), B~(t)) along the nominal."""
        x, u = self.nominal(t)
        return self.at_point(x, u, t)


def _gradient(e, size: int) -> np.ndarray:
    if isinstance(e, AutoDiffXd):
        d = e.derivatives()
        return d if d.size == size else np.zeros(size)  # a constant entry has no derivatives
    return np.zeros(size)


@dc.dataclass
class LinearizedTrajectory:
    """A~(t_k), B~(t_k) sampled at times t_k (Eq 3.11).

    Attributes:
        times: (N,) [s].
        A: (N, n, n).
        B: (N, n, m).
    """

    times: np.ndarray
    A: np.ndarray
    B: np.ndarray

    def A_trajectory(self) -> PiecewisePolynomial:
        """A~(t) as a (matrix-valued) first-order-hold PiecewisePolynomial through the samples."""
        return PiecewisePolynomial.FirstOrderHold(self.times, list(self.A))

    def B_trajectory(self) -> PiecewisePolynomial:
        """B~(t) as a (matrix-valued) first-order-hold PiecewisePolynomial through the samples."""
        return PiecewisePolynomial.FirstOrderHold(self.times, list(self.B))


def linearize_along(
    system_or_model,
    q_nom,
    omega_nom,
    times=None,
    *,
    input_port_name: str | None = None,
) -> LinearizedTrajectory:
    """A~(t) = d(F(q) Omega)/dq and B~(t) = F(q) along a nominal trajectory (Eq 3.8-3.11).

    Args:
        system_or_model: a plant with continuous state and one vector input (its ToAutoDiffXd()
            is differentiated) or a RollingPair (first_order on AutoDiffXd).
        q_nom: nominal state, a Drake Trajectory, or samples (n, N) / (N, n) at `times`.
        omega_nom: nominal input, a Drake Trajectory, samples at `times`, or a constant vector.
        times: sample times [s]; default: the breaks of q_nom (or 101 uniform samples if it has
            no breaks attribute).
        input_port_name: the plant's command input if it has several vector inputs.

    Returns:
        LinearizedTrajectory with A (N, n, n) and B (N, n, m); `.A_trajectory()` and
        `.B_trajectory()` give them as PiecewisePolynomials.
    """
    x_nom = as_trajectory(q_nom, times, "q_nom")
    u_nom = as_trajectory(omega_nom, times, "omega_nom")
    lin = TrajectoryLinearization(system_or_model, x_nom, u_nom, input_port_name=input_port_name)
    if times is None:
        if hasattr(x_nom, "get_segment_times"):
            times = np.asarray(x_nom.get_segment_times())
        else:
            times = np.linspace(lin.start_time, lin.end_time, 101)
    times = np.asarray(times, dtype=float)
    pairs = [lin(t) for t in times]
    return LinearizedTrajectory(
        times=times, A=np.array([p[0] for p in pairs]), B=np.array([p[1] for p in pairs])
    )
