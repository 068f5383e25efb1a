"""Numba kernel of the oriented / paper-moves catalogue build (plane or sphere).

A *level* holds every n-crossing shadow (a diagram without over/under) as arrays: ``word``
``(S, 2n)`` (crossing met at each passage, numbered by first passage), ``eps`` ``(S, n)``
(local orientation +1/-1) and ``outer`` ``(S,)`` (smallest dart of the outer face, -1 on the
sphere; darts as in :mod:`knotplan.core.diagram`: ``2*(segment-1) + (0 fwd | 1 back)``). The
states of a shadow are its ``2**n`` over/under masks: bit ``c`` says crossing ``c``'s first
passage is over.

* **Construction tree.** Every n-crossing plane diagram has exactly one ``C_I-`` parent, so the
  ``C_I+(k, d, U, t)`` moves of the (n-1)-crossing shadows give every n-crossing shadow once
  (:func:`children`), in :func:`knotplan.core.moves.candidate_moves` order.
* **Predecessor edges.** Each of the paper's moves adds one crossing. For each shadow,
  :func:`pred_edges` lists the inverse moves that apply (``C_I-``, ``C_T-``, ``R_I-`` at every
  kink): the predecessor shadow (by its integer key, :func:`shadow_keys`), the removed crossing
  ``c`` and the forward move's parameters (segment, side, ``t``, in/out). The predecessor
  state of mask ``m`` is the mask with bit ``c`` deleted, and the forward move's mark (``U``/``L``
  or the kink's sign) depends on bit ``c`` only.
* **Costs.** :func:`cheapest` is the layered dynamic programme: a state's minimum cost is the
  least predecessor cost plus the move's cost over its edges, the first such edge winning ties.

The Python model (``Diagram``, ``moves``) is the reference; ``tests/catalogue/test_kernel.py``
checks every shadow, edge and state against it through 4 crossings.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Edge kinds (the forward move that the inverse undoes).
C_I, C_T, R_I = 0, 1, 2
#: ``t`` codes: not given, cw, ccw.
T_NONE, T_CW, T_CCW = 0, 1, 2
KEY_MAX_CROSSINGS = 8  # a shadow key packs word, eps and outer dart into 62 bits


@njit(cache=True, nogil=True)
def next_darts(word, eps, n, nxt):
    """Face-walk permutation of one shadow into ``nxt`` (length ``2*(2n+1)``)."""
    nseg = 2 * n + 1
    first = np.empty(n, np.int64)
    second = np.empty(n, np.int64)
    for c in range(n):
        first[c] = -1
    for q in range(2 * n):
        c = word[q]
        if first[c] < 0:
            first[c] = q
        else:
            second[c] = q
    ccw = np.empty(4, np.int64)
    for c in range(n):
        q1, q2 = first[c], second[c]
        out1, in1 = 2 * (q1 + 1), 2 * q1 + 1
        out2, in2 = 2 * (q2 + 1), 2 * q2 + 1
        ccw[0], ccw[2] = out1, in1
        if eps[c] > 0:
            ccw[1], ccw[3] = out2, in2
        else:
            ccw[1], ccw[3] = in2, out2
        for i in range(4):
            nxt[ccw[i] ^ 1] = ccw[(i + 3) % 4]
    nxt[2 * (nseg - 1)] = 2 * (nseg - 1) + 1
    nxt[1] = 0


@njit(cache=True, nogil=True)
def face_buffers(n):
    """Dart count ``m`` of an n-crossing shadow and scratch arrays for :func:`next_darts`
    (``nxt``) and :func:`faces` (``fid``, ``fmin``)."""
    m = 2 * (2 * n + 1)
    return m, np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)


@njit(cache=True, nogil=True)
def faces(nxt, m, fid, fmin):
    """Face id of each dart (faces numbered by smallest dart) and each face's smallest dart."""
    for d in range(m):
        fid[d] = -1
    nf = 0
    for start in range(m):
        if fid[start] >= 0:
            continue
        d = start
        while fid[d] < 0:
            fid[d] = nf
            d = nxt[d]
        fmin[nf] = start
        nf += 1
    return nf


@njit(cache=True, nogil=True)
def face_min_of(word, eps, n, dart):
    """Smallest dart of the face of ``dart`` in the shadow (``word``, ``eps``)."""
    m = 2 * (2 * n + 1)
    nxt = np.empty(m, np.int64)
    next_darts(word, eps, n, nxt)
    best = dart
    d = nxt[dart]
    while d != dart:
        best = min(best, d)
        d = nxt[d]
    return best


