"""HybridPlant: the machinery PlanarHybridPlant and SpatialHybridPlant share: a hybrid model
(rolling_drake.hybrid: modes, guards, resets as a TransitionMap) as one Drake system.

The continuous state is the model's fixed-size superset vector; the current mode is a discrete
state (its index in the transition map); each continuous mode's guards are witness functions
(one per guard name), returned by DoGetWitnessFunctions only for the current mode; a crossing
runs an unrestricted update that takes the first guard of that name whose condition holds,
applies its reset, and, through an instantaneous mode (an impact), the first of that mode's
guards that holds. Entering a terminal mode ends the simulation (ReachedTermination naming it).
The mode history (ModeRecord) is abstract state, read with mode_history(context) or the
`mode_history` output port. Subclasses declare the object's output ports
(`_declare_object_outputs`).
"""

from __future__ import annotations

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

from rolling_drake.hybrid.framework import HybridError

_DIRECTIONS = {
    "positive_then_non_positive": WitnessFunctionDirection.kPositiveThenNonPositive,
    "crosses_zero": WitnessFunctionDirection.kCrossesZero,
}


class ModeRecord(NamedTuple):
    """One entry of the mode history: the mode entered, the time [s], the guard taken (empty for
    the initial mode) and the hybrid state just after the reset."""

    mode: str
    time: float
    guard: str
    state: tuple


