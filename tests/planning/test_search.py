"""The planner: the paper's optimum, optimality against brute force, k-best, cost changes."""

from __future__ import annotations

import itertools

import pytest

from knotplan.core.diagram import Diagram
from knotplan.core.moves import PAPER_MOVES, apply_move, legal_steps
from knotplan.errors import NoPlanError
from knotplan.planning.costs import load_costs
from knotplan.planning.search import knot_goal, plan, search_tree
from knotplan.planning.targets import load_target


def test_check4_paper_plan_to_overhand():
    (p,) = plan(Diagram.straight(), load_target("overhand"))
    assert p.total == 17
    assert [str(s.move) for s in p.steps] == ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]
    assert str(p.first_move) == "R_I+(1,l,-,ccw)"


@pytest.mark.slow
def test_paper_optimum_survives_every_move_kind():
    (p,) = plan(Diagram.straight(), load_target("overhand"), moves="all", max_crossings=3)
    assert p.total == 17


def brute_force(start: Diagram, target: Diagram, cost, depth: int) -> float | None:
    """Cheapest total over every sequence of paper moves of exactly ``depth`` steps."""
    best = None
    frontier = [(start, 0.0)]
    for _ in range(depth):
        frontier = [
            (s.state, g + cost(s.cost_class))
            for d, g in frontier
            for s in legal_steps(d, PAPER_MOVES)
        ]
    for d, g in frontier:
        if d == target and (best is None or g < best):
            best = g
    return best


@pytest.mark.parametrize("seed", range(6))
def test_optimal_against_brute_force(seed):
    cost = load_costs()
    # Targets: every 2-crossing state reached by a deterministic pseudo-random pair of moves.
    first = legal_steps(Diagram.straight(), PAPER_MOVES)
    a = first[(seed * 7) % len(first)].state
    second = legal_steps(a, PAPER_MOVES)
    target = second[(seed * 11) % len(second)].state
    (p,) = plan(Diagram.straight(), target, cost=cost)
    assert p.total == brute_force(Diagram.straight(), target, cost, 2)


def test_k_best_plans_are_distinct_and_ordered():
    plans = plan(Diagram.straight(), load_target("overhand"), k=6)
    totals = [p.total for p in plans]
    assert totals == sorted(totals) and totals[0] == 17 and len(plans) == 6
    seqs = [tuple(str(s.move) for s in p.steps) for p in plans]
    assert len(set(seqs)) == len(seqs)


def test_every_plan_replays_to_its_target():
    target = load_target("overhand")
    for p in plan(Diagram.straight(), target, k=5):
        d = Diagram.straight()
        for s in p.steps:
            d = apply_move(d, s.move).state
            assert d == s.state
        assert d == target


def test_changing_a_cost_changes_the_plan():
    cost = load_costs()
    dearer_kink = cost.with_costs({"RM_I+(in)": 10})
    (p,) = plan(Diagram.straight(), load_target("overhand"), cost=dearer_kink)
    # With kinks at 10 the three-cross route (8 + 8 + 6 = 22) beats 10 + 8 + 8.
    assert p.total == 22
    assert all(s.move.kind != "R_I+" for s in p.steps)


def test_untying_uses_the_inverse_moves():
    (p,) = plan(load_target("overhand"), Diagram.straight())
    assert p.total == 17
    assert [s.move.kind for s in p.steps] == ["C_T-", "C_T-", "R_I-"]


def test_increasing_moves_cannot_untie():
    with pytest.raises(NoPlanError, match="only add crossings"):
        plan(load_target("overhand"), Diagram.straight(), moves="paper")


def test_unreachable_within_bound():
    with pytest.raises(NoPlanError, match="bound"):
        plan(Diagram.straight(), load_target("overhand"), moves="both", max_crossings=2)


def test_search_tree_marks_the_plan():
    target = load_target("overhand")
    (p,) = plan(Diagram.straight(), target)
    tree = search_tree(Diagram.straight(), target, p)
    assert [lvl[0]["move"] for lvl in tree["levels"]] == [str(s.move) for s in p.steps]
    assert all(lvl[0]["on_plan"] for lvl in tree["levels"])
    totals = [a["best_total"] for lvl in tree["levels"] for a in lvl]
    assert min(t for t in totals if t is not None) == 17


def test_plans_are_deterministic():
    runs = [
        [
            tuple(str(s.move) for s in p.steps)
            for p in plan(Diagram.straight(), load_target("overhand"), k=4)
        ]
        for _ in range(2)
    ]
    assert runs[0] == runs[1]
    assert list(itertools.chain(*runs))


