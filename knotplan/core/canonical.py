"""Canonical forms: one representative and one code per state for each surface/ends setting.

Oriented states need no search: tracing from the initial endpoint labels everything. The
unoriented form is the tracing with the smaller :func:`tracing_key`; the sphere form forgets the
outer face.

>>> from knotplan.core.diagram import Diagram
>>> canonical_code(Diagram.straight())
'po:::1'
"""

from __future__ import annotations

from knotplan.core.diagram import Diagram
from knotplan.core.notation import format_code, parse_code
from knotplan.errors import NotationError

SURFACES = ("plane", "sphere")
ENDS = ("oriented", "unoriented")


def tracing_key(d: Diagram) -> tuple:
    """What orders the two tracings of a string: the passages as (crossing, over) pairs, then
    the crossing signs (``+`` first), then the outer dart. Up to 9 crossings this is the order of
    the codes' text, with the outer face compared by its dart; the catalogue kernel computes the
    same order on arrays."""
    outer = -1 if d.outer is None else d.outer
    return tuple(zip(d.word, d.over, strict=True)), tuple(s < 0 for s in d.signs), outer


def canonical(d: Diagram, surface: str = "plane", ends: str = "oriented") -> Diagram:
    """The representative of ``d`` under the given surface and ends setting."""
    if surface not in SURFACES:
        raise NotationError(f"surface must be plane or sphere, got {surface!r}")
    if ends not in ENDS:
        raise NotationError(f"ends must be oriented or unoriented, got {ends!r}")
    if surface == "sphere" and d.outer is not None:
        d = d.on_sphere()
    elif surface == "plane" and d.outer is None:
        raise NotationError("a sphere state has no outer face to put it in the plane")
    if ends == "unoriented":
        r = d.reversed()
        if tracing_key(r) < tracing_key(d):
            return r
    return d


def canonical_code(d: Diagram, surface: str | None = None, ends: str = "oriented") -> str:
    """The canonical code: equal exactly when the states are equal under the setting."""
    return format_code(canonical(d, surface or d.surface, ends), ends)


def from_code(code: str) -> tuple[Diagram, str]:
    """Parse a code; the diagram is returned as its canonical representative."""
    d, ends = parse_code(code)
    return canonical(d, d.surface, ends), ends
