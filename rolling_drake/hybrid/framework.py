"""Hybrid systems as data (thesis Ch. 2.4.1): modes, guards, resets and the transition map.

A mode i has its dynamics x' = f_i(x, u) on a domain D_i; the guard G_jk is the set where a witness
function of (x, u) crosses zero out of D_j, and the reset R_jk maps the state across (the identity
for a smooth transition, a velocity jump for an impact). The transition map is the graph with the
modes as nodes and the guards as edges. Nothing here is a Drake system: systems/ simulates these.

Conventions:
  * A witness is > 0 inside the domain and crosses zero where the guard is reached (the direction
    `positive_then_non_positive`, Drake's kPositiveThenNonPositive).
  * Guards of one mode that share a name share one witness (a simulator declares one witness
    function per name) and differ by their condition and target.
  * A guard may carry a `condition` (x, u) -> bool: at the crossing it is taken only when the
    condition holds, so one zero crossing can lead to different modes (e.g. slip stops: roll if
    the rolling friction fits in the cone, else slide the other way). Guards are tried in order.
  * An instantaneous mode (an impact) has no dynamics: on entry its guards' conditions are
    evaluated at once and the first that holds is taken (the last should hold always).
  * A terminal mode has no dynamics and no guards: entering it ends the simulation, naming it.
  * kind (Ch. 2.4.1): `controlled` if the input alone can reach the guard at once (a witness that
    depends on u directly, e.g. the normal force: accelerating away releases the contact),
    `partially_controlled` if it needs both the state and the input (the friction cone),
    `state_determined` if it depends on the state only (a touch-down, a slip stopping).
  * transition: `smooth` (the reset keeps positions and velocities) or `impact` (velocities jump).
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable

from rolling_drake.errors import RollingDrakeError

GUARD_KINDS = ("controlled", "partially_controlled", "state_determined")
TRANSITIONS = ("smooth", "impact")
DIRECTIONS = ("positive_then_non_positive", "crosses_zero")


class HybridError(RollingDrakeError, ValueError):
    """A mode, guard or transition map is malformed (the message names it)."""


def identity_reset(x, u):
    """The reset of a smooth transition: the state is unchanged."""
    return x


@dc.dataclass(frozen=True)
class Guard:
    """An edge of the transition map: the guard G_jk and its reset R_jk.

    Args:
        name: the event's name (e.g. "friction_cone_exceeded").
        witness: (x, u) -> float, > 0 inside the source mode's domain, zero on the guard.
        target: the name of the mode entered.
        reset: (x, u) -> x+, the reset map (identity_reset for a smooth transition).
        kind: "controlled", "partially_controlled" or "state_determined".
        transition: "smooth" or "impact".
        direction: "positive_then_non_positive" (default) or "crosses_zero".
        condition: (x, u) -> bool, or None (always): the guard is taken at the crossing only when
            it holds.
    """

    name: str
    witness: Callable | None
    target: str
    reset: Callable = identity_reset
    kind: str = "state_determined"
    transition: str = "smooth"
    direction: str = "positive_then_non_positive"
    condition: Callable | None = None

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str):
            raise HybridError(f"Guard: name must be a non-empty string, got {self.name!r}")
        if self.kind not in GUARD_KINDS:
            raise HybridError(
                f"Guard {self.name}: kind must be one of {GUARD_KINDS}, got {self.kind!r}"
            )
        if self.transition not in TRANSITIONS:
            raise HybridError(
                f"Guard {self.name}: transition must be one of {TRANSITIONS}, "
                f"got {self.transition!r}"
            )
        if self.direction not in DIRECTIONS:
            raise HybridError(
                f"Guard {self.name}: direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        if not callable(self.reset):
            raise HybridError(f"Guard {self.name}: reset must be callable")
        if self.witness is not None and not callable(self.witness):
            raise HybridError(f"Guard {self.name}: witness must be callable or None")

    def enabled(self, x, u) -> bool:
        """Whether the guard's condition holds at (x, u) (True without a condition)."""
        return True if self.condition is None else bool(self.condition(x, u))


