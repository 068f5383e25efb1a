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

from knotplan.core.describe import describe
from knotplan.core.moves import apply_move, legal_steps
from knotplan.core.notation import parse_moves
from knotplan.errors import KnotplanError
from knotplan.planning.targets import resolve_state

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
    from knotplan.core.moves import ALL_KINDS
    from knotplan.planning.costs import load_costs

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
    from knotplan.planning.costs import load_costs
    from knotplan.planning.search import knot_goal, plan, search_tree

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
        from knotplan.geometry.draw import draw_plan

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
    from knotplan.planning.targets import closure_name, get_target, target_names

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


# --- catalogue commands ---
def catalog_option(fn):
    """``--catalog PATH`` (default ``$KNOTPLAN_CATALOG`` or ``./knotplan.sqlite``)."""
    return click.option(
        "--catalog",
        "catalog",
        type=click.Path(dir_okay=False),
        help="Catalogue file (default: $KNOTPLAN_CATALOG or ./knotplan.sqlite).",
    )(fn)


@main.command()
@click.option("--max-crossings", type=int, required=True, help="Largest crossing number kept.")
@click.option(
    "--surface", type=click.Choice(["plane", "sphere"]), default="plane", show_default=True
)
@click.option(
    "--ends", type=click.Choice(["oriented", "unoriented"]), default="oriented", show_default=True
)
@click.option("--moves", "moves_list", help="Comma-separated move kinds (default: R_I+,C_I+,C_T+).")
@click.option("--edges", is_flag=True, help="Also store every edge (src, dst, move, class, cost).")
@click.option("--costs", "costs_path", type=click.Path(dir_okay=False), help="Cost model TOML.")
@click.option(
    "--builder",
    type=click.Choice(["auto", "fast", "generic"]),
    default="auto",
    show_default=True,
    help="Fast shadow builder where it applies, or plain BFS.",
)
@catalog_option
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@domain_errors
def build(
    max_crossings, surface, ends, moves_list, edges, costs_path, builder, catalog, as_json
) -> None:
    """Build the state catalogue up to --max-crossings (written atomically on success)."""
    import time

    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from knotplan.catalogue.store import BuildSettings, build_catalogue, default_catalogue_path
    from knotplan.core.moves import PAPER_MOVES
    from knotplan.planning.costs import load_costs

    kinds = PAPER_MOVES if not moves_list else tuple(k.strip() for k in moves_list.split(","))
    settings = BuildSettings(max_crossings, surface, ends, kinds, edges, load_costs(costs_path))
    settings.check()
    path = catalog or default_catalogue_path()
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[states]:>10,} states  {task.fields[rate]:>8,.0f}/s"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    t0 = time.perf_counter()
    with Progress(*columns, console=Console(stderr=True), disable=as_json) as bar:
        tasks: dict[str, int] = {}

        def progress(phase, done, total, states):
            if phase not in tasks:
                tasks[phase] = bar.add_task(phase, total=total, states=0, rate=0.0)
            rate = states / max(time.perf_counter() - t0, 1e-9)
            bar.update(tasks[phase], completed=done, total=total, states=states, rate=rate)

        summary = build_catalogue(settings, path, progress, builder)
    if as_json:
        emit_json(summary)
        return
    console.print(
        f"built {summary['states']:,} states ({summary['builder']} builder) in "
        f"{summary['seconds']:.1f} s -> {summary['path']}"
    )


@main.command()
@catalog_option
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def stats(catalog, as_json) -> None:
    """Counts of catalogue states by crossings, knot type and endpoint faces."""
    from knotplan.catalogue.store import open_catalogue
    from knotplan.catalogue.store import stats as catalogue_stats

    rec = catalogue_stats(open_catalogue(catalog))
    if as_json:
        emit_json(rec)
        return
    s = rec["settings"]
    console.print(
        f"catalogue: {s['surface']}, {s['ends']}, moves {','.join(s['moves'])}, "
        f"up to {s['max_crossings']} crossings, costs {s['cost_model']}"
    )
    table = Table("crossings", "shadows", "states")
    for n, c in rec["by_crossings"].items():
        table.add_row(n, f"{rec['shadows_by_crossings'].get(n, 0):,}", f"{c:,}")
    table.add_row("total", f"{sum(rec['shadows_by_crossings'].values()):,}", f"{rec['total']:,}")
    console.print(table)
    ends = Table("endpoints", "states")
    for k, c in rec["by_endpoints"].items():
        ends.add_row(k, f"{c:,}")
    console.print(ends)
    knots = Table("closure knot", "states")
    for k, c in rec["by_knot"].items():
        knots.add_row(k, f"{c:,}")
    console.print(knots)


