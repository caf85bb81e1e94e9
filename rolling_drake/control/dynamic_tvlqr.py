"""TVLQR stabilization of a dynamic rolling plan (thesis Ch. 5.8, Eq 5.17-5.19).

The plan's knots (s_k, u_k) become a first-order-hold nominal; the DynamicRollingPlant (on the
compiled model, in the plan's reduced view) is linearized by AutoDiffXd along it, and Drake's
FiniteHorizonLinearQuadraticRegulator gives K(t); the closed loop u = u_nom - K (s - s_nom)
runs in the same C++ controller sub-diagram as the kinematic case (MakeClosedLoopDiagram).

Controllability is reported on the tangent space of the rolling constraints: q' carries the
two (rolling) or three (pure rolling) constraint directions of Eq 5.32/5.33 that no control can
move, so the Gramian is projected onto the null space of the constraints' Jacobian at t_f.
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.control.controllability import piecewise_controllability_gramian
from rolling_drake.control.nominal import NominalTrajectory
from rolling_drake.control.tvlqr import ComputeTvlqr, MakeTvlqrController, TvlqrOptions
from rolling_drake.diagrams.closed_loop import MakeClosedLoopDiagram, simulate_closed_loop
from rolling_drake.systems import DynamicRollingPlant


@dc.dataclass
class DynamicStabilizationResult:
    """Open- and closed-loop runs of a stabilized dynamic plan, and the controllability report.

    Errors are Euclidean over the plan's states with wrapped angles: `*_deviation` from the
    nominal s_nom(t_f) (Fig 5.9), `*_goal_error` from the goal state (the thesis's s_error).
    """

    weights: dict
    gramian_rank: int
    tangent_space_dimension: int
    gramian_singular_values: list
    gramian_min_eigenvalue: float
    gramian_trace_inverse: float
    initial_error: float
    final_error_open_loop: float
    final_error_closed_loop: float
    final_goal_error_open_loop: float
    final_goal_error_closed_loop: float
    max_command_closed_loop: float
    tvlqr_time_s: float
    gramian_time_s: float
    termination_open_loop: str
    termination_closed_loop: str
    open_loop: object = dc.field(repr=False, default=None)
    closed_loop: object = dc.field(repr=False, default=None)

    def to_json_dict(self) -> dict:
        def num(x):
            return float(x) if math.isfinite(float(x)) else None

        out = {}
        for field in dc.fields(self):
            value = getattr(self, field.name)
            if field.name in ("open_loop", "closed_loop"):
                continue
            out[field.name] = num(value) if isinstance(value, float) else value
        return out


def default_dynamic_tvlqr_options(plan_options) -> TvlqrOptions:
    """TVLQR weights from the plan's Table 5.2 weights (the thesis prints none for 5.8.1):
    Q_LQR = P1 / 1000, Qf = P1, R_LQR = R, and the plan's control limits. The Riccati equation
    is integrated at accuracy 1e-4 without the square-root form: with these weights (gains up to
    ~1e4) the square-root form takes ~10x longer for the same gains."""
    P1 = np.asarray(plan_options.P1, dtype=float)
    return TvlqrOptions(
        Q=(P1 / 1000.0).tolist(),
        R=list(plan_options.R),
        Qf=P1.tolist(),
        command_limits=list(plan_options.control_limit),
        wrap_angles=True,
        riccati_accuracy=1e-4,
        use_square_root_method=False,
    )


def _tangent_basis(view, x: np.ndarray) -> np.ndarray:
    """An orthonormal basis (n, n - c) of the null space of the rolling constraints' Jacobian."""
    n = len(x)
    x_ad = [AutoDiffXd(float(x[i]), np.eye(n)[i]) for i in range(n)]
    residual = view.model.constraint_residuals(view.full_state(x_ad))
    C = np.array([np.asarray(e.derivatives()) for e in residual])
    _, sv, Vt = np.linalg.svd(C)
    rank = int(np.sum(sv > 1e-9 * max(1.0, sv.max(initial=0.0))))
    return Vt[rank:].T


def _object_size(view) -> float:
    """A characteristic length of the object: |f_o| at a sample point of its chart [m]."""
    surface = view.pair.object
    u = 0.5 * sum(max(min(x, 1.0), -1.0) for x in surface.u_range)
    v = 0.5 * sum(max(min(x, 1.0), -1.0) for x in surface.v_range)
    return float(np.linalg.norm(surface.position(u + 0.3, v + 0.2))) or 1.0


def _hand_is_planar(view) -> bool:
    return view.pair.hand.name == "Plane"


def stabilize_dynamic_plan(
    view,
    plan,
    options: TvlqrOptions | None = None,
    perturbation=None,
    accuracy: float = 1e-9,
) -> DynamicStabilizationResult:
    """Stabilizes a DynamicPlanResult with TVLQR and runs open and closed loop.

    Args:
        view: the plan's model view (e.g. BallOnPlateView) over the compiled or Python model.
        plan: DynamicPlanResult (t, s, u, s_goal, state_names).
        options: TvlqrOptions (default: default_dynamic_tvlqr_options is the caller's choice;
            here Table 3.2 defaults apply if None).
        perturbation: initial state error (n,) (default zero: the error comes from the coarse
            collocation, as in 5.8.1).
        accuracy: RK5 accuracy of the fine simulations.
    """
    options = options or TvlqrOptions()
    t, S, U = np.asarray(plan.t), np.asarray(plan.s), np.asarray(plan.u)
    nominal = NominalTrajectory(
        state=PiecewisePolynomial.FirstOrderHold(t, S.T),
        command=PiecewisePolynomial.FirstOrderHold(t, U.T),
    )
    angles = [i for i, name in enumerate(plan.state_names)
              if name in ("theta_sh", "beta_sh", "gamma_sh", "psi")]  # fmt: skip
    start = time.perf_counter()
    plant = DynamicRollingPlant(view)
    tvlqr = ComputeTvlqr(plant, nominal, options)
    tvlqr_time = time.perf_counter() - start
    start = time.perf_counter()
    gramian = piecewise_controllability_gramian(plant, nominal, rtol=1e-8)
    # Scale lengths on the hand (a plane's u_h, v_h [m]) and their rates by the object's size, so
    # the rank test compares like with like (radians against meters of ball circumference).
    scale = np.ones(S.shape[1])
    size = _object_size(view)
    for i, name in enumerate(plan.state_names):
        if name in ("u_h", "v_h", "du_h", "dv_h") and _hand_is_planar(view):
            scale[i] = size
    Sinv = np.diag(1.0 / scale)
    T = _tangent_basis(view, S[-1])
    T = np.linalg.qr(Sinv @ T)[0]
    W_t = T.T @ (Sinv @ gramian.W @ Sinv) @ T
    sv = np.linalg.svd(W_t, compute_uv=False)
    rank = int(np.sum(sv > gramian.rank_tolerance * sv.max()))
    singular_values = (sv / sv.max()).tolist()
    eig = np.linalg.eigvalsh(0.5 * (W_t + W_t.T))
    gramian_time = time.perf_counter() - start
    x0 = S[0] + (np.zeros(S.shape[1]) if perturbation is None else np.asarray(perturbation))
    from pydrake.systems.analysis import SimulatorConfig

    config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy)
    logs = {}
    for feedback in (False, True):
        run_options = dc.replace(options, feedback=feedback)
        controller = MakeTvlqrController(
            plant, nominal, run_options, tvlqr=tvlqr, periodic_indices=angles
        )
        diagram = MakeClosedLoopDiagram(
            DynamicRollingPlant(view), nominal, run_options, controller=controller
        )
        logs[feedback] = simulate_closed_loop(diagram, x0, t[-1] - t[0], simulator_config=config)
    goal = np.asarray(plan.s_goal, dtype=float)

    def wrapped_norm(d):
        d = np.array(d, dtype=float)
        d[angles] = (d[angles] + np.pi) % (2 * np.pi) - np.pi
        return float(np.linalg.norm(d))

    return DynamicStabilizationResult(
        weights={
            "Q": list(options.Q),
            "R": list(options.R),
            "Qf": list(options.Qf),
            "command_limits": options.command_limits,
        },  # fmt: skip
        gramian_rank=rank,
        tangent_space_dimension=int(T.shape[1]),
        gramian_singular_values=singular_values,
        gramian_min_eigenvalue=float(eig.min()),
        gramian_trace_inverse=float(np.sum(1.0 / eig)) if eig.min() > 0 else math.inf,
        initial_error=wrapped_norm(x0 - S[0]),
        final_error_open_loop=wrapped_norm(logs[False].state[-1] - S[-1]),
        final_error_closed_loop=wrapped_norm(logs[True].state[-1] - S[-1]),
        final_goal_error_open_loop=wrapped_norm(logs[False].state[-1] - goal),
        final_goal_error_closed_loop=wrapped_norm(logs[True].state[-1] - goal),
        max_command_closed_loop=float(np.max(np.abs(logs[True].command))),
        tvlqr_time_s=tvlqr_time,
        gramian_time_s=gramian_time,
        termination_open_loop=logs[False].termination,
        termination_closed_loop=logs[True].termination,
        open_loop=logs[False],
        closed_loop=logs[True],
    )


