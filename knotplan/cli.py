"""The ``knotplan`` command line: parses, calls the library, renders with rich (or ``--json``).

Domain errors (:class:`~knotplan.errors.KnotplanError`) become one-line ``click`` errors with
exit status 1; nothing here holds domain logic.
"""

from __future__ import annotations

import functools
import json
import sys

import click
from rich.console import Console
from rich.table import Table

from knotplan.describe import describe
from knotplan.errors import KnotplanError
from knotplan.moves import apply_move, legal_steps
from knotplan.notation import parse_moves
from knotplan.targets import resolve_state

console = Console(highlight=False)


def domain_errors(fn):
    """Turn knotplan's named errors into a clear one-line message and a non-zero exit."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except KnotplanError as exc:
            raise click.ClickException(str(exc)) from None
        except OSError as exc:
            raise click.ClickException(f"{exc.filename or ''}: {exc.strerror}".strip(": ")) from None

    return wrapper


def emit_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2))


def state_options(fn):
    """``--pdata/--faces/--surface/--ends``: how a STATE is given and canonicalised."""
    fn = click.option("--ends", type=click.Choice(["oriented", "unoriented"]), default="oriented",
                      show_default=True, help="Whether the two endpoints are told apart.")(fn)
    fn = click.option("--surface", type=click.Choice(["plane", "sphere"]), default="plane",
                      show_default=True, help="Plane (outer face marked) or sphere.")(fn)
    fn = click.option("--faces", help="Face List in the paper's notation (with --pdata).")(fn)
    fn = click.option("--pdata", help="P-data rows separated by ';' (instead of STATE).")(fn)
    return fn


def render_state(rec: dict, title: str | None = None) -> None:
    """Print a state record as the paper shows it: P-data matrix, Face List, endpoints."""
    if title:
        console.print(f"[bold]{title}[/bold]")
    if rec["crossings"]:
        table = Table(show_header=False, box=None, padding=(0, 1))
        labels = ["passage", "crossing", "sign", "U/L", "value"]
        for label, row in zip(labels, rec["pdata"], strict=True):
            table.add_row(f"[dim]{label}[/dim]", *[str(x) for x in row])
        console.print(table)
    else:
        console.print("P-data: [] (no crossings)")
    console.print(f"Face List: {rec['face_list']}")
    ends = rec["endpoints"]
    where = {k: f"{v['face']} ({'outer' if v['outer'] else 'inner'})" for k, v in ends.items()}
    console.print(f"endpoints: I in {where['I']}, T in {where['T']}")
    if rec["crossings"]:
        console.print(f"Gauss word: {rec['gauss_word']}   writhe: {rec['writhe']}")
    console.print(f"code: {rec['code']}")


@click.group()
@click.version_option(package_name="knotplan")
def main() -> None:
    """Knot-state explorer and planner for robot string tying (P-data + Face List)."""


@main.command()
@click.argument("state", required=False)
@state_options
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def show(state, pdata, faces, surface, ends, as_json) -> None:
    """Show STATE (a target name such as overhand, or a state code): P-data, Face List, code."""
    rec = describe(resolve_state(state, pdata, faces, surface, ends), ends)
    emit_json(rec) if as_json else render_state(rec)


@main.command()
@click.argument("moves", nargs=-1, required=True)
@click.option("--from", "start", help="Start state (default: straight).")
@state_options
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def apply(moves, start, pdata, faces, surface, ends, as_json) -> None:
    """Apply MOVES in order (e.g. 'R_I+(1,l,-,ccw)' 'C_T+(2,r,U,ccw)') and show the result."""
    state = resolve_state(start, pdata, faces, surface, ends)
    steps = []
    for i, m in enumerate(parse_moves(list(moves)), 1):
        try:
            step = apply_move(state, m)
        except KnotplanError as exc:
            raise KnotplanError(f"step {i}: {exc}") from None
        state = step.state
        steps.append({"move": str(m), "class": step.cost_class, "state": describe(state, ends)})
    if as_json:
        emit_json({"steps": steps, "state": describe(state, ends)})
        return
    for i, s in enumerate(steps, 1):
        console.print(f"{i}. {s['move']}  [dim]{s['class']}[/dim]  {s['state']['face_list']}")
    render_state(describe(state, ends), "result")


@main.command(name="moves")
@click.argument("state", required=False)
@state_options
@click.option("--kinds", help="Comma-separated move kinds (default: all).")
@click.option("--costs", "costs_path", type=click.Path(dir_okay=False), help="Cost model TOML.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def moves_cmd(state, pdata, faces, surface, ends, kinds, costs_path, as_json) -> None:
    """Every legal move from STATE with its cost class, cost and resulting Face List."""
    from knotplan.costs import load_costs
    from knotplan.moves import ALL_KINDS

    cost = load_costs(costs_path)
    d = resolve_state(state, pdata, faces, surface, ends)
    chosen = ALL_KINDS if not kinds else tuple(k.strip() for k in kinds.split(","))
    bad = [k for k in chosen if k not in ALL_KINDS]
    if bad:
        raise KnotplanError(f"unknown move kind {bad[0]!r} (known: {', '.join(ALL_KINDS)})")
    rows = [
        {"move": str(s.move), "class": s.cost_class, "cost": cost(s.cost_class),
         "face_list": s.state.face_list_text(), "code": describe(s.state, ends)["code"]}
        for s in legal_steps(d, chosen)
    ]
    if as_json:
        emit_json({"state": describe(d, ends)["code"], "moves": rows})
        return
    table = Table("move", "class", "cost", "result Face List")
    for r in rows:
        table.add_row(r["move"], r["class"], f"{r['cost']:g}", r["face_list"])
    console.print(table)
    console.print(f"{len(rows)} legal moves")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
