"""Named target states shipped in ``catalog/targets/`` and the resolution of a STATE argument.

A target file holds ``key: value`` lines: ``source`` (one line saying where the state comes
from), ``pdata`` and ``faces`` in the paper's notation. ``#`` starts a comment.

>>> load_target("overhand").gauss_word()
'1 2 3 1 2 3'
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from knotplan.core.canonical import canonical, from_code
from knotplan.core.diagram import Diagram
from knotplan.core.notation import from_pdata
from knotplan.errors import NotationError
from knotplan.inputs import clip
from knotplan.planning.shipped import shipped


@dataclass(frozen=True)
class Target:
    """A named state with the note that says where it comes from."""

    name: str
    state: Diagram
    source: str


def _dir():
    return shipped("targets")


def target_names() -> list[str]:
    """Names of the shipped targets, sorted."""
    return sorted(p.name[:-4] for p in _dir().iterdir() if p.name.endswith(".txt"))


def parse_target(text: str, name: str) -> Target:
    """Parse a target file's text."""
    fields: dict[str, str] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        if not sep:
            raise NotationError(f"target {name}: cannot read line {raw.strip()!r}")
        fields[key.strip()] = value.strip()
    if "pdata" not in fields or "faces" not in fields or "source" not in fields:
        raise NotationError(f"target {name}: needs source, pdata and faces lines")
    return Target(name, from_pdata(fields["pdata"], fields["faces"]), fields["source"])


_TARGET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}", re.ASCII)


def load_target(name: str) -> Diagram:
    """The state of a shipped target."""
    return get_target(name).state


def get_target(name: str) -> Target:
    path = _dir() / f"{name}.txt"
    if not _TARGET_NAME.fullmatch(name) or not path.is_file():
        raise NotationError(
            f"unknown state name {clip(name)!r} "
            f"(known: {', '.join(target_names())}; or give a state code)"
        )
    return parse_target(path.read_text(encoding="utf-8"), name)


def resolve_state(
    text: str | None = None,
    pdata: str | None = None,
    faces: str | None = None,
    surface: str = "plane",
    ends: str = "oriented",
) -> Diagram:
    """A STATE argument: a target name, a state code, or P-data (+ Face List in the plane)."""
    if pdata is not None:
        if text is not None:
            raise NotationError("give either a STATE or --pdata/--faces, not both")
        d = from_pdata(pdata, faces, surface)
    elif faces is not None:
        raise NotationError("--faces needs --pdata")
    elif text is None:
        d = Diagram.straight()
    elif ":" in text:
        d, _ = from_code(text)
    else:
        d = load_target(text)
    return canonical(d, surface, ends)


def closure_name(d: Diagram) -> str | None:
    """Knot type name of the closure when the state is closable (see
    :mod:`knotplan.knots.closure`), else None."""
    from knotplan.knots.closure import closure_name as name

    return name(d)


def target_table() -> list[dict]:
    """Every shipped target: name, crossings, closure knot type, canonical code and source."""
    from knotplan.core.describe import describe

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
    return rows
