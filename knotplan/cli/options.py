"""Options shared by several commands, and the error boundary of every command.

Each decorator declares one option once, so its name, default and help read the same in every
command that takes it.
"""

from __future__ import annotations

import functools
import json
import math

import click

from knotplan.errors import KnotplanError
from knotplan.inputs import InputLimitError
from knotplan.limits import MAX_LAYOUT_CROSSINGS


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


def _strict(obj):
    """``obj`` with every non-finite float replaced: infinity by "forbidden", NaN by None."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else "forbidden"
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict(v) for v in obj]
    return obj


def emit_json(obj) -> None:
    """Print ``obj`` as indented strict JSON (never a bare NaN or Infinity token)."""
    click.echo(json.dumps(_strict(obj), indent=2, allow_nan=False))


json_option = click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")

surface_option = click.option(
    "--surface",
    type=click.Choice(["plane", "sphere"]),
    default="plane",
    show_default=True,
    help="Plane (outer face marked) or sphere.",
)

ends_option = click.option(
    "--ends",
    type=click.Choice(["oriented", "unoriented"]),
    default="oriented",
    show_default=True,
    help="Whether the two endpoints are told apart.",
)

costs_option = click.option(
    "--costs",
    "costs_path",
    type=click.Path(dir_okay=False),
    help="Cost model TOML, or a shipped model's name (paper-table1, rv6sl-calibrated).",
)

catalog_option = click.option(
    "--catalog",
    "catalog",
    type=click.Path(),
    help="Catalogue directory (default: $KNOTPLAN_CATALOG or ./knotplan.catalogue).",
)


def state_options(fn):
    """``--pdata/--faces/--surface/--ends``: how a STATE is given and canonicalised."""
    fn = ends_option(fn)
    fn = surface_option(fn)
    fn = click.option("--faces", help="Face List in the paper's notation (with --pdata).")(fn)
    fn = click.option("--pdata", help="P-data rows separated by ';' (instead of STATE).")(fn)
    return fn


def layout_limit(d) -> None:
    """Refuse to lay out a state beyond MAX_LAYOUT_CROSSINGS (``draw``, ``embed``)."""
    if d.n > MAX_LAYOUT_CROSSINGS:
        raise InputLimitError(
            f"state has {d.n} crossings; draw/embed lay out at most {MAX_LAYOUT_CROSSINGS}"
            " (docs/limits.md)"
        )


def output_option(required: bool, help: str):
    """``-o/--output FILE``."""
    return click.option(
        "-o", "--output", required=required, type=click.Path(dir_okay=False), help=help
    )
