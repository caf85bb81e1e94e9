"""Time-varying LQR about a nominal trajectory (thesis Ch. 3.7.4, Eq 3.14-3.15, Table 3.2).

The Riccati equation (Eq 3.14) is solved by Drake's FiniteHorizonLinearQuadraticRegulator with
options x0 = q_nom(t), u0 = Omega_nom(t), Qf = P1, which linearizes its system by AutoDiffXd along
the nominal. Two ways to give it the model (`TvlqrOptions.linearization`):

  * "plant": the plant itself (its ToAutoDiffXd()); exact, but every Riccati step re-enters the
    Python plant (seconds for T = 1).
  * "sampled" (default): a TrajectoryAffineSystem (C++) x' = A~(t) x + B~(t) u + f0(t) whose
    A~, B~ are the plant's AutoDiffXd linearization at `linearization_samples` uniform times,
    interpolated by cubic splines, and f0 = x_nom' - A~ x_nom - B~ u_nom keeps the nominal an
    exact solution. Same linearization, sampled once (tests check the gains agree with "plant").

The feedback law (Eq 3.15) Omega = Omega_nom(t) - K(t) eps(q, q_nom(t)), with eps the
coordinate error wrapped to [-pi, pi) in the periodic coordinates, runs as Drake C++ systems: a
TrajectoryAffineSystem with no state, input -eps, D(t) = K(t) and y0(t) = Omega_nom(t), then a
Saturation at the command limits (Table 3.1: |w_x|, |w_y| <= 30 rad/s). Drake's result also has
an affine term k0(t), which corrects for x_nom' != f(x_nom, u_nom); our nominals are solutions up
to their interpolation error, so |k0| is ~1e-6 of |u_nom| (tested) and is left out.
"""

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    FiniteHorizonLinearQuadraticRegulatorResult,
)
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import (
    MatrixGain,
    Multiplexer,
    Saturation,
    TrajectoryAffineSystem,
    TrajectorySource,
    WrapToSystem,
)
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.config.tvlqr import LINEARIZATIONS, TvlqrOptions  # noqa: F401 (re-exported)
from rolling_drake.control.linearization import TrajectoryLinearization, plant_ports
from rolling_drake.control.nominal import NominalTrajectory


def _diagonal(values, n: int) -> np.ndarray:
    # 1 value broadcasts to all n (TvlqrOptions.validate checked the lengths and signs).
    return np.diag(np.broadcast_to(np.asarray(values, dtype=float).ravel(), (n,)))


def _limits(options: TvlqrOptions, m: int) -> np.ndarray | None:
    if options.command_limits is None:
        return None
    return np.diag(_diagonal(options.command_limits, m)).copy()


def periodic_state_indices(plant: System) -> list[int]:
    """Indices of the plant's periodic state coordinates (a kinematic plant's pair.periodic)."""
    pair = getattr(plant, "pair", None)
    if pair is None or plant.CreateDefaultContext().num_continuous_states() != 5:
        return []
    return [i for i, periodic in enumerate(pair.periodic) if periodic]


def MakeLinearizedPlant(
    plant: System, nominal: NominalTrajectory, num_samples: int = 201
) -> TrajectoryAffineSystem:
    """The plant's linearization along the nominal as a C++ TrajectoryAffineSystem.

    x' = A~(t) x + B~(t) u + f0(t), y = x, with A~, B~ from AutoDiffXd at `num_samples` uniform
    times (cubic splines between them) and f0 = x_nom' - A~ x_nom - B~ u_nom.
    """
    lin = TrajectoryLinearization(plant, nominal.state, nominal.command)
    n, m = lin.num_states, lin.num_inputs
    times = np.linspace(lin.start_time, lin.end_time, max(int(num_samples), 4))
    xdot = nominal.state.MakeDerivative()
    A, B, f0 = [], [], []
    for t in times:
        x, u = lin.nominal(t)
        At, Bt = lin.at_point(x, u, t)
        A.append(At)
        B.append(Bt)
        f0.append((xdot.value(t).ravel() - At @ x - Bt @ u).reshape(n, 1))

    def spline(samples):
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, samples, False)

    return TrajectoryAffineSystem(
        spline(A),
        spline(B),
        spline(f0),
        PiecewisePolynomial(np.eye(n)),
        PiecewisePolynomial(np.zeros((n, m))),
        PiecewisePolynomial(np.zeros((n, 1))),
    )


