"""Shared helpers for the geometry tests: the plane states tree and sample chains."""

from __future__ import annotations

import random

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_moves, legal_steps
from knotplan.core.notation import parse_moves


def levels(nmax: int) -> list[list[Diagram]]:
    """All plane oriented states with 0..nmax crossings (the C_I+ construction tree)."""
    lev = [Diagram.straight()]
    out = [lev]
    for _ in range(nmax):
        lev = [s.state for d in lev for s in legal_steps(d, ["C_I+"])]
        out.append(lev)
    return out


def shadows(states: list[Diagram]) -> list[Diagram]:
    """One state per shadow (word, eps, outer): the layout depends only on the shadow."""
    seen: dict[tuple, Diagram] = {}
    for d in states:
        seen.setdefault((d.word, d.eps, d.outer), d)
    return list(seen.values())


def sample(states: list[Diagram], k: int, seed: int = 0) -> list[Diagram]:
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
