"""The hand plan's shared parts: moves read by the one grammar."""

from __future__ import annotations

import pytest

from knotplan.sim.execute import straight_rope
from knotplan.sim.primitives import PrimitiveError, plan_move


def test_moves_are_read_by_the_one_grammar() -> None:
    """The simulator reads moves with :func:`knotplan.core.notation.parse_move` and refuses
    text that is no move, or a move it has no kind of primitive for, with a PrimitiveError."""
    from knotplan.core.notation import parse_move
    from knotplan.sim.primitives.common import as_move

    m = as_move("C_T+(2,r,U,ccw)")
    assert m == parse_move("C_T+(2,r,U,ccw)") and as_move(m) is m
    assert (m.kind, m.segs, m.sides, m.mark, m.t) == ("C_T+", (2,), ("r",), "U", "ccw")
    assert as_move("C_T-").kind == "C_T-"
    for bad in ("X(1)", "C_T+(3,l,X)", "R_II+(1,l,2,r,U)"):
        with pytest.raises(PrimitiveError):
            as_move(bad)
    with pytest.raises(PrimitiveError, match="not a move the simulator knows"):
        plan_move(straight_rope(), "R_III(1,2,3)")
