"""Commands on single states: ``show``, ``apply``, ``moves``, ``targets``."""

from __future__ import annotations

import itertools

import click

from knotplan.cli.options import costs_option, domain_errors, emit_json, json_option, state_options
from knotplan.cli.render import console, render_moves, render_state, render_targets
from knotplan.core.canonical import canonical_code
from knotplan.core.describe import describe
from knotplan.core.moves import (
    apply_move,
    apply_moves,
    candidate_moves,
    cost_key,
    count_moves,
    parse_kinds,
)
from knotplan.core.notation import parse_moves
from knotplan.errors import NotationError
from knotplan.limits import MOVES_LIST_DEFAULT
from knotplan.planning.costs import cost_json, load_costs
from knotplan.planning.targets import resolve_state, target_table


@click.command()
@click.argument("state", required=False)
@state_options
@json_option
@domain_errors
def show(state, pdata, faces, surface, ends, as_json) -> None:
    """Show STATE (a target name such as overhand, or a state code): P-data, Face List, code.

    \b
    Example:
        knotplan show overhand
        knotplan show po:1U2L3U1L2U3L:---:1 --json
    """
    rec = describe(resolve_state(state, pdata, faces, surface, ends), ends)
    emit_json(rec) if as_json else render_state(rec)


@click.command()
@click.argument("moves", nargs=-1, required=True)
@click.option("--from", "start", help="Start state (default: straight).")
@state_options
@json_option
@domain_errors
def apply(moves, start, pdata, faces, surface, ends, as_json) -> None:
    """Apply MOVES in order and show the result.

    \b
    Example (the paper's Fig. 7 state):
        knotplan apply 'R_I+(1,l,-,ccw)' 'C_T+(2,r,U,ccw)'
    """
    state = resolve_state(start, pdata, faces, surface, ends)
    parsed = parse_moves(list(moves))
    if not parsed:
        raise NotationError("no move given (e.g. knotplan apply 'R_I+(1,l,-,ccw)')")
    done = apply_moves(state, parsed, numbered=True)
    steps = [
        {"move": str(s.move), "class": s.cost_class, "state": describe(s.state, ends)} for s in done
    ]
    final = describe(done[-1].state if done else state, ends)
    if as_json:
        emit_json({"steps": steps, "state": final})
        return
    for i, s in enumerate(steps, 1):
        console.print(f"{i}. {s['move']}  [dim]{s['class']}[/dim]  {s['state']['face_list']}")
    render_state(final, "result")


@click.command(name="moves")
@click.argument("state", required=False)
@state_options
@click.option("--kinds", help="Comma-separated move kinds (default: all).")
@costs_option
@click.option(
    "--limit",
    type=click.IntRange(0, None),
    default=MOVES_LIST_DEFAULT,
    show_default=True,
    help="List at most this many moves (all are counted); 0 lists every one.",
)
@json_option
@domain_errors
def moves_cmd(state, pdata, faces, surface, ends, kinds, costs_path, limit, as_json) -> None:
    """Every legal move from STATE with its cost class, cost and resulting Face List.

    \b
    Example (the untying moves of the overhand knot):
        knotplan moves overhand --kinds R_I-,C_I-,C_T-
    """
    cost = load_costs(costs_path)
    d = resolve_state(state, pdata, faces, surface, ends)
    chosen = parse_kinds(kinds)
    total = count_moves(d, chosen)
    listed = itertools.islice(candidate_moves(d, chosen), limit or None)
    rows = []
    for m in listed:
        step = apply_move(d, m)
        rows.append(
            {
                "move": str(step.move),
                "class": step.cost_class,
                "cost": cost_json(cost(cost_key(d, m, step.cost_class))),
                "face_list": step.state.face_list_text(),
                "code": canonical_code(step.state, step.state.surface, ends),
            }
        )
    if as_json:
        emit_json({"state": describe(d, ends)["code"], "moves": rows, "count": total})
        return
    render_moves(rows, total)


@click.command()
@json_option
@domain_errors
def targets(as_json) -> None:
    """The named target states shipped in catalog/targets/ with their knot types.

    \b
    Example:
        knotplan targets --json
    """
    rows = target_table()
    emit_json(rows) if as_json else render_targets(rows)