def ComputeTvlqr(
    plant: System, nominal: NominalTrajectory, options: TvlqrOptions | None = None
) -> FiniteHorizonLinearQuadraticRegulatorResult:
    """K(t), S(t) of the TVLQR about the nominal (Eq 3.14) by FiniteHorizonLinearQuadraticRegulator.

    Args:
        plant: the plant (one vector input, continuous state, AutoDiffXd-convertible).
        nominal: x_nom(t), u_nom(t) on [t0, tf].
        options: weights and numerics (default: Table 3.2).

    Returns:
        Drake's result: K (m x n), S (n x n), k0, x0, u0 as trajectories on [t0, tf].
    """
    options = options or TvlqrOptions()
    n, m = nominal.num_states, nominal.num_inputs
    options.validate(n, m)
    input_port, _ = plant_ports(plant)
    fh = FiniteHorizonLinearQuadraticRegulatorOptions()
    fh.x0 = nominal.state
    fh.u0 = nominal.command
    fh.Qf = _diagonal(options.Qf, n)
    fh.use_square_root_method = options.use_square_root_method
    fh.simulator_config = SimulatorConfig(
        integration_scheme="runge_kutta5", accuracy=options.riccati_accuracy
    )
    if options.linearization == "plant":
        model = plant
        fh.input_port_index = input_port.get_index()
    else:
        model = MakeLinearizedPlant(plant, nominal, options.linearization_samples)
    return FiniteHorizonLinearQuadraticRegulator(
        model,
        model.CreateDefaultContext(),
        nominal.start_time,
        nominal.end_time,
        _diagonal(options.Q, n),
        _diagonal(options.R, m),
        fh,
    )


def MakeTvlqrController(
    plant: System,
    nominal: NominalTrajectory,
    options: TvlqrOptions | None = None,
    *,
    tvlqr: FiniteHorizonLinearQuadraticRegulatorResult | None = None,
    periodic_indices: list[int] | None = None,
) -> Diagram:
    """The TVLQR feedback law Omega = Omega_nom - K(t) eps(q, q_nom(t)) (Eq 3.15) as a Diagram.

    Subsystems (all Drake C++): `nominal_state` (TrajectorySource q_nom), `error_mux`
    (Multiplexer), `state_error` (MatrixGain [-I, I]: x_nom - x), `error_wrap` (WrapToSystem on
    the periodic coordinates, if any), `feedback` (TrajectoryAffineSystem without state,
    D = K(t), y0 = u_nom(t)), `saturation` (Saturation, if limits are set).

    Ports: input `state` (n, the plant's state), output `command` (m, the saturated command).
    The controller reads only its input and the time, so it serves a simulated plant and a
    hardware interface alike.

    Args:
        plant: the plant the gains are computed for (used only if `tvlqr` is None, and for its
            periodic coordinates).
        nominal: x_nom(t), u_nom(t).
        options: weights, limits and switches (default: Table 3.2 weights, |u| <= 30).
        tvlqr: precomputed ComputeTvlqr(plant, nominal, options) result.
        periodic_indices: the state coordinates to wrap (default: the plant's periodic ones).

    Returns:
        The Diagram, named "controller".
    """
    options = options or TvlqrOptions()
    n, m = nominal.num_states, nominal.num_inputs
    options.validate(n, m)
    if options.feedback:
        if tvlqr is None:
            tvlqr = ComputeTvlqr(plant, nominal, options)
        gain = tvlqr.K
    else:
        gain = PiecewisePolynomial(np.zeros((m, n)))
    if periodic_indices is None:
        periodic_indices = periodic_state_indices(plant) if options.wrap_angles else []

    builder = DiagramBuilder()
    x_nom = builder.AddNamedSystem("nominal_state", TrajectorySource(nominal.state))
    mux = builder.AddNamedSystem("error_mux", Multiplexer([n, n]))
    # The negated error x_nom - x, so that the gain is K(t) itself (Eq 3.15).
    error = builder.AddNamedSystem("state_error", MatrixGain(np.hstack([-np.eye(n), np.eye(n)])))
    builder.ExportInput(mux.get_input_port(0), "state")
    builder.Connect(x_nom.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), error.get_input_port())
    error_out = error.get_output_port()
    if periodic_indices:
        wrap = builder.AddNamedSystem("error_wrap", WrapToSystem(n))
        for i in periodic_indices:
            wrap.set_interval(i, -np.pi, np.pi)
        builder.Connect(error_out, wrap.get_input_port())
        error_out = wrap.get_output_port()
    # A stateless affine system: y = K(t) (x_nom - x) + u_nom(t) (A, B, f0, C are empty).
    feedback = builder.AddNamedSystem(
        "feedback",
        TrajectoryAffineSystem(
            PiecewisePolynomial(np.zeros((0, 0))),
            PiecewisePolynomial(np.zeros((0, n))),
            PiecewisePolynomial(np.zeros((0, 1))),
            PiecewisePolynomial(np.zeros((m, 0))),
            gain,
            nominal.command,
        ),
    )
    builder.Connect(error_out, feedback.get_input_port())
    command = feedback.get_output_port()
    limits = _limits(options, m)
    if limits is not None:
        saturation = builder.AddNamedSystem("saturation", Saturation(-limits, limits))
        builder.Connect(command, saturation.get_input_port())
        command = saturation.get_output_port()
    builder.ExportOutput(command, "command")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram
