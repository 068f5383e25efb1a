"""Rope layouts: a plane drawing faired at rope scale until it meets the rope bounds.

The relaxed drawing behind the plain layout is subdivided (:func:`_fine_graph`, every segment its
share of the rope), faired (rope sliding through crossings, a curvature-squared energy and a
bend-radius hinge, then a polish at the bounds' own scales: ``ROPE_STAGES``), repaired towards
the bounds by constraint projection (:func:`repair`), smoothed by a B-spline and scaled to rope
size. :func:`rope_layout` returns the first candidate that reads back and meets
``ROPE_CLEARANCE`` and ``ROPE_BEND_RADIUS``, grown longer if allowed (:func:`rope_grow`), else
the best one; every step keeps the plane drawing, so a candidate reads back as the same shadow
unless the spline or the scaling loses a crossing (then it is dropped).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.geometry.layout import (
    BUMP,
    Layout,
    LayoutBroken,
    StringGraph,
    bspline,
    chain_metrics,
    crossing_heights,
    finish_layout,
    incidence,
    resample,
    seg_point_dist,
    string_graph,
)
from knotplan.geometry.recognize import RecognitionError, recognize
from knotplan.geometry.relax import Weights, normalise, planar_step_limit, relax, scatter, slide

__all__ = [
    "ROPE_BEND_RADIUS",
    "ROPE_BOX",
    "ROPE_CLEARANCE",
    "ROPE_MAX_LENGTH",
    "repair",
    "rope_box",
    "rope_candidates",
    "rope_fit",
    "rope_grow",
    "rope_layout",
    "rope_polylines",
    "rope_quality",
]

ROPE_CLEARANCE = 0.012  # m: rope bound: two rope radii centre to centre (``rope=True`` checks)
ROPE_BEND_RADIUS = 0.015  # m: rope bound on the least bend radius (``rope=True`` checks)
ROPE_MAX_LENGTH = 1.0  # m: a rope layout may grow to this length ...
ROPE_BOX = 0.6  # m: ... and this square
ROPE_PITCH = 0.01  # m: vertex spacing of the rope fairing graph
ROPE_WEIGHTS = Weights(  # chosen on the fixed sample of bench/bench_embed.py
    bend=0.0,
    repulse=0.02,
    radius=2.2,
    cross=0.05,
    skip=4,
    quiet=0.002,
    slide=0.2,
    turn=0.1,
    hinge=0.28,
    radius_min=2.2,
)
ROPE_POLISH = dataclasses.replace(  # then at the bounds' own scales (same sample)
    ROPE_WEIGHTS, repulse=0.1, radius=1.5, turn=0.0, radius_min=1.8
)
ROPE_STAGES = ((300, ROPE_WEIGHTS), (600, ROPE_WEIGHTS), (300, ROPE_POLISH))  # steps per candidate
ROPE_KINK = 2 * math.pi * 0.02  # m: least length of a kink loop in a rope layout
ROPE_INNER = 0.06  # m: least length of any other segment between two crossings
ROPE_SPLINE_STEP = 1.0  # B-spline control points this far apart (mean edge lengths)
ROPE_SPLINE_FALLBACK = (0.5, 0.25)  # closer ones, tried only if no rope candidate reads back
ROPE_TAIL = 0.08  # m: least length of each tail
ROPE_GROW_MARGIN = 1.01  # a layout grown beyond ROPE_MAX_LENGTH starts this much over its need
ROPE_GROW_STEP = 1.15  # ... and is faired anew at lengths this ratio apart (:func:`rope_grow`)
ROPE_ALLOT_POWER = 2.0  # spare length per segment ~ (plain length - least share) ** this
ROPE_REPAIR_ITERS = 200  # most constraint-repair iterations after the fairing
ROPE_REPAIR_MARGIN = (1.08, 1.1)  # repair targets: clearance and bend radius bounds times these
ROPE_REPAIR_ZONE = 0.025  # m: pairs this close (arc) to a crossing are not pushed apart
ROPE_REPAIR_SAME = 0.055  # m: pairs this close along the rope are not pushed apart
ROPE_REPAIR_SLIDE = 0.2  # rate of the rope sliding through crossings during the repair
ROPE_REPAIR_STALL = 20  # stop after this many iterations without less total violation


def _fine_graph(
    d: Diagram, g0: StringGraph, pos0: np.ndarray, pitch: float, length: float
) -> StringGraph:
    """The drawing ``pos0`` of string graph ``g0`` with its edges subdivided (so exactly the same
    plane drawing): segment ``j`` gets about ``allot[j] / pitch`` edges (see :func:`_allot`),
    spread over its edges by length; ``rest_min`` from ``_segment_need``."""
    n, poly = d.n, g0.poly
    ev = np.diff(pos0[poly], axis=0)
    el = np.hypot(ev[:, 0], ev[:, 1])
    seg = np.cumsum(np.r_[0, poly[1:-1] < n])  # segment of each polyline edge
    cur = np.bincount(seg, el)
    shares = _allot(d, cur * length / cur.sum(), length)
    ids, xy = [int(poly[0])], [pos0[poly[0]]]
    nv = len(pos0)
    counts = np.zeros(len(shares), dtype=int)
    for i, (j, e) in enumerate(zip(seg, el, strict=True)):
        m = max(1, int(round(max(3, shares[j] / pitch) * e / cur[j])))
        counts[j] += m
        t = np.arange(1, m)[:, None] / m
        xy += list(pos0[poly[i]] + t * ev[i])
        ids += list(range(nv, nv + m - 1))
        nv += m - 1
        ids.append(int(poly[i + 1]))
        xy.append(pos0[poly[i + 1]])
    pos = np.zeros((nv, 2))
    pos[ids] = np.array(xy)
    g = string_graph(np.array(ids), pos, n)
    need = np.array([_segment_need(d, j) for j in range(len(counts))])
    unit = length / counts.sum()  # metres per mean edge length
    return dataclasses.replace(g, rest_min=np.repeat(need / counts / unit, counts))


def _allot(d: Diagram, cur: np.ndarray, length: float) -> np.ndarray:
    """Rope length (m) per segment, summing to ``length``: each its least share
    (:func:`_segment_need`), the rest in proportion to the square (``ROPE_ALLOT_POWER``) of how far
    ``cur`` exceeds that (most of it to the segments that are long in the plain drawing)."""
    need = np.array([_segment_need(d, j) for j in range(len(cur))])
    if need.sum() >= length:
        return need * length / need.sum()
    spare = np.maximum(cur - need, 0.0) ** ROPE_ALLOT_POWER
    return need + spare * (length - need.sum()) / max(spare.sum(), 1e-12)


def _segment_need(d: Diagram, j: int) -> float:
    """Least length (m) of segment ``j`` (0-based) in a rope layout: ``ROPE_TAIL`` for the two
    tails, ``ROPE_KINK`` for a kink loop (both ends at one crossing), else ``ROPE_INNER``."""
    if j == 0 or j == 2 * d.n:
        return ROPE_TAIL
    return ROPE_KINK if d.word[j - 1] == d.word[j] else ROPE_INNER


def rope_polylines(d: Diagram, g0: StringGraph, pos0: np.ndarray, length: float):
    """The drawing ``pos0`` of ``g0`` faired at rope scale, then polished at the bounds' own
    scales (``ROPE_STAGES``): yields the string polyline after each stage, and last the polished
    one after the constraint repair (:func:`repair`)."""
    g = _fine_graph(d, g0, pos0, ROPE_PITCH, length)
    pos, rest = g.pos, None
    for steps, w in ROPE_STAGES:
        pos = relax(g, pos, steps, w, rest)
        rest = _edge_lengths(g, pos)
        yield pos[g.poly]
    yield repair(g, pos, length)[g.poly]


def repair(
    g: StringGraph, pos: np.ndarray, length: float, iters: int = ROPE_REPAIR_ITERS
) -> np.ndarray:
    """Constraint projection (position-based dynamics, Jacobi) after the fairing, towards the
    rope bounds at ``length``: vertex-edge pairs of different strands closer than the clearance
    target away from crossings are pushed apart, vertices whose circumradius (with their two
    neighbours) is under the bend target straightened, edges held at rest lengths that slide
    through crossings (:func:`slide`); crossings pinned. Every step is capped like
    :func:`relax`'s (a third of the distance to the nearest edge), so the plane drawing cannot
    change. Stops when both targets hold or the total violation stalls. Returns the positions."""
    n = len(g.occ)
    a, b = g.edges.T
    inc = incidence(g.edges, len(pos))
    pos = normalise(pos, a, b)
    rest = np.hypot(*(pos[b] - pos[a]).T)
    arc = np.r_[0.0, np.cumsum(rest)]
    pair = _repair_pairs(g, arc, inc, _repair_unit(pos, length, float(arc[-1])))
    inv = np.ones(len(pos))
    inv[:n] = 0.0  # crossings stay put (pinned: measured better than free)
    seg = np.cumsum(g.poly[:-1] < n)
    rest = rest / rest.mean()
    best, stall = -1e300, 0
    for _ in range(iters):
        unit = _repair_unit(pos, length, float(arc[-1]))
        ct = ROPE_CLEARANCE * ROPE_REPAIR_MARGIN[0] / unit
        rt = ROPE_BEND_RADIUS * ROPE_REPAIR_MARGIN[1] / unit
        disp, deficit, de = _clearance_push(pos, a, b, inc, pair, ct)
        dh, R = _bend_push(disp, pos, g.poly, inv, rt)
        rest = _length_push(disp, pos, a, b, inv, rest, seg, g.rest_min)
        clear = float(np.where(pair, de, np.inf).min(initial=np.inf))
        worst = min(clear / ct, float(R.min(initial=np.inf)) / rt)
        if worst >= 1.0:
            break
        total = float(deficit.sum() + dh.sum())
        if -total > best + 1e-3 * max(1.0, abs(best)):
            best, stall = -total, 0
        else:
            stall += 1
            if stall >= ROPE_REPAIR_STALL:
                break
        disp *= 0.5 * inv[:, None]
        lim = planar_step_limit(de, inc)
        dn = np.maximum(np.hypot(*disp.T), 1e-300)
        step = np.minimum(np.minimum(dn, 0.98 * lim / 3.0), 0.1)
        pos = pos + disp * (step / dn)[:, None]
    return pos


def _repair_unit(pos: np.ndarray, length: float, arc: float) -> float:
    """Metres per unit of the drawing ``pos`` (string length ``arc``) once scaled to
    ``length`` within :func:`rope_box`."""
    ext = float(np.ptp(pos, axis=0).max())
    return min(length / arc, 0.96 * rope_box(length) / max(ext, 1e-12))


def _repair_pairs(g: StringGraph, arc: np.ndarray, inc: np.ndarray, unit: float) -> np.ndarray:
    """(V,E) vertex-edge pairs the repair pushes apart: both farther than ``ROPE_REPAIR_ZONE``
    along the rope from every crossing, farther than ``ROPE_REPAIR_SAME`` from each other, and
    the vertex not on the edge (``arc``: arc length at each polyline vertex, drawing units)."""
    n, poly = len(g.occ), g.poly
    arc_v = np.zeros(len(inc))
    arc_v[poly] = arc
    cs = arc[g.occ.ravel()]
    mid = 0.5 * (arc[:-1] + arc[1:])
    zone = ROPE_REPAIR_ZONE / unit
    away_v = np.abs(arc_v[:, None] - cs[None]).min(axis=1, initial=np.inf) > zone
    away_v[:n] = False
    away_e = np.abs(mid[:, None] - cs[None]).min(axis=1, initial=np.inf) > zone
    pair = away_v[:, None] & away_e[None] & ~inc
    pair &= np.abs(arc_v[:, None] - mid[None]) > ROPE_REPAIR_SAME / unit
    return pair


def _clearance_push(
    pos: np.ndarray, a: np.ndarray, b: np.ndarray, inc: np.ndarray, pair: np.ndarray, ct: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clearance: for every ``pair`` closer than ``ct``, vertex ``v`` and the edge's nearest
    point each move half the deficit. Returns the displacements, the deficits and the (V,E)
    vertex-edge distances (infinite where the vertex is on the edge)."""
    nv = len(pos)
    de, t, vec = seg_point_dist(pos, pos[a], pos[b])
    de = np.where(inc, np.inf, de)
    deficit = np.where(pair & (de < ct), ct - de, 0.0)
    push = (0.5 * deficit / np.maximum(de, 1e-12))[..., None] * vec
    disp = push.sum(axis=1)
    disp -= scatter(a, ((1 - t)[..., None] * push).sum(axis=0), nv)
    disp -= scatter(b, (t[..., None] * push).sum(axis=0), nv)
    return disp, deficit, de


