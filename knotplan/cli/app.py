"""The ``knotplan`` command group: every command is registered here from its group module.

Domain errors (:class:`~knotplan.errors.KnotplanError`) become one-line ``click`` errors with
exit status 1 (:func:`knotplan.cli.options.domain_errors`); the modules hold no domain logic.
"""

from __future__ import annotations

import click

from knotplan.cli import calibrate, catalogue, geometry, plan, sim, state


@click.group()
@click.version_option(package_name="knotplan")
def main() -> None:
    """Knot-state explorer and planner for robot string tying (P-data + Face List).

    \b
    Example (plan the paper's overhand knot, then tie it on the simulated arm):
        knotplan plan --to overhand
        knotplan execute --to overhand --seed 0 --log run.mcap && knotplan replay run.mcap
    """


for command in (
    state.show,
    state.apply,
    state.moves_cmd,
    plan.plan_cmd,
    state.targets,
    catalogue.build,
    catalogue.stats,
    catalogue.query,
    catalogue.export,
    geometry.recognize,
    geometry.embed,
    geometry.draw,
    sim.execute_cmd,
    sim.replay_cmd,
    calibrate.calibrate_cmd,
):
    main.add_command(command)
