"""Catalogue commands: ``build``, ``stats``, ``query``, ``export``."""

from __future__ import annotations

import sys
import time

import click
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from knotplan.cli.options import (
    catalog_option,
    costs_option,
    domain_errors,
    emit_json,
    ends_option,
    json_option,
    surface_option,
)
from knotplan.cli.render import console, render_query, render_stats
from knotplan.core.moves import PAPER_MOVES, parse_kinds
from knotplan.files import atomic_output, check_not_input
from knotplan.limits import MAX_STATE_CROSSINGS
from knotplan.planning.costs import load_costs


def _progress_bar(disable: bool) -> Progress:
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[states]:>10,} states  {task.fields[rate]:>8,.0f}/s"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    return Progress(*columns, console=Console(stderr=True), disable=disable)


def _reporter(bar: Progress):
    """A ``progress(phase, done, total, states)`` callback drawing one bar per phase."""
    t0 = time.perf_counter()
    tasks: dict[str, int] = {}

    def progress(phase, done, total, states):
        if phase not in tasks:
            tasks[phase] = bar.add_task(phase, total=total, states=0, rate=0.0)
        rate = states / max(time.perf_counter() - t0, 1e-9)
        bar.update(tasks[phase], completed=done, total=total, states=states, rate=rate)

    return progress


