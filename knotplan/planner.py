"""Minimum-cost plans of shape operations (the paper's section VI), exact.

The move graph is implicit: states are :class:`~knotplan.diagram.Diagram` values, edges are legal
moves priced by a cost model. Three exact searches, chosen by the move set:

* **tying to a given state** with moves that only add crossings (the paper's ``R_I+``, ``C_I+``,
  ``C_T+``, optionally ``R_II+``): Dijkstra *backwards* from the target over predecessors. A state
  has at most two endpoint retractions plus one kink removal per kink as predecessors, so the
  search touches a few dozen states.
* **tying to a knot type**: A* forwards from the start. The goal states are those with both
  endpoints outer whose closure is the knot and that have no kink (a kink left in the goal is a
  wasted move: deleting it from the plan keeps every other move's class and lowers the cost). A
  kink can only be broken by a move that puts a passage on its loop, so a state with ``j`` kinks
  needs at least ``j`` more such moves: ``h = j * (cheapest kink-breaking cost)`` is admissible
  and consistent.
* **anything else** (untying, mixed move sets): Dijkstra forwards within the crossing bound.

All searches break ties by state code, so results are deterministic; ``k > 1`` returns the ``k``
cheapest distinct move sequences (each state may be settled ``k`` times).

>>> from knotplan.targets import load_target
>>> p = plan(Diagram.straight(), load_target("overhand"))[0]
>>> p.total, [str(s.move) for s in p.steps]
(17.0, ['R_I+(1,l,-,ccw)', 'C_T+(2,r,U,ccw)', 'C_T+(3,l,L)'])
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from knotplan.costs import CostModel, load_costs
from knotplan.diagram import Diagram
from knotplan.errors import MoveError, NoPlanError
from knotplan.moves import (
    ALL_KINDS,
    PAPER_MOVES,
    Move,
    Step,
    apply_move,
    candidate_moves,
    forward_moves,
    inverse_kind,
)
from knotplan.notation import format_code

INVERSE_MOVES = ("R_I-", "C_I-", "C_T-")
MOVE_SETS = {
    "paper": PAPER_MOVES,
    "inverse": INVERSE_MOVES,
    "both": PAPER_MOVES + INVERSE_MOVES,
    "all": ALL_KINDS,
}
_ADDS = {"R_I+": 1, "C_I+": 1, "C_T+": 1, "R_II+": 2}

Cost = Callable[[str], float]


@dataclass(frozen=True)
class PlanStep:
    """One operation of a plan and the state it produces."""

    move: Move
    cost_class: str
    cost: float
    state: Diagram


@dataclass(frozen=True)
class Plan:
    """A sequence of operations from ``start``; ``first_move`` is what the robot executes next."""

    start: Diagram
    steps: tuple[PlanStep, ...]
    total: float

    @property
    def first_move(self) -> Move | None:
        return self.steps[0].move if self.steps else None

    @property
    def end(self) -> Diagram:
        return self.steps[-1].state if self.steps else self.start


@dataclass(frozen=True)
class KnotGoal:
    """Goal: both endpoints outer, no kink, closure of knot type ``name`` (see invariants)."""

    name: str
    min_crossings: int

    def __call__(self, d: Diagram) -> bool:
        if d.n < self.min_crossings or kinks(d) or d.outer is None:
            return False
        if not (d.endpoint_in_outer("I") and d.endpoint_in_outer("T")):
            return False
        from knotplan.invariants import knot_type

        kt = knot_type(list(d.word), list(d.over), list(d.signs))
        return kt is not None and kt.name == self.name


def kinks(d: Diagram) -> int:
    """Number of kinks: crossings whose two passages are consecutive."""
    w = d.word
    return sum(1 for q in range(len(w) - 1) if w[q] == w[q + 1])


def resolve_moves(spec: str | Iterable[str] | None) -> tuple[str, ...] | None:
    """A move-set name (``paper``, ``inverse``, ``both``, ``all``), a kind list, or None (auto)."""
    if spec is None or spec == "auto":
        return None
    if isinstance(spec, str):
        if spec in MOVE_SETS:
            return MOVE_SETS[spec]
        spec = [s.strip() for s in spec.split(",") if s.strip()]
    kinds = tuple(spec)
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        raise NoPlanError(
            f"unknown move kind {bad[0] if bad else ''!r}; use {', '.join(MOVE_SETS)} "
            f"or a list of {', '.join(ALL_KINDS)}"
        )
    return kinds


def _code(d: Diagram) -> str:
    return format_code(d)


def successors(d: Diagram, kinds: Iterable[str], cost: Cost) -> Iterator[tuple[Step, float]]:
    """Every legal move of ``d`` of the given kinds, with its cost."""
    for m in candidate_moves(d, kinds):
        step = apply_move(d, m)
        yield step, cost(step.cost_class)


def predecessors(
    d: Diagram, kinds: Iterable[str], cost: Cost
) -> Iterator[tuple[Step, Diagram, float]]:
    """States from which one move of ``kinds`` reaches ``d``: (forward step, predecessor, cost)."""
    kinds = tuple(kinds)
    undo_kinds = tuple(dict.fromkeys(inverse_kind(k) for k in kinds))
    for um in candidate_moves(d, undo_kinds):
        try:
            pred = apply_move(d, um).state
        except MoveError:
            continue
        kind = inverse_kind(um.kind)
        if kind not in kinds:
            continue
        for fm in forward_moves(pred, d, kind, um):
            step = apply_move(pred, fm)
            yield step, pred, cost(step.cost_class)


@dataclass(frozen=True)
class _Label:
    """A path in the search (linked list of steps); ``g`` is its cost."""

    g: float
    state: Diagram
    step: PlanStep | None
    parent: _Label | None


def _unwind(label: _Label) -> list[PlanStep]:
    steps = []
    while label.step is not None:
        steps.append(label.step)
        label = label.parent
    return steps


def _search(
    start: Diagram,
    expand: Callable[[Diagram], Iterable[tuple[Step, Diagram, float]]],
    is_goal: Callable[[Diagram], bool],
    h: Callable[[Diagram], float],
    k: int,
    max_crossings: int | None,
) -> list[_Label]:
    """K-best A*: each state may be settled ``k`` times; returns up to ``k`` goal labels."""
    tie = itertools.count()
    first = _Label(0.0, start, None, None)
    heap = [(h(start), 0.0, _code(start), next(tie), first)]
    settled: dict[str, int] = {}
    goals: list[_Label] = []
    while heap and len(goals) < k:
        _f, g, code, _t, label = heapq.heappop(heap)
        if settled.get(code, 0) >= k:
            continue
        settled[code] = settled.get(code, 0) + 1
        if is_goal(label.state):
            goals.append(label)
            continue
        for step, nxt, c in expand(label.state):
            if max_crossings is not None and nxt.n > max_crossings:
                continue
            ncode = _code(nxt)
            if settled.get(ncode, 0) >= k:
                continue
            ps = PlanStep(step.move, step.cost_class, c, step.state)
            nl = _Label(g + c, nxt, ps, label)
            heapq.heappush(heap, (g + c + h(nxt), g + c, ncode, next(tie), nl))
    return goals


def _cheapest(cost: Cost, classes: Iterable[str]) -> float:
    return min(cost(c) for c in classes)


def _kink_break_cost(kinds: tuple[str, ...], cost: Cost) -> float:
    """Least cost per kink broken: crosses break one, R_II+ at most two, R_I+ none net."""
    options = []
    if "C_I+" in kinds or "C_T+" in kinds:
        options.append(_cheapest(cost, [f"CR+({v},{w})" for v in "UL" for w in ("in", "out")]))
    if "R_II+" in kinds:
        options.append(
            _cheapest(cost, [f"RM_II+({v},{w})" for v in "UL" for w in ("in", "out")]) / 2
        )
    return min(options) if options else 0.0


def knot_goal(name: str) -> KnotGoal:
    """The goal "closure is knot ``name``" (``3_1``, ``m3_1``, ``4_1``, ``3_1#m3_1`` ...)."""
    from knotplan.invariants import crossing_number_of

    return KnotGoal(name, crossing_number_of(name))


def choose_moves(start: Diagram, goal: Diagram | KnotGoal, moves=None) -> tuple[str, ...]:
    """The move kinds a search uses: as given, or the automatic choice described in :func:`plan`."""
    kinds = resolve_moves(moves)
    if kinds is not None:
        return kinds
    if isinstance(goal, KnotGoal) or goal.n > start.n:
        return PAPER_MOVES
    return INVERSE_MOVES if goal.n < start.n else MOVE_SETS["both"]


def plan(
    start: Diagram,
    goal: Diagram | KnotGoal,
    *,
    cost: Cost | None = None,
    moves: str | Iterable[str] | None = None,
    max_crossings: int | None = None,
    k: int = 1,
    catalogue=None,
) -> list[Plan]:
    """The ``k`` cheapest plans from ``start`` to ``goal`` (a state, or a :class:`KnotGoal`).

    ``moves`` is a move-set name or kind list; ``None``/``"auto"`` picks the paper's increasing
    moves when the goal has more crossings (or is a knot type), their inverses when it has fewer,
    and both otherwise. ``catalogue`` (a path) answers "from straight" queries by lookup when it
    was built with the same moves and costs. Raises :class:`NoPlanError` when nothing is
    reachable within ``max_crossings``.
    """
    if k < 1:
        raise NoPlanError("k must be at least 1")
    cost = cost or load_costs()
    kinds = choose_moves(start, goal, moves)
    if isinstance(goal, Diagram):
        if goal.surface != start.surface:
            raise NoPlanError("start and target must be on the same surface (plane or sphere)")
        if catalogue is not None and k == 1:
            hit = _catalogue_plan(catalogue, start, goal, kinds, cost)
            if hit is not None:
                return [hit]
        labels = _plan_to_state(start, goal, kinds, cost, k, max_crossings)
    else:
        labels = _plan_to_knot(start, goal, kinds, cost, k, max_crossings)
    plans = []
    for label in labels:
        steps = _unwind(label)
        if not (isinstance(goal, Diagram) and _monotone_up(kinds)):
            steps.reverse()  # a backward search's labels already run from the start
        plans.append(Plan(start, tuple(steps), label.g))
    return plans


def _monotone_up(kinds: tuple[str, ...]) -> bool:
    return all(kk in _ADDS for kk in kinds)


def _plan_to_state(start, target, kinds, cost, k, max_crossings) -> list[_Label]:
    if _monotone_up(kinds):
        if target.n < start.n:
            raise NoPlanError(
                f"the target has {target.n} crossings, fewer than the start's {start.n}, and "
                f"{', '.join(kinds)} only add crossings (use --moves inverse or both)"
            )
        start_code = _code(start)

        def expand_back(d: Diagram):
            if d.n <= start.n:
                return
            for step, pred, c in predecessors(d, kinds, cost):
                # Walking backwards, the label's step is the forward move out of ``pred``.
                yield Step(step.move, d, step.cost_class), pred, c

        labels = _search(
            target, expand_back, lambda d: _code(d) == start_code, lambda d: 0.0, k, None
        )
        if not labels:
            raise NoPlanError(
                f"the target is not reachable from the start with {', '.join(kinds)} "
                f"(no sequence of these moves builds it)"
            )
        return labels
    bound = max_crossings if max_crossings is not None else max(start.n, target.n) + 1
    if target.n > bound or start.n > bound:
        raise NoPlanError(f"the crossing bound {bound} is below the start or target")
    tcode = _code(target)

    def expand(d: Diagram):
        for step, c in successors(d, kinds, cost):
            yield step, step.state, c

    labels = _search(start, expand, lambda d: _code(d) == tcode, lambda d: 0.0, k, bound)
    if not labels:
        raise NoPlanError(
            f"no plan within {bound} crossings with {', '.join(kinds)} "
            f"(raise --max-crossings, or allow more moves)"
        )
    return labels


def _plan_to_knot(start, goal: KnotGoal, kinds, cost, k, max_crossings) -> list[_Label]:
    bound = max_crossings if max_crossings is not None else max(start.n, goal.min_crossings) + 2
    if goal.min_crossings > bound:
        raise NoPlanError(
            f"knot {goal.name} needs at least {goal.min_crossings} crossings; "
            f"the bound {bound} is too low"
        )
    monotone = _monotone_up(kinds)
    per_kink = _kink_break_cost(kinds, cost) if monotone else 0.0

    def h(d: Diagram) -> float:
        return per_kink * kinks(d)

    def expand(d: Diagram):
        for step, c in successors(d, kinds, cost):
            yield step, step.state, c

    labels = _search(start, expand, goal, h, k, bound)
    if not labels:
        raise NoPlanError(
            f"no state with closure {goal.name} within {bound} crossings reachable with "
            f"{', '.join(kinds)} (raise --max-crossings)"
        )
    return labels


def _catalogue_plan(path, start: Diagram, goal: Diagram, kinds, cost) -> Plan | None:
    """A stored plan from straight, when the catalogue's moves and costs are the query's."""
    from knotplan.catalogue import lookup_plan

    if start != Diagram.straight(start.surface) or not isinstance(cost, CostModel):
        return None
    found = lookup_plan(path, format_code(goal), kinds=kinds, costs=cost.as_dict())
    if found is None:
        return None
    steps = []
    state = start
    for text, _cls, _c in found:
        from knotplan.notation import parse_move

        step = apply_move(state, parse_move(text))
        steps.append(PlanStep(step.move, step.cost_class, cost(step.cost_class), step.state))
        state = step.state
    if state != goal:
        return None
    return Plan(start, tuple(steps), sum(s.cost for s in steps))


def search_tree(
    start: Diagram,
    goal: Diagram | KnotGoal,
    best: Plan,
    *,
    cost: Cost | None = None,
    moves=None,
    max_crossings: int | None = None,
    width: int = 6,
) -> dict:
    """The tree of Fig. 9/11: at each state of ``best``, the alternative moves and the cheapest
    total reachable through each (``None`` if the goal cannot be reached through it)."""
    cost = cost or load_costs()
    kinds = choose_moves(start, goal, moves)
    levels = []
    state, g = start, 0.0
    for chosen in best.steps:
        alts = []
        for step, c in successors(state, kinds, cost):
            if max_crossings is not None and step.state.n > max_crossings:
                continue
            try:
                rest = plan(step.state, goal, cost=cost, moves=kinds, max_crossings=max_crossings)
                total: float | None = g + c + rest[0].total
            except NoPlanError:
                total = None
            alts.append(
                {
                    "move": str(step.move),
                    "class": step.cost_class,
                    "cost": c,
                    "best_total": total,
                    "on_plan": step.move == chosen.move,
                }
            )
        alts.sort(
            key=lambda a: (
                not a["on_plan"],
                a["best_total"] is None,
                a["best_total"] or 0.0,
                a["move"],
            )
        )
        on_plan = [a for a in alts if a["on_plan"]]
        others = [a for a in alts if not a["on_plan"] and a["best_total"] is not None]
        levels.append(on_plan + others[: width - 1])
        state, g = chosen.state, g + chosen.cost
    return {"state": format_code(start), "levels": levels}
