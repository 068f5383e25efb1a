"""Hypothesis strategies shared by the tests: random states reached by random legal moves."""

from __future__ import annotations

from hypothesis import strategies as st

from knotplan.core.diagram import Diagram
from knotplan.core.moves import ALL_KINDS, PAPER_MOVES, apply_move, candidate_moves
from knotplan.core.notation import parse_moves

PAPER_OVERHAND = "R_I+(1,l,-,ccw) C_T+(2,r,U,ccw) C_T+(3,l,L)"


@st.composite
def walks(draw, kinds=ALL_KINDS, max_steps: int = 5, max_crossings: int = 5):
    """A (start state, steps) walk of random legal moves, staying within ``max_crossings``."""
    surface = draw(st.sampled_from(["plane", "plane", "sphere"]))
    d = Diagram.straight(surface)
    steps = []
    for _ in range(draw(st.integers(0, max_steps))):
        moves = [m for m in candidate_moves(d, kinds)]
        if not moves:
            break
        m = draw(st.sampled_from(moves))
        step = apply_move(d, m)
        if step.state.n > max_crossings:
            continue
        steps.append(step)
        d = step.state
    return d, steps


def states(kinds=ALL_KINDS, max_steps: int = 5, max_crossings: int = 5):
    """Random reachable states (plane or sphere)."""
    return walks(kinds, max_steps, max_crossings).map(lambda w: w[0])


def paper_moves():
    return parse_moves([PAPER_OVERHAND])


__all__ = ["PAPER_MOVES", "PAPER_OVERHAND", "paper_moves", "states", "walks"]