def stabilize_dynamic(scenario, plan, output_dir) -> dict:
    """Stabilizes a dynamic scenario's plan (TVLQR, Ch. 5.8) and writes the report.

    Weights: the scenario's `stabilize` block if given, else default_dynamic_tvlqr_options of
    its `dynamic_planner` (stated in result.json). Writes output_dir/result.json (the RD-4
    fields: gramian_rank (on the rolling constraints' tangent space, with its dimension),
    gramian_min_eigenvalue, gramian_trace_inverse, initial_error, final_error_open_loop,
    final_error_closed_loop (deviations from the nominal), the goal distances beside them),
    trajectory.npz (t, open- and closed-loop states and errors) and stabilization.png (Fig 5.9).

    Returns:
        The result.json contents as a dict (with `success`).
    """
    import json
    from pathlib import Path

    from rolling_drake.compiled import fast_dynamics
    from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions, planning_model
    from rolling_drake.visualization import SaveStabilizationFigure

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    planner = scenario.dynamic_planner or DynamicPlannerOptions()
    if not len(plan.t):
        summary = {"success": False, "status": "plan_failed", "message": plan.message}
        (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary
    model = scenario.make_dynamics()
    model = getattr(model, "model", model)
    view = planning_model(fast_dynamics(model), planner)
    options = getattr(scenario, "stabilize", None) or default_dynamic_tvlqr_options(planner)
    perturbation = getattr(scenario, "perturbation", None)
    if perturbation is not None and len(perturbation) != len(plan.s[0]):
        perturbation = None  # a kinematic-length perturbation does not apply here
    result = stabilize_dynamic_plan(view, plan, options, perturbation=perturbation)
    summary = {"success": True, "status": "stabilized", **result.to_json_dict(),
               "plan_status": plan.status, "plan_final_error": float(plan.final_error)}  # fmt: skip
    np.savez(
        out / "trajectory.npz",
        t_open=result.open_loop.t, s_open=result.open_loop.state,
        t_closed=result.closed_loop.t, s_closed=result.closed_loop.state,
        error_open=result.open_loop.error, error_closed=result.closed_loop.error,
        state_names=np.array(plan.state_names),
    )  # fmt: skip
    figure = SaveStabilizationFigure(
        out / "stabilization.png",
        (result.open_loop.t, result.open_loop.error),
        (result.closed_loop.t, result.closed_loop.error),
        labels=list(plan.state_names),
        title=f"{scenario.name}: TVLQR about the plan (Fig 5.9)",
    )
    summary["artifacts"] = ["result.json", "trajectory.npz", Path(figure).name]
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"stabilize {scenario.name}: deviation from the nominal at t_f: open loop "
        f"{result.final_error_open_loop:.3g}, closed loop {result.final_error_closed_loop:.3g} "
        f"(Gramian rank {result.gramian_rank} of {result.tangent_space_dimension}); "
        f"wrote {out}",
        flush=True,
    )
    return summary
