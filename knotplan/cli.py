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
            raise click.ClickException(
                f"{exc.filename or ''}: {exc.strerror}".strip(": ")
            ) from None

    return wrapper


def emit_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2))


def state_options(fn):
    """``--pdata/--faces/--surface/--ends``: how a STATE is given and canonicalised."""
    fn = click.option(
        "--ends",
        type=click.Choice(["oriented", "unoriented"]),
        default="oriented",
        show_default=True,
        help="Whether the two endpoints are told apart.",
    )(fn)
    fn = click.option(
        "--surface",
        type=click.Choice(["plane", "sphere"]),
        default="plane",
        show_default=True,
        help="Plane (outer face marked) or sphere.",
    )(fn)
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
        {
            "move": str(s.move),
            "class": s.cost_class,
            "cost": cost(s.cost_class),
            "face_list": s.state.face_list_text(),
            "code": describe(s.state, ends)["code"],
        }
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


# --- planner commands ---
def plan_record(p, ends: str) -> dict:
    """A plan as JSON: also the input format of ``knotplan execute``."""
    running = 0.0
    steps = []
    for s in p.steps:
        running += s.cost
        steps.append(
            {
                "move": str(s.move),
                "class": s.cost_class,
                "cost": s.cost,
                "total": running,
                "state": describe(s.state, ends),
            }
        )
    return {
        "start": describe(p.start, ends),
        "total_cost": p.total,
        "steps": steps,
        "first_move": str(p.first_move) if p.first_move else None,
    }


def render_plan(rec: dict, title: str) -> None:
    table = Table("step", "move", "class", "cost", "total", "resulting Face List", title=title)
    for i, s in enumerate(rec["steps"], 1):
        table.add_row(
            str(i),
            s["move"],
            s["class"],
            f"{s['cost']:g}",
            f"{s['total']:g}",
            s["state"]["face_list"],
        )
    console.print(table)
    console.print(f"total cost: [bold]{rec['total_cost']:g}[/bold]")
    if rec["first_move"]:
        console.print(f"first operation to execute: [bold]{rec['first_move']}[/bold]")
    else:
        console.print("the start already is the target: nothing to do")


@main.command(name="plan")
@click.option("--from", "start", help="Start state (default: straight).")
@click.option("--to", "target", help="Target state (name or code).")
@click.option("--knot", help="Target knot type of the closure, e.g. 3_1, m3_1, 4_1.")
@click.option("--costs", "costs_path", type=click.Path(dir_okay=False), help="Cost model TOML.")
@click.option(
    "--moves",
    "move_set",
    default="auto",
    show_default=True,
    help="auto, paper, inverse, both, all, or a comma list of kinds.",
)
@click.option("--max-crossings", type=click.IntRange(0, 12), help="Crossing bound of the search.")
@click.option(
    "-k",
    "k",
    type=click.IntRange(1, 100),
    default=1,
    show_default=True,
    help="Number of cheapest distinct plans.",
)
@click.option(
    "--catalog",
    "catalog_path",
    type=click.Path(dir_okay=False),
    help="Catalogue to speed up the search (never changes the answer).",
)
@click.option("--tree", is_flag=True, help="Draw the search tree around the optimum.")
@click.option(
    "--draw", "draw_path", type=click.Path(dir_okay=False), help="Draw the plan (SVG/PNG)."
)
@click.option(
    "--surface", type=click.Choice(["plane", "sphere"]), default="plane", show_default=True
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def plan_cmd(
    start,
    target,
    knot,
    costs_path,
    move_set,
    max_crossings,
    k,
    catalog_path,
    tree,
    draw_path,
    surface,
    as_json,
) -> None:
    """Minimum-cost plan from --from to --to (a state) or --knot (a knot type)."""
    from knotplan.costs import load_costs
    from knotplan.planner import knot_goal, plan, search_tree

    if (target is None) == (knot is None):
        raise KnotplanError("give exactly one of --to STATE or --knot TYPE")
    cost = load_costs(costs_path)
    s = resolve_state(start, surface=surface)
    goal = resolve_state(target, surface=surface) if target is not None else knot_goal(knot)
    plans = plan(
        s, goal, cost=cost, moves=move_set, max_crossings=max_crossings, k=k, catalogue=catalog_path
    )
    recs = [plan_record(p, "oriented") for p in plans]
    if draw_path:
        from knotplan.draw import draw_plan

        best = plans[0]
        draw_plan(
            [best.start, *[st.state for st in best.steps]],
            [str(st.move) for st in best.steps],
            [st.cost for st in best.steps],
            draw_path,
        )
    tree_rec = (
        search_tree(s, goal, plans[0], cost=cost, moves=move_set, max_crossings=max_crossings)
        if tree
        else None
    )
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


def render_tree(rec: dict) -> None:
    """The search tree around the optimum, like the paper's Fig. 9/11."""
    from rich.tree import Tree

    root = Tree(f"[bold]{rec['state']}[/bold]")
    node = root
    for level in rec["levels"]:
        nxt = None
        for alt in level:
            total = (
                "unreachable" if alt["best_total"] is None else f"best total {alt['best_total']:g}"
            )
            label = f"{alt['move']}  [dim]{alt['class']}[/dim] cost {alt['cost']:g}  ({total})"
            if alt["on_plan"]:
                label = f"[bold green]{label}[/bold green]"
            child = node.add(label)
            if alt["on_plan"]:
                nxt = child
        if nxt is None:
            break
        node = nxt
    console.print(root)


@main.command()
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def targets(as_json) -> None:
    """The named target states shipped in catalog/targets/ with their knot types."""
    from knotplan.targets import closure_name, get_target, target_names

    rows = []
    for name in target_names():
        t = get_target(name)
        rows.append(
            {
                "name": name,
                "crossings": t.state.n,
                "knot": closure_name(t.state),
                "code": describe(t.state)["code"],
                "source": t.source,
            }
        )
    if as_json:
        emit_json(rows)
        return
    table = Table("name", "crossings", "knot", "code", "source")
    for r in rows:
        table.add_row(r["name"], str(r["crossings"]), r["knot"] or "-", r["code"], r["source"])
    console.print(table)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