@njit(cache=True, nogil=True)
def _count_children(word, eps, outer, n):
    counts = np.zeros(word.shape[0], np.int64)
    m, nxt, fid, fmin = face_buffers(n)
    for p in range(word.shape[0]):
        next_darts(word[p], eps[p], n, nxt)
        faces(nxt, m, fid, fmin)
        face = fid[0]
        nts = 2 if outer[p] >= 0 and fid[outer[p]] == face else 1
        for k in range(1, 2 * n + 2):
            for side in range(2):  # 0 = l (forward dart), 1 = r
                if fid[2 * (k - 1) + side] == face:
                    counts[p] += nts
    return counts


@njit(cache=True, nogil=True)
def _fill_children(word, eps, outer, n, starts, cw, ce, co, cp):
    m, nxt, fid, fmin = face_buffers(n)
    for p in range(word.shape[0]):
        next_darts(word[p], eps[p], n, nxt)
        faces(nxt, m, fid, fmin)
        face = fid[0]
        split = outer[p] >= 0 and fid[outer[p]] == face
        j = starts[p]
        for k in range(1, 2 * n + 2):
            for side in range(2):
                if fid[2 * (k - 1) + side] != face:
                    continue
                for ti in range(2 if split else 1):
                    # word [x] + pre + [x] + post, x relabelled to 0 and the others shifted
                    cw[j, 0] = 0
                    for q in range(k - 1):
                        cw[j, 1 + q] = word[p, q] + 1
                    cw[j, k] = 0
                    for q in range(k - 1, 2 * n):
                        cw[j, 2 + q] = word[p, q] + 1
                    ce[j, 0] = 1 if side == 1 else -1
                    for c in range(n):
                        ce[j, 1 + c] = eps[p, c]
                    if split:  # ti 0 = ccw (the right of the new piece stays outer), 1 = cw
                        od = 2 if ti == 0 else 3
                    else:
                        o = outer[p]
                        seg = o // 2 + 1
                        od = 2 * (seg + 1 + (1 if k < seg else 0) - 1) + o % 2
                    co[j] = face_min_of(cw[j], ce[j], n + 1, od) if outer[p] >= 0 else -1
                    cp[j] = p
                    j += 1


def children(word: np.ndarray, eps: np.ndarray, outer: np.ndarray):
    """Every shadow one ``C_I+`` above the given level: (word, eps, outer, parent index)."""
    n = eps.shape[1]
    counts = _count_children(word, eps, outer, n)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)
    total = int(counts.sum())
    cw = np.empty((total, 2 * n + 2), np.int8)
    ce = np.empty((total, n + 1), np.int8)
    co = np.empty(total, np.int16)
    cp = np.empty(total, np.int64)
    _fill_children(word, eps, outer, n, starts, cw, ce, co, cp)
    return cw, ce, co, cp


@njit(cache=True, nogil=True)
def key_of(word, eps, n, outer):
    key = np.int64(0)
    for q in range(2 * n):
        key |= np.int64(word[q]) << np.int64(3 * q)
    for c in range(n):
        if eps[c] > 0:
            key |= np.int64(1) << np.int64(48 + c)
    return key | (np.int64(outer + 1) << np.int64(56))


@njit(cache=True, nogil=True)
def _keys(word, eps, outer, n, out):
    for s in range(word.shape[0]):
        out[s] = key_of(word[s], eps[s], n, outer[s])


