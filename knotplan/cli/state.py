"""Commands on single states: ``show``, ``apply``, ``moves``, ``targets``."""

from __future__ import annotations

import click

from knotplan.cli.options import costs_option, domain_errors, emit_json, json_option, state_options
from knotplan.cli.render import console, render_moves, render_state, render_targets
from knotplan.core.describe import describe
from knotplan.core.moves import apply_moves, legal_steps, parse_kinds
from knotplan.core.notation import parse_moves
from knotplan.planning.costs import load_costs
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
    done = apply_moves(state, parse_moves(list(moves)), numbered=True)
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
@json_option
@domain_errors
def moves_cmd(state, pdata, faces, surface, ends, kinds, costs_path, as_json) -> None:
    """Every legal move from STATE with its cost class, cost and resulting Face List.

    \b
    Example (the untying moves of the overhand knot):
        knotplan moves overhand --kinds R_I-,C_I-,C_T-
    """
    cost = load_costs(costs_path)
    d = resolve_state(state, pdata, faces, surface, ends)
    rows = [
        {
            "move": str(s.move),
            "class": s.cost_class,
            "cost": cost(s.cost_class),
            "face_list": s.state.face_list_text(),
            "code": describe(s.state, ends)["code"],
        }
        for s in legal_steps(d, parse_kinds(kinds))
    ]
    if as_json:
        emit_json({"state": describe(d, ends)["code"], "moves": rows})
        return
    render_moves(rows)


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
