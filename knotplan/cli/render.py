"""Rich rendering of the library's records (the ``--json`` output is the records themselves)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table
from rich.tree import Tree

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)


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


def render_moves(rows: list[dict], total: int) -> None:
    table = Table("move", "class", "cost", "result Face List")
    for r in rows:
        cost = r["cost"] if isinstance(r["cost"], str) else f"{r['cost']:g}"
        table.add_row(r["move"], r["class"], cost, r["face_list"])
    console.print(table)
    if total > len(rows):
        console.print(f"{total:,} legal moves; the first {len(rows):,} listed (--limit 0 for all)")
    else:
        console.print(f"{total:,} legal moves")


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


def render_tree(rec: dict) -> None:
    """The search tree around the optimum, like the paper's Fig. 9/11."""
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


def render_targets(rows: list[dict]) -> None:
    table = Table("name", "crossings", "knot", "code", "source")
    for r in rows:
        table.add_row(r["name"], str(r["crossings"]), r["knot"] or "-", r["code"], r["source"])
    console.print(table)


def render_costs(rec: dict) -> None:
    table = Table("key", "cost", "Table I", "measured", "rate (95%)")
    for r in rec["keys"]:
        rate = ""
        if all(f in r for f in ("successes", "trials", "rate", "ci_low", "ci_high")):
            rate = f"{r['successes']}/{r['trials']} = {r['rate']:.0%}"
            rate += f" ({r['ci_low']:.0%}-{r['ci_high']:.0%})"
        table.add_row(
            r["key"], str(r["cost"]), str(r["paper_cost"]), "yes" if r["measured"] else "", rate
        )
    console.print(table)
    console.print(f"cost model {rec['name']} ({rec['source']})")
    if "command" in rec:
        console.print(f"measured {rec.get('date', '')} by: {rec['command']}")


def render_stats(rec: dict) -> None:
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


def render_query(rows: list[dict], limit: int | None, with_plan: bool) -> None:
    table = Table("code", "n", "cost", "I", "T", "knot", "Face List")
    table.columns[0].no_wrap = True  # a code is never cut or wrapped
    table.columns[0].min_width = max((len(r["code"]) for r in rows), default=4)
    for r in rows:
        table.add_row(
            r["code"],
            str(r["crossings"]),
            "unreachable" if r["cost"] is None else f"{r['cost']:g}",
            f"F{r['i_face']}{'o' if r['i_outer'] else ''}",
            f"F{r['t_face']}{'o' if r['t_outer'] else ''}",
            r["knot"] or "",
            r["face_list"],
        )
    console.print(table)
    if with_plan:
        for r in rows:
            moves = (
                "unreachable" if r["plan"] is None else " -> ".join(p["move"] for p in r["plan"])
            )
            console.print(f"{r['code']}: {moves}")
    console.print(
        f"{len(rows)} states" + (f" (limit {limit})" if limit and len(rows) == limit else "")
    )


def ok_cell(ok: bool, error: str) -> str:
    """The ``ok`` column of a step: yes, no, or refused (failed before the hand moved)."""
    if ok:
        return "[green]yes[/green]"
    return "[yellow]refused[/yellow]" if error.startswith("MoveRefused") else "[red]no[/red]"


def print_step_errors(steps: list[dict]) -> None:
    """One line per step that raised an error, under its table (numbered as in the table)."""
    for i, st in enumerate(steps, 1):
        if st["error"]:
            console.print(f"step {i}: {st['error']}", soft_wrap=True, markup=False)


def render_plan_warnings(warnings: list[dict]) -> None:
    for w in warnings:
        err_console.print(
            f"[yellow]warning:[/yellow] step {w['step']} {w['move']}: {w['reason']};"
            " the run replans from where it stops",
            soft_wrap=True,
        )


def render_execution(rec: dict, seed: int) -> None:
    table = Table(
        "step", "move", "expected", "recognized", "ok", "sim s", "wall s",
        title=f"execution (seed {seed})",
    )  # fmt: skip
    for i, st in enumerate(rec["steps"], 1):
        seen = st["recognized"] or f"[red]{st['error'] or 'unrecognised'}[/red]"
        table.add_row(
            str(i),
            st["move"],
            st["expected"],
            seen,
            ok_cell(st["ok"], st["error"]),
            f"{st['time']:.1f}",
            f"{st['wall_time']:.1f}",
        )
    console.print(table)
    print_step_errors(rec["steps"])
    verdict = "[green]success[/green]" if rec["success"] else "[red]FAILED[/red]"
    console.print(f"{verdict}: final state {rec['final']}  log {rec['log']}")


def render_replay(rec: dict, n_images: int, frames_dir: str | None) -> None:
    rows = rec["steps"]
    console.print(
        f"log {rec['log']}: {rec['messages']} messages, "
        f"{len(rows)} steps, {n_images} images; start {rec['start']}"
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
            ok_cell(r["ok"], r["error"]),
            f"{r['time']:.1f}",
        )
    console.print(table)
    print_step_errors(rows)
    if rec["finished"]:
        console.print(rec["finished"])
    if rec["frames"]:
        console.print(f"wrote {len(rec['frames'])} frames to {frames_dir}")
