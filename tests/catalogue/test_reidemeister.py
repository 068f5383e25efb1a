"""The Reidemeister II/III rows of the kernel against the model's moves, state by state."""

from __future__ import annotations

import numpy as np
import pytest

from knotplan.catalogue import kernel as K
from knotplan.catalogue import reidemeister as R
from knotplan.core.diagram import Diagram, over_of_mask
from knotplan.core.moves import apply_move, candidate_moves

# On one xdist worker: a fresh checkout compiles the numba kernels (about a minute) once.
pytestmark = pytest.mark.xdist_group("numba-kernels")

KINDS = {R.R2_ADD: "R_II+", R.R2_REMOVE: "R_II-", R.R3: "R_III"}


def levels(top: int, surface: str):
    w, e = np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8)
    o = np.full(1, -1 if surface == "sphere" else 0, np.int16)
    out = [(w, e, o)]
    for _ in range(top):
        w, e, o, _p = K.children(w, e, o)
        out.append((w, e, o))
    return out


def diagram(w, e, o, mask) -> Diagram:
    word = tuple(int(x) for x in w)
    return Diagram(word, over_of_mask(word, mask), tuple(int(x) for x in e),
                   int(o) if o >= 0 else None)  # fmt: skip


def predicted(rows, r, mask, mark, target) -> Diagram:
    """The state a row gives for source mask ``mask`` (and mark 0 = U, 1 = L)."""
    nb = rows["nb"]
    out = 0
    for j in range(nb):
        c, f = int(rows["bc"][r, j]), int(rows["bf"][r, j])
        bit = ((mask >> c) & 1) ^ f if c >= 0 else (1 - mark) ^ f
        out |= bit << j
    keys = K.shadow_keys(*target)
    s = int(np.nonzero(keys == rows["key"][r])[0][0])
    return diagram(target[0][s], target[1][s], target[2][s], out)


def applies(rows, r, mask) -> bool:
    k = int(rows["ncond"][r])
    if not k:
        return True
    cond = rows["cond"][r]
    return any(((mask >> int(c[0])) & 1) ^ int(c[1]) == ((mask >> int(c[2])) & 1) ^ int(c[3])
               for c in cond[:k])  # fmt: skip


@pytest.mark.parametrize("surface", ["plane", "sphere"])
@pytest.mark.parametrize("kind", [R.R2_ADD, R.R2_REMOVE, R.R3])
def test_rows_are_the_models_moves(surface, kind):
    """Through 3 crossings (R_II+ from 0..1 to 2..3, R_II- and R_III on 2..3 and a sample of
    4): for every shadow and a spread of masks, the rows that apply give exactly the model's
    legal moves of that kind, with the same results."""
    lv = levels(5 if kind == R.R2_ADD else 4, surface)
    rng = np.random.default_rng(0)
    sources = (0, 1, 2) if kind == R.R2_ADD else (2, 3, 4)
    for n in sources:
        w, e, o = lv[n]
        delta = {R.R2_ADD: 2, R.R2_REMOVE: -2, R.R3: 0}[kind]
        rows = R.shadow_rows(w, e, o, kind)
        shadows = range(len(w)) if n < 4 else rng.choice(len(w), 60, replace=False)
        for s in shadows:
            mine = np.nonzero(rows["src"] == s)[0]
            for mask in sorted({0, (1 << n) - 1, *rng.integers(0, 1 << n, 3).tolist()}):
                d = diagram(w[s], e[s], o[s], mask)
                want = {}
                for m in candidate_moves(d, (KINDS[kind],)):
                    want[str(m)] = apply_move(d, m).state
                got = {}
                for r in mine:
                    if not applies(rows, r, mask):
                        continue
                    for mark in (0, 1) if kind == R.R2_ADD else (0,):
                        text = R.move_text(kind, int(rows["code"][r]), mark)
                        got[text] = predicted(rows, r, mask, mark, lv[n + delta])
                assert got == want, (n, s, mask)
