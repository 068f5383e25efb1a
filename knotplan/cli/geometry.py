"""Geometry commands: ``recognize``, ``embed``, ``draw``."""

from __future__ import annotations

import click

from knotplan.cli.options import (
    domain_errors,
    emit_json,
    ends_option,
    json_option,
    layout_limit,
    output_option,
    state_options,
    surface_option,
)
from knotplan.cli.render import console, render_state
from knotplan.core.describe import describe
from knotplan.planning.targets import resolve_state

DEPTH_SUFFIXES = (".npz", ".png")


def _parse_xy(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"expected X,Y in metres, got {text!r}") from None
    return (x, y)


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option(
    "--tol", type=float, help="Height tolerance in metres (default: see docs/geometry.md)."
)
@surface_option
@ends_option
@json_option
@click.option(
    "--chain",
    "chain_out",
    type=click.Path(dir_okay=False),
    help="Depth captures: write the recovered chain (.csv, .npy or .json).",
)
@click.option(
    "--initial-end",
    metavar="X,Y",
    help="Depth captures: the I end is the rope end nearest this table point (metres).",
)
@click.option(
    "--intrinsics",
    type=click.Path(dir_okay=False),
    help="PNG captures: intrinsics JSON (default STEM.intrinsics.json).",
)
@click.option(
    "--pose",
    type=click.Path(dir_okay=False),
    help="PNG captures: camera-to-table pose JSON (default STEM.pose.json).",
)
@domain_errors
def recognize(file, tol, surface, ends, as_json, chain_out, initial_end, intrinsics, pose) -> None:
    """Recognise the state of a 3D point chain (CSV, .npy or JSON; initial endpoint first), or of
    a depth capture (.npz with depth, K, pose; or a 16-bit PNG in mm with JSON intrinsics and
    pose; see docs/perception.md).

    \b
    Example:
        knotplan embed overhand -o overhand.csv && knotplan recognize overhand.csv
        knotplan recognize capture.npz --initial-end 0.45,0.1 --chain rope.csv
    """
    from pathlib import Path

    from knotplan.geometry.recognize import load_points
    from knotplan.geometry.recognize import recognize as recognize_chain

    if Path(file).suffix.lower() in DEPTH_SUFFIXES:
        _recognize_capture(file, ends, as_json, chain_out, _parse_xy(initial_end), intrinsics, pose)
        return
    if chain_out or initial_end or intrinsics or pose:
        raise click.UsageError(
            "--chain, --initial-end, --intrinsics, --pose are for depth captures"
        )
    points = load_points(file)
    kwargs = {} if tol is None else {"tol": tol}
    rec = describe(recognize_chain(points, surface=surface, **kwargs), ends)
    emit_json(rec) if as_json else render_state(rec, f"{file}: {len(points)} points")


def _recognize_capture(file, ends, as_json, chain_out, initial_end, intrinsics, pose) -> None:
    from knotplan.geometry.capture import load_capture
    from knotplan.geometry.chainfile import save_points
    from knotplan.geometry.depth import recognize_depth

    cap = load_capture(file, intrinsics=intrinsics, pose=pose)
    res = recognize_depth(cap.depth, cap.K, cap.pose, initial_end=initial_end)
    if chain_out:
        save_points(res.chain, chain_out)
    rec = describe(res.state, ends)
    if as_json:
        x, y = res.initial_end
        emit_json(
            rec | {"initial_end": [round(x, 4), round(y, 4)], "initial_end_rule": res.end_rule}
        )
        return
    h, w = cap.depth.shape
    x, y = res.initial_end
    title = f"{file}: {w}x{h} depth, chain {len(res.chain)} points, I at ({x:.3f}, {y:.3f})"
    render_state(rec, title)
    console.print(f"I end: {res.end_rule}")


def _embed_record(output, points, d, ends, quality, max_length) -> dict:
    return {
        "output": output,
        "points": len(points),
        "state": describe(d, ends),
        "clearance_mm": round(quality.clearance * 1e3, 1),
        "bend_radius_mm": round(quality.bend_radius * 1e3, 1),
        "length_m": round(quality.length, 3),
        "rope_bounds_met": quality.rope_like,
        "max_length_m": max_length,
    }


@click.command()
@click.argument("state", required=False)
@state_options
@output_option(required=True, help="Output chain: .csv, .npy or .json.")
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
@json_option
@domain_errors
def embed(state, pdata, faces, surface, ends, output, rope, plain, max_length, as_json) -> None:
    """Lay STATE out as a smooth 3D chain that recognises back to it (see docs/geometry.md).

    Prints the achieved clearance, bend radius and length; a warning line when the rope bounds
    are not met (the chain is still correct; --rope makes that an error). With --max-length a
    longer rope is allowed: the layout grows to the shortest length found that meets the bounds.

    \b
    Example:
        knotplan embed overhand -o overhand.csv
        knotplan embed po:1U2U3U3L2L4U4L1L:--++:7b -o k.csv --max-length 1.5
    """
    from knotplan.geometry.chainfile import save_points
    from knotplan.geometry.embed import embed_with_quality

    if rope and plain:
        raise click.UsageError("--rope and --plain exclude each other")
    if plain and max_length is not None:
        raise click.UsageError("--max-length applies to the rope layout, not to --plain")
    d = resolve_state(state, pdata, faces, surface, ends)
    layout_limit(d)
    points, quality = embed_with_quality(
        d, rope=True if rope else (False if plain else None), max_length=max_length
    )
    save_points(points, output)
    rec = _embed_record(output, points, d, ends, quality, max_length)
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


@click.command()
@click.argument("state", required=False)
@state_options
@output_option(required=True, help="Picture: .svg or .png.")
@domain_errors
def draw(state, pdata, faces, surface, ends, output) -> None:
    """Draw STATE like the paper's figures (segments, faces, gaps, direction).

    \b
    Example:
        knotplan draw overhand -o overhand.svg
    """
    from knotplan.geometry.draw import draw as draw_state

    d = resolve_state(state, pdata, faces, surface, ends)
    layout_limit(d)
    draw_state(d, output)
    console.print(f"wrote {output}")
