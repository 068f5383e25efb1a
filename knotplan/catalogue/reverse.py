"""Numba kernel of the unoriented quotient of a catalogue level.

An unoriented state is a pair {x, reversed x} of oriented states (the string traced from its
other end). A level of the oriented build (see :mod:`knotplan.catalogue.kernel`) holds both, so
the unoriented level is the oriented one with each pair kept once, as the tracing with the
smaller :func:`knotplan.core.canonical.tracing_key`:

* :func:`reversed_shadows` gives, per shadow, its reversed shadow (word, eps, outer dart) and the
  crossing relabelling ``perm``; the reversed state of mask ``m`` has bit ``perm[c]`` equal to
  ``1 - bit c`` (the first passage of a crossing becomes its second).
* :func:`class_ids` compares every state with its reversal, numbers the kept states in
  (shadow, mask) order and gives every oriented state the id of its pair.

Reversal commutes with the paper's moves (``C_I+`` on ``x`` is ``C_T+`` on its reversal, with
the same cost class), so a state and its reversal have the same cheapest cost and the oriented
cost programme serves the unoriented catalogue unchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from knotplan.catalogue.kernel import face_min_of, second_flags


@njit(cache=True, nogil=True)
def _reverse_one(word, eps, outer, n, rw, re, perm):
    """Reversed shadow of one shadow into ``rw``/``re``; returns its outer dart (-1: sphere)."""
    for c in range(n):
        perm[c] = -1
    label = 0
    for q in range(2 * n):
        c = word[2 * n - 1 - q]
        if perm[c] < 0:
            perm[c] = label
            label += 1
        rw[q] = perm[c]
    for c in range(n):
        re[perm[c]] = -eps[c]
    if outer < 0:
        return -1
    seg = outer // 2 + 1
    new_seg = 2 * n + 2 - seg
    dart = 2 * (new_seg - 1) + (1 - outer % 2)
    return face_min_of(rw, re, n, dart)


@njit(cache=True, nogil=True)
def _reverse_all(word, eps, outer, n, rw, re, ro, perm):
    for s in range(word.shape[0]):
        ro[s] = _reverse_one(word[s], eps[s], outer[s], n, rw[s], re[s], perm[s])


def reversed_shadows(word: np.ndarray, eps: np.ndarray, outer: np.ndarray):
    """Per shadow: the reversed shadow's (word, eps, outer) and ``perm[c]``, the label in the
    reversed shadow of crossing ``c``."""
    s_count, n = eps.shape
    rw = np.empty_like(word)
    re = np.empty_like(eps)
    ro = np.empty(s_count, np.int16)
    perm = np.empty((s_count, n), np.int8)
    _reverse_all(word, eps, outer, n, rw, re, ro, perm)
    return rw, re, ro, perm


@njit(cache=True, nogil=True)
def _over(word, q, second, msk):
    bit = (msk >> word[q]) & 1
    return 1 - bit if second[q] else bit


@njit(cache=True, nogil=True)
def _compare(word, eps, outer, s, m, s2, m2, n, fx, fy):
    """-1, 0 or 1 as the tracing key of state (s, m) is below, equal to or above (s2, m2)."""
    for q in range(2 * n):
        wx, wy = word[s, q], word[s2, q]
        if wx != wy:
            return -1 if wx < wy else 1
        ox, oy = _over(word[s], q, fx, m), _over(word[s2], q, fy, m2)
        if ox != oy:
            return -1 if ox < oy else 1
    for c in range(n):
        nx = (eps[s, c] > 0) != (((m >> c) & 1) == 1)  # sign < 0
        ny = (eps[s2, c] > 0) != (((m2 >> c) & 1) == 1)
        if nx != ny:
            return -1 if ny else 1
    if outer[s] != outer[s2]:
        return -1 if outer[s] < outer[s2] else 1
    return 0


@njit(cache=True, nogil=True)
def _classes(word, eps, outer, rev, perm, base, keep, cid, count, full):
    s_count, n = eps.shape
    size = 1 << n
    fx = np.empty(2 * n, np.bool_)
    fy = np.empty(2 * n, np.bool_)
    nxt = base
    for s in range(s_count):
        s2 = rev[s]
        second_flags(word[s], n, fx)
        second_flags(word[s2], n, fy)
        kept = 0
        for m in range(size):
            m2 = 0
            for c in range(n):
                m2 |= (1 - ((m >> c) & 1)) << perm[s, c]
            i = s * size + m
            if _compare(word, eps, outer, s, m, s2, m2, n, fx, fy) <= 0:
                keep[i] = True
                if full:
                    cid[i] = nxt
                nxt += 1
                kept += 1
            else:
                keep[i] = False
                if full:
                    cid[i] = -1 - (s2 * size + m2)  # resolved below: its pair is kept
        count[s] = kept
    for i in range(s_count * size if full else 0):
        if cid[i] < 0:
            cid[i] = cid[-1 - cid[i]]


def class_ids(word, eps, outer, rev: np.ndarray, perm: np.ndarray, base: int, keep, cid=None):
    """Fill ``keep`` (is the state its pair's representative) and, if given, ``cid`` (the
    pair's unoriented id, the kept states numbered from ``base`` in (shadow, mask) order), both
    flat in (shadow, mask) order; return the number of kept states per shadow. ``rev[s]`` is
    the index of shadow ``s``'s reversal in the level."""
    count = np.empty(eps.shape[0], np.int64)
    full = cid is not None
    out = cid if full else np.empty(1, np.int64)
    _classes(word, eps, outer, rev, perm, base, keep, out, count, full)
    return count