def cheapest_by_dp(goal, bound: int) -> float:
    """Slow reference: cheapest cost to any goal state, by DP over every state level by level."""
    cost = load_costs()
    level = {Diagram.straight(): 0.0}
    best = float("inf")
    for n in range(bound + 1):
        for d, g in level.items():
            if d.n >= goal.min_crossings and d.outer is not None and goal_ignoring_kinks(goal, d):
                best = min(best, g)
        if n == bound:
            break
        nxt: dict[Diagram, float] = {}
        for d, g in level.items():
            for s in legal_steps(d, PAPER_MOVES):
                c = g + cost(s.cost_class)
                if c < nxt.get(s.state, float("inf")):
                    nxt[s.state] = c
        level = nxt
    return best


def goal_ignoring_kinks(goal, d: Diagram) -> bool:
    """Closure test without the planner's no-kink restriction (which the DP must justify)."""
    from knotplan.knots.invariants import knot_type

    if not (d.endpoint_in_outer("I") and d.endpoint_in_outer("T")):
        return False
    kt = knot_type(list(d.word), list(d.over), list(d.signs))
    return kt is not None and kt.name == goal.name


def test_knot_plan_is_optimal_against_dp():
    goal = knot_goal("m3_1")
    (p,) = plan(Diagram.straight(), goal, max_crossings=3)
    assert p.total == cheapest_by_dp(goal, 3) == 17
    assert goal(p.end)


@pytest.mark.slow
def test_figure_eight_plan_is_optimal_against_dp():
    goal = knot_goal("4_1")
    (p,) = plan(Diagram.straight(), goal, max_crossings=4)
    assert p.total == cheapest_by_dp(goal, 4)


def test_knot_goal_finds_the_shipped_figure_eight():
    (p,) = plan(Diagram.straight(), knot_goal("4_1"), max_crossings=4)
    assert p.total == 18
    assert p.end == load_target("figure-eight")


def test_knot_k_best_are_ordered_goals():
    goal = knot_goal("m3_1")
    plans = plan(Diagram.straight(), goal, max_crossings=3, k=3)
    assert [p.total for p in plans] == sorted(p.total for p in plans)
    assert all(goal(p.end) for p in plans)
    assert len({tuple(str(s.move) for s in p.steps) for p in plans}) == 3


def test_knot_bound_too_low():
    with pytest.raises(NoPlanError, match="too low"):
        plan(Diagram.straight(), knot_goal("4_1"), max_crossings=3)


def _keys(p) -> list[str]:
    from knotplan.core.moves import cost_key

    states = [p.start, *(s.state for s in p.steps)]
    return [cost_key(d, s.move, s.cost_class) for d, s in zip(states, p.steps, strict=False)]


def _paid(p, cost) -> float:
    return sum(cost(key) for key in _keys(p))


#: Table I's cheapest 4_1 state and plan (cost 18) twist an inner segment at step 2.
FIGURE_EIGHT_18 = "po:1L2U3L4U2L1U4L3U:--++:1"


def _refined(inner: float | None):
    table = load_costs()
    return table if inner is None else table.with_costs({"RM_I+(in):inner": inner})


@pytest.mark.parametrize("inner, best", [(None, 18.0), (50.0, 23.0), (0.5, 17.5)])
def test_a_refined_price_is_what_a_plan_pays_and_can_change_it(inner, best):
    """To the 4_1 state of Table I's cheapest plan: with the inner twist priced at 50 the
    plan leaves it out (23), at 0.5 it keeps it (17.5); each total is what its keys cost."""
    from knotplan.core.canonical import from_code

    cost = _refined(inner)
    (p,) = plan(Diagram.straight(), from_code(FIGURE_EIGHT_18)[0], cost=cost)
    assert p.total == _paid(p, cost) == best
    assert ("RM_I+(in):inner" in _keys(p)) == (inner != 50.0)


@pytest.mark.slow  # three knot-type searches of 5-10 s each
@pytest.mark.parametrize("inner, best", [(None, 18.0), (50.0, 23.0), (0.5, 17.5)])
def test_a_knot_search_prices_refined_keys_and_stays_exact(inner, best):
    """The knot-type search prices moves by key too, and its lower bound uses the cheapest
    key of a class, so a cheaper refinement still gives the cheapest plan."""
    cost = _refined(inner)
    (p,) = plan(Diagram.straight(), knot_goal("4_1"), cost=cost)
    assert p.total == _paid(p, cost) == best
    assert ("RM_I+(in):inner" in _keys(p)) == (inner != 50.0)


def test_the_knot_search_prices_an_own_segment_cross_by_its_key():
    """With kinks dear (20), Table I's cheapest trefoil makes its first kink as a Cross over the
    end's own segment; with that key priced at 50 the kink is made as a kink instead."""
    dear_kinks = load_costs().with_costs({"RM_I+(in)": 20.0})
    own = {f"CR+({v},out):own": 50.0 for v in "UL"}
    for cost, first in ((dear_kinks, "CR+(U,out):own"), (dear_kinks.with_costs(own), "RM_I+(in)")):
        (p,) = plan(Diagram.straight(), knot_goal("3_1"), cost=cost)
        assert _keys(p)[0] == first and p.total == _paid(p, cost)
