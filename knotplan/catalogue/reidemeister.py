"""Numba kernel of the Reidemeister II and III moves between catalogue levels.

A move of these kinds changes the shadow in a way that does not depend on the over/under mask
(except whether it applies), so it is listed once per shadow as a *row*: the source shadow, the
resulting shadow's key, the move's packed parameters, and for every crossing ``j`` of the
result where its bit comes from — bit ``c`` of the source mask, flipped or not (the passages
keep their over/under as they move), or, for the two crossings an ``R_II+`` makes, the move's
mark. ``R_II-`` and ``R_III`` apply only to some masks: the condition is one (``R_II-``: the
bigon's strand is over at both ends) or any of three (``R_III``: some side of the triangle is
over or under both others) equalities of passage over-flags. The rules are those of
:mod:`knotplan.core.moves` (``_r2_add``, ``_r2_remove``, ``_r3``), which is the reference:
``tests/catalogue/test_reidemeister.py`` checks every row against ``apply_move``.

Packed parameters (``code``): ``R_II+(a,da,b,db[,t])`` is
``a + 32*(b + 32*(da + 2*(db + 2*t)))``, ``R_II-(p,q)`` is ``p + 32*q`` and ``R_III(s1,s2,s3)``
is ``s1 + 32*(s2 + 32*s3)`` (segments < 32; ``d`` 0 = l, 1 = r; ``t`` 0 none, 1 cw, 2 ccw).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from knotplan.catalogue.kernel import (
    face_buffers,
    face_min_of,
    faces,
    key_of,
    next_darts,
    outer_survivor,
    second_flags,
)

R2_ADD, R2_REMOVE, R3 = 0, 1, 2
T_NONE, T_CW, T_CCW = 0, 1, 2


@njit(cache=True, nogil=True)
def _finish(raw, raw_eps, srcq, m2, word, second, nw, ne, bc, bf, lab):
    """Relabel the raw passages ``raw`` (``m2`` of them) by first passage into ``nw``/``ne`` and
    fill each new crossing's bit source: ``bc`` (source crossing, -1 for a new one) and ``bf``
    (flip; for a new crossing 0 if its first passage is on segment a, 1 if on b)."""
    for i in range(lab.shape[0]):
        lab[i] = -1
    k = 0
    for q in range(m2):
        c = raw[q]
        if lab[c] < 0:
            lab[c] = k
            src = srcq[q]
            if src >= 0:
                bc[k] = word[src]
                bf[k] = 1 if second[src] else 0
            else:
                bc[k] = -1
                bf[k] = 0 if src == -1 else 1
            k += 1
        nw[q] = lab[c]
    for c in range(lab.shape[0]):
        if lab[c] >= 0:
            ne[lab[c]] = raw_eps[c]


@njit(cache=True, nogil=True)
def _finger_shadow(word, eps, n, second, fid, outer, xa, xb, t, nw, ne, bc, bf, lab, raw, reps,
                   srcq):  # fmt: skip
    """Result of ``R_II+`` pushing the side ``xa`` (a dart) of segment a over/under the side
    ``xb`` of segment b: fills the new shadow, returns its outer dart (-1: sphere)."""
    a, b = xa // 2 + 1, xb // 2 + 1
    sa = 1 if xa % 2 == 0 else -1
    sb = 1 if xb % 2 == 0 else -1
    x1, x2 = n, n + 1
    for c in range(n):
        reps[c] = eps[c]
    e1 = sa * sb if a < b else -sa * sb
    reps[x1], reps[x2] = e1, -e1
    j = 0
    for seg in range(1, 2 * n + 2):
        if seg == a:
            raw[j], raw[j + 1] = (x1, x2) if sa > 0 else (x2, x1)
            srcq[j], srcq[j + 1] = -1, -1
            j += 2
        elif seg == b:
            raw[j], raw[j + 1] = (x2, x1) if sb > 0 else (x1, x2)
            srcq[j], srcq[j + 1] = -2, -2
            j += 2
        if seg <= 2 * n:
            raw[j], srcq[j] = word[seg - 1], seg - 1
            j += 1
    _finish(raw, reps, srcq, 2 * n + 4, word, second, nw, ne, bc, bf, lab)
    if outer < 0:
        return -1
    if fid[xa] == fid[outer]:  # the finger splits the outer face: t says which part stays
        a_new = a + (2 if b < a else 0)
        if sa > 0:
            west, east = 2 * (a_new - 1), 2 * (a_new + 1)
        else:
            west, east = 2 * (a_new + 1) + 1, 2 * (a_new - 1) + 1
        od = east if t == T_CCW else west
    else:
        seg = outer // 2 + 1
        new = seg + (2 if a < seg else 0) + (2 if b < seg else 0)
        od = 2 * (new - 1) + outer % 2
    return face_min_of(nw, ne, n + 2, od)


@njit(cache=True, nogil=True)
def _remove_passages(word, eps, n, second, gone, ngone, nw, ne, bc, bf, lab, raw, reps, srcq):
    """Delete the passages ``gone`` (all passages of some crossings) and relabel."""
    j = 0
    for q in range(2 * n):
        dropped = False
        for i in range(ngone):
            dropped = dropped or q == gone[i]
        if not dropped:
            raw[j], srcq[j] = word[q], q
            j += 1
    for c in range(n):
        reps[c] = eps[c]
    _finish(raw, reps, srcq, j, word, second, nw, ne, bc, bf, lab)


@njit(cache=True, nogil=True)
def _new_segment(seg, gone, ngone):
    new = 1
    for q in range(seg - 1):
        kept = True
        for i in range(ngone):
            kept = kept and q != gone[i]
        if kept:
            new += 1
    return new


@njit(cache=True, nogil=True)
def _face_darts(nxt, start, out):
    k, d = 0, start
    while True:
        out[k] = d
        k += 1
        d = nxt[d]
        if d == start:
            return k


@njit(cache=True, nogil=True)
def _emit(rows, j, fill, s, key, code, io, nb, bc, bf, cond, ncond):
    """Write row ``j`` (if ``fill``): src, key, code, io, ncond, bc[nb], bf[nb], cond[3][4]."""
    if fill:
        rows[j, 0], rows[j, 1], rows[j, 2], rows[j, 3], rows[j, 4] = s, key, code, io, ncond
        for i in range(nb):
            rows[j, 5 + i], rows[j, 5 + nb + i] = bc[i], bf[i]
        for i in range(ncond):
            for x in range(4):
                rows[j, 5 + 2 * nb + 4 * i + x] = cond[i, x]
    return j + 1


@njit(cache=True, nogil=True)
def _scan(word, eps, outer, n, kind, fill, rows):
    """Count (``fill`` False) or write the rows of one kind for every shadow of a level."""
    m, nxt, fid, fmin = face_buffers(n)
    walk, second = np.empty(m, np.int64), np.empty(max(2 * n, 1), np.bool_)
    size = 2 * n + 4
    raw, srcq = np.empty(size, np.int64), np.empty(size, np.int64)
    nw, ne = np.empty(size, np.int8), np.empty(n + 2, np.int8)
    reps, lab = np.empty(n + 2, np.int8), np.empty(n + 2, np.int64)
    bc, bf = np.empty(n + 2, np.int8), np.empty(n + 2, np.int8)
    cond, gone, lost = np.empty((3, 4), np.int8), np.empty(4, np.int64), np.empty(3, np.int64)
    j = 0
    for s in range(word.shape[0]):
        w, ep, o = word[s], eps[s], outer[s]
        next_darts(w, ep, n, nxt)
        nf = faces(nxt, m, fid, fmin)
        second_flags(w, n, second)
        for f in range(nf):
            k = _face_darts(nxt, fmin[f], walk)
            inner = o < 0 or fid[o] != f
            if kind == R2_ADD:
                j = _scan_r2_add(w, ep, o, n, s, fid, walk, k, second, fill, rows, j, nw, ne,
                                 bc, bf, lab, raw, reps, srcq, cond)  # fmt: skip
            elif kind == R2_REMOVE and k == 2 and inner:
                j = _scan_bigon(w, ep, o, n, s, nxt, walk, second, fill, rows, j, nw, ne, bc,
                                bf, lab, raw, reps, srcq, cond, gone, lost)  # fmt: skip
            elif kind == R3 and k == 3 and inner:
                j = _scan_triangle(w, ep, o, n, s, nxt, walk, second, fill, rows, j, nw, ne,
                                   bc, bf, lab, raw, reps, srcq, cond, lost)  # fmt: skip
    return j


@njit(cache=True, nogil=True)
def _scan_r2_add(w, ep, o, n, s, fid, walk, k, second, fill, rows, j, nw, ne, bc, bf, lab, raw,
                 reps, srcq, cond):  # fmt: skip
    for ia in range(k):
        for ib in range(k):
            xa, xb = walk[ia], walk[ib]
            if xa // 2 == xb // 2:
                continue
            split = o >= 0 and fid[xa] == fid[o]
            for t in (T_CCW, T_CW) if split else (T_NONE, T_NONE):
                if fill:
                    od = _finger_shadow(w, ep, n, second, fid, o, xa, xb, t, nw, ne, bc, bf, lab,
                                        raw, reps, srcq)  # fmt: skip
                    key = key_of(nw, ne, n + 2, od)
                else:
                    key = 0
                a, b = xa // 2 + 1, xb // 2 + 1
                code = a + 32 * (b + 32 * (xa % 2 + 2 * (xb % 2 + 2 * t)))
                j = _emit(rows, j, fill, s, key, code, 1 if split else 0, n + 2, bc, bf, cond, 0)
                if not split:
                    break
    return j


@njit(cache=True, nogil=True)
def _scan_bigon(w, ep, o, n, s, nxt, walk, second, fill, rows, j, nw, ne, bc, bf, lab, raw,
                reps, srcq, cond, gone, lost):  # fmt: skip
    p, q = walk[0] // 2 + 1, walk[1] // 2 + 1
    if p > q:
        p, q = q, p
    if p == q or p <= 1 or q >= 2 * n + 1 or q == p + 1:
        return j
    if fill:
        gone[0], gone[1], gone[2], gone[3] = p - 2, p - 1, q - 2, q - 1
        _remove_passages(w, ep, n, second, gone, 4, nw, ne, bc, bf, lab, raw, reps, srcq)
        od = -1
        if o >= 0:
            lost[0], lost[1] = p, q
            d = outer_survivor(nxt, o, lost, 2, 2 * (2 * n + 1))
            od = 2 * (_new_segment(d // 2 + 1, gone, 4) - 1) + d % 2
            od = face_min_of(nw, ne, n - 2, od)
        cond[0, 0], cond[0, 1] = w[p - 2], second[p - 2]
        cond[0, 2], cond[0, 3] = w[p - 1], second[p - 1]
        key = key_of(nw, ne, n - 2, od)
    else:
        key = 0
    return _emit(rows, j, fill, s, key, p + 32 * q, 0, max(n - 2, 1), bc, bf, cond, 1)


@njit(cache=True, nogil=True)
def _scan_triangle(w, ep, o, n, s, nxt, walk, second, fill, rows, j, nw, ne, bc, bf, lab, raw,
                   reps, srcq, cond, lost):  # fmt: skip
    a, b, c = walk[0] // 2 + 1, walk[1] // 2 + 1, walk[2] // 2 + 1
    s1, s3 = min(a, min(b, c)), max(a, max(b, c))
    s2 = a + b + c - s1 - s3
    if s1 == s2 or s2 == s3 or s1 <= 1 or s3 >= 2 * n + 1:
        return j
    seen = 0
    for x in (s1, s2, s3):
        seen |= (1 << w[x - 2]) | (1 << w[x - 1])
    count = 0
    for x in range(n):
        count += (seen >> x) & 1
    if count != 3:
        return j
    key = 0
    if fill:
        for q in range(2 * n):
            raw[q], srcq[q] = w[q], q
        for i, x in enumerate((s1, s2, s3)):
            raw[x - 2], raw[x - 1] = w[x - 1], w[x - 2]
            srcq[x - 2], srcq[x - 1] = x - 1, x - 2
            cond[i, 0], cond[i, 1] = w[x - 2], second[x - 2]
            cond[i, 2], cond[i, 3] = w[x - 1], second[x - 1]
        for x in range(n):
            reps[x] = ep[x]
        _finish(raw, reps, srcq, 2 * n, w, second, nw, ne, bc, bf, lab)
        od = -1
        if o >= 0:
            lost[0], lost[1], lost[2] = s1, s2, s3
            od = face_min_of(nw, ne, n, outer_survivor(nxt, o, lost, 3, 2 * (2 * n + 1)))
        key = key_of(nw, ne, n, od)
    return _emit(rows, j, fill, s, key, s1 + 32 * (s2 + 32 * s3), 0, n, bc, bf, cond, 3)


def row_width(nb: int) -> int:
    return 5 + 2 * nb + 12


def shadow_rows(word: np.ndarray, eps: np.ndarray, outer: np.ndarray, kind: int) -> dict:
    """Every row of one kind leaving the shadows of a level (see the module docstring):
    ``src`` shadow index, ``key`` of the result, ``code``, ``io`` (1: ``R_II+`` splits the
    outer face), ``bc``/``bf`` bit sources of the result's ``nb`` crossings, ``cond``
    (c1, f1, c2, f2 per condition) and ``ncond``."""
    n = eps.shape[1]
    nb = n + {R2_ADD: 2, R2_REMOVE: -2, R3: 0}[kind]
    width = row_width(max(nb, 1))
    count = _scan(word, eps, outer, n, kind, False, np.zeros((0, width), np.int64))
    rows = np.zeros((count, width), np.int64)
    _scan(word, eps, outer, n, kind, True, rows)
    nbw = max(nb, 1)
    return {
        "src": rows[:, 0].copy(),
        "key": rows[:, 1].copy(),
        "code": rows[:, 2].copy(),
        "io": rows[:, 3].astype(np.int8),
        "ncond": rows[:, 4].astype(np.int8),
        "bc": rows[:, 5 : 5 + nbw].astype(np.int8),
        "bf": rows[:, 5 + nbw : 5 + 2 * nbw].astype(np.int8),
        "cond": rows[:, 5 + 2 * nbw :].reshape(count, 3, 4).astype(np.int8),
        "nb": nb,
    }


def move_text(kind: int, code: int, mark: int = 0) -> str:
    """The move of a row as text (``mark`` 0 = U, 1 = L for ``R_II+``)."""
    if kind == R2_ADD:
        a, rest = code % 32, code // 32
        b, rest = rest % 32, rest // 32
        da, rest = rest % 2, rest // 2
        db, t = rest % 2, rest // 2
        tail = ("", ",cw", ",ccw")[t]
        return f"R_II+({a},{'lr'[da]},{b},{'lr'[db]},{'UL'[mark]}{tail})"
    if kind == R2_REMOVE:
        return f"R_II-({code % 32},{code // 32})"
    return f"R_III({code % 32},{code // 32 % 32},{code // 1024})"


@njit(cache=True, nogil=True)
def _applies(cond, ncond, r, msk):
    if ncond[r] == 0:
        return True
    for i in range(ncond[r]):
        x = ((msk >> cond[r, i, 0]) & 1) ^ cond[r, i, 1]
        y = ((msk >> cond[r, i, 2]) & 1) ^ cond[r, i, 3]
        if x == y:
            return True
    return False


@njit(cache=True, nogil=True)
def _target_mask(bc, bf, r, nb, msk, mk):
    out = 0
    for j in range(nb):
        c = bc[r, j]
        bit = (((msk >> c) & 1) ^ bf[r, j]) if c >= 0 else ((1 - mk) ^ bf[r, j])
        out |= bit << j
    return out


@njit(cache=True, nogil=True)
def relax_rows(src, dst, io, mid, bc, bf, cond, ncond, n_src, nb, marks, step, cost_a, base_a,
               active, low_a, cost_b, pred_b, move_b, flags_b, high_b):  # fmt: skip
    """Relax the state edges of the rows from ``active`` source shadows (source level costs
    ``cost_a``, whose first state has id ``base_a``; target level ``cost_b``/``pred_b``/
    ``move_b``, changed in place, and ``flags_b`` set to 7 where a shadow's costs change; the
    move id of mark ``mk`` is ``mid + mk``, its cost ``step[mk, io]``). A row is skipped whole
    when its source shadow's least cost (``low_a``) plus its cheapest step cannot undercut the
    target shadow's greatest cost (``high_b``, an upper bound). Returns the changes."""
    size_a, size_b = 1 << n_src, 1 << nb
    changed = 0
    for r in range(src.shape[0]):
        if not active[src[r]]:
            continue
        least = step[0, io[r]]
        for mk in range(marks):
            least = min(least, step[mk, io[r]])
        if low_a[src[r]] + least >= high_b[dst[r]]:
            continue
        for msk in range(size_a):
            ca = cost_a[src[r] * size_a + msk]
            if ca == np.inf or not _applies(cond, ncond, r, msk):
                continue
            for mk in range(marks):
                i = dst[r] * size_b + _target_mask(bc, bf, r, nb, msk, mk)
                v = ca + step[mk, io[r]]
                if v < cost_b[i]:
                    cost_b[i] = v
                    pred_b[i] = base_a + src[r] * size_a + msk
                    move_b[i] = mid[r] + mk
                    flags_b[dst[r]] = 7
                    changed += 1
    return changed


