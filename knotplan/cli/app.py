"""The ``knotplan`` command group: every command is registered here from its group module.

Domain errors (:class:`~knotplan.errors.KnotplanError`) become one-line ``click`` errors with
exit status 1 (:func:`knotplan.cli.options.domain_errors`); the modules hold no domain logic.
"""

from __future__ import annotations

import signal
import sys

import click

from knotplan.cli import calibrate, catalogue, geometry, plan, sim, state


class OneLineErrors(click.Group):
    """A group whose every error, usage errors included, is one line on stderr."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, False, **extra)
        signal.signal(signal.SIGTERM, _terminated)  # unwind: temporary outputs are removed
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except click.ClickException as exc:
            click.echo(f"Error: {one_line(exc)}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("Error: aborted", err=True)
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


def _terminated(signum, _frame) -> None:
    raise click.ClickException(f"terminated by signal {signum}")


def one_line(exc: click.ClickException) -> str:
    """The message of ``exc`` on one line, with where to find help for a usage error."""
    text = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and ctx is not None:
        text += f" (see {ctx.command_path} --help)"
    return text


@click.group(cls=OneLineErrors)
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
    plan.costs_cmd,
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
