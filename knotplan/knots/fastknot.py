"""Closure knot types of many states at once: every over/under mask of a batch of shadows.

A state of a shadow is its mask (bit ``c``: crossing ``c``'s first passage is over). A numba
kernel computes, per state, the normalised Kauffman bracket ``f(A) = (-A^3)^-w <D>`` of the
closure after removing its kinks (a knot invariant: ``V(t) = f(t^(-1/4))``); mask ``m`` and
``m ^ full`` are mirror images, so one of each pair is summed and the other is ``f(1/A)``.
States are then grouped by ``f`` (and whether more than 7 crossings remain). A group
whose Jones polynomial names no knot of the table, or exactly one when the reduced closure has
at most 7 crossings
(:func:`knotplan.knots.invariants.knot_type`'s decisive tests), gets the name of one
representative; a group that needs Alexander to decide is named state by state. So the
result is exactly ``knot_type`` per state (``tests/catalogue/test_kernel.py`` checks it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from knotplan.core.diagram import over_of_mask
from knotplan.knots.invariants import jones_polynomial, knot_type
from knotplan.knots.knottable import knot_table

EXACT_UPTO = 7  # the knot table's bound: Jones alone is decisive below it when unique
_MAXN = 16


@njit(cache=True, nogil=True)
def _reduce(word, over, sign, m):
    """Remove kinks (cyclically adjacent passages of one crossing) in place; new length."""
    changed = True
    while changed and m >= 2:
        changed = False
        for i in range(m):
            j = (i + 1) % m
            if word[i] == word[j]:
                lo, hi = (i, j) if i < j else (j, i)
                k = 0
                for q in range(m):
                    if q != lo and q != hi:
                        word[k], over[k] = word[q], over[q]
                        k += 1
                m -= 2
                changed = True
                break
    return m


@njit(cache=True, nogil=True)
def _normalised_bracket(word, over, sign, m, out, off):
    """``f(A)`` of the closed diagram into ``out`` (coefficient of ``A^(4i)`` at ``off + i``)."""
    for i in range(out.shape[0]):
        out[i] = 0
    if m == 0:
        out[off] = 1
        return
    n_all = sign.shape[0]
    u_in = np.full(n_all, -1, np.int64)
    u_out = np.empty(n_all, np.int64)
    o_in = np.empty(n_all, np.int64)
    o_out = np.empty(n_all, np.int64)
    for p in range(m):
        c = word[p]
        e_in, e_out = 2 * ((p - 1) % m) + 1, 2 * p
        if over[p]:
            o_in[c], o_out[c] = e_in, e_out
        else:
            u_in[c], u_out[c] = e_in, e_out
    k = m // 2
    legs = np.empty((k, 4), np.int64)
    w = 0
    j = 0
    for c in range(n_all):
        if u_in[c] < 0:
            continue
        legs[j, 0], legs[j, 2] = u_in[c], u_out[c]
        if sign[c] > 0:
            legs[j, 1], legs[j, 3] = o_out[c], o_in[c]
        else:
            legs[j, 1], legs[j, 3] = o_in[c], o_out[c]
        w += sign[c]
        j += 1
    ends = 2 * m
    hist = np.zeros((k + 1, k + 2), np.int64)
    join = np.empty(ends, np.int64)
    seen = np.empty(ends, np.bool_)
    for state in range(1 << k):
        a = 0
        for c in range(k):
            l0, l1, l2, l3 = legs[c, 0], legs[c, 1], legs[c, 2], legs[c, 3]
            if (state >> c) & 1:
                join[l0], join[l3], join[l1], join[l2] = l3, l0, l2, l1
            else:
                join[l0], join[l1], join[l2], join[l3] = l1, l0, l3, l2
                a += 1
        for x in range(ends):
            seen[x] = False
        cycles = 0
        for x in range(ends):
            if seen[x]:
                continue
            cycles += 1
            y = x
            while not seen[y]:
                seen[y] = True
                y = join[y ^ 1]
        hist[a, cycles // 2] += 1
    # <D> = sum hist[a, L] A^(2a-k) d^(L-1), d = -A^2 - A^-2; then times (-A^3)^-w
    full = np.zeros(8 * k + 9, np.int64)  # exponent e at index e + 4k + 4
    binom = np.zeros(k + 2, np.int64)
    for a in range(k + 1):
        for loops in range(1, k + 2):
            h = hist[a, loops]
            if h == 0:
                continue
            r = loops - 1
            binom[0] = 1
            for i in range(1, r + 1):
                binom[i] = binom[i - 1] * (r - i + 1) // i
            s = -1 if r % 2 else 1
            for i in range(r + 1):  # (-1)^r (A^2 + A^-2)^r = sum C(r,i) A^(2r-4i)
                full[2 * a - k + 2 * r - 4 * i + 4 * k + 4] += s * h * binom[i]
    sgn = -1 if w % 2 else 1
    for idx in range(full.shape[0]):
        c = full[idx]
        if c != 0:
            e = idx - 4 * k - 4 - 3 * w
            out[off + e // 4] += sgn * c


@njit(cache=True, nogil=True)
def _batch(word, eps, out, off):
    s_count, n = eps.shape
    size = 1 << n
    full = size - 1
    m0 = 2 * n
    w = np.empty(m0, np.int64)
    o = np.empty(m0, np.bool_)
    sign = np.empty(n, np.int64)
    width = out.shape[1] - 1  # the last column: 1 if more than EXACT_UPTO crossings are left
    for s in range(s_count):
        for mask in range(size):
            if mask > (mask ^ full):
                continue
            seen = 0
            for q in range(m0):
                c = word[s, q]
                bit = (mask >> c) & 1
                first = ((seen >> c) & 1) == 0
                w[q] = c
                o[q] = (bit == 1) if first else (bit == 0)
                seen |= 1 << c
            for c in range(n):
                sign[c] = eps[s, c] if (mask >> c) & 1 else -eps[s, c]
            m = _reduce(w, o, sign, m0)
            row = s * size + mask
            _normalised_bracket(w, o, sign, m, out[row, :width], off)
            out[row, width] = 1 if m // 2 > EXACT_UPTO else 0
            mirror = s * size + (mask ^ full)
            if mirror != row:
                for i in range(width):
                    out[mirror, i] = out[row, 2 * off - i]
                out[mirror, width] = out[row, width]


def normalised_brackets(word: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``f(A)`` per (shadow, mask), flat rows; column ``off + i`` holds the ``A^(4i)``
    coefficient, ``off = 2n``; the last column is 1 where the closure keeps more than
    ``EXACT_UPTO`` crossings after its kinks are removed."""
    s_count, n = eps.shape
    off = 2 * n
    out = np.zeros((s_count << n, 2 * off + 2), np.int32)  # |coefficients| < 2**n * 2**n
    _batch(word.astype(np.int64), eps.astype(np.int64), out, off)
    return out


