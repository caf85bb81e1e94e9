"""Primitive-sequence planning (thesis Ch. 2.4.2, RD-8 item 3): the block's transition map as a
weighted graph and a search for the k cheapest mode sequences from a start mode to a goal mode.

The graph's nodes are the block model's continuous modes; its edges are the TransitionMap's
guards, an edge through an instantaneous impact mode expanded into one edge per contact mode the
impact can enter (`BlockModel.impact_targets`). Guards into the terminal off-edge modes are
failures and left out. Each edge carries its kind (controlled, partially controlled, state
determined), whether it is smooth or an impact, and the constraints it gains (> 0) or loses
(< 0): m_target - m_source, m_i the holonomic plus Pfaffian rows.

Cost of a sequence (SequenceWeights): per transition `step` + `impact` if it is an impact +
`constraint_change` |dm| + the kind's weight + `simultaneous_contacts` per corner beyond the
first that must touch at the same instant (a flat landing on two corners together is a
measure-zero event: not robust to state uncertainty); plus `spin` per quarter turn the block
must turn in free flight between its last contact and its landing (orientation in quarter
turns: face k -> k, corner k -> k - 1/2, `ContactMode.orientation`).
The search is A* over partial sequences (the heuristic: the cheapest cost-to-go ignoring spin,
admissible), so sequences come out in cost order; a sequence revisiting a mode is allowed (the
thesis's catches return to FF), a sequence that cannot reach the goal within `max_modes` is
pruned.
"""

from __future__ import annotations

import dataclasses as dc
import heapq
import math
from collections.abc import Callable

from rolling_drake.errors import OptionsError
from rolling_drake.hybrid.block import FIG_2_3, FLIGHT, BlockError, BlockModel, parse_mode

START_MODE = "plate.face0.F"  # the block flat on its face 0, at rest on the plate (FF)
GOAL_MODE = "ledge.face2.F"  # at rest on the ledge on its face 2: turned by pi


@dc.dataclass(frozen=True)
class SequenceWeights:
    """Edge weights of the sequence search (all >= 0)."""

    step: float = 1.0
    impact: float = 2.0
    constraint_change: float = 0.5
    controlled: float = 0.0
    partially_controlled: float = 0.5
    state_determined: float = 0.5
    simultaneous_contacts: float = 4.0
    spin: float = 4.0

    def validate(self, path: str = "weights") -> None:
        for f in dc.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise OptionsError(f"{path}.{f.name}", f"must be a finite number >= 0, got {v!r}")


@dc.dataclass(frozen=True)
class MapEdge:
    """One transition of the graph."""

    source: str
    target: str
    guard: str
    kind: str
    transition: str
    constraints_gained: int
    new_contacts: int

    def cost(self, weights: SequenceWeights) -> float:
        return (
            weights.step
            + (weights.impact if self.transition == "impact" else 0.0)
            + weights.constraint_change * abs(self.constraints_gained)
            + getattr(weights, self.kind)
            + weights.simultaneous_contacts * max(0, self.new_contacts - 1)
        )


@dc.dataclass(frozen=True)
class ModeSequence:
    """A mode sequence found by the search: its modes, edges, total cost and flight spin."""

    modes: tuple
    edges: tuple
    cost: float
    spin_quarter_turns: float

    def fig23_names(self) -> tuple:
        """The modes in Fig 2.3's letters where they have them (face 0 of the plate)."""
        back = {v: k for k, v in FIG_2_3.items()}
        return tuple(back.get(m, m) for m in self.modes)


def mode_graph(model: BlockModel) -> dict[str, list[MapEdge]]:
    """The transition map as a graph: for each continuous mode its out-edges (the cheapest
    guard per target, ties by guard order), impacts expanded into their possible targets."""
    tm = model.transition_map()
    graph: dict[str, list[MapEdge]] = {}
    for mode in model.modes():
        edges: dict[str, MapEdge] = {}
        m_source = mode.constraints
        for guard in tm[mode.name].guards:
            target_node = tm[guard.target]
            if target_node.terminal:
                continue
            if target_node.instantaneous:
                targets = model.impact_targets(mode, guard.name)
                transition = "impact"
            else:
                targets = [guard.target]
                transition = guard.transition
            for t in targets:
                if t == mode.name or t in edges:
                    continue
                target = parse_mode(t)
                kept = set(mode.corners) if mode.surface == target.surface else set()
                new = len(set(target.corners) - kept)
                gained = target.constraints - m_source
                edges[t] = MapEdge(mode.name, t, guard.name, guard.kind, transition, gained, new)
        graph[mode.name] = list(edges.values())
    return graph


def _spin(launch: float, land: float) -> float:
    d = (land - launch) % 4.0
    return min(d, 4.0 - d)


