"""Plans answered from a catalogue where it holds them, by the search where it does not.

A catalogue built with the same moves and costs stores, for every state, the cheapest cost from
the straight string and the move that reaches it, so a plan from straight is a walk back along
stored predecessors. The walk is replayed on the model (:func:`~knotplan.core.moves.apply_move`):
a catalogue that disagrees with the model is not trusted and the search answers instead.
"""

from __future__ import annotations

from knotplan.catalogue.store import open_catalogue, plan_from_straight, settings_of
from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_move
from knotplan.core.notation import format_code, parse_move
from knotplan.errors import CatalogueError
from knotplan.planning.costs import CostModel
from knotplan.planning.plan import Plan, PlanStep
from knotplan.planning.search import KnotGoal, choose_moves, plan


def stored_plan(path, start: Diagram, goal: Diagram, kinds, cost) -> Plan | None:
    """A stored plan from straight, when the catalogue was built with the query's moves and
    costs (plane, oriented) and holds the goal; otherwise None."""
    if start != Diagram.straight(start.surface) or not isinstance(cost, CostModel):
        return None
    conn = open_catalogue(path)
    try:
        s = settings_of(conn)
        same = (
            (s.surface, s.ends) == (goal.surface, "oriented")
            and set(s.moves) == set(kinds)
            and s.costs.as_dict() == cost.as_dict()
            and goal.n <= s.max_crossings
        )
        if not same:
            return None
        try:
            found = plan_from_straight(conn, format_code(goal))
        except CatalogueError:
            return None
    finally:
        conn.close()
    steps, state = [], start
    for text, _cls, _c, _code in found:
        step = apply_move(state, parse_move(text))
        steps.append(PlanStep(step.move, step.cost_class, cost(step.cost_class), step.state))
        state = step.state
    if state != goal:
        return None
    return Plan(start, tuple(steps), sum(x.cost for x in steps))


def plan_with_catalogue(
    catalogue,
    start: Diagram,
    goal: Diagram | KnotGoal,
    *,
    cost: CostModel,
    moves=None,
    max_crossings: int | None = None,
    k: int = 1,
) -> list[Plan]:
    """:func:`knotplan.planning.search.plan`, answered from ``catalogue`` (a path) when it can
    be; the answer is the same either way."""
    if isinstance(goal, Diagram) and k == 1:
        bound_ok = max_crossings is None or max(start.n, goal.n) <= max_crossings
        hit = stored_plan(catalogue, start, goal, choose_moves(start, goal, moves), cost)
        if hit is not None and bound_ok:
            return [hit]
    return plan(start, goal, cost=cost, moves=moves, max_crossings=max_crossings, k=k)
