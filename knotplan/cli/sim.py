"""Simulation commands: ``execute`` (the closed loop on the simulated RV-6SL) and ``replay``."""

from __future__ import annotations

import sys

import click

from knotplan.cli.options import costs_option, domain_errors, emit_json, json_option
from knotplan.cli.render import err_console, render_execution, render_plan_warnings, render_replay
from knotplan.files import atomic_path, check_not_input


@click.command(name="execute")
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False), help="knotplan plan --json.")
@click.option("--to", "target", help="Target state (name or code).")
@click.option("--knot", help="Target knot type of the closure, e.g. 4_1.")
@click.option("--from", "start", help="Start state (default: straight).")
@click.option(
    "--log", "log_path", type=click.Path(dir_okay=False), required=True, help="MCAP log to write."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Simulation variation seed.")
@click.option("--gui", is_flag=True, help="Show the pybullet GUI (default headless).")
@costs_option
@click.option(
    "--max-retries",
    type=click.IntRange(0, 20),
    default=5,
    show_default=True,
    help="Failed attempts allowed (each followed by a retry or a replan); a move refused "
    "before the arm moves is replanned around without counting.",
)
@click.option(
    "--perception",
    type=click.Choice(["truth", "camera"]),
    default="truth",
    show_default=True,
    help="Read each state from the rope's link centres, or from the simulated depth camera "
    "(docs/perception.md; not yet the default: it refuses too many frames).",
)
@click.option(
    "--rehearse",
    is_flag=True,
    help="Before each under-crossing, try its variants on a model of the rope and make the "
    "first that comes out there (docs/simulation.md).",
)
@json_option
@domain_errors
def execute_cmd(
    plan_path,
    target,
    knot,
    start,
    log_path,
    seed,
    gui,
    costs_path,
    max_retries,
    perception,
    rehearse,
    as_json,
) -> None:
    """Execute a plan on the simulated RV-6SL, recognising the rope after every step.

    \b
    Example:
        knotplan execute --to overhand --seed 0 --log run.mcap
        knotplan execute --to overhand --seed 1 --perception camera --log camera.mcap
        knotplan execute --to overhand --seed 2 --rehearse --log rehearsed.mcap
        knotplan plan --to overhand --json > p.json && knotplan execute --plan p.json --log p.mcap
    """
    from knotplan.planning.costs import load_costs
    from knotplan.planning.plan import read_plan
    from knotplan.sim.run import RunError, plan_warnings, planned_from_plan, run

    if sum(x is not None for x in (plan_path, target, knot)) != 1:
        raise RunError("give exactly one of --plan PLAN.json, --to TARGET or --knot TYPE")
    check_not_input(log_path, (plan_path, costs_path))
    planned, warnings = None, []
    if plan_path is not None:
        start, planned, target = planned_from_plan(read_plan(plan_path), start)
        warnings = plan_warnings(start, planned, load_costs(costs_path))
        if not as_json:
            render_plan_warnings(warnings)
    with atomic_path(log_path, inputs=(plan_path, costs_path)) as tmp_log:
        res = run(
            start, target, knot=knot, seed=seed, log_path=tmp_log, costs=costs_path, gui=gui,
            max_retries=max_retries, planned=planned, perception=perception, rehearse=rehearse,
        )  # fmt: skip
    rec = {**res.to_dict(), "log": log_path}
    if as_json:
        emit_json({**rec, "warnings": warnings})
    else:
        render_execution(rec, seed)
    if not res.success:
        sys.exit(1)


@click.command(name="replay")
@click.argument("log_file", type=click.Path(dir_okay=False))
@click.option(
    "--frames",
    "frames_dir",
    type=click.Path(file_okay=False),
    help="Write the camera JPEGs into this folder.",
)
@json_option
@domain_errors
def replay_cmd(log_file, frames_dir, as_json) -> None:
    """Timeline of a run's MCAP log; re-recognises the rope at every step boundary.

    Exit status 2 when the log is damaged (what was read up to there is shown), 3 when a
    re-recognised state differs from the logged one.

    \b
    Example:
        knotplan replay run.mcap --frames frames/
    """
    from knotplan.io.replay import replay_log

    rep = replay_log(log_file, frames_dir=frames_dir)
    rec = rep.to_dict()
    if as_json:
        emit_json(rec)
    else:
        render_replay(rec, len(rep.read.images), frames_dir)
    if not rep.read.complete:
        err_console.print(
            f"error: log damaged after byte {rep.read.stopped_at} ({rep.read.error}); "
            f"read {len(rec['steps'])} steps up to there",
            markup=False, soft_wrap=True,
        )  # fmt: skip
        sys.exit(2)
    if not rep.consistent:
        err_console.print("error: re-recognised states differ from the logged ones", markup=False)
        sys.exit(3)