class HybridPlant(LeafSystem):
    """A hybrid model as one Drake system (module docstring). Input `hand_acceleration`
    (model.num_inputs); outputs: the subclass's object ports, `hybrid_state`
    (model.num_states), `mode` (1), `mode_history` (tuple of ModeRecord)."""

    NAME = "HybridPlant"  # names the subclass in errors

    def __init__(self, model, *, initial_mode: str, max_transitions_per_event: int):
        super().__init__()
        self.model = model
        self.transition_map = model.transition_map
        if initial_mode not in self.transition_map.initial:
            raise HybridError(
                f"{self.NAME}: initial_mode must be one of {self.transition_map.initial}, "
                f"got {initial_mode!r}"
            )
        self._max_chain = int(max_transitions_per_event)
        self._names = self.transition_map.names
        self._u = self.DeclareVectorInputPort("hand_acceleration", model.num_inputs)
        self.DeclareContinuousState(model.num_states)
        self._mode_index = self.DeclareDiscreteState(
            np.array([float(self.transition_map.index(initial_mode))])
        )
        self._history = self.DeclareAbstractState(AbstractValue.Make(()))
        state = {self.all_state_ticket()}
        self._declare_object_outputs(state)
        self.DeclareVectorOutputPort(
            "hybrid_state", model.num_states, self._calc_hybrid_state, prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort(
            "mode", BasicVector(1), self._calc_mode, prerequisites_of_calc=state
        )
        self.DeclareAbstractOutputPort(
            "mode_history",
            lambda: AbstractValue.Make(()),
            self._calc_history,
            prerequisites_of_calc=state,
        )
        self._witnesses = {}
        for mode in self.transition_map.modes.values():
            if mode.dynamics is None:
                continue
            seen = []
            for guard in mode.guards:
                if guard.name in seen:
                    continue
                seen.append(guard.name)
                self._witnesses.setdefault(mode.name, []).append(
                    self.MakeWitnessFunction(
                        f"{mode.name}:{guard.name}",
                        _DIRECTIONS[guard.direction],
                        self._witness_calc(guard.witness),
                        UnrestrictedUpdateEvent(
                            system_callback=self._transition_callback(mode.name, guard.name)
                        ),
                    )
                )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize_history)

    def _declare_object_outputs(self, state_ticket) -> None:
        """Declares the object's output ports (prerequisite: the state)."""
        raise NotImplementedError

    # ---- context helpers ----------------------------------------------------------------------
    def mode(self, context) -> str:
        """The current mode's name."""
        return self._names[int(round(context.get_discrete_state(self._mode_index).GetAtIndex(0)))]

    def state(self, context) -> np.ndarray:
        return context.get_continuous_state_vector().CopyToVector()

    def set_state(self, context, mode: str, x) -> None:
        """Set the mode and the continuous state (model.num_states; the model's conversions
        build one); the history restarts with this entry at the context's time."""
        if mode not in self.transition_map.initial:
            raise HybridError(
                f"{self.NAME}: mode must be one of {self.transition_map.initial}, got {mode!r}"
            )
        x = self.model.check_state(x)
        context.SetContinuousState(x)
        context.SetDiscreteState(
            self._mode_index, np.array([float(self.transition_map.index(mode))])
        )
        record = ModeRecord(mode, float(context.get_time()), "", tuple(x))
        context.SetAbstractState(self._history, (record,))

    def hand_acceleration(self, context) -> np.ndarray:
        """The input, checked finite (HybridError naming the port otherwise)."""
        u = self._u.Eval(context)
        if not np.all(np.isfinite(u)):
            raise HybridError(f"{self.NAME}: hand_acceleration is not finite: {list(u)}")
        return u

    def mode_history(self, context) -> tuple:
        """The tuple of ModeRecord (mode, time, guard, state) since the initial state."""
        return context.get_abstract_state(self._history).get_value()

    # ---- Drake callbacks ----------------------------------------------------------------------
    def DoCalcTimeDerivatives(self, context, derivatives):
        mode = self.transition_map[self.mode(context)]
        if mode.dynamics is None:
            derivatives.SetFromVector(np.zeros(self.model.num_states))
            return
        u = self.hand_acceleration(context)
        derivatives.SetFromVector(mode.dynamics(self.state(context), u))

    def DoGetWitnessFunctions(self, context):
        return self._witnesses.get(self.mode(context), [])

    def _witness_calc(self, witness):
        def calc(context):
            return float(witness(self.state(context), self.hand_acceleration(context)))

        return calc

    def _initialize_history(self, context, state):
        if not context.get_abstract_state(self._history).get_value():
            record = ModeRecord(
                self.mode(context), float(context.get_time()), "", tuple(self.state(context))
            )
            state.get_mutable_abstract_state(self._history).set_value((record,))
        return EventStatus.Succeeded()

    def _transition_callback(self, mode_name: str, guard_name: str):
        def callback(system, context, event, state):
            return self._apply_transition(context, state, mode_name, guard_name)

        return callback

    def _apply_transition(self, context, state, mode_name, guard_name):
        # Two witnesses that trigger together run their updates on one State: the first one
        # taken wins (the others see the mode already changed and do nothing).
        if state.get_discrete_state().get_vector(self._mode_index).GetAtIndex(0) != float(
            self.transition_map.index(mode_name)
        ):
            return EventStatus.DidNothing()
        x, u = self.state(context), self.hand_acceleration(context)
        mode = self.transition_map[mode_name]
        guard = next((g for g in mode.guards if g.name == guard_name and g.enabled(x, u)), None)
        if guard is None:
            return EventStatus.DidNothing()
        t = float(context.get_time())
        records = list(self.mode_history(context))
        for _ in range(self._max_chain):
            x = np.asarray(guard.reset(x, u), dtype=float)
            target = self.transition_map[guard.target]
            records.append(ModeRecord(target.name, t, guard.name, tuple(x)))
            if not target.instantaneous:
                break
            guard = target.select_guard(x, u)
        else:
            raise HybridError(
                f"{self.NAME}: more than {self._max_chain} transitions at t = {t:.6g} s"
            )
        state.get_mutable_continuous_state().SetFromVector(x)
        state.get_mutable_discrete_state(self._mode_index).SetAtIndex(
            0, float(self.transition_map.index(target.name))
        )
        state.get_mutable_abstract_state(self._history).set_value(tuple(records))
        if target.terminal:
            return EventStatus.ReachedTermination(
                self, f"{target.name} at t = {t:.6g} s ({target.description}; guard {guard.name})"
            )
        return EventStatus.Succeeded()

    def _calc_object_state(self, context, output):
        output.SetFromVector(self.model.object_state(self.mode(context), self.state(context)))

    def _calc_hybrid_state(self, context, output):
        output.SetFromVector(self.state(context))

    def _calc_mode(self, context, output):
        output.SetAtIndex(0, float(self.transition_map.index(self.mode(context))))

    def _calc_history(self, context, output):
        output.set_value(self.mode_history(context))