@dc.dataclass(frozen=True)
class Mode:
    """A node of the transition map.

    Args:
        name: the mode's name (e.g. "rolling").
        dynamics: (x, u) -> x', or None for an instantaneous or terminal mode.
        guards: the guards out of this mode, in the order they are tried.
        instantaneous: an impact: no dynamics, its guards' conditions chosen on entry.
        description: one line on the mode's contact state and constraints.
    """

    name: str
    dynamics: Callable | None
    guards: tuple = ()
    instantaneous: bool = False
    description: str = ""

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str):
            raise HybridError(f"Mode: name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "guards", tuple(self.guards))
        for g in self.guards:
            if not isinstance(g, Guard):
                raise HybridError(f"Mode {self.name}: guards must be Guard objects, got {g!r}")
        if self.instantaneous:
            if self.dynamics is not None:
                raise HybridError(f"Mode {self.name}: an instantaneous mode has no dynamics")
            if not self.guards:
                raise HybridError(f"Mode {self.name}: an instantaneous mode needs guards")
        elif self.dynamics is None and self.guards:
            raise HybridError(f"Mode {self.name}: a mode with guards needs dynamics")
        elif self.dynamics is not None and not callable(self.dynamics):
            raise HybridError(f"Mode {self.name}: dynamics must be callable")
        if not self.instantaneous and any(g.witness is None for g in self.guards):
            raise HybridError(f"Mode {self.name}: every guard of a continuous mode needs a witness")

    @property
    def terminal(self) -> bool:
        """No dynamics and no guards: entering the mode ends the simulation."""
        return self.dynamics is None and not self.instantaneous

    def select_guard(self, x, u) -> Guard:
        """The first guard whose condition holds (instantaneous modes).

        Raises:
            HybridError: no guard's condition holds.
        """
        for g in self.guards:
            if g.enabled(x, u):
                return g
        raise HybridError(f"Mode {self.name}: no guard's condition holds at the state")


def impact_mode(
    name: str,
    *,
    off_plate: Callable,
    edge: str,
    bounces: Callable,
    flight: str,
    to_contact: Callable,
    stick: Callable,
    rolling: str,
    slips: tuple = (),
    description: str = "",
) -> Mode:
    """The instantaneous impact mode every contact model here shares: its guards, in the order
    they are tried, are `edge_contact` (the touch-down missed the plate: `edge`), `bounce` (the
    separation speed exceeds the capture speed: `flight`), `stick` (the plastic no-slip impulse
    fits the cone: `rolling`, reset by `to_contact`), then each slip guard of `slips`, given as
    (guard name, target mode, reset, condition), and `released` (back to `flight`)."""
    guards = (
        Guard("edge_contact", None, edge, condition=off_plate),
        Guard("bounce", None, flight, condition=bounces),
        Guard("stick", None, rolling, to_contact, condition=stick),
        *(Guard(g, None, target, reset, condition=c) for g, target, reset, c in slips),
        Guard("released", None, flight),
    )
    return Mode(name, None, guards, instantaneous=True, description=description)


@dc.dataclass(frozen=True)
class Edge:
    """One transition: source -> target through the guard `guard`."""

    source: str
    guard: str
    target: str
    kind: str
    transition: str


class TransitionMap:
    """The graph of modes (nodes) and guards (edges), checked on construction.

    Args:
        modes: the modes; names unique.
        initial: the names of the modes a simulation may start in (default all continuous modes).

    Raises:
        HybridError: a duplicate mode name, a guard whose target is not a mode, a repeated
            (guard name, target) within a mode, or an unknown initial mode.
    """

    def __init__(self, modes, initial=None):
        self.modes: dict[str, Mode] = {}
        for mode in modes:
            if not isinstance(mode, Mode):
                raise HybridError(f"TransitionMap: expected Mode objects, got {mode!r}")
            if mode.name in self.modes:
                raise HybridError(f"TransitionMap: duplicate mode {mode.name!r}")
            self.modes[mode.name] = mode
        for mode in self.modes.values():
            edges = [(g.name, g.target) for g in mode.guards]
            if len(set(edges)) != len(edges):
                raise HybridError(
                    f"TransitionMap: mode {mode.name!r} repeats a guard (name, target)"
                )
            for g in mode.guards:
                if g.target not in self.modes:
                    raise HybridError(
                        f"TransitionMap: guard {g.name!r} of mode {mode.name!r} targets the "
                        f"unknown mode {g.target!r}"
                    )
        if initial is None:
            initial = [m.name for m in self.modes.values() if m.dynamics is not None]
        for name in initial:
            if name not in self.modes or self.modes[name].dynamics is None:
                raise HybridError(f"TransitionMap: initial mode {name!r} is not a continuous mode")
        self.initial = tuple(initial)
        self.names = tuple(self.modes)

    def __getitem__(self, name: str) -> Mode:
        try:
            return self.modes[name]
        except KeyError:
            raise HybridError(
                f"TransitionMap: unknown mode {name!r} (modes: {self.names})"
            ) from None

    def index(self, name: str) -> int:
        """The mode's index (its position in `names`), as a simulator stores it."""
        self[name]
        return self.names.index(name)

    def edges(self) -> list[Edge]:
        """Every transition, in mode order then guard order."""
        return [
            Edge(m.name, g.name, g.target, g.kind, g.transition)
            for m in self.modes.values()
            for g in m.guards
        ]

    def reachable(self, start: str) -> set[str]:
        """The modes reachable from `start` along the edges (start included)."""
        seen, stack = {start}, [start]
        while stack:
            for g in self[stack.pop()].guards:
                if g.target not in seen:
                    seen.add(g.target)
                    stack.append(g.target)
        return seen

    def describe(self) -> str:
        """One line per edge: `source --guard [kind, transition]--> target`."""
        return "\n".join(
            f"{e.source} --{e.guard} [{e.kind}, {e.transition}]--> {e.target}" for e in self.edges()
        )
