"""``knotplan calibrate``: measure every primitive class on the simulated arm, write costs."""

from __future__ import annotations

import click
from rich.console import Console
from rich.progress import MofNCompleteColumn, Progress, TextColumn
from rich.table import Table

from knotplan.cli.options import domain_errors, emit_json, json_option, output_option
from knotplan.cli.render import console


def _progress_bar(disable: bool) -> Progress:
    """Rich's default bar with the trial count, the successes so far and the last trial."""
    extra = (MofNCompleteColumn(), TextColumn("{task.fields[ok]} ok, last {task.fields[last]}"))
    return Progress(
        *Progress.get_default_columns(), *extra, console=Console(stderr=True), disable=disable
    )


def _render(rec: dict) -> None:
    table = Table("class", "ok/trials", "rate (95%)", "s/attempt", "cost (95%)", "")
    for name, c in rec["classes"].items():
        table.add_row(
            name,
            f"{c['successes']}/{c['trials']}",
            f"{c['rate']:.0%} ({c['ci_low']:.0%}-{c['ci_high']:.0%})",
            f"{c['mean_seconds']:.1f}",
            f"{c['cost']:g} ({c['cost_low']:g}-{c['cost_high']:g})",
            "unmeasurable" if c["unmeasurable"] else "",
        )
    console.print(table)
    unit = rec["unit_seconds"]
    console.print(
        f"cost unit: {unit:g} s to a success" if unit else "no class succeeded: no cost unit"
    )
    console.print(f"{rec['new_trials']} new trials in {rec['results']}; costs in {rec['output']}")


def _list(chosen, as_json: bool) -> None:
    from knotplan.sim.calibrate import describe_classes

    rows = describe_classes(chosen)
    if as_json:
        emit_json(rows)
        return
    table = Table("class", "prices", "what the arm does")
    table.add_column("start state", no_wrap=True)
    table.add_column("move", no_wrap=True)
    table.add_column("rope")
    for r in rows:
        for i, st in enumerate(r["starts"]):
            head = (r["class"], r["cost_class"], r["about"]) if i == 0 else ("", "", "")
            rope = st["rope"].removesuffix(".json") or "embedded"
            table.add_row(*head, st["state"], st["move"], rope)
    console.print(table)


@click.command(name="calibrate")
@click.option("--classes", help="Comma list of classes (default: all), e.g. 'CR+(L,in),RM_I+(in)'.")
@click.option("--trials", type=click.IntRange(1), default=4, show_default=True, help="Per class.")
@click.option(
    "--seeds", default="0..269", show_default=True, help="Seed range A..B (both included)."
)
@click.option("--jobs", type=click.IntRange(1), default=1, show_default=True, help="Processes.")
@click.option(
    "--results",
    type=click.Path(dir_okay=False),
    help="JSON-lines trial file; trials already in it are not run again (resume). Required.",
)
@output_option(False, "Cost model TOML to write. Required.")
@click.option("--list", "list_only", is_flag=True, help="List the classes and start states.")
@json_option
@domain_errors
def calibrate_cmd(classes, trials, seeds, jobs, results, output, list_only, as_json) -> None:
    """Measure each primitive class on the simulated arm and write a cost model from it.

    Each trial performs one move of the class from one of its start states on one seed, with
    no retry, and recognises the result; cost = expected seconds to a success, scaled so the
    cheapest measured class costs 1.

    \b
    Example:
        knotplan calibrate --list
        knotplan calibrate --classes 'CR+(L,in),RM_I+(in)' --trials 4 --seeds 0..3 \\
            --results cal.jsonl -o calibrated.toml && knotplan plan --to overhand \\
            --costs calibrated.toml
    """
    from knotplan.sim.calibrate import (
        CalibrationError,
        parse_class_list,
        parse_seeds,
        plan_trials,
        run_calibration,
    )

    chosen = parse_class_list(classes)
    if list_only:
        _list(chosen, as_json)
        return
    if results is None or output is None:
        raise CalibrationError("give --results FILE and -o FILE (or --list)")
    seed_range = parse_seeds(seeds)
    total = len(plan_trials(chosen, trials, seed_range))
    names = "" if classes is None else f"--classes '{','.join(c.name for c in chosen)}' "
    command = (
        f"knotplan calibrate {names}--trials {trials} --seeds {seeds} "
        f"--jobs {jobs} --results {results} -o {output}"
    )
    with _progress_bar(disable=as_json) as bar:
        task = bar.add_task("trials", total=total, ok=0, last="")
        ok = 0

        def on_result(rec: dict) -> None:
            nonlocal ok
            ok += bool(rec["success"])
            last = f"{rec['class']} {rec['move']} seed {rec['seed']}"
            bar.update(task, advance=1, ok=ok, last=last + (" ok" if rec["success"] else " x"))

        cal = run_calibration(
            chosen, trials, seed_range, results, output, jobs=jobs, command=command,
            on_result=on_result,
        )  # fmt: skip
    rec = cal.to_dict()
    if as_json:
        emit_json(rec)
    else:
        _render(rec)