def _cost_to_go(graph, goal: str, weights: SequenceWeights):
    """Dijkstra backwards from the goal: (cheapest cost, fewest transitions) to the goal."""
    reverse: dict[str, list[MapEdge]] = {}
    for edges in graph.values():
        for e in edges:
            reverse.setdefault(e.target, []).append(e)
    out = {}
    for metric in ("cost", "hops"):
        dist = {goal: 0.0}
        heap = [(0.0, goal)]
        while heap:
            d, node = heapq.heappop(heap)
            if d > dist.get(node, math.inf):
                continue
            for e in reverse.get(node, []):
                nd = d + (e.cost(weights) if metric == "cost" else 1.0)
                if nd < dist.get(e.source, math.inf):
                    dist[e.source] = nd
                    heapq.heappush(heap, (nd, e.source))
        out[metric] = dist
    return out["cost"], out["hops"]


def enumerate_mode_sequences(
    model: BlockModel,
    *,
    start: str = START_MODE,
    goal: str = GOAL_MODE,
    max_modes: int = 8,
    weights: SequenceWeights | None = None,
    graph: dict | None = None,
):
    """Yield every mode sequence from `start` to `goal` with at most `max_modes` modes, cheapest
    first (ModeSequence). Raises BlockError for an unknown start or goal."""
    weights = weights or SequenceWeights()
    weights.validate()
    if not isinstance(max_modes, int) or max_modes < 1:
        raise OptionsError("max_modes", f"must be an integer >= 1, got {max_modes!r}")
    graph = graph if graph is not None else mode_graph(model)
    for name, value in (("start", start), ("goal", goal)):
        if value not in graph:
            raise BlockError(f"{name}: unknown mode {value!r}")
    h_cost, h_hops = _cost_to_go(graph, goal, weights)
    if start not in h_cost:
        return
    counter = 0
    # (f = g + h, tie, g, modes, edges, launch orientation or None, spin)
    heap = [(h_cost[start], 0, 0.0, (start,), (), parse_mode(start).orientation(), 0.0)]
    while heap:
        _, _, g, modes, edges, launch, spin = heapq.heappop(heap)
        node = modes[-1]
        if node == goal:
            yield ModeSequence(modes, edges, g, spin)
            continue
        for e in graph[node]:
            hops = h_hops.get(e.target)
            if hops is None or len(modes) + 1 + hops > max_modes:
                continue
            extra_spin = 0.0
            new_launch = launch
            if e.target == FLIGHT:
                new_launch = parse_mode(node).orientation()
            elif node == FLIGHT:
                extra_spin = _spin(launch, parse_mode(e.target).orientation())
                new_launch = None
            g2 = g + e.cost(weights) + weights.spin * extra_spin
            counter += 1
            heapq.heappush(
                heap,
                (g2 + h_cost[e.target], counter, g2, modes + (e.target,), edges + (e,), new_launch,
                 spin + extra_spin),
            )  # fmt: skip


def cheapest_mode_sequences(model: BlockModel, k: int = 8, **kwargs) -> list[ModeSequence]:
    """The k cheapest mode sequences (`enumerate_mode_sequences`' arguments)."""
    if not isinstance(k, int) or k < 1:
        raise OptionsError("k", f"must be an integer >= 1, got {k!r}")
    out = []
    for seq in enumerate_mode_sequences(model, **kwargs):
        out.append(seq)
        if len(out) == k:
            break
    return out


def is_thesis_sequence(seq: ModeSequence) -> bool:
    """The thesis's hand-chosen sequence (Sec 2.5.2) in these modes: FF -> FN (balance on
    corner 0 and roll over onto face 3) -> impact into FF (catch, face 3) -> LL or RR (sliding
    regrasp) -> FF (catch: the slip stops) -> NN (flight) -> landing on the ledge (any ledge
    modes) ending at rest on face 2."""
    m = seq.modes
    head = ("plate.face0.F", "plate.corner0.F", "plate.face3.F")
    return (
        len(m) >= 7
        and m[:3] == head
        and m[3] in ("plate.face3.L", "plate.face3.R")
        and m[4] == "plate.face3.F"
        and m[5] == FLIGHT
        and all(x.startswith("ledge.") for x in m[6:])
        and m[-1] == GOAL_MODE
    )


def rank_of(
    model: BlockModel, predicate: Callable[[ModeSequence], bool], *, limit: int = 100000, **kwargs
) -> tuple[int, ModeSequence] | None:
    """(1-based rank, sequence) of the cheapest sequence satisfying `predicate`, searching at most
    `limit` sequences in cost order; None if not found."""
    for i, seq in enumerate(enumerate_mode_sequences(model, **kwargs), start=1):
        if predicate(seq):
            return i, seq
        if i >= limit:
            return None
    return None