@njit(cache=True, nogil=True)
def _row_edges(src, dst, mid, bc, bf, cond, ncond, n_src, nb, marks, base_a, base_b, fill,
               e_id, e_src, e_dst, e_move, id_base):  # fmt: skip
    size_a, size_b = 1 << n_src, 1 << nb
    seen = np.zeros(size_a, np.int64)  # edges so far per mask of the current source shadow
    j, current = 0, -1
    for r in range(src.shape[0]):
        if src[r] != current:
            current = src[r]
            seen[:] = 0
        for msk in range(size_a):
            if not _applies(cond, ncond, r, msk):
                continue
            for mk in range(marks):
                if fill:
                    a = base_a + src[r] * size_a + msk
                    e_id[j] = id_base + a * 4096 + seen[msk]
                    e_src[j] = a
                    e_dst[j] = base_b + dst[r] * size_b + _target_mask(bc, bf, r, nb, msk, mk)
                    e_move[j] = mid[r] + mk
                seen[msk] += 1
                j += 1
    return j


def row_edges(rows: dict, n_src: int, marks: int, base_a: int, base_b: int, id_base: int):
    """Every state edge of the rows (``rows`` with ``dst`` and ``mid`` filled, sorted by
    source): columns ``id`` (``id_base + 4096 * source state + k``), ``src``, ``dst``,
    ``move`` (oriented state ids)."""
    args = [rows[x] for x in ("src", "dst", "mid", "bc", "bf", "cond", "ncond")]
    nb = rows["nb"]
    empty = np.zeros(0, np.int64)
    count = _row_edges(*args, n_src, nb, marks, base_a, base_b, False, empty, empty, empty,
                       empty, id_base)  # fmt: skip
    out = {x: np.empty(count, np.int64) for x in ("id", "src", "dst", "move")}
    _row_edges(*args, n_src, nb, marks, base_a, base_b, True, out["id"], out["src"],
               out["dst"], out["move"], id_base)  # fmt: skip
    out["move"] = out["move"].astype(np.int32)
    return out