@click.command()
@click.option("--max-crossings", type=int, required=True, help="Largest crossing number kept.")
@surface_option
@ends_option
@click.option("--moves", "moves_list", help="Comma-separated move kinds (default: R_I+,C_I+,C_T+).")
@click.option("--edges", is_flag=True, help="Also store every edge (src, dst, move, class, cost).")
@costs_option
@click.option(
    "--builder",
    type=click.Choice(["auto", "fast", "generic"]),
    default="auto",
    show_default=True,
    help="The kernel (fast) wherever --moves holds the paper's three, or the plain BFS (generic).",
)
@catalog_option
@click.option("--scheduler", help="Run the build's tasks on this Dask scheduler (tcp://HOST:PORT).")
@click.option("--workers", type=int, help="Run the build's tasks on a local Dask cluster of K.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@domain_errors
def build(
    max_crossings, surface, ends, moves_list, edges, costs_path, builder, catalog, scheduler,
    workers, as_json,
) -> None:  # fmt: skip
    """Build the state catalogue up to --max-crossings (written atomically on success).

    --scheduler/--workers need the cluster extra (pip install 'knotplan[cluster]') and a
    catalogue path every worker can reach.

    \b
    Example:
        knotplan build --max-crossings 4 --catalog states.catalogue
        knotplan build --max-crossings 7 --workers 2 --catalog /work/tmp/c7.catalogue
        knotplan build --max-crossings 5 --ends unoriented --moves R_I+,C_I+,C_T+,R_II+,R_III
    """
    from contextlib import nullcontext

    from knotplan.catalogue.build import build_catalogue
    from knotplan.catalogue.store import BuildSettings, default_catalogue_path
    from knotplan.errors import KnotplanError

    kinds = parse_kinds(moves_list, default=PAPER_MOVES)
    settings = BuildSettings(max_crossings, surface, ends, kinds, edges, load_costs(costs_path))
    settings.check()
    path = catalog or default_catalogue_path()
    if scheduler is not None and workers is not None:
        raise KnotplanError("give --scheduler or --workers, not both")
    if scheduler is not None or workers is not None:
        from knotplan.catalogue.cluster import dask_runner

        cluster = dask_runner(scheduler, workers)
    else:
        cluster = nullcontext(None)
    with cluster as runner, _progress_bar(disable=as_json) as bar:
        summary = build_catalogue(settings, path, _reporter(bar), builder, runner)
    if as_json:
        emit_json(summary)
        return
    console.print(
        f"built {summary['states']:,} states ({summary['builder']} builder) in "
        f"{summary['seconds']:.1f} s -> {summary['path']}"
    )


@click.command()
@catalog_option
@json_option
@domain_errors
def stats(catalog, as_json) -> None:
    """Counts of catalogue states by crossings, knot type and endpoint faces.

    \b
    Example:
        knotplan stats --catalog states.catalogue --json
    """
    from knotplan.catalogue.read import stats as catalogue_stats
    from knotplan.catalogue.store import open_catalogue

    rec = catalogue_stats(open_catalogue(catalog))
    emit_json(rec) if as_json else render_stats(rec)


@click.command()
@catalog_option
@click.option(
    "--crossings",
    type=click.IntRange(0, MAX_STATE_CROSSINGS),
    help="Only states with this many crossings.",
)
@click.option("--knot", help="Only states whose closure is this knot (e.g. m3_1, 0_1).")
@click.option("--ends-outer", is_flag=True, help="Both endpoints in the outer face.")
@click.option("--I", "i_face", type=click.Choice(["inner", "outer"]), help="Face of I.")
@click.option("--T", "t_face", type=click.Choice(["inner", "outer"]), help="Face of T.")
@click.option("--plan", "with_plan", is_flag=True, help="Also give each state's plan.")
@click.option("--limit", type=int, default=20, show_default=True, help="0 for no limit.")
@json_option
@domain_errors
def query(catalog, crossings, knot, ends_outer, i_face, t_face, with_plan, limit, as_json) -> None:
    """States of the catalogue matching the filters, with their cost from straight.

    \b
    Example (left-handed trefoils with both ends outer, and how to tie them):
        knotplan query --knot m3_1 --ends-outer --plan --limit 5
    """
    from knotplan.catalogue.read import plan_from_straight
    from knotplan.catalogue.read import query as catalogue_query
    from knotplan.catalogue.store import open_catalogue

    if ends_outer:
        i_face, t_face = i_face or "outer", t_face or "outer"
    conn = open_catalogue(catalog)
    rows = catalogue_query(conn, crossings, knot, i_face, t_face, limit or None)
    if with_plan:
        for r in rows:
            r["plan"] = (
                None  # unreachable with the catalogue's moves and costs
                if r["cost"] is None
                else [
                    {"move": m, "class": c, "cost": k, "code": s}
                    for m, c, k, s in plan_from_straight(conn, r["code"])
                ]
            )
    if as_json:
        emit_json({"states": rows, "count": len(rows)})
        return
    render_query(rows, limit, with_plan)


@click.command()
@catalog_option
@click.option(
    "--format", "fmt", type=click.Choice(["graphml", "json", "csv", "sqlite"]), required=True
)
@click.option("-o", "--output", type=click.Path(), help="File (default: stdout).")
@click.option("--no-edges", is_flag=True, help="States only.")
@domain_errors
def export(catalog, fmt, output, no_edges) -> None:
    """Export the catalogue as GraphML (networkx), JSON lines, CSV or SQLite (sqlite-utils,
    datasette; needs -o).

    Edges are the stored ones (build --edges) or, without them, generated on demand (slow).

    \b
    Example:
        knotplan export --format graphml -o states.graphml
        knotplan export --format sqlite --no-edges -o states.sqlite
    """
    from knotplan.catalogue.export import export as catalogue_export
    from knotplan.catalogue.store import default_catalogue_path, open_catalogue
    from knotplan.errors import KnotplanError

    inputs = [catalog or default_catalogue_path()]
    if output is not None:
        check_not_input(output, inputs)
    cat = open_catalogue(catalog)
    if fmt == "sqlite":  # written beside and renamed into place by the exporter itself
        if output is None:
            raise KnotplanError("--format sqlite needs -o FILE")
        counts = catalogue_export(cat, fmt, output, not no_edges)
    elif output is None:
        out = sys.stdout.buffer if fmt == "graphml" else sys.stdout
        catalogue_export(cat, fmt, out, not no_edges)
        return
    else:
        with atomic_output(output, inputs, fmt == "graphml") as out:
            counts = catalogue_export(cat, fmt, out, not no_edges)
    click.echo(f"wrote {counts['states']} states, {counts['edges']} edges to {output}", err=True)
