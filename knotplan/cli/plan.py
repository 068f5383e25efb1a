"""The ``plan`` command: minimum-cost plans to a state or a knot type."""

from __future__ import annotations

import time

import click

from knotplan.cli.options import (
    costs_option,
    domain_errors,
    emit_json,
    json_option,
    layout_limit,
    surface_option,
)
from knotplan.cli.render import render_costs, render_plan, render_tree
from knotplan.errors import KnotplanError, SearchLimitError
from knotplan.files import check_not_input
from knotplan.limits import PLAN_MAX_EXPANSIONS, PLAN_TIMEOUT_S
from knotplan.planning.costs import cost_report, load_costs
from knotplan.planning.search import knot_goal, plan, search_tree
from knotplan.planning.targets import resolve_state


def _plans(s, goal, cost, move_set, max_crossings, k, catalog_path, budget):
    if catalog_path is None:
        return plan(s, goal, cost=cost, moves=move_set, max_crossings=max_crossings, k=k, **budget)
    from knotplan.catalogue.lookup import plan_with_catalogue

    return plan_with_catalogue(
        catalog_path, s, goal, cost=cost, moves=move_set, max_crossings=max_crossings, k=k,
        **budget,
    )  # fmt: skip


def _draw(best, path: str, inputs) -> None:
    from knotplan.geometry.draw import draw_plan

    states = [best.start, *[st.state for st in best.steps]]
    for d in states:
        layout_limit(d)
    check_not_input(path, inputs)
    draw_plan(states, [str(st.move) for st in best.steps], [st.cost for st in best.steps], path)


def _ran_out(exc: SearchLimitError, timeout: float, budget: int) -> KnotplanError:
    return SearchLimitError(
        f"no plan within --timeout {timeout:g} s and --max-expansions {budget:,} ({exc}); "
        "allow more"
    )


@click.command(name="plan")
@click.option("--from", "start", help="Start state (default: straight).")
@click.option("--to", "target", help="Target state (name or code).")
@click.option("--knot", help="Target knot type of the closure, e.g. 3_1, m3_1, 4_1.")
@costs_option
@click.option(
    "--moves",
    "move_set",
    default="auto",
    show_default=True,
    help="auto, paper, inverse, both, all, or a comma list of kinds.",
)
@click.option("--max-crossings", type=click.IntRange(0, 12), help="Crossing bound of the search.")
@click.option(
    "-k", "k", type=click.IntRange(1, 100), default=1, show_default=True,
    help="Number of cheapest distinct plans.",
)  # fmt: skip
@click.option(
    "--catalog",
    "catalog_path",
    type=click.Path(),
    help="Catalogue to speed up the search (never changes the answer).",
)
@click.option(
    "--timeout",
    type=click.FloatRange(0, 86400, min_open=True),
    default=PLAN_TIMEOUT_S,
    show_default=True,
    metavar="SECONDS",
    help="Give up (one line, exit 1) when the search has run this long.",
)
@click.option(
    "--max-expansions", type=click.IntRange(1, None), default=PLAN_MAX_EXPANSIONS,
    show_default=True, help="Give up (one line, exit 1) past this many expansions (bounds memory).",
)  # fmt: skip
@click.option("--tree", is_flag=True, help="Draw the search tree around the optimum.")
@click.option(
    "--draw", "draw_path", type=click.Path(dir_okay=False), help="Draw the plan (SVG/PNG)."
)
@surface_option
@json_option
@domain_errors
def plan_cmd(
    start, target, knot, costs_path, move_set, max_crossings, k, catalog_path, timeout,
    max_expansions, tree, draw_path, surface, as_json,
) -> None:  # fmt: skip
    """Minimum-cost plan from --from to --to (a state) or --knot (a knot type).

    The search gives up after --timeout seconds (default 60) or --max-expansions states taken
    off its queue (default 1,000,000, about 2 GB) with a one-line error.

    \b
    Example (the paper's overhand knot, cost 17, with the tree of Fig. 11):
        knotplan plan --to overhand --tree
        knotplan plan --knot 4_1 --max-crossings 6 --json
        knotplan plan --knot 6_1 --catalog knotplan.catalogue
    """
    if (target is None) == (knot is None):
        raise KnotplanError("give exactly one of --to STATE or --knot TYPE")
    cost = load_costs(costs_path)
    s = resolve_state(start, surface=surface)
    goal = resolve_state(target, surface=surface) if target is not None else knot_goal(knot)
    budget = {"deadline": time.monotonic() + timeout, "max_expansions": max_expansions}
    try:
        plans = _plans(s, goal, cost, move_set, max_crossings, k, catalog_path, budget)
        tree_rec = None
        if tree:
            tree_rec = search_tree(
                s, goal, plans[0], cost=cost, moves=move_set, max_crossings=max_crossings,
                deadline=budget["deadline"],
            )  # fmt: skip
    except SearchLimitError as exc:
        raise _ran_out(exc, timeout, max_expansions) from None
    recs = [p.to_dict("oriented") for p in plans]
    if draw_path:
        _draw(plans[0], draw_path, (costs_path, catalog_path))
    if as_json:
        out = dict(recs[0])
        out.update({"costs": cost.name, "moves": move_set})
        if k > 1:
            out["plans"] = recs
        if tree_rec is not None:
            out["tree"] = tree_rec
        emit_json(out)
        return
    for i, rec in enumerate(recs, 1):
        render_plan(rec, f"plan {i} of {len(recs)}" if k > 1 else "cheapest plan")
    if tree_rec is not None:
        render_tree(tree_rec)


@click.command(name="costs")
@click.argument("model", required=False)
@json_option
@domain_errors
def costs_cmd(model: str | None, as_json: bool) -> None:
    """Every cost key of MODEL (a cost TOML or a shipped model's name; default: Table I) with
    its cost, Table I's, and for a calibrated model the rate measured on the arm.

    \b
    Example:
        knotplan costs rv6sl-calibrated
        knotplan costs cal.toml --json
    """
    rec = cost_report(model)
    if as_json:
        emit_json(rec)
        return
    render_costs(rec)
