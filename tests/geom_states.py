"""Shared helpers for the geometry tests: the plane states tree and sample chains."""

from __future__ import annotations

import random
from collections.abc import Sequence
from functools import cache

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_moves, legal_steps
from knotplan.core.notation import parse_moves


@cache
def levels(nmax: int) -> tuple[tuple[Diagram, ...], ...]:
    """All plane oriented states with 0..nmax crossings (the C_I+ construction tree). Computed
    once per process (3 s through 4 crossings) and shared by the modules that import it, so
    immutable."""
    lev = (Diagram.straight(),)
    out = [lev]
    for _ in range(nmax):
        lev = tuple(s.state for d in lev for s in legal_steps(d, ["C_I+"]))
        out.append(lev)
    return tuple(out)


def shadows(states: Sequence[Diagram]) -> list[Diagram]:
    """One state per shadow (word, eps, outer): the layout depends only on the shadow."""
    seen: dict[tuple, Diagram] = {}
    for d in states:
        seen.setdefault((d.word, d.eps, d.outer), d)
    return list(seen.values())


def sample(states: Sequence[Diagram], k: int, seed: int = 0) -> list[Diagram]:
    return random.Random(seed).sample(states, min(k, len(states)))


def state(*moves: str) -> Diagram:
    if not moves:
        return Diagram.straight()
    return apply_moves(Diagram.straight(), parse_moves(list(moves)))[-1].state


OVERHAND = ("R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)")


def kink_chain(n: int = 400, over_first: bool = True) -> np.ndarray:
    """A trochoid with one loop (eps = +1), the first passage raised by 1 cm if ``over_first``."""
    t = np.linspace(-3, 3, n)
    x, y = t - 2 * np.sin(t), -2 * np.cos(t)
    z = np.zeros(n)
    first = np.abs(t + 1.895) < 0.3
    second = np.abs(t - 1.895) < 0.3
    z[first if over_first else second] = 0.01
    return np.c_[x * 0.05, y * 0.05, z]
