"""Minimum-cost plans of shape operations (the paper's section VI), exact.

The move graph is implicit: states are :class:`~knotplan.core.diagram.Diagram` values, edges are
legal moves priced by a cost model. Three exact searches, chosen by the move set:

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

>>> from knotplan.planning.targets import load_target
>>> p = plan(Diagram.straight(), load_target("overhand"))[0]
>>> p.total, [str(s.move) for s in p.steps]
(17.0, ['R_I+(1,l,-,ccw)', 'C_T+(2,r,U,ccw)', 'C_T+(3,l,L)'])
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from knotplan.core.diagram import Diagram, dart
from knotplan.core.moves import (
    ALL_KINDS,
    PAPER_MOVES,
    Move,
    Step,
    apply_move,
    candidate_moves,
    cost_key,
    forward_moves,
    inverse_kind,
    preview,
)
from knotplan.core.notation import format_code
from knotplan.errors import MoveError, NoPlanError, SearchLimitError
from knotplan.planning.costs import CostModel, load_costs
from knotplan.planning.plan import Plan, PlanStep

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
class KnotGoal:
    """Goal: both endpoints outer, no kink, closure of knot type ``name`` (see invariants)."""

    name: str
    min_crossings: int

    def __call__(self, d: Diagram) -> bool:
        if d.n < self.min_crossings or kinks(d) or d.outer is None:
            return False
        if not (d.endpoint_in_outer("I") and d.endpoint_in_outer("T")):
            return False
        from knotplan.knots.invariants import knot_type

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


def successors(d: Diagram, kinds: Iterable[str], cost: Cost) -> Iterator[tuple[Step, float]]:
    """Every legal move of ``d`` of the given kinds, with its cost."""
    for m in candidate_moves(d, kinds):
        step = apply_move(d, m)
        c = cost(cost_key(d, m, step.cost_class))
        if c != math.inf:  # a forbidden move is never taken
            yield step, c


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
            c = cost(cost_key(pred, fm, step.cost_class))
            if c != math.inf:
                yield step, pred, c


class _Budget:
    """Counts a search's expansions against ``max_expansions`` and the clock against
    ``deadline`` (a :func:`time.monotonic` value); raises :class:`SearchLimitError` past
    either."""

    CLOCK_EVERY = 64  # expansions between looks at the clock

    def __init__(self, deadline: float | None, max_expansions: int | None):
        self.deadline, self.max_expansions, self.used = deadline, max_expansions, 0

    def spend(self) -> None:
        self.used += 1
        if self.max_expansions is not None and self.used > self.max_expansions:
            raise SearchLimitError(
                f"search stopped after {self.max_expansions} expansions without a plan"
            )
        late = self.deadline is not None and self.used % self.CLOCK_EVERY == 0
        if late and time.monotonic() > self.deadline:
            raise SearchLimitError(
                f"search stopped at its deadline after {self.used} expansions without a plan"
            )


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


def _is_loop(d: Diagram, seg: int) -> bool:
    return 2 <= seg <= 2 * d.n and d.word[seg - 2] == d.word[seg - 1]


def child_kinks(d: Diagram, m: Move, j: int) -> int:
    """Kinks of the result of an increasing move, from ``d`` (which has ``j`` kinks) alone."""
    if m.kind == "R_II+":
        return j - _is_loop(d, m.segs[0]) - _is_loop(d, m.segs[1])
    seg = m.segs[0]
    if m.kind == "R_I+":
        return j + 1 - _is_loop(d, seg)
    own_end = seg == (1 if m.kind == "C_I+" else d.nsegments)
    return j - _is_loop(d, seg) + own_end


class _Heuristic:
    """A* lower bound: ``exact(state)`` and, cheaper, ``estimator(parent)(move)``.

    The estimate for a move must not exceed ``exact`` of its result; ``None`` means the result
    cannot lead to a goal within the bound and is pruned.
    """

    def exact(self, d: Diagram) -> float:
        return 0.0

    def estimator(self, d: Diagram) -> Callable[[Move, int], float | None]:
        return lambda m, n_after: 0.0

    def expand(
        self, d: Diagram, kinds: tuple[str, ...], cost: Cost, bound: int | None
    ) -> Iterator[tuple[Move, str, float, float]]:
        """Every legal move of ``d`` within the bound: (move, class, cost, estimate)."""
        estimate = self.estimator(d)
        for m in candidate_moves(d, kinds):
            mcls, n_after = preview(d, m)
            if bound is not None and n_after > bound:
                continue
            he = estimate(m, n_after)
            if he is not None:
                yield m, mcls, cost(cost_key(d, m, mcls)), he


def _search(
    start: Diagram,
    kinds: tuple[str, ...],
    cost: Cost,
    is_goal: Callable[[Diagram], bool],
    h: _Heuristic,
    k: int,
    max_crossings: int | None,
    budget: _Budget,
) -> list[_Label]:
    """Lazy K-best A* forwards: a move is priced from its parent (:func:`preview`) and only
    applied when its entry is popped; each state may be settled ``k`` times. A popped entry
    whose exact bound is larger than its estimate goes back on the heap.
    """
    tie = itertools.count()
    heap: list = [(h.exact(start), 0.0, next(tie), None, None, None, 0.0, 0.0)]
    settled: dict[Diagram, int] = {}
    goals: list[_Label] = []
    while heap and len(goals) < k:
        budget.spend()
        _f, g, _t, parent, move, cls, c, hx = heapq.heappop(heap)
        if parent is None:
            label = _Label(0.0, start, None, None)
        else:
            state = apply_move(parent.state, move).state
            if settled.get(state, 0) >= k:
                continue
            exact = h.exact(state)
            if exact > hx:
                heapq.heappush(heap, (g + exact, g, next(tie), parent, move, cls, c, exact))
                continue
            label = _Label(g, state, PlanStep(move, cls, c, state), parent)
        count = settled.get(label.state, 0)
        if count >= k:
            continue
        settled[label.state] = count + 1
        if is_goal(label.state):
            goals.append(label)
            continue
        for m, mcls, mc, he in h.expand(label.state, kinds, cost, max_crossings):
            if mc == math.inf:
                continue  # a forbidden move is never taken
            heapq.heappush(heap, (g + mc + he, g + mc, next(tie), label, m, mcls, mc, he))
    return goals


def _search_back(
    target: Diagram, start: Diagram, kinds, cost: Cost, k: int, budget: _Budget
) -> list[_Label]:
    """K-best Dijkstra backwards from ``target`` over predecessors (increasing move sets)."""
    tie = itertools.count()
    heap: list = [(0.0, next(tie), _Label(0.0, target, None, None))]
    settled: dict[Diagram, int] = {}
    goals: list[_Label] = []
    while heap and len(goals) < k:
        budget.spend()
        g, _t, label = heapq.heappop(heap)
        count = settled.get(label.state, 0)
        if count >= k:
            continue
        settled[label.state] = count + 1
        if label.state == start:
            goals.append(label)
            continue
        if label.state.n <= start.n:
            continue
        for step, pred, c in predecessors(label.state, kinds, cost):
            # The label's step is the forward move out of ``pred``, so unwinding from the
            # start's label reads the plan forwards.
            ps = PlanStep(step.move, step.cost_class, c, label.state)
            heapq.heappush(heap, (g + c, next(tie), _Label(g + c, pred, ps, label)))
    return goals


def _floor(cost: Cost, cost_class: str) -> float:
    """The least price of a class and its refined keys (what a lower bound may assume)."""
    return cost.floor(cost_class) if isinstance(cost, CostModel) else cost(cost_class)


def _cheapest(cost: Cost, classes: Iterable[str]) -> float:
    return min(_floor(cost, c) for c in classes)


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
    from knotplan.knots.invariants import parse_knot_name

    kt = parse_knot_name(name)
    return KnotGoal(kt.name, kt.crossing_number)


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
    deadline: float | None = None,
    max_expansions: int | None = None,
) -> list[Plan]:
    """The ``k`` cheapest plans from ``start`` to ``goal`` (a state, or a :class:`KnotGoal`).

    ``moves`` is a move-set name or kind list; ``None``/``"auto"`` picks the paper's increasing
    moves when the goal has more crossings (or is a knot type), their inverses when it has fewer,
    and both otherwise. Raises :class:`NoPlanError` when nothing is reachable within
    ``max_crossings`` (a bound below the target's crossing number is an error too), and
    :class:`SearchLimitError` when the search passes ``deadline`` (a :func:`time.monotonic`
    value) or ``max_expansions`` states taken off its queue before it has the plans.
    """
    if k < 1:
        raise NoPlanError("k must be at least 1")
    cost = cost or load_costs()
    kinds = choose_moves(start, goal, moves)
    budget = _Budget(deadline, max_expansions)
    if isinstance(goal, Diagram):
        if goal.surface != start.surface:
            raise NoPlanError("start and target must be on the same surface (plane or sphere)")
        labels = _plan_to_state(start, goal, kinds, cost, k, max_crossings, budget)
    else:
        labels = _plan_to_knot(start, goal, kinds, cost, k, max_crossings, budget)
    plans = []
    for label in labels:
        steps = _unwind(label)
        if not (isinstance(goal, Diagram) and _monotone_up(kinds)):
            steps.reverse()  # a backward search's labels already run from the start
        plans.append(Plan(start, tuple(steps), label.g))
    return plans


def _monotone_up(kinds: tuple[str, ...]) -> bool:
    return all(kk in _ADDS for kk in kinds)


def _plan_to_state(start, target, kinds, cost, k, max_crossings, budget) -> list[_Label]:
    if max_crossings is not None and max(start.n, target.n) > max_crossings:
        which = "target" if target.n >= start.n else "start"
        raise NoPlanError(
            f"the crossing bound {max_crossings} is below the {which}'s "
            f"{max(start.n, target.n)} crossings"
        )
    if _monotone_up(kinds):
        if target.n < start.n:
            raise NoPlanError(
                f"the target has {target.n} crossings, fewer than the start's {start.n}, and "
                f"{', '.join(kinds)} only add crossings (use --moves inverse or both)"
            )
        labels = _search_back(target, start, kinds, cost, k, budget)
        if not labels:
            raise NoPlanError(
                f"the target is not reachable from the start with {', '.join(kinds)} "
                f"(no sequence of these moves builds it)"
            )
        return labels
    bound = max_crossings if max_crossings is not None else max(start.n, target.n) + 1
    if target.n > bound or start.n > bound:
        raise NoPlanError(f"the crossing bound {bound} is below the start or target")

    labels = _search(start, kinds, cost, lambda d: d == target, _Heuristic(), k, bound, budget)
    if not labels:
        raise NoPlanError(
            f"no plan within {bound} crossings with {', '.join(kinds)} "
            f"(raise --max-crossings, or allow more moves)"
        )
    return labels


def _plan_to_knot(start, goal: KnotGoal, kinds, cost, k, max_crossings, budget) -> list[_Label]:
    bound = max_crossings if max_crossings is not None else max(start.n, goal.min_crossings) + 2
    if goal.min_crossings > bound:
        raise NoPlanError(
            f"knot {goal.name} needs at least {goal.min_crossings} crossings; "
            f"the bound {bound} is too low"
        )
    h = _KnotHeuristic(kinds, cost, goal, bound) if _monotone_up(kinds) else _Heuristic()
    labels = _search(start, kinds, cost, goal, h, k, bound, budget)
    if not labels:
        raise NoPlanError(
            f"no state with closure {goal.name} within {bound} crossings reachable with "
            f"{', '.join(kinds)} (raise --max-crossings)"
        )
    return labels


class _KnotHeuristic(_Heuristic):
    """Admissible, consistent lower bound for increasing moves towards a knot goal.

    Every kink must still be broken and every endpoint in an inner face must still cross out
    (faces only split, so nothing else brings an endpoint out); one cross does at most one of
    each, so at least ``max(kinks, inner ends)`` kink-breaking moves remain, plus one cheapest
    move per crossing still missing below the crossing number. Every move adds a crossing, so
    a state needing more such moves than the bound leaves room for is pruned.
    """

    def __init__(self, kinds: tuple[str, ...], cost: Cost, goal: KnotGoal, bound: int):
        self.per = _kink_break_cost(kinds, cost)
        self.cheapest = _cheapest(cost, _classes_of(kinds))
        self.goal, self.bound = goal, bound

    def _value(self, j: int, inner: int, n: int) -> float | None:
        crosses = max(j, inner)
        if crosses > self.bound - n:
            return None
        return self.per * crosses + self.cheapest * max(0, self.goal.min_crossings - n - crosses)

    def exact(self, d: Diagram) -> float:
        inner = 2 - d.endpoint_in_outer("I") - d.endpoint_in_outer("T")
        v = self._value(kinks(d), inner, d.n)
        return float("inf") if v is None else v

    def expand(self, d: Diagram, kinds, cost: Cost, bound: int | None):
        """The paper's moves, generated a segment at a time so hopeless groups are skipped."""
        if any(kk not in PAPER_MOVES for kk in kinds):
            yield from super().expand(d, kinds, cost, bound)
            return
        n1, nseg, j = d.n + 1, d.nsegments, kinks(d)
        if n1 > self.bound:
            return
        fi = d.face_index
        outer = fi[d.outer] if d.outer is not None else -1
        loops = {q + 2 for q in range(len(d.word) - 1) if d.word[q] == d.word[q + 1]}
        inner_i, inner_t = not d.endpoint_in_outer("I"), not d.endpoint_in_outer("T")
        price = {}

        def priced(cls: str) -> float:
            if cls not in price:
                price[cls] = cost(cls)
            return price[cls]

        if "R_I+" in kinds:
            for seg in range(1, nseg + 1):
                he = self._value(j + 1 - (seg in loops), inner_i + inner_t, n1)
                if he is None:
                    continue
                for side in ("l", "r"):
                    is_out = fi[dart(seg, side == "l")] == outer
                    for t in ("ccw", "cw") if is_out else (None,):
                        big = is_out and (side == "l") == (t == "cw")
                        cls = "RM_I+(out)" if big else "RM_I+(in)"
                        for sign in ("+", "-"):
                            m = Move("R_I+", (seg,), (side,), sign, t)
                            yield m, cls, priced(cost_key(d, m, cls)), he
        for kind, end, own in (("C_I+", dart(1, True), 1), ("C_T+", dart(nseg, True), nseg)):
            if kind not in kinds:
                continue
            face = fi[end]
            where = "out" if face == outer else "in"
            inner = (inner_i and kind != "C_I+") + (inner_t and kind != "C_T+")
            for seg in range(1, nseg + 1):
                he = self._value(j - (seg in loops) + (seg == own), inner, n1)
                if he is None:
                    continue
                for side in ("l", "r"):
                    if fi[dart(seg, side == "l")] != face:
                        continue
                    for t in ("ccw", "cw") if where == "out" else (None,):
                        for v in ("U", "L"):
                            cls = f"CR+({v},{where})"
                            m = Move(kind, (seg,), (side,), v, t)
                            yield m, cls, priced(cost_key(d, m, cls)), he

    def estimator(self, d: Diagram):
        j = kinks(d)
        inner_i, inner_t = not d.endpoint_in_outer("I"), not d.endpoint_in_outer("T")

        def estimate(m: Move, n_after: int) -> float | None:
            # A cross may take its own endpoint out; nothing else changes an endpoint's face
            # from inner to outer.
            inner = (inner_i and m.kind != "C_I+") + (inner_t and m.kind != "C_T+")
            return self._value(child_kinks(d, m, j), inner, n_after)

        return estimate


def _classes_of(kinds: tuple[str, ...]) -> list[str]:
    from knotplan.planning.costs import CLASSES

    prefix = {"R_I+": "RM_I+", "C_I+": "CR+", "C_T+": "CR+", "R_II+": "RM_II+"}
    return [c for c in CLASSES if any(c.startswith(prefix[k] + "(") for k in kinds)]


def search_tree(
    start: Diagram,
    goal: Diagram | KnotGoal,
    best: Plan,
    *,
    cost: Cost | None = None,
    moves=None,
    max_crossings: int | None = None,
    width: int = 6,
    deadline: float | None = None,
) -> dict:
    """The tree of Fig. 9/11: at each state of ``best``, the alternative moves and the cheapest
    total reachable through each (``None`` if the goal cannot be reached through it).
    Raises :class:`SearchLimitError` past ``deadline`` (a :func:`time.monotonic` value)."""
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
                rest = plan(
                    step.state, goal, cost=cost, moves=kinds, max_crossings=max_crossings,
                    deadline=deadline,
                )  # fmt: skip
                total: float | None = g + c + rest[0].total
            except SearchLimitError:
                raise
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
