"""PlanarHybridStationPlant: the 3R arm and the object on its plate through rolling, sliding,
flight and impacts (RD-7), the arm coupled exactly in every mode.

The station's counterpart of PlanarHybridPlant (rolling_drake.hybrid.planar's modes on an
acceleration-controlled hand): here the hand is the arm's plate, driven by joint torques, and the
object's contact forces and impulses act back on the arm. Frames and signs are
PlanarStationPlant's (the table frame T, the rolling model's {s} and {h}; planar_arm's docstring).

State (continuous, 16): the arm's q (3) [rad], v (3) [rad/s] (integrated in every mode); the free
body (x_o, z_o, theta_o [m, m, rad] and their rates in {s}: the centre of mass's position and
velocity, which differ from {o}'s by the truth's com_offset; integrated in flight, held in contact);
the contact (s_o, u_h, ds_o, du_h; integrated in contact, held in flight). Every reset refreshes
the held part. The mode (its index in transition_map.names) is discrete state, the mode history
(StationModeRecord) abstract state.

Modes (the names of rolling_drake.hybrid.planar; witnesses > 0 inside the domain):
  rolling: PlanarStationPlant's exact coupled equations (its compiled fast path when there is
      one). Guards friction_cone_exceeded (mu_s^2 f_z^2 - f_x^2) -> sliding against the required
      friction; contact_lost (f_z) -> flight; off_plate_edge (W/2 - |u_h|) -> edge.
  sliding_forward / sliding_backward: Coulomb sliding (PlanarHybridModel's sliding equations),
      coupled to the arm as rolling is: the object's accelerations and contact wrench are affine
      in the hand's acceleration u, (dds_o, ddu_h) = f0 + B u and w_c = w0 + W u (four
      evaluations), so the arm's equation stays the one 3x3 solve
          (M - J^T K W P J) vdot = tau - b + J^T K (w0 + W (P Jdot_v + c + du))
      (PlanarStationPlant's docstring: P, c, K from conversion_maps, du the disturbance's input
      shift). Unlike rolling's, the matrix is not symmetric (friction is not the dual of a
      velocity). Guards slip_stopped -> rolling if the rolling wrench fits the mu_s cone (reset
      du_h = g ds_o), else the other sliding mode; contact_lost; off_plate_edge.
  flight: the arm alone, M vdot + b = tau; the object a free body under gravity (plus the
      disturbance). Guard touchdown (PlanarHybridModel.touchdown_witness, the plate's edges
      included) -> impact.
  impact (instantaneous): one impulse P at the touch-down point acts on the object and, as -P,
      on the plate; the plate's point there moves with the arm's inverse effective mass
      Gamma_T = J M^-1 J^T (in T, mapped to {h}: Gamma_h = Q^T Gamma_T Q, Q = diag(-1, R_TH)),
      PlanarHybridModel.impact(x, hand_mobility=Gamma_h); the joint velocities jump by
      M^-1 J^T Q w_P (w_P the impulse on the plate about H in {h}), so the hand's velocity jumps
      too. Plastic by default (the relative contact velocity zeroed if the no-slip impulse is in
      the mu_s cone, else the sliding impulse on the mu_k cone's edge), Poisson's restitution by
      Routh's method, the capture rule (capture_speed). Then, in order: edge_contact -> edge;
      bounce -> flight; stick -> rolling; slip_forward / slip_backward -> sliding; released ->
      flight.
  edge (terminal): the contact reached the plate's edge (rolling on the corner is not modelled).
  joint_velocity_limit (terminal, from every continuous mode): a joint reached its velocity
      limit (witness v_limit_i - |v_i|), as PlanarStationPlant's named stop.
A terminal mode ends the simulation (ReachedTermination naming it).

Witnesses and input jumps. One witness function per guard name of the current mode
(kPositiveThenNonPositive; guard_margins lists their values) isolates crossings within a step. A
sampled controller's torque that jumps between steps can put a witness below zero with no crossing
to isolate, so a per-step unrestricted update at the start of each step takes the guard with the
least witness if it is <= 0 (at most one step late).

Scalar type: float only (a plain LeafSystem, for simulation). Python path: rolling goes through
PlanarStationPlant.solve (compiled C when a compiler is available), sliding and flight evaluate the
object's Python model and the arm's terms (PlanarStationPlant.kinematics: closed-form compiled or
MultibodyPlant) per evaluation. A compiled fast path for sliding and flight would trace
_coupled_solve and the flight equations the way rolling_drake.compiled.station traces rolling's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from rolling_drake.dynamics.guards import (
    CONTACT_LOST,
    FRICTION_CONE_EXCEEDED,
    contact_loss_witness,
    friction_cone_witness,
)
from rolling_drake.dynamics.planar_arm import saturate
from rolling_drake.dynamics.station_truth import PlanarStationTruth
from rolling_drake.errors import ArmInputError
from rolling_drake.hybrid.framework import Guard, HybridError, Mode, TransitionMap, impact_mode
from rolling_drake.hybrid.planar import (
    EDGE,
    FLIGHT,
    IMPACT,
    OFF_PLATE_EDGE,
    ROLLING,
    SLIDE_DIRECTION,
    SLIDING_BACKWARD,
    SLIDING_FORWARD,
    SLIP_STOPPED,
    TOUCHDOWN,
    PainleveError,
    PlanarHybridModel,
)
from rolling_drake.systems.planar_station_plant import (
    JOINT_VELOCITY_LIMIT,
    PlanarStationPlant,
    conversion_maps,
)

STATE_SIZE = 16
ARM = slice(0, 6)
BODY = slice(6, 12)
CONTACT = slice(12, 16)
CONTACT_MODES = (ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD)


class StationModeRecord(NamedTuple):
    """One entry of the mode history: the mode entered, the time [s], the guard taken (empty for
    the initial mode), the plant state (16) just after the reset and just before it (the same
    for the initial entry), and the impact's impulse (P_t, P_n) [N s] on the object (an entry
    through the impact; () otherwise)."""

    mode: str
    time: float
    guard: str
    state: tuple
    state_before: tuple
    impulse: tuple = ()


class ModeHistory(tuple):
    """The mode history: an immutable tuple of StationModeRecord. Drake copies the abstract state
    before every unrestricted update (here every step: the per-step guard check), which for a
    Python value is a deepcopy; an immutable history is its own copy, so the copy is O(1)
    instead of walking every record."""

    __slots__ = ()

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


class HybridSolution(NamedTuple):
    """One evaluation of a mode's equations: xdot (16); contact_wrench (tau_y, f_x, f_z) of the
    hand on the object in {h} (zero in flight); the applied (saturated) torque and the
    saturation flags (3 each); the hand's body acceleration u (3) in {h}."""

    xdot: np.ndarray
    contact_wrench: np.ndarray
    torque: np.ndarray
    saturation: np.ndarray
    hand_acceleration: np.ndarray


