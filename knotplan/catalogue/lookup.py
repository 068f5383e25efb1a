"""Plans answered from a catalogue where it holds them, by the search where it does not.

A catalogue built with the same moves and costs stores, for every state, the cheapest cost from
the straight string and the move that reaches it, so a plan from straight is a walk back along
stored predecessors. The walk is replayed on the model (:func:`~knotplan.core.moves.apply_move`):
a catalogue that disagrees with the model is not trusted and the search answers instead.
"""

from __future__ import annotations

from knotplan.catalogue.read import cheapest_with_knot, find_state, plan_to
from knotplan.catalogue.store import Catalogue, open_catalogue
from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_move, cost_key
from knotplan.core.notation import format_code, parse_move
from knotplan.errors import CatalogueError
from knotplan.planning.costs import CostModel
from knotplan.planning.plan import Plan, PlanStep
from knotplan.planning.search import KnotGoal, choose_moves, plan


def _usable(cat: Catalogue, start: Diagram, kinds, cost) -> bool:
    """The catalogue answers "from straight" with exactly these moves and costs (plane,
    oriented)."""
    s = cat.settings
    return (
        start == Diagram.straight("plane")
        and isinstance(cost, CostModel)
        and (s.surface, s.ends) == ("plane", "oriented")
        and set(s.moves) == set(kinds)
        and s.costs.as_dict() == cost.as_dict()
    )


def _replay(cat: Catalogue, sid: int, start: Diagram, cost: CostModel) -> Plan:
    steps, state = [], start
    for text, _cls, _c, _code in plan_to(cat, sid):
        step = apply_move(state, parse_move(text))
        price = cost(cost_key(state, step.move, step.cost_class))
        steps.append(PlanStep(step.move, step.cost_class, price, step.state))
        state = step.state
    return Plan(start, tuple(steps), sum(x.cost for x in steps))


def stored_plan(path, start: Diagram, goal: Diagram, kinds, cost) -> Plan | None:
    """A stored plan from straight, when the catalogue was built with the query's moves and
    costs (plane, oriented) and holds the goal; otherwise None."""
    cat = open_catalogue(path)
    if not _usable(cat, start, kinds, cost) or goal.n > cat.settings.max_crossings:
        return None
    try:
        sid = find_state(cat, format_code(goal))
    except CatalogueError:
        return None
    found = _replay(cat, sid, start, cost)
    return found if found.end == goal else None


def stored_knot_plan(path, start: Diagram, goal: KnotGoal, kinds, cost, bound: int) -> Plan | None:
    """The cheapest stored state with closure ``goal`` within ``bound`` crossings, when the
    catalogue holds every state up to ``bound`` with these moves and costs; otherwise None."""
    cat = open_catalogue(path)
    if not _usable(cat, start, kinds, cost) or bound > cat.settings.max_crossings:
        return None
    sid = cheapest_with_knot(cat, goal.name, bound)
    if sid is None:
        return None
    found = _replay(cat, sid, start, cost)
    return found if goal(found.end) else None


def plan_with_catalogue(
    catalogue,
    start: Diagram,
    goal: Diagram | KnotGoal,
    *,
    cost: CostModel,
    moves=None,
    max_crossings: int | None = None,
    k: int = 1,
    deadline: float | None = None,
    max_expansions: int | None = None,
) -> list[Plan]:
    """:func:`knotplan.planning.search.plan`, answered from ``catalogue`` (a path) when it can
    be; the answer's cost is the same either way. ``deadline`` and ``max_expansions`` bound
    the search when the catalogue cannot answer."""
    kinds = choose_moves(start, goal, moves)
    if k == 1 and isinstance(goal, Diagram):
        bound_ok = max_crossings is None or max(start.n, goal.n) <= max_crossings
        hit = stored_plan(catalogue, start, goal, kinds, cost)
        if hit is not None and bound_ok:
            return [hit]
    elif k == 1:
        bound = max_crossings if max_crossings is not None else goal.min_crossings + 2
        hit = stored_knot_plan(catalogue, start, goal, kinds, cost, bound)
        if hit is not None:
            return [hit]
    return plan(
        start, goal, cost=cost, moves=moves, max_crossings=max_crossings, k=k,
        deadline=deadline, max_expansions=max_expansions,
    )  # fmt: skip