def rows_targets(rows: dict, sorted_keys: np.ndarray, order: np.ndarray) -> None:
    """Set ``rows["dst"]``, the index in the target level of each row's result (the level's
    shadow keys sorted, and the order that sorts them)."""
    pos = np.searchsorted(sorted_keys, rows["key"]).clip(0, max(len(sorted_keys) - 1, 0))
    if len(rows["key"]) and not np.array_equal(sorted_keys[pos], rows["key"]):
        raise ValueError("a Reidemeister move leads to a shadow missing from its level")
    rows["dst"] = order[pos].astype(np.int64)


def move_keys(kind: int, rows: dict) -> np.ndarray:
    """What names a row's move: its code and (``R_II+``) whether it splits the outer face."""
    return rows["code"] * 2 + rows["io"] if kind == R2_ADD else rows["code"]


def move_list(kind: int, keys: np.ndarray) -> list[tuple[str, str]]:
    """(text, class) of the moves of sorted distinct ``keys``: two (U, L) each for ``R_II+``."""
    out = []
    for key in keys.tolist():
        if kind == R2_ADD:
            code, io = divmod(key, 2)
            where = ("in", "out")[io]
            out += [(move_text(kind, code, mk), f"RM_II+({'UL'[mk]},{where})") for mk in (0, 1)]
        else:
            out.append((move_text(kind, key), "RM_II-" if kind == R2_REMOVE else "RM_III"))
    return out


def move_ids(kind: int, rows: dict, keys: np.ndarray, first: int) -> None:
    """Set ``rows["mid"]``: the id of each row's move (mark U for ``R_II+``) when the moves of
    ``keys`` (:func:`move_list`) are numbered from ``first``."""
    marks = 2 if kind == R2_ADD else 1
    rows["mid"] = first + marks * np.searchsorted(keys, move_keys(kind, rows)).astype(np.int64)