def _bend_push(
    disp: np.ndarray, pos: np.ndarray, poly: np.ndarray, inv: np.ndarray, rt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Bend: adds to ``disp`` the moves that reduce the sagitta ``h`` of each interior vertex
    over the chord of its neighbours to that of radius ``rt`` (weights ``inv``: 0 pinned).
    Returns the sagitta excesses and the circumradii."""
    nv = len(pos)
    w0, w1, w2 = inv[poly[:-2]], inv[poly[1:-1]], inv[poly[2:]]
    p0, p1, p2 = pos[poly[:-2]], pos[poly[1:-1]], pos[poly[2:]]
    ch = p2 - p0
    c = np.maximum(np.hypot(*ch.T), 1e-12)
    cr = ch[:, 0] * (p1 - p0)[:, 1] - ch[:, 1] * (p1 - p0)[:, 0]
    h = np.abs(cr) / c
    l01, l12 = np.hypot(*(p1 - p0).T), np.hypot(*(p2 - p1).T)
    R = l01 * l12 * c / np.maximum(2 * np.abs(cr), 1e-12)
    ht = rt - np.sqrt(np.maximum(rt**2 - 0.25 * c**2, 0.0))
    dh = np.where(R < rt, np.maximum(h - ht, 0.0), 0.0)
    nrm = np.sign(cr)[:, None] * np.c_[ch[:, 1], -ch[:, 0]] / c[:, None]  # p1 -> chord
    lam = dh / np.maximum(w1 + 0.25 * (w0 + w2), 1e-12)
    disp += scatter(poly[1:-1], (w1 * lam)[:, None] * nrm, nv)
    disp -= scatter(poly[:-2], (0.5 * w0 * lam)[:, None] * nrm, nv)
    disp -= scatter(poly[2:], (0.5 * w2 * lam)[:, None] * nrm, nv)
    return dh, R


def _length_push(
    disp: np.ndarray,
    pos: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    inv: np.ndarray,
    rest: np.ndarray,
    seg: np.ndarray,
    rest_min: np.ndarray | None,
) -> np.ndarray:
    """Edge lengths: adds to ``disp`` the moves towards the rest lengths, which first slide
    through the crossings towards equal tension (:func:`slide`); returns the new rest lengths."""
    nv = len(pos)
    ev = pos[b] - pos[a]
    ln = np.maximum(np.hypot(*ev.T), 1e-12)
    rest = slide(rest, ln, seg, ROPE_REPAIR_SLIDE, rest_min)
    wa, wb = inv[a], inv[b]
    corr = ((ln - rest) / ln / np.maximum(wa + wb, 1e-12))[:, None] * ev
    disp += scatter(a, wa[:, None] * corr, nv) - scatter(b, wb[:, None] * corr, nv)
    return rest


def _edge_lengths(g: StringGraph, pos: np.ndarray) -> np.ndarray:
    """Edge lengths normalised to mean 1 (the rest lengths a later fairing stage starts from)."""
    ln = np.hypot(*(pos[g.edges[:, 1]] - pos[g.edges[:, 0]]).T)
    return ln / ln.mean()


def _reads_back(d: Diagram, lay: Layout) -> bool:
    try:
        return recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d
    except RecognitionError:
        return False


def rope_layout(
    d: Diagram,
    base: Layout,
    g0: StringGraph | None,
    pos0: np.ndarray | None,
    spacing: float,
    length: float,
    max_length: float = ROPE_MAX_LENGTH,
) -> Layout:
    """The first rope candidate that reads back and meets ``ROPE_CLEARANCE``/``ROPE_BEND_RADIUS``
    (grown once up to ``ROPE_MAX_LENGTH`` within ``ROPE_BOX`` if that is what it takes); else,
    if ``max_length`` allows more, the shortest layout that meets both found by
    :func:`rope_grow`; else the best one that reads back; if none does, the best of the
    B-splines of every faired polyline with closer control points (``ROPE_SPLINE_FALLBACK``);
    ``base`` (whose corners can bend at a fraction of a millimetre) only if none of those
    reads back either."""
    if g0 is None or pos0 is None:
        return base
    best, best_q = None, -math.inf
    polys: list[np.ndarray] = []  # the faired polylines, for the spline fallback below
    fits: list[tuple[float, np.ndarray]] = []  # (length the candidate needs, its curve)
    top = min(ROPE_MAX_LENGTH, max_length)
    for cand, curve, lay, q in rope_candidates(d, g0, pos0, spacing, length, top):
        polys.append(cand)
        if q >= 1.0:
            return lay
        if lay is not None:
            fits.append((float(lay.arc[-1]) / q, curve))
        if q > best_q:
            best, best_q = lay, q
    if max_length > top:
        lay, q = rope_grow(d, g0, pos0, spacing, max_length, fits)
        if lay is not None and (q >= 1.0 or q > best_q):
            return lay
    for step in ROPE_SPLINE_FALLBACK if best is None else ():
        for poly in polys or [pos0[g0.poly]]:
            lay, q = rope_fit(d, bspline(resample(poly, step), 4), spacing, length)
            if lay is not None and q > best_q:
                best, best_q = lay, q
        if best is not None:
            break
    return base if best is None else best


def rope_candidates(
    d: Diagram,
    g0: StringGraph,
    pos0: np.ndarray,
    spacing: float,
    length: float,
    max_length: float,
    tries: int = 2,
):
    """Each candidate polyline of the drawing faired at ``length`` (:func:`rope_polylines`),
    its B-spline curve, and that curve's rope fit (:func:`rope_fit`): ``(poly, curve, lay, q)``."""
    for poly in rope_polylines(d, g0, pos0, length):
        curve = bspline(resample(poly, ROPE_SPLINE_STEP), 4)
        yield (poly, curve, *rope_fit(d, curve, spacing, length, max_length, tries))


def rope_grow(
    d: Diagram,
    g0: StringGraph,
    pos0: np.ndarray,
    spacing: float,
    max_length: float,
    fits: list[tuple[float, np.ndarray]],
) -> tuple[Layout | None, float]:
    """The shortest rope layout up to ``max_length`` meeting both bounds (or the best one): the
    candidate curves ``fits`` (each with the length it needs, ``length / quality``, as both
    bounds scale with the layout) grown to that length and on (:func:`rope_fit`), shortest need
    first; then, at lengths ``ROPE_GROW_STEP`` apart from ``ROPE_MAX_LENGTH`` up to
    ``max_length``, the drawing faired anew at that length (the fairing works at
    ``ROPE_PITCH``, so a longer rope gets more vertices and rounder bends) and its candidates
    scaled to their own need (down as well as up), until a level gives a layout that meets
    both or lies more than ``ROPE_GROW_STEP`` beyond the shortest found."""
    best, best_q, met = None, -math.inf, math.inf
    levels, level = [], ROPE_MAX_LENGTH * ROPE_GROW_STEP
    while level < max_length:
        levels.append(level)
        level *= ROPE_GROW_STEP
    levels.append(max_length)
    for level in [None, *levels]:
        if level is not None:
            if level >= met * ROPE_GROW_STEP:  # its candidates would have to shrink by more
                break
            fits = [
                (float(lay.arc[-1]) / q, curve)
                for _, curve, lay, q in rope_candidates(d, g0, pos0, spacing, level, level, 1)
                if lay is not None
            ]
        shorter = False
        for want, curve in sorted(fits, key=lambda x: x[0]):
            start = min(max_length, want * ROPE_GROW_MARGIN)
            if start >= met:
                break
            lay, q = rope_fit(d, curve, spacing, start, max_length, 5)
            if lay is None:
                continue
            if q >= 1.0 and lay.arc[-1] < met:
                best, best_q, met, shorter = lay, q, float(lay.arc[-1]), True
            elif math.isinf(met) and q > best_q:
                best, best_q = lay, q
        if level is not None and shorter:
            break
    return best, best_q


def rope_fit(
    d: Diagram,
    curve: np.ndarray,
    spacing: float,
    length: float,
    max_length: float = ROPE_MAX_LENGTH,
    tries: int = 2,
) -> tuple[Layout | None, float]:
    """``curve`` as a rope layout of ``length``, grown towards ``max_length`` by the missing ratio
    while a bound is missed (``tries`` layouts at most); the best that reads back and its
    :func:`rope_quality`."""
    best, best_q = None, -math.inf
    for _ in range(tries):
        try:
            lay = finish_layout(d, curve, "rope", spacing, length, rope_box(length), False)
        except (LayoutBroken, RecognitionError):
            break
        if not _reads_back(d, lay):
            break
        q = rope_quality(d, lay)
        if q > best_q:
            best, best_q = lay, q
        if q >= 1.0 or length >= max_length:
            break
        length = min(max_length, length / q * 1.01)
    return best, best_q


def rope_box(length: float) -> float:
    """The square a rope layout of ``length`` lies in: ``ROPE_BOX`` up to ``ROPE_MAX_LENGTH``,
    beyond that growing in proportion (a longer rope needs a larger table)."""
    return ROPE_BOX * max(1.0, length / ROPE_MAX_LENGTH)


def rope_quality(d: Diagram, lay: Layout) -> float:
    """min(clearance / ROPE_CLEARANCE, bend radius / ROPE_BEND_RADIUS): >= 1 is rope-like."""
    m = chain_metrics(np.c_[lay.points, crossing_heights(d, lay, BUMP)], lay.passage_s)
    return min(m["clearance"] / ROPE_CLEARANCE, m["bend_radius"] / ROPE_BEND_RADIUS)