def hand_mobility(terms) -> tuple[np.ndarray, np.ndarray]:
    """The hand's inverse effective mass in {h}'s body coordinates.

    Args:
        terms: planar_arm.ArmTerms at the arm's state (M, J, pose).
    Returns:
        (Gamma_h, Q): Q = diag(-1, R_TH) takes a planar wrench in {h} (torque about H, f_x, f_z)
        to T's (tau_z, f_x, f_y) (table_wrench_from_body) and Q^T takes T's hand velocity
        (phidot, xdot, ydot) to the body twist (w_y, v_x, v_z) in {h}; Gamma_h = Q^T J M^-1 J^T Q
        maps an impulse wrench on the plate in {h} to the jump of the hand's body twist.
    """
    co, si = math.cos(float(terms.pose[0])), math.sin(float(terms.pose[0]))
    Q = np.array([[-1.0, 0.0, 0.0], [0.0, co, -si], [0.0, si, co]])
    JQ = terms.J.T @ Q
    return JQ.T @ np.linalg.solve(terms.M, JQ), Q


class PlanarHybridStationPlant(LeafSystem):
    """The arm and the object on its plate through contact transitions (module docstring).

    Args:
        truth: the simulated truth (station_truth(scenario)), any com_offset (the free body's
            position is the centre of mass's; object_pose_T is {o}'s, as PlanarStationPlant's).
        mu_k: the kinetic friction coefficient (default truth.mu_s).
        restitution: Poisson's coefficient of restitution in [0, 1] (default 0: plastic).
        capture_speed: the Zeno rule: an impact whose normal separation speed would be at most
            this becomes contact [m/s].
        initial_mode: the default context's mode: rolling, sliding_forward, sliding_backward or
            flight.
        fast_path: PlanarStationPlant's compiled rolling equations and arm terms when a C
            compiler is available (False: the Python path throughout).
        max_transitions_per_event: a chain of transitions longer than this in one update is an
            error (an instantaneous loop).

    State: continuous (16): q (3), v (3), the free body (6), the contact (4) (module
    docstring); discrete (1): the mode's index in transition_map.names; abstract: the mode
    history (a tuple of StationModeRecord).

    Input ports:
        torque: joint torques (3) [N m], clipped to +-the arm's torque limits.
        disturbance_wrench: applied to the object (3): torque about its centre of mass about
            y_s [N m], force along x_s and z_s [N]; optional, zero when unconnected.
    Output ports (PlanarStationPlant's, plus the last four):
        arm_state: (q, v) (6) [rad, rad/s].
        object_state: the planar state (10) in {s}: the hand from the arm's kinematics, then
            (s_o, u_h, ..., ds_o, du_h) from the contact part (held in flight: the last contact).
        contact_wrench: (tau_y [N m], f_x, f_z [N]) of the hand on the object in {h}, torque
            about the contact point (3); zero in flight.
        torque_applied: the saturated torque (3) [N m].
        saturation: 1.0 for each joint whose torque was clipped, else 0.0 (3).
        object_pose_T: (x_T, y_T [m], theta_T [rad]) of the object frame {o} in T (its centre,
            as PlanarStationPlant's and the camera's), in every mode (3).
        object_body_state: (x, z, theta, x', z', theta') of the free body in {s}: the centre of
            mass's position and velocity (6), every mode.
        state: the continuous state (16).
        mode: the mode's index in transition_map.names (1).
        mode_history: the tuple of StationModeRecord (abstract).

    Raises:
        OptionsError: a bad truth field (named). HybridError: a bad mu_k, restitution,
            capture_speed or initial_mode (named). ArmInputError (at evaluation): a non-finite
            input.
    """

    def __init__(
        self,
        truth: PlanarStationTruth,
        *,
        mu_k: float | None = None,
        restitution: float = 0.0,
        capture_speed: float = 0.05,
        initial_mode: str = ROLLING,
        fast_path: bool = True,
        max_transitions_per_event: int = 8,
    ):
        super().__init__()
        self.truth = truth
        self.station = PlanarStationPlant(truth, detect_events=False, fast_path=fast_path)
        self.arm = self.station.arm
        self.model = PlanarHybridModel(
            self.station.object_model,
            mu_k=mu_k,
            restitution=restitution,
            capture_speed=capture_speed,
            plate_width=float(truth.arm.plate_width),
        )
        self.transition_map = self._build_map()
        if initial_mode not in self.transition_map.initial:
            raise HybridError(
                f"PlanarHybridStationPlant: initial_mode must be one of "
                f"{self.transition_map.initial}, got {initial_mode!r}"
            )
        self.mode_names = self.transition_map.names
        self._limits = self.arm.torque_limits
        self._vlimits = [float(v) for v in self.arm.velocity_limits]
        self._home = self.arm.home_hand_position
        self._arm_context = self.arm.plant.CreateDefaultContext()
        self._zero3 = np.zeros(3)
        self._inputs = [np.zeros(3), *np.eye(3)]
        self._memo = (None, None)
        self._max_chain = int(max_transitions_per_event)
        self._torque = self.DeclareVectorInputPort("torque", 3)
        self._disturbance = self.DeclareVectorInputPort("disturbance_wrench", 3)
        self.DeclareContinuousState(STATE_SIZE)
        self._mode_index = self.DeclareDiscreteState(
            np.array([float(self.transition_map.index(initial_mode))])
        )
        self._history = self.DeclareAbstractState(AbstractValue.Make(ModeHistory()))
        state = {self.all_state_ticket()}
        for name, size, calc in (
            ("arm_state", 6, lambda c, o: o.SetFromVector(self._state(c)[ARM])),
            ("object_state", 10, self._calc_object_state),
        ):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort(
            "contact_wrench", 3, lambda c, o: o.SetFromVector(self._solve(c).contact_wrench)
        )
        self.DeclareVectorOutputPort(
            "torque_applied", 3, lambda c, o: o.SetFromVector(self._solve(c).torque)
        )
        self.DeclareVectorOutputPort(
            "saturation", 3, lambda c, o: o.SetFromVector(self._solve(c).saturation)
        )
        for name, size, calc in (
            ("object_pose_T", 3, self._calc_pose_T),
            ("object_body_state", 6, self._calc_body_state),
            ("state", STATE_SIZE, lambda c, o: o.SetFromVector(self._state(c))),
        ):
            self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort(
            "mode",
            BasicVector(1),
            lambda c, o: o.SetAtIndex(0, float(self.transition_map.index(self.mode(c)))),
            prerequisites_of_calc=state,
        )
        self.DeclareAbstractOutputPort(
            "mode_history",
            lambda: AbstractValue.Make(ModeHistory()),
            lambda c, o: o.set_value(self.mode_history(c)),
            prerequisites_of_calc=state,
        )
        # One witness function per guard name of each continuous mode (a single one, the least
        # of them, would miss crossings whenever another guard's witness starts at zero, as the
        # slip does on entering sliding).
        self._guard_witnesses = {
            mode.name: [
                (name, next(g.witness for g in mode.guards if g.name == name))
                for name in dict.fromkeys(g.name for g in mode.guards)
            ]
            for mode in self.transition_map.modes.values()
            if mode.dynamics is not None
        }
        self._witnesses = {
            mode: [
                self.MakeWitnessFunction(
                    f"{mode}:{name}",
                    WitnessFunctionDirection.kPositiveThenNonPositive,
                    self._witness_calc(witness),
                    UnrestrictedUpdateEvent(system_callback=self._transition_callback(mode, name)),
                )
                for name, witness in guards
            ]
            for mode, guards in self._guard_witnesses.items()
        }
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize_history)
        self.DeclarePerStepUnrestrictedUpdateEvent(self._check_guards)

    def __repr__(self) -> str:
        return f"PlanarHybridStationPlant({self.model})"

    # ---- states -------------------------------------------------------------------------------
    @staticmethod
    def station_state(x) -> np.ndarray:
        """PlanarStationPlant's 10-state (q, v, s_o, u_h, ds_o, du_h) of a plant state."""
        x = np.asarray(x, dtype=float)
        return np.concatenate([x[ARM], x[CONTACT]])

    def model_state(self, x) -> np.ndarray:
        """The PlanarHybridModel state (16) of a plant state: the hand's pose and body twist in
        {s} from the arm's kinematics, then the free body and the contact parts."""
        x = np.asarray(x, dtype=float)
        xo = self.station.kinematics(self.station_state(x)).object_state
        return np.concatenate([xo[0:3], xo[5:8], x[BODY], x[CONTACT]])

    def _with_model_state(self, x, xm) -> np.ndarray:
        """x with its free body and contact parts from the model state xm (the arm's kept)."""
        x = np.array(x, dtype=float)
        x[6:16] = np.asarray(xm, dtype=float)[6:16]
        return x

    def check_state(self, x) -> np.ndarray:
        """x as 16 finite floats (HybridError naming it otherwise)."""
        try:
            x = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError) as err:
            raise HybridError(f"station state must be 16 numbers, got {x!r}") from err
        if x.size != STATE_SIZE or not np.all(np.isfinite(x)):
            raise HybridError(f"station state must be 16 finite numbers, got {x.tolist()}")
        return x

    def contact_state(self, s_o: float, u_h: float, q=None, v=None, ds_o: float = 0.0):
        """The plant state (16) in contact: PlanarStationPlant.consistent_state (rolling, du_h =
        g ds_o; arm default home at rest), the free body filled in."""
        x10 = self.station.consistent_state(s_o, u_h, q=q, v=v, ds_o=ds_o)
        x = np.concatenate([x10[:6], np.zeros(6), x10[6:]])
        return self._with_model_state(x, self.model.free_body_from_contact(self.model_state(x)))

    def flight_state(self, body, q=None, v=None) -> np.ndarray:
        """The plant state (16) in flight: the arm at (q, v) (default home at rest) and the
        free body's (x, z, theta, x', z', theta') in {s} (the centre of mass's position and
        velocity: model.free_body_from_object_pose converts {o}'s); the contact part zero."""
        q = self.arm.home_positions if q is None else np.asarray(q, dtype=float)
        v = np.zeros(3) if v is None else np.asarray(v, dtype=float)
        body = np.asarray(body, dtype=float)
        if q.shape != (3,) or v.shape != (3,) or body.shape != (6,):
            raise HybridError("flight_state: expected q (3), v (3) and body (6)")
        return self.check_state(np.concatenate([q, v, body, np.zeros(4)]))

    def mode(self, context) -> str:
        """The current mode's name."""
        index = int(round(context.get_discrete_state(self._mode_index).GetAtIndex(0)))
        return self.mode_names[index]

    def set_state(self, context, mode: str, x) -> None:
        """Set the mode and the state (16; contact_state / flight_state build one); the history
        restarts with this entry at the context's time."""
        if mode not in self.transition_map.initial:
            raise HybridError(
                f"PlanarHybridStationPlant: mode must be one of {self.transition_map.initial}, "
                f"got {mode!r}"
            )
        x = self.check_state(x)
        context.SetContinuousState(x)
        context.SetDiscreteState(
            self._mode_index, np.array([float(self.transition_map.index(mode))])
        )
        record = StationModeRecord(mode, float(context.get_time()), "", tuple(x), tuple(x))
        context.SetAbstractState(self._history, ModeHistory((record,)))

    def mode_history(self, context) -> tuple:
        """The ModeHistory (a tuple of StationModeRecord) since the initial state."""
        return context.get_abstract_state(self._history).get_value()

    # ---- the equations ------------------------------------------------------------------------
    def solve(self, mode: str, x, torque, disturbance=None) -> HybridSolution:
        """The mode's equations at state x (16) for the commanded torque (3) [N m] and the
        disturbance wrench (3) on the object (module docstring)."""
        x = np.asarray(x, dtype=float)
        torque = np.asarray(torque, dtype=float)
        disturbance = self._zero3 if disturbance is None else np.asarray(disturbance, float)
        key = mode.encode() + x.tobytes() + torque.tobytes() + disturbance.tobytes()
        if key == self._memo[0]:
            return self._memo[1]
        if not all(map(math.isfinite, torque.tolist())):
            raise ArmInputError(f"torque: non-finite input {list(torque)}")
        if not all(map(math.isfinite, disturbance.tolist())):
            raise ArmInputError(f"disturbance_wrench: non-finite input {list(disturbance)}")
        if mode == ROLLING:
            sol = self.station.solve(self.station_state(x), torque, disturbance)
            xdot = np.concatenate([sol.xdot[:6], np.zeros(6), sol.xdot[6:]])
            result = HybridSolution(
                xdot, sol.contact_wrench, sol.torque, sol.saturation, sol.hand_acceleration
            )
        elif mode in SLIDE_DIRECTION:
            result = self._sliding_solve(mode, x, torque, disturbance)
        elif mode == FLIGHT:
            result = self._flight_solve(x, torque, disturbance)
        else:
            tau, flags = saturate(torque, self._limits)
            result = HybridSolution(np.zeros(STATE_SIZE), np.zeros(3), tau, flags, np.zeros(3))
        self._memo = (key, result)
        return result

    def coupled_solve(self, x, torque, disturbance, object_terms) -> HybridSolution:
        """The arm and a contact mode's object solved together (PlanarStationPlant's equation
        with the mode's affine terms).

        Args:
            x: the plant state (16). torque, disturbance: the inputs (3 each).
            object_terms: (xo, u) -> (x' (10), wrench (3)) of the object's planar model in the
                mode, affine in the hand acceleration u.
        """
        x10 = self.station_state(x)
        kin = self.station.kinematics(x10)
        terms, twist, xo = kin.terms, kin.twist, kin.object_state
        values = []
        for u in self._inputs:
            d, w = object_terms(xo, u)
            values.append([d[8], d[9], *w])
        values = np.array(values, dtype=float).T  # (5, 4)
        f0, w0 = values[:2, 0], values[2:, 0]
        B = values[:2, 1:] - f0[:, None]
        W = values[2:, 1:] - w0[:, None]
        P, c, K = conversion_maps(terms.pose[0], twist, xo[4])
        du = self.station.disturbance_input(xo, disturbance) if disturbance.any() else self._zero3
        tau, flags = saturate(torque, self._limits)
        J = terms.J
        KW = K @ W
        lhs = terms.M - J.T @ (KW @ P) @ J
        rhs = tau - terms.bias + J.T @ (K @ w0 + KW @ (P @ terms.Jdot_v + c + du))
        vdot = np.linalg.solve(lhs, rhs)
        u = P @ (J @ vdot + terms.Jdot_v) + c
        obj_acc = f0 + B @ (u + du)
        wrench = w0 + W @ (u + du)
        xdot = np.concatenate([x[3:6], vdot, np.zeros(6), x[14:16], obj_acc])
        return HybridSolution(xdot, wrench, tau, flags, u)

    def _sliding_solve(self, mode, x, torque, disturbance):
        direction = SLIDE_DIRECTION[mode]

        def terms(xo, u):
            return self.model.sliding_derivative_and_wrench(xo, u, direction)

        return self.coupled_solve(x, torque, disturbance, terms)

    def _flight_solve(self, x, torque, disturbance):
        kin = self.station.kinematics(self.station_state(x))
        terms = kin.terms
        tau, flags = saturate(torque, self._limits)
        vdot = np.linalg.solve(terms.M, tau - terms.bias)
        P, c, _ = conversion_maps(terms.pose[0], kin.twist, 0.0)
        u = P @ (terms.J @ vdot + terms.Jdot_v) + c
        tau_d, fx, fz = disturbance.tolist()
        model = self.model
        gx, gz = model.gravity.tolist()
        body_acc = [gx + fx / model.mass, gz + fz / model.mass, tau_d / model.inertia]
        xdot = np.concatenate([x[3:6], vdot, x[9:12], body_acc, np.zeros(4)])
        return HybridSolution(xdot, np.zeros(3), tau, flags, u)

    def holding_torque(self, x) -> np.ndarray:
        """PlanarStationPlant.holding_torque at the contact part of x (16): the torque [N m]
        that holds arm and object at rest (rolling)."""
        return self.station.holding_torque(self.station_state(x))

    # ---- the impact ---------------------------------------------------------------------------
    def impact(self, x):
        """The arm-coupled impact at the touch-down (module docstring).

        Returns:
            (x after (16), the model's Impulse, the joint velocity jump dv (3) [rad/s]).
        """
        x = np.asarray(x, dtype=float)
        terms = self.station.kinematics(self.station_state(x)).terms
        mobility, Q = hand_mobility(terms)
        result = self.model.impact(self.model_state(x), hand_mobility=mobility)
        dv = np.linalg.solve(terms.M, terms.J.T @ (Q @ result.plate_impulse))
        after = self._with_model_state(x, result.x)
        after[3:6] = x[3:6] + dv
        return after, result, dv

    # ---- energy -------------------------------------------------------------------------------
    def energy(self, mode: str, x) -> float:
        """Kinetic plus gravitational potential energy of arm and object [J]."""
        x = np.asarray(x, dtype=float)
        plant, context = self.arm.plant, self._arm_context
        plant.SetPositionsAndVelocities(context, x[ARM])
        arm = plant.CalcKineticEnergy(context) + plant.CalcPotentialEnergy(context)
        return float(arm + self.model.energy(mode, self.model_state(x)))

    def object_body_state(self, mode: str, x) -> np.ndarray:
        """(x, z, theta, x', z', theta') of the free body (the centre of mass) in {s}."""
        return self.model.object_state(mode, self.model_state(x))

    def object_pose_T(self, mode: str, x) -> np.ndarray:
        """(x_T, y_T [m], theta_T [rad]) of {o} (the ellipse's centre) in T at state x (16)."""
        pose = self.model.object_pose_planar(mode, self.model_state(x))
        return np.array([self._home[0] + pose[0], self._home[1] + pose[1], -pose[2]])

    # ---- the transition map -------------------------------------------------------------------
    def _inputs_of(self, u):
        return u[:3], u[3:]

    def _wrench(self, mode, x, u):
        torque, disturbance = self._inputs_of(u)
        return self.solve(mode, x, torque, disturbance).contact_wrench

    def _to_flight(self, x, u):
        return self._with_model_state(x, self.model.free_body_from_contact(self.model_state(x)))

    def _to_contact(self, x, u):
        return self._with_model_state(x, self.model.contact_from_free_body(self.model_state(x)))

    def _stick(self, x, u):
        x = np.array(x, dtype=float)
        x[15] = self.model.curve.terms(x[12], math).speed * x[14]
        return self._to_flight(x, u)

    def _impact_reset(self, x, u):
        return self.impact(x)[0]

    def _rolling_fits(self, x, u) -> bool:
        _, fx, fz = self._wrench(ROLLING, x, u)
        return fz > 0.0 and abs(fx) <= self.model.mu_s * fz

    def _witness_fz(self, mode):
        def witness(x, u):
            tau, fx, fz = self._wrench(mode, x, u)
            return float(contact_loss_witness((0.0, tau, 0.0, fx, 0.0, fz)).value)

        return witness

    def _witness_cone(self, x, u) -> float:
        tau, fx, fz = self._wrench(ROLLING, x, u)
        spatial = (0.0, tau, 0.0, fx, 0.0, fz)
        return float(friction_cone_witness(spatial, self.model.mu_s).value)

    def _edge_witness(self, x, u) -> float:
        return 0.5 * self.model.plate_width - abs(float(x[13]))

    def _velocity_witness(self, x, u) -> float:
        return min(lim - abs(float(v)) for lim, v in zip(self._vlimits, x[3:6], strict=True))

    def _slip_witness(self, direction):
        def witness(x, u):
            return direction * self.model.slip_velocity(self.model_state(x))

        return witness

    def _touchdown_witness(self, x, u) -> float:
        return self.model.touchdown_witness(self.model_state(x))

    def _relative_contact(self, x):
        xm = self.model_state(x)
        return self.model.plate_contact(xm), self.model.relative_contact_velocity(xm)

    def _captured(self, x) -> bool:
        contact, velocity = self._relative_contact(x)
        return contact.on_plate and contact.normal @ velocity <= self.model.capture_speed

    def _impact_stick(self, x, u) -> bool:
        if not self._captured(x):
            return False
        if abs(self._relative_contact(x)[1][0]) > self.model.slip_tolerance:
            return False
        return self._rolling_fits(self._to_contact(x, u), u)

    def _impact_slip(self, direction):
        mode = SLIDING_FORWARD if direction > 0 else SLIDING_BACKWARD

        def condition(x, u):
            if not self._captured(x):
                return False
            slip = self._relative_contact(x)[1][0]
            contact = self._to_contact(x, u)
            if abs(slip) <= self.model.slip_tolerance:
                slip = -self._wrench(ROLLING, contact, u)[1]  # slip against the friction
            if slip * direction <= 0.0:
                return False
            try:
                return self._wrench(mode, contact, u)[2] > 0.0
            except PainleveError:
                return False

        return condition

    def _slide_from_roll(self, direction):
        def condition(x, u):
            return -self._wrench(ROLLING, x, u)[1] * direction > 0.0

        return condition

    def _build_map(self) -> TransitionMap:
        edge = Guard(OFF_PLATE_EDGE, self._edge_witness, EDGE, self._to_flight)
        limit = Guard(JOINT_VELOCITY_LIMIT, self._velocity_witness, JOINT_VELOCITY_LIMIT)
        limit_contact = Guard(
            JOINT_VELOCITY_LIMIT, self._velocity_witness, JOINT_VELOCITY_LIMIT, self._to_flight
        )

        def dynamics(mode):
            return lambda x, u: self.solve(mode, x, u[:3], u[3:]).xdot

        roll_guards = [
            Guard(
                FRICTION_CONE_EXCEEDED,
                self._witness_cone,
                target,
                kind="partially_controlled",
                condition=self._slide_from_roll(direction),
            )
            for target, direction in ((SLIDING_FORWARD, 1.0), (SLIDING_BACKWARD, -1.0))
        ]
        roll_guards += [
            Guard(CONTACT_LOST, self._witness_fz(ROLLING), FLIGHT, self._to_flight, "controlled"),
            edge,
            limit_contact,
        ]
        modes = [Mode(ROLLING, dynamics(ROLLING), roll_guards, description="rolling, coupled")]
        for mode, other, direction in (
            (SLIDING_FORWARD, SLIDING_BACKWARD, 1.0),
            (SLIDING_BACKWARD, SLIDING_FORWARD, -1.0),
        ):
            slip = self._slip_witness(direction)
            guards = (
                Guard(
                    SLIP_STOPPED,
                    slip,
                    ROLLING,
                    self._stick,
                    condition=lambda x, u: self._rolling_fits(self._stick(x, u), u),
                ),
                Guard(SLIP_STOPPED, slip, other, self._stick),
                Guard(CONTACT_LOST, self._witness_fz(mode), FLIGHT, self._to_flight, "controlled"),
                edge,
                limit_contact,
            )
            description = f"Coulomb sliding, slip sign {direction:+g}, coupled"
            modes.append(Mode(mode, dynamics(mode), guards, description=description))
        touchdown = Guard(
            TOUCHDOWN, self._touchdown_witness, IMPACT, self._impact_reset, transition="impact"
        )
        modes.append(
            Mode(FLIGHT, dynamics(FLIGHT), (touchdown, limit), description="arm alone, free body")
        )
        modes.append(
            impact_mode(
                IMPACT,
                off_plate=lambda x, u: not self._relative_contact(x)[0].on_plate,
                edge=EDGE,
                bounces=lambda x, u: not self._captured(x),
                flight=FLIGHT,
                to_contact=self._to_contact,
                stick=self._impact_stick,
                rolling=ROLLING,
                slips=(
                    ("slip_forward", SLIDING_FORWARD, self._to_contact, self._impact_slip(1.0)),
                    ("slip_backward", SLIDING_BACKWARD, self._to_contact, self._impact_slip(-1.0)),
                ),
                description="one impulse on the object and the arm (J M^-1 J^T)",
            )
        )
        modes.append(Mode(EDGE, None, description="the contact reached the plate's edge"))
        modes.append(
            Mode(JOINT_VELOCITY_LIMIT, None, description="a joint reached its velocity limit")
        )
        return TransitionMap(modes, initial=(ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD, FLIGHT))

    # ---- Drake callbacks ----------------------------------------------------------------------
    def _state(self, context) -> np.ndarray:
        return context.get_continuous_state_vector().CopyToVector()

    def _input_vector(self, context) -> np.ndarray:
        torque = self._torque.Eval(context)
        disturbance = (
            self._disturbance.Eval(context) if self._disturbance.HasValue(context) else self._zero3
        )
        return np.concatenate([torque, disturbance])

    def _solve(self, context) -> HybridSolution:
        u = self._input_vector(context)
        return self.solve(self.mode(context), self._state(context), u[:3], u[3:])

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(self._solve(context).xdot)

    def DoGetWitnessFunctions(self, context):
        return self._witnesses.get(self.mode(context), [])

    def guard_margins(self, mode: str, x, u) -> list[tuple[str, float]]:
        """(guard name, witness value) for each guard of the continuous mode `mode` at state x
        and inputs u = (torque, disturbance) (6); all > 0 inside the mode's domain."""
        return [(name, float(witness(x, u))) for name, witness in self._guard_witnesses[mode]]

    def _witness_calc(self, witness):
        def calc(context):
            return float(witness(self._state(context), self._input_vector(context)))

        return calc

    def _initialize_history(self, context, state):
        if not context.get_abstract_state(self._history).get_value():
            x = tuple(self._state(context))
            record = StationModeRecord(self.mode(context), float(context.get_time()), "", x, x)
            state.get_mutable_abstract_state(self._history).set_value(ModeHistory((record,)))
        return EventStatus.Succeeded()

    def _transition_callback(self, mode_name: str, guard_name: str):
        def callback(system, context, event, state):
            return self._apply_transition(context, state, mode_name, guard_name)

        return callback

    def _check_guards(self, context, state):
        # At the start of each step: a guard that an input jump crossed between steps (no
        # crossing within a step for its witness to see) is taken now, the least first.
        name = self.mode(context)
        if self.transition_map[name].dynamics is None:
            return EventStatus.DidNothing()
        x, u = self._state(context), self._input_vector(context)
        guard, value = min(self.guard_margins(name, x, u), key=lambda margin: margin[1])
        if value > 0.0:
            return EventStatus.DidNothing()
        return self._apply_transition(context, state, name, guard)

    def _apply_transition(self, context, state, mode_name, guard_name):
        # Witnesses triggering together run their updates on one State: the first one taken
        # wins (the others see the mode already changed and do nothing).
        current = state.get_discrete_state().get_vector(self._mode_index).GetAtIndex(0)
        if current != float(self.transition_map.index(mode_name)):
            return EventStatus.DidNothing()
        x, u = self._state(context), self._input_vector(context)
        mode = self.transition_map[mode_name]
        guard = next((g for g in mode.guards if g.name == guard_name and g.enabled(x, u)), None)
        if guard is None:
            return EventStatus.DidNothing()
        t = float(context.get_time())
        records = list(self.mode_history(context))
        for _ in range(self._max_chain):
            before = x
            impulse = ()
            if guard.transition == "impact":
                x, result, _ = self.impact(before)
                impulse = tuple(result.impulse)
            else:
                x = np.asarray(guard.reset(before, u), dtype=float)
            target = self.transition_map[guard.target]
            records.append(
                StationModeRecord(target.name, t, guard.name, tuple(x), tuple(before), impulse)
            )
            if not target.instantaneous:
                break
            guard = target.select_guard(x, u)
        else:
            raise HybridError(
                f"PlanarHybridStationPlant: more than {self._max_chain} transitions at "
                f"t = {t:.6g} s"
            )
        state.get_mutable_continuous_state().SetFromVector(x)
        state.get_mutable_discrete_state(self._mode_index).SetAtIndex(
            0, float(self.transition_map.index(target.name))
        )
        state.get_mutable_abstract_state(self._history).set_value(ModeHistory(records))
        if target.terminal:
            return EventStatus.ReachedTermination(
                self, f"{target.name} at t = {t:.6g} s ({target.description}; guard {guard.name})"
            )
        return EventStatus.Succeeded()

    # ---- outputs ------------------------------------------------------------------------------
    def _calc_object_state(self, context, output):
        x = self._state(context)
        output.SetFromVector(np.array(self.station.kinematics(self.station_state(x)).object_state))

    def _calc_body_state(self, context, output):
        output.SetFromVector(self.object_body_state(self.mode(context), self._state(context)))

    def _calc_pose_T(self, context, output):
        output.SetFromVector(self.object_pose_T(self.mode(context), self._state(context)))