def shadow_keys(word: np.ndarray, eps: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """One int64 per shadow, equal exactly when (word, eps, outer) are (n <= 8)."""
    out = np.empty(word.shape[0], np.int64)
    _keys(word, eps, outer, eps.shape[1], out)
    return out


@njit(cache=True, nogil=True)
def outer_survivor(nxt, outer, lost, nlost, m):
    """A dart of the outer region whose segment is not one of ``lost[:nlost]``: the outer face
    itself if it has one, else a face reached across lost segments (faces only merge when
    passages are deleted). -1 if there is none."""
    seen = np.zeros(m, np.bool_)
    stack = np.empty(m + 1, np.int64)
    stack[0], top = outer, 1
    while top > 0:
        top -= 1
        start = stack[top]
        d = start
        while True:
            seg = d // 2 + 1
            gone = False
            for i in range(nlost):
                gone = gone or seg == lost[i]
            if not gone:
                return d
            d = nxt[d]
            if d == start:
                break
        d = start
        while True:
            if not seen[d ^ 1]:
                seen[d ^ 1] = True
                stack[top] = d ^ 1
                top += 1
            d = nxt[d]
            if d == start:
                break
    return -1


@njit(cache=True, nogil=True)
def second_flags(word, n, out):
    """``out[q]``: passage ``q`` is the second passage of its crossing."""
    seen = 0
    for q in range(2 * n):
        c = word[q]
        out[q] = ((seen >> c) & 1) == 1
        seen |= 1 << c


@njit(cache=True, nogil=True)
def _removed_key(word, eps, n, nxt, fid, outer, a, b, lost1, lost2, pw, pe):
    """Key of the shadow left when passages ``a < b`` (one crossing) are deleted.

    ``lost1``/``lost2`` are the segments that vanish (``lost2`` = -1 if only one). The outer
    face of the result is found from any surviving dart of the outer region (faces only merge).
    """
    c = word[a]
    j = 0
    for q in range(2 * n):
        if q != a and q != b:
            x = word[q]
            pw[j] = x - 1 if x > c else x
            j += 1
    j = 0
    for x in range(n):
        if x != c:
            pe[j] = eps[x]
            j += 1
    if outer < 0:  # the sphere: no outer face to follow
        return key_of(pw, pe, n - 1, -1)
    lost = np.empty(2, np.int64)
    lost[0], lost[1] = lost1, lost2
    found = outer_survivor(nxt, outer, lost, 2, 2 * (2 * n + 1))
    seg = found // 2 + 1
    new = seg - (1 if seg - 1 > a else 0) - (1 if seg - 1 > b else 0)
    od = 2 * (new - 1) + found % 2
    pout = face_min_of(pw, pe, n - 1, od)
    return key_of(pw, pe, n - 1, pout)


@njit(cache=True, nogil=True)
def _t_of(fid, outer_face, seg, ccw_dart):
    """``t`` of the move that created segment ``seg``: given iff that piece touches the outer
    face; ``ccw`` iff ``ccw_dart`` is on the outer face."""
    if fid[2 * (seg - 1)] != outer_face and fid[2 * (seg - 1) + 1] != outer_face:
        return T_NONE
    return T_CCW if fid[ccw_dart] == outer_face else T_CW


@njit(cache=True, nogil=True)
def _edges(word, eps, outer, n, e_key, e_c, e_kind, e_k, e_side, e_t, e_io, e_count):
    m, nxt, fid, fmin = face_buffers(n)
    pw = np.empty(max(2 * n - 2, 1), np.int8)
    pe = np.empty(max(n - 1, 1), np.int8)
    last = 2 * n
    for s in range(word.shape[0]):
        w, ep = word[s], eps[s]
        next_darts(w, ep, n, nxt)
        faces(nxt, m, fid, fmin)
        of = fid[outer[s]] if outer[s] >= 0 else -1  # -1: the sphere, no outer face
        # C_I+: crossing 0, its second passage b is the segment the endpoint crossed
        b = 1
        while w[b] != 0:
            b += 1
        t = _t_of(fid, of, 2, 2)
        e_key[s, 0] = _removed_key(
            w, ep, n, nxt, fid, outer[s], 0, b, 1, 2 if b == 1 else -1, pw, pe
        )
        e_c[s, 0], e_kind[s, 0], e_k[s, 0] = 0, C_I, b
        e_side[s, 0] = 1 if ep[0] > 0 else 0
        e_t[s, 0], e_io[s, 0] = t, 1 if t != T_NONE else 0
        # C_T+: the crossing of the last passage; the tail passage is its second one
        c = w[last - 1]
        a = 0
        while w[a] != c:
            a += 1
        t = _t_of(fid, of, last, 2 * (last - 1) + 1)
        lost2 = last if a == last - 2 else -1
        e_key[s, 1] = _removed_key(
            w, ep, n, nxt, fid, outer[s], a, last - 1, last + 1, lost2, pw, pe
        )
        e_c[s, 1], e_kind[s, 1], e_k[s, 1] = c, C_T, a + 1
        e_side[s, 1] = 1 if ep[c] > 0 else 0
        e_t[s, 1], e_io[s, 1] = t, 1 if t != T_NONE else 0
        r = 2
        for j in range(2 * n - 1):  # R_I+: every kink
            c = w[j]
            if w[j + 1] != c:
                continue
            loop = j + 2
            side = 0 if ep[c] < 0 else 1
            e_key[s, r] = _removed_key(w, ep, n, nxt, fid, outer[s], j, j + 1, loop, -1, pw, pe)
            e_c[s, r], e_kind[s, r], e_k[s, r], e_side[s, r] = c, R_I, j + 1, side
            e_t[s, r] = _t_of(fid, of, loop, 2 * (loop - 1) + 1)
            e_io[s, r] = 1 if fid[2 * (loop - 1) + side] == of else 0
            r += 1
        e_count[s] = r


def pred_edges(word: np.ndarray, eps: np.ndarray, outer: np.ndarray) -> dict[str, np.ndarray]:
    """Predecessor edges of every shadow of a level (n >= 1): arrays ``(S, n + 2)`` by edge rank
    (``key`` of the predecessor shadow, removed crossing ``c``, ``kind``, the forward move's
    segment ``k``, ``side`` 0=l/1=r, ``t``, ``io`` 0=in/1=out) and ``count`` per shadow."""
    s_count, n = eps.shape
    shape = (s_count, n + 2)
    e = {
        "key": np.zeros(shape, np.int64),
        "c": np.zeros(shape, np.int8),
        "kind": np.zeros(shape, np.int8),
        "k": np.zeros(shape, np.int8),
        "side": np.zeros(shape, np.int8),
        "t": np.zeros(shape, np.int8),
        "io": np.zeros(shape, np.int8),
        "count": np.zeros(s_count, np.int8),
    }
    _edges(
        word,
        eps,
        outer,
        n,
        *(e[x] for x in ("key", "c", "kind", "k", "side", "t", "io")),
        e["count"],
    )
    return e


@njit(cache=True, nogil=True)
def mark(kind, eps_c, bit):
    """Mark index of the forward move for bit ``bit`` of its crossing: 0 = ``U``/``+``,
    1 = ``L``/``-``."""
    if kind == C_I:
        return 0 if bit == 1 else 1
    if kind == C_T:
        return 0 if bit == 0 else 1
    # R_I+: sign = eps if the first passage is over, else -eps
    sign = eps_c if bit == 1 else -eps_c
    return 0 if sign > 0 else 1


@njit(cache=True, nogil=True)
def edge_mask(kind, c, eps_c, msk):
    """For state ``msk`` and an edge removing crossing ``c``: the predecessor's mask and the
    forward move's mark index."""
    bit = (msk >> c) & 1
    return (msk & ((1 << c) - 1)) | ((msk >> (c + 1)) << c), mark(kind, eps_c, bit)


@njit(cache=True, nogil=True)
def _cheapest(
    eps,
    e_pred,
    e_c,
    e_kind,
    e_io,
    e_count,
    cross_cost,
    kink_cost,
    prev_cost,
    prev_base,
    out_cost,
    out_pred,
    out_rank,
    out_mark,
):
    s_count, n = eps.shape
    size = 1 << n
    half = size >> 1
    for s in range(s_count):
        for msk in range(size):
            best = np.inf
            rb, pb, mb = 0, -1, 0
            for r in range(e_count[s]):
                c = e_c[s, r]
                pm, mk = edge_mask(e_kind[s, r], c, eps[s, c], msk)
                if e_kind[s, r] == R_I:
                    step = kink_cost[e_io[s, r]]
                else:
                    step = cross_cost[mk, e_io[s, r]]
                v = prev_cost[e_pred[s, r] * half + pm] + step
                if v < best:
                    best, rb, mb = v, r, mk
                    pb = prev_base + e_pred[s, r] * half + pm
            out_cost[s * size + msk] = best
            out_pred[s * size + msk] = pb
            out_rank[s * size + msk] = rb
            out_mark[s * size + msk] = mb


def cheapest(
    eps: np.ndarray,
    edges: dict[str, np.ndarray],
    pred_index: np.ndarray,
    cross_cost: np.ndarray,
    kink_cost: np.ndarray,
    prev_cost: np.ndarray,
    prev_base: int,
    pred_dtype=np.int64,
) -> dict[str, np.ndarray]:
    """Minimum cost from straight of every state of a level, flat in (shadow, mask) order, with
    the predecessor state id, the winning edge rank and the forward move's mark index.

    ``pred_index`` ``(S, n + 2)`` is each edge's predecessor shadow index in the previous level;
    ``cross_cost[mark, io]`` prices ``CR+(U|L, in|out)``, ``kink_cost[io]`` ``RM_I+(in|out)``;
    ``prev_cost`` is the previous level's flat cost array, whose first state has id
    ``prev_base``.
    """
    s_count, n = eps.shape
    total = s_count << n
    out = {
        "cost": np.empty(total, np.float64),
        "pred": np.empty(total, pred_dtype),
        "rank": np.empty(total, np.int8),
        "mark": np.empty(total, np.int8),
    }
    _cheapest(
        eps,
        pred_index,
        edges["c"],
        edges["kind"],
        edges["io"],
        edges["count"],
        cross_cost,
        kink_cost,
        prev_cost,
        prev_base,
        out["cost"],
        out["pred"],
        out["rank"],
        out["mark"],
    )
    return out


@njit(cache=True, nogil=True)
def _all_edges(eps, e_pred, e_c, e_kind, e_side, e_t, e_io, e_k, e_count, prev_base, first,
               src, dst, move, rank):  # fmt: skip
    s_count, n = eps.shape
    size = 1 << n
    half = size >> 1
    j = 0
    for s in range(s_count):
        for msk in range(size):
            for r in range(e_count[s]):
                c = e_c[s, r]
                pm, mk = edge_mask(e_kind[s, r], c, eps[s, c], msk)
                src[j] = prev_base + e_pred[s, r] * half + pm
                dst[j] = first + s * size + msk
                rest = np.int64(e_io[s, r]) + 2 * np.int64(e_k[s, r])
                rest = np.int64(e_t[s, r]) + 3 * rest
                move[j] = np.int64(e_kind[s, r]) + 3 * (
                    np.int64(e_side[s, r]) + 2 * (mk + 2 * rest)
                )
                rank[j] = r
                j += 1


def all_edges(eps, edges, pred_index, prev_base: int, first_state: int) -> dict[str, np.ndarray]:
    """Every edge into the states of these shadows: ``src``, ``dst`` (state ids), ``move``
    (packed move id) and ``rank`` (the edge's rank at its shadow), in (shadow, mask, rank)
    order."""
    size = 1 << eps.shape[1]
    total = int(edges["count"].astype(np.int64).sum()) * size
    out = {
        "src": np.empty(total, np.int64),
        "dst": np.empty(total, np.int64),
        "move": np.empty(total, np.int32),
        "rank": np.empty(total, np.int64),
    }
    f = [edges[x] for x in ("c", "kind", "side", "t", "io", "k", "count")]
    _all_edges(eps, pred_index, *f, prev_base, first_state, *out.values())
    return out


@njit(cache=True, nogil=True)
def _move_ids(kind, side, t, io, k, rank, mark, size, out):
    for i in range(out.shape[0]):
        s, r = i // size, rank[i]
        rest = np.int64(io[s, r]) + 2 * np.int64(k[s, r])
        rest = np.int64(t[s, r]) + 3 * rest
        rest = np.int64(mark[i]) + 2 * rest
        out[i] = np.int64(kind[s, r]) + 3 * (np.int64(side[s, r]) + 2 * rest)


def move_ids(edges: dict[str, np.ndarray], best: dict[str, np.ndarray], n: int) -> np.ndarray:
    """Packed move id (:func:`move_code`) of each state's cheapest move."""
    out = np.empty(len(best["rank"]), np.int32)
    f = [edges[x] for x in ("kind", "side", "t", "io", "k")]
    _move_ids(*f, best["rank"], best["mark"], 1 << n, out)
    return out


def move_code(kind, side, mark, t, io, k):
    """Packed id of a kernel move from its kind, side, mark, t, in/out and segment (numpy ok)."""
    return kind + 3 * (side + 2 * (mark + 2 * (t + 3 * (io + 2 * k))))


@njit(cache=True, nogil=True)
def _endpoints(word, eps, outer, n, i_out, t_out, same):
    m, nxt, fid, fmin = face_buffers(n)
    for s in range(word.shape[0]):
        next_darts(word[s], eps[s], n, nxt)
        faces(nxt, m, fid, fmin)
        of = fid[outer[s]] if outer[s] >= 0 else -1
        i_out[s] = fid[0] == of
        t_out[s] = fid[m - 2] == of
        same[s] = fid[0] == fid[m - 2]


def endpoints(word: np.ndarray, eps: np.ndarray, outer: np.ndarray):
    """Per shadow: is ``I`` in the outer face, is ``T``, are they in one face."""
    i_out = np.empty(word.shape[0], np.bool_)
    t_out = np.empty(word.shape[0], np.bool_)
    same = np.empty(word.shape[0], np.bool_)
    _endpoints(word, eps, outer, eps.shape[1], i_out, t_out, same)
    return i_out, t_out, same
