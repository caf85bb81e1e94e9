"""PlanarRollingController: the station's rolling controller (RD-6), the feedback of a
precomputed PlanarControllerDesign on the estimated planar state, with a safe mode.

Every period it reads the estimate x (10, planar state in {s}) and its quality, the arm
status time and the operator's e-stop, and outputs the hand's body acceleration command
u (alpha_y, a_x, a_z) in {h} and the wrench the object is predicted to apply to the plate
(the planar model's `wrench_on_hand` at (x, u): the hand controller's feed-forward).

Modes (output `mode`: the mode code and the reason code):
    WAITING (0): no valid estimate yet (the camera has not delivered a fresh frame): u = 0.
    RUNNING (1): u = design.command(t, x) (closed loop) or design.open_loop_command(t).
    SAFE (2): entered on a stale arm status (older than `status_stale_limit`), an e-stop, or
        an estimate that stopped being valid after running; u = 0 from then on (the hand
        controller then holds the hand where its integrated reference is), latched: the reason
        (STALE_STATUS 1, ESTOP 2, ESTIMATOR_LOST 3) and the time are kept.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

WAITING, RUNNING, SAFE = 0.0, 1.0, 2.0
NO_REASON, STALE_STATUS, ESTOP, ESTIMATOR_LOST = 0.0, 1.0, 2.0, 3.0
SAFE_REASONS = {STALE_STATUS: "stale_status", ESTOP: "estop", ESTIMATOR_LOST: "estimator_lost"}
# Discrete state: [mode, reason, time entered, u (3), predicted wrench (3)].
_MODE, _REASON, _SINCE, _U, _W, _SIZE = 0, 1, 2, slice(3, 6), slice(6, 9), 9


class PlanarRollingController(LeafSystem):
    """The station's rolling controller (see the module docstring).

    Args:
        design: a control.planar_design.PlanarControllerDesign (times from the trial's start).
        model: the controller's dynamics.PlanarRollingModel (for the predicted wrench).
        closed_loop: False runs the design's nominal commands only (the open-loop trials).
        rate: update rate [Hz] (the station's controller_rate, 1 kHz).
        status_stale_limit: an arm status older than this [s] enters SAFE.

    Input ports:
        state (10): the estimated planar state in {s}.
        quality (3): (camera age [s], valid 1/0, residual [m]) from the ContactEstimator.
        status_time (1): when the latest arm status was measured [s].
        estop (1): 1.0 once an e-stop was requested.

    Output ports:
        hand_acceleration (3): (alpha_y, a_x, a_z) in {h} [rad/s^2, m/s^2].
        predicted_wrench (3): (tau_y, f_x, f_z), the object on the plate in {h}, torque about H.
        mode (3): (mode, reason, time the mode was entered [s]).
    """

    def __init__(
        self,
        design,
        model,
        *,
        closed_loop: bool = True,
        rate: float = 1000.0,
        status_stale_limit: float = 0.005,
    ):
        super().__init__()
        self.design, self.model = design, model
        self.closed_loop = bool(closed_loop)
        self.status_stale_limit = float(status_stale_limit)
        self._state = self.DeclareVectorInputPort("state", 10)
        self._quality = self.DeclareVectorInputPort("quality", 3)
        self._status_time = self.DeclareVectorInputPort("status_time", 1)
        self._estop = self.DeclareVectorInputPort("estop", 1)
        index = self.DeclareDiscreteState(_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate, 0.0, self._update)
        tickets = {self.discrete_state_ticket(index)}
        for name, rows in (("hand_acceleration", _U), ("predicted_wrench", _W)):
            self.DeclareVectorOutputPort(name, 3, self._reader(rows), prerequisites_of_calc=tickets)
        self.DeclareVectorOutputPort(
            "mode", 3, self._reader(slice(0, 3)), prerequisites_of_calc=tickets
        )

    @staticmethod
    def _reader(rows):
        def calc(context, output: BasicVector):
            output.SetFromVector(context.get_discrete_state_vector().value()[rows])

        return calc

    def _update(self, context, discrete_state):
        t = context.get_time()
        s = context.get_discrete_state_vector().value().copy()
        x = self._state.Eval(context)
        valid = self._quality.Eval(context)[1] > 0.5
        status_age = t - self._status_time.Eval(context)[0]
        estop = self._estop.Eval(context)[0] > 0.5
        mode = s[_MODE]
        if mode != SAFE:
            reason = NO_REASON
            if estop:
                reason = ESTOP
            elif status_age > self.status_stale_limit:
                reason = STALE_STATUS
            elif mode == RUNNING and not valid:
                reason = ESTIMATOR_LOST
            if reason != NO_REASON:
                s[_MODE], s[_REASON], s[_SINCE] = SAFE, reason, t
            elif mode == WAITING and valid:
                s[_MODE], s[_SINCE] = RUNNING, t
        if s[_MODE] == RUNNING:
            u = self.design.command(t, x) if self.closed_loop else self.design.open_loop_command(t)
            s[_U] = u
            s[_W] = np.asarray(self.model.wrench_on_hand(x, u), dtype=float)
        else:
            s[_U] = 0.0
            s[_W] = np.asarray(self.model.wrench_on_hand(x, np.zeros(3)), dtype=float)
        discrete_state.set_value(s)