@main.command()
@catalog_option
@click.option("--crossings", type=int, help="Only states with this many crossings.")
@click.option("--knot", help="Only states whose closure is this knot (e.g. m3_1, 0_1).")
@click.option("--ends-outer", is_flag=True, help="Both endpoints in the outer face.")
@click.option("--I", "i_face", type=click.Choice(["inner", "outer"]), help="Face of I.")
@click.option("--T", "t_face", type=click.Choice(["inner", "outer"]), help="Face of T.")
@click.option("--plan", "with_plan", is_flag=True, help="Also give each state's plan.")
@click.option("--limit", type=int, default=20, show_default=True, help="0 for no limit.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def query(catalog, crossings, knot, ends_outer, i_face, t_face, with_plan, limit, as_json) -> None:
    """States of the catalogue matching the filters, with their cost from straight."""
    from knotplan.catalogue.store import open_catalogue, plan_from_straight
    from knotplan.catalogue.store import query as catalogue_query

    if ends_outer:
        i_face, t_face = i_face or "outer", t_face or "outer"
    conn = open_catalogue(catalog)
    rows = catalogue_query(conn, crossings, knot, i_face, t_face, limit or None)
    if with_plan:
        for r in rows:
            r["plan"] = [
                {"move": m, "class": c, "cost": k, "code": s}
                for m, c, k, s in plan_from_straight(conn, r["code"])
            ]
    if as_json:
        emit_json({"states": rows, "count": len(rows)})
        return
    table = Table("code", "n", "cost", "I", "T", "knot", "Face List")
    table.columns[0].no_wrap = True  # a code is never cut or wrapped
    table.columns[0].min_width = max((len(r["code"]) for r in rows), default=4)
    for r in rows:
        table.add_row(
            r["code"],
            str(r["crossings"]),
            f"{r['cost']:g}",
            f"F{r['i_face']}{'o' if r['i_outer'] else ''}",
            f"F{r['t_face']}{'o' if r['t_outer'] else ''}",
            r["knot"] or "",
            r["face_list"],
        )
    console.print(table)
    if with_plan:
        for r in rows:
            console.print(f"{r['code']}: " + " -> ".join(p["move"] for p in r["plan"]))
    console.print(
        f"{len(rows)} states" + (f" (limit {limit})" if limit and len(rows) == limit else "")
    )


@main.command()
@catalog_option
@click.option("--format", "fmt", type=click.Choice(["graphml", "json", "csv"]), required=True)
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="File (default: stdout).")
@click.option("--no-edges", is_flag=True, help="States only.")
@domain_errors
def export(catalog, fmt, output, no_edges) -> None:
    """Export the catalogue as GraphML (networkx), JSON lines or CSV.

    Edges are the stored ones (build --edges) or, without them, generated on demand (slow).
    """
    from knotplan.catalogue.store import export as catalogue_export
    from knotplan.catalogue.store import open_catalogue

    conn = open_catalogue(catalog)
    if output is None:
        out = sys.stdout.buffer if fmt == "graphml" else sys.stdout
        catalogue_export(conn, fmt, out, not no_edges)
    else:
        mode = "wb" if fmt == "graphml" else "w"
        with open(output, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as out:
            counts = catalogue_export(conn, fmt, out, not no_edges)
        click.echo(
            f"wrote {counts['states']} states, {counts['edges']} edges to {output}", err=True
        )


# --- geometry commands ---
@main.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option(
    "--tol", type=float, help="Height tolerance in metres (default: see docs/geometry.md)."
)
@click.option(
    "--surface", type=click.Choice(["plane", "sphere"]), default="plane", show_default=True
)
@click.option(
    "--ends", type=click.Choice(["oriented", "unoriented"]), default="oriented", show_default=True
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def recognize(file, tol, surface, ends, as_json) -> None:
    """Recognise the state of a 3D point chain (CSV, .npy or JSON; initial endpoint first)."""
    from knotplan.geometry.recognize import load_points
    from knotplan.geometry.recognize import recognize as recognize_chain

    points = load_points(file)
    kwargs = {} if tol is None else {"tol": tol}
    rec = describe(recognize_chain(points, surface=surface, **kwargs), ends)
    emit_json(rec) if as_json else render_state(rec, f"{file}: {len(points)} points")


@main.command()
@click.argument("state", required=False)
@state_options
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Output chain: .csv, .npy or .json.",
)
@click.option(
    "--rope",
    is_flag=True,
    help="Insist on the rope bounds (clearance >= 12 mm, bend radius >= 15 mm) or fail.",
)
@click.option(
    "--plain", is_flag=True, help="The fast plain layout (correct, not faired at rope scale)."
)
@click.option(
    "--max-length",
    type=float,
    default=None,
    metavar="METRES",
    help="Let the rope layout grow up to this length (default 1.0) until the rope bounds hold;"
    " the length used is printed.",
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def embed(state, pdata, faces, surface, ends, output, rope, plain, max_length, as_json) -> None:
    """Lay STATE out as a smooth 3D chain that recognises back to it (see docs/geometry.md).

    Prints the achieved clearance, bend radius and length; a warning line when the rope bounds
    are not met (the chain is still correct; --rope makes that an error). With --max-length a
    longer rope is allowed: the layout grows to the shortest length found that meets the bounds.
    """
    from knotplan.geometry.chainfile import save_points
    from knotplan.geometry.embed import embed_with_quality

    if rope and plain:
        raise click.UsageError("--rope and --plain exclude each other")
    if plain and max_length is not None:
        raise click.UsageError("--max-length applies to the rope layout, not to --plain")
    d = resolve_state(state, pdata, faces, surface, ends)
    points, quality = embed_with_quality(
        d, rope=True if rope else (False if plain else None), max_length=max_length
    )
    save_points(points, output)
    rec = {
        "output": output,
        "points": len(points),
        "state": describe(d, ends),
        "clearance_mm": round(quality.clearance * 1e3, 1),
        "bend_radius_mm": round(quality.bend_radius * 1e3, 1),
        "length_m": round(quality.length, 3),
        "rope_bounds_met": quality.rope_like,
        "max_length_m": max_length,
    }
    if as_json:
        emit_json(rec)
        return
    console.print(f"wrote {len(points)} points to {output} ({rec['state']['code']})")
    console.print(str(quality))
    if not quality.rope_like:
        hint = "" if plain or max_length is not None else "; --max-length 3 lets the rope grow"
        console.print(
            f"warning: rope bounds not met (the chain is correct{hint}; see docs/geometry.md)"
        )


@main.command()
@click.argument("state", required=False)
@state_options
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="Picture: .svg or .png."
)
@domain_errors
def draw(state, pdata, faces, surface, ends, output) -> None:
    """Draw STATE like the paper's figures (segments, faces, gaps, direction)."""
    from knotplan.geometry.draw import draw as draw_state

    draw_state(resolve_state(state, pdata, faces, surface, ends), output)
    console.print(f"wrote {output}")


# --- execution commands ---
def _planned_from_json(path: str, start):
    """(start Diagram, PlannedRun, goal code) from the output of ``knotplan plan --json``."""
    from knotplan.core.canonical import canonical_code
    from knotplan.sim.run import PlannedRun, RunError

    try:
        with open(path, encoding="utf-8") as f:
            rec = json.load(f)
        moves = tuple(str(s["move"]) for s in rec["steps"])
        codes = tuple(str(s["state"]["code"]) for s in rec["steps"])
        start_code = str(rec["start"]["code"])
    except json.JSONDecodeError as exc:
        raise RunError(f"{path}: not JSON: {exc.msg} (line {exc.lineno})") from None
    except (KeyError, TypeError) as exc:
        raise RunError(f"{path}: not a plan from 'knotplan plan --json' (missing {exc})") from None
    s = resolve_state(start_code)
    if start is not None and canonical_code(resolve_state(start)) != canonical_code(s):
        raise RunError(f"--from {start} differs from the plan's start {start_code}")
    parse_moves(list(moves))  # named NotationError on a bad move
    goal = codes[-1] if codes else canonical_code(s)
    return s, PlannedRun(moves, codes), goal


def _ok_cell(ok: bool, error: str) -> str:
    """The ``ok`` column of a step: yes, no, or refused (failed before the hand moved)."""
    if ok:
        return "[green]yes[/green]"
    return "[yellow]refused[/yellow]" if error.startswith("MoveRefused") else "[red]no[/red]"


def _print_step_errors(steps: list[dict]) -> None:
    """One line per step that raised an error, under its table (numbered as in the table)."""
    for i, st in enumerate(steps, 1):
        if st["error"]:
            console.print(f"step {i}: {st['error']}", soft_wrap=True, markup=False)


@main.command(name="execute")
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False), help="knotplan plan --json.")
@click.option("--to", "target", help="Target state (name or code).")
@click.option("--knot", help="Target knot type of the closure, e.g. 4_1.")
@click.option("--from", "start", help="Start state (default: straight).")
@click.option(
    "--log", "log_path", type=click.Path(dir_okay=False), required=True, help="MCAP log to write."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Simulation variation seed.")
@click.option("--gui", is_flag=True, help="Show the pybullet GUI (default headless).")
@click.option("--costs", "costs_path", type=click.Path(dir_okay=False), help="Cost model TOML.")
@click.option(
    "--max-retries",
    type=click.IntRange(0, 20),
    default=5,
    show_default=True,
    help="Failed attempts allowed (each followed by a retry or a replan); a move refused "
    "before the arm moves is replanned around without counting.",
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def execute_cmd(
    plan_path, target, knot, start, log_path, seed, gui, costs_path, max_retries, as_json
) -> None:
    """Execute a plan on the simulated RV-6SL, recognising the rope after every step."""
    from knotplan.sim.run import RunError, planned_problems, run

    if sum(x is not None for x in (plan_path, target, knot)) != 1:
        raise RunError("give exactly one of --plan PLAN.json, --to TARGET or --knot TYPE")
    planned, warnings = None, []
    if plan_path is not None:
        s, planned, target = _planned_from_json(plan_path, start)
        start = s
        warnings = [
            {"step": i + 1, "move": planned.moves[i], "reason": why}
            for i, why in planned_problems(s, planned)
        ]
        if not as_json:
            err = Console(stderr=True, highlight=False)
            for w in warnings:
                err.print(
                    f"[yellow]warning:[/yellow] step {w['step']} {w['move']}: {w['reason']};"
                    " the run replans from where it stops",
                    soft_wrap=True,
                )
    res = run(
        start,
        target,
        knot=knot,
        seed=seed,
        log_path=log_path,
        costs=costs_path,
        gui=gui,
        max_retries=max_retries,
        planned=planned,
    )
    steps = [
        {
            "move": st.move,
            "expected": st.expected,
            "recognized": st.recognized,
            "ok": st.ok,
            "attempt": st.attempt,
            "time": round(st.time, 3),
            "wall_time": round(st.wall_time, 3),
            "error": st.error,
        }
        for st in res.steps
    ]
    if as_json:
        emit_json(
            {
                "success": res.success,
                "steps": steps,
                "final": res.final_code,
                "log": res.log_path,
                "sim_time": round(res.sim_time, 3),
                "wall_time": round(res.wall_time, 3),
                "warnings": warnings,
            }
        )
    else:
        table = Table(
            "step",
            "move",
            "expected",
            "recognized",
            "ok",
            "sim s",
            "wall s",
            title=f"execution (seed {seed})",
        )
        for i, st in enumerate(steps, 1):
            rec = st["recognized"] or f"[red]{st['error'] or 'unrecognised'}[/red]"
            table.add_row(
                str(i),
                st["move"],
                st["expected"],
                rec,
                _ok_cell(st["ok"], st["error"]),
                f"{st['time']:.1f}",
                f"{st['wall_time']:.1f}",
            )
        console.print(table)
        _print_step_errors(steps)
        verdict = "[green]success[/green]" if res.success else "[red]FAILED[/red]"
        console.print(f"{verdict}: final state {res.final_code}  log {res.log_path}")
    if not res.success:
        sys.exit(1)


@main.command(name="replay")
@click.argument("log_file", type=click.Path(dir_okay=False))
@click.option(
    "--frames",
    "frames_dir",
    type=click.Path(file_okay=False),
    help="Write the camera JPEGs into this folder.",
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@domain_errors
def replay_cmd(log_file, frames_dir, as_json) -> None:
    """Timeline of a run's MCAP log; re-recognises the rope at every step boundary."""
    from pathlib import Path

    from knotplan.io.mcaplog import read_log
    from knotplan.sim.run import RunError, recognize_code

    if not Path(log_file).is_file():
        raise RunError(f"{log_file}: no such log file")
    log = read_log(log_file)
    if log.message_count == 0 and not log.complete and not log.metadata:
        raise RunError(f"{log_file}: not a readable MCAP log ({log.error})")

    def again(points) -> str:
        try:
            return recognize_code(points)
        except KnotplanError as exc:
            return f"<{exc}>"

    rows = []
    for st in log.steps:
        re_code = again(st.points) if len(st.points) else ""
        rows.append(
            {
                "step": st.step,
                "attempt": st.attempt,
                "move": st.move,
                "expected": st.expected,
                "recognized": st.recognized,
                "rerecognized": re_code,
                "consistent": re_code == st.recognized,
                "ok": st.ok,
                "time": round(st.time, 3),
                "error": st.error,
            }
        )
    start = next((again(p) for k, p in log.rope_points if k == -1), None)
    frames = []
    if frames_dir:
        out = Path(frames_dir)
        out.mkdir(parents=True, exist_ok=True)
        for n, (t, jpeg) in enumerate(log.images):
            f = out / f"frame_{n:03d}_{t:07.2f}s.jpg"
            f.write_bytes(jpeg)
            frames.append(str(f))
    meta = dict(log.metadata.get("knotplan", {}))
    finished = next((m for m in reversed(log.logs) if m.startswith("finished:")), None)
    rec = {
        "log": log_file,
        "complete": log.complete,
        "error": log.error,
        "stopped_at": log.stopped_at,
        "messages": log.message_count,
        "start": start,
        "steps": rows,
        "consistent": all(r["consistent"] for r in rows),
        "finished": finished,
        "frames": frames,
        "metadata": meta,
    }
    if as_json:
        emit_json(rec)
    else:
        console.print(
            f"log {log_file}: {log.message_count} messages, "
            f"{len(rows)} steps, {len(log.images)} images; start {start}"
        )
        table = Table("step", "move", "expected", "logged", "re-recognised", "ok", "sim s")
        for r in rows:
            same = "[green]=[/green]" if r["consistent"] else f"[red]{r['rerecognized']}[/red]"
            table.add_row(
                str(r["step"] + 1),
                r["move"],
                r["expected"],
                r["recognized"],
                same,
                _ok_cell(r["ok"], r["error"]),
                f"{r['time']:.1f}",
            )
        console.print(table)
        _print_step_errors(rows)
        if finished:
            console.print(finished)
        if frames:
            console.print(f"wrote {len(frames)} frames to {frames_dir}")
    if not log.complete:
        click.echo(
            f"error: log damaged after byte {log.stopped_at} ({log.error}); "
            f"read {len(rows)} steps up to there",
            err=True,
        )
        sys.exit(2)
    if not rec["consistent"]:
        click.echo("error: re-recognised states differ from the logged ones", err=True)
        sys.exit(3)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