def _state(word, eps, mask: int) -> tuple:
    """(word, over, sign) of state ``mask`` of a shadow, as :func:`knot_type` takes it."""
    word = tuple(int(x) for x in word)
    sign = tuple(int(e) if (mask >> c) & 1 else -int(e) for c, e in enumerate(eps))
    return word, over_of_mask(word, mask), sign


def _name(word, over, sign) -> str:
    k = knot_type(word, over, sign)
    return k.name if k is not None else "unknown"


def knot_names() -> tuple[str, ...]:
    """Every name :func:`knot_type` can give (table order, then ``unknown``): fixed ids."""
    return (*(entry[0].name for entry in knot_table(EXACT_UPTO).entries), "unknown")


class KnotNamer:
    """Names closure knot types of whole shadows, remembering decisive polynomials."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self._index: dict[str, int] = {}
        self._decided: dict[bytes, int] = {}
        self._table = knot_table(EXACT_UPTO)

    def index(self, name: str) -> int:
        if name not in self._index:
            self._index[name] = len(self.names)
            self.names.append(name)
        return self._index[name]

    def _decide(self, key: bytes, state: tuple, big: bool) -> None:
        """Remember the group's name if Jones alone decides it, as in ``knot_candidates``: no
        table knot has it (``unknown``), or exactly one does and the reduced closure has at
        most ``EXACT_UPTO`` crossings (``big`` is False)."""
        hits = self._table.by_jones.get(jones_polynomial(*state).terms, ())
        if not hits or (len(hits) == 1 and not big):
            self._decided[key] = self.index(_name(*state))

    def shadows(self, word: np.ndarray, eps: np.ndarray) -> np.ndarray:
        """Knot index (into :attr:`names`) per (shadow, mask), shape ``(S, 2**n)``."""
        s_count, n = eps.shape
        size = 1 << n
        polys = np.ascontiguousarray(normalised_brackets(word, eps))
        rows = polys.view(np.dtype((np.void, polys.shape[1] * polys.itemsize))).ravel()
        uniq, inverse = np.unique(rows, return_inverse=True)
        inverse = inverse.ravel()
        order = np.argsort(inverse, kind="stable")
        bounds = np.searchsorted(inverse[order], np.arange(len(uniq) + 1))
        out = np.empty(s_count * size, np.int64)

        def state(i: int) -> tuple:
            return _state(word[i // size], eps[i // size], i % size)

        for g in range(len(uniq)):
            members = order[bounds[g] : bounds[g + 1]]
            key = uniq[g].tobytes()
            if key not in self._decided:
                self._decide(key, state(int(members[0])), bool(polys[members[0], -1]))
            if key in self._decided:
                out[members] = self._decided[key]
            else:  # Jones is shared by several table knots: decide state by state
                out[members] = [self.index(_name(*state(int(i)))) for i in members]
        return out.reshape(s_count, size)


def closure_knots(word: np.ndarray, eps: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Knot names and, per (shadow, mask), the index of its closure's name (``unknown`` where
    the table cannot name it)."""
    namer = KnotNamer()
    ids = namer.shadows(word, eps)
    return namer.names, ids
