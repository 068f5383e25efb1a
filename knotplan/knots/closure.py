"""When an open string state has a closure knot type, and what it is: the one definition.

The ends of a string can be joined without a new crossing exactly when both endpoints lie in
one face, and the closure's Gauss code is then the word read cyclically whichever face it is.
On the sphere that is the rule. In the plane knotplan asks for both endpoints in the *outer*
face, the closure the paper's robot makes (around the outside of the drawing); a state with
both ends in one inner face is closable on the sphere but not in the plane.
"""

from __future__ import annotations

from knotplan.core.diagram import Diagram


def closable(d: Diagram) -> bool:
    """True if the closure's knot type is recorded for ``d`` (see the module docstring)."""
    if d.outer is None:
        return d.endpoint_face("I") == d.endpoint_face("T")
    return d.endpoint_in_outer("I") and d.endpoint_in_outer("T")


def knot_name(d: Diagram) -> str:
    """Knot type of the closure with chirality (``m3_1`` is the left trefoil), or ``unknown``."""
    from knotplan.knots.invariants import knot_type

    k = knot_type(d.word, d.over, d.signs)
    return k.name if k is not None else "unknown"


def closure_name(d: Diagram) -> str | None:
    """Knot type name of the closure when :func:`closable`, else None."""
    return knot_name(d) if closable(d) else None
