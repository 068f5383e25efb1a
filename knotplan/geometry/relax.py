"""Planarity-keeping force-directed relaxation (PrEd) of a string graph.

Forces, with edge lengths normalised to mean 1 every step: springs whose rest lengths may slide
through crossings (:func:`slide`), bending along the string, vertex-edge repulsion between
pieces that are not neighbours, a pull towards right-angled crossings, and optionally a turning
energy with a bend-radius hinge. Every vertex moves less than a third of its distance to any
edge it is not on, and edge ends less than a third of any vertex's distance to that edge, so no
vertex ever meets an edge and the plane drawing (rotation system, faces, outer face) is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knotplan.geometry.layout import StringGraph, incidence, seg_point_dist

__all__ = ["Weights", "normalise", "planar_step_limit", "relax", "scatter", "slide"]

BEND_W = 0.5  # relaxation weights (edge lengths normalised to 1): bending along the string,
REPULSE_W = 0.05  # vertex-edge repulsion,
REPULSE_R = 2.5  # its range,
CROSS_W = 0.5  # pull towards right-angled crossings,
STEP = 0.2  # step per unit force
QUIET = 0.01  # stop when no vertex moved more than this for 3 steps


@dataclass(frozen=True)
class Weights:
    """Relaxation weights (edge lengths normalised to mean 1)."""

    bend: float = BEND_W
    repulse: float = REPULSE_W
    radius: float = REPULSE_R
    cross: float = CROSS_W
    skip: int = 0  # no repulsion between a vertex and edges this close along the string
    quiet: float = QUIET  # stop when no vertex moved more than this for 3 steps
    slide: float = 0.0  # rate at which rope slides through crossings towards equal tension
    turn: float = 0.0  # bending energy t^2 / l per vertex (t turning angle: integral of k^2),
    hinge: float = 0.0  # extra energy on turning beyond ``radius_min`` (edge lengths 1),
    radius_min: float = 1.0  # least bend radius wanted, in mean edge lengths


def relax(
    g: StringGraph,
    pos: np.ndarray,
    iters: int,
    w: Weights = Weights(),
    rest: np.ndarray | None = None,
) -> np.ndarray:
    """Planarity-keeping force layout (PrEd) of the string graph; returns vertex positions.

    Forces (edge lengths normalised to mean 1 every step): springs (rest lengths ``rest``, which
    slide between segments if ``w.slide``), bending along the string (midpoint pull; turning
    energy and bend-radius hinge, :func:`_turn_force`), vertex-edge repulsion between pieces that
    are not neighbours, right-angled crossings. Every vertex moves less than a third of its
    distance to any edge it is not on, and edge ends less than a third of any vertex's distance
    to that edge (:func:`planar_step_limit`), so no vertex ever meets an edge and the embedding
    (rotation system, faces, outer face) is kept. Stops early when nothing moves.
    """
    poly, edges = g.poly, g.edges
    a, b = edges.T
    inc = incidence(edges, len(pos))
    quiet_pair = _near_pairs(poly, inc, w.skip)
    bending = _bend_terms(poly, w.bend)
    pos = normalise(pos, a, b)
    rest = np.ones(len(edges)) if rest is None else rest
    seg = np.cumsum(poly[:-1] < len(g.occ))
    quiet = 0
    for _ in range(iters):
        ev = pos[b] - pos[a]
        ln = np.maximum(np.hypot(ev[:, 0], ev[:, 1]), 1e-12)
        if w.slide:
            rest = slide(rest, ln, seg, w.slide, g.rest_min)
        f = _spring_bend_force(pos, a, b, ev, ln, rest, bending)
        push, de = _repulsion(pos, a, b, inc, quiet_pair, w)
        f += push
        f += w.cross * _cross_force(pos, g.occ, poly)
        if w.turn or w.hinge:
            f += _turn_force(pos, poly, w)
        lim = planar_step_limit(de, inc)
        fn = np.maximum(np.hypot(f[:, 0], f[:, 1]), 1e-300)
        step = np.minimum(np.minimum(STEP * fn, 0.98 * lim / 3.0), 0.2)
        pos = normalise(pos + f * (step / fn)[:, None], a, b)
        quiet = quiet + 1 if step.max() < w.quiet else 0
        if quiet >= 3:
            break
    return pos


def scatter(idx: np.ndarray, v: np.ndarray, nv: int) -> np.ndarray:
    """Rows of ``v`` (K,2) summed into rows ``idx`` of an (nv,2) array (bincount: unlike a
    matrix product, it starts no BLAS threads)."""
    return np.stack(
        [np.bincount(idx, v[:, 0], minlength=nv), np.bincount(idx, v[:, 1], minlength=nv)], 1
    )


def planar_step_limit(de: np.ndarray, inc: np.ndarray) -> np.ndarray:
    """Per vertex, the distance whose third bounds its step: the least distance to an edge it
    is not on, and to any vertex off an edge it is on (``de`` (V,E) vertex-edge distances,
    infinite where the vertex is on the edge; ``inc`` from :func:`~knotplan.geometry.layout.\
incidence`)."""
    lim_e = de.min(axis=0)
    return np.minimum(de.min(axis=1), np.where(inc, lim_e, np.inf).min(axis=1))


def _near_pairs(poly: np.ndarray, inc: np.ndarray, skip: int) -> np.ndarray:
    """(V,E) vertex-edge pairs without repulsion: each edge and its own ends, and with ``skip``
    every pair at most that many edges apart along the string."""
    if not skip:
        return inc
    nv, ne = inc.shape
    ar = np.arange(ne)
    sep = np.full((nv, ne), np.iinfo(np.int64).max)
    for i, v in enumerate(poly):
        sep[v] = np.minimum(sep[v], np.abs(ar - i))
        sep[v] = np.minimum(sep[v], np.abs(ar + 1 - i))
    return sep <= skip


def _bend_terms(poly: np.ndarray, bend: float) -> tuple[np.ndarray, ...]:
    """Bending: each interior point pulled to its neighbours' midpoint, the reaction split
    between the neighbours so that the forces sum to zero: ``(prev, mid, nxt, targets,
    weights)``, the targets and weights of the pulls on ``mid``, ``prev`` and ``nxt``."""
    prev, mid, nxt = poly[:-2], poly[1:-1], poly[2:]
    tgt = np.r_[mid, prev, nxt]
    wgt = np.r_[np.ones(len(mid)), np.full(2 * len(mid), -0.5)] * bend
    return prev, mid, nxt, tgt, wgt


def _spring_bend_force(
    pos: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    ev: np.ndarray,
    ln: np.ndarray,
    rest: np.ndarray,
    bending: tuple[np.ndarray, ...],
) -> np.ndarray:
    """Springs towards the rest lengths on the edges ``a``-``b`` (vectors ``ev``, lengths
    ``ln``) plus the midpoint bending pull (:func:`_bend_terms`)."""
    nv = len(pos)
    prev, mid, nxt, tgt, wgt = bending
    g_s = ((ln - rest) / ln)[:, None] * ev
    bend = 0.5 * (pos[prev] + pos[nxt]) - pos[mid]
    pull = scatter(tgt, wgt[:, None] * np.tile(bend, (3, 1)), nv)
    return scatter(a, g_s, nv) - scatter(b, g_s, nv) + pull


def _repulsion(
    pos: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    inc: np.ndarray,
    quiet_pair: np.ndarray,
    w: Weights,
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-edge repulsion within ``w.radius`` (times ``w.repulse``, none for
    ``quiet_pair``), the reaction shared by the edge's ends; and the (V,E) distances from
    vertices to edges, infinite where the vertex is on the edge."""
    nv = len(pos)
    de, t, vec = seg_point_dist(pos, pos[a], pos[b])
    de = np.where(inc, np.inf, de)
    dsafe = np.maximum(de, 1e-12)
    rw = np.where((de < w.radius) & ~quiet_pair, (w.radius / dsafe - 1.0) ** 2 / dsafe, 0.0)
    wv = rw[..., None] * vec  # (V,E,2): push on the vertex, away from the edge
    on_b = (t[..., None] * wv).sum(axis=0)
    on_a = wv.sum(axis=0) - on_b
    return w.repulse * (wv.sum(axis=1) - scatter(a, on_a, nv) - scatter(b, on_b, nv)), de


def slide(
    rest: np.ndarray, ln: np.ndarray, seg: np.ndarray, rate: float, floor: np.ndarray | None
) -> np.ndarray:
    """Rest lengths after rope slid a little from slack segments to taut ones (mean kept 1).

    A rope free to slide through its crossings has one tension; this moves towards that.
    """
    cnt = np.bincount(seg)
    tension = np.bincount(seg, ln / rest - 1.0) / np.maximum(cnt, 1)
    grow = np.clip(1.0 + rate * (tension - np.average(tension, weights=cnt)), 0.95, 1.05)
    rest = rest * grow[seg]
    if floor is not None:
        rest = np.maximum(rest, floor)
    return rest / rest.mean()


def _turn_force(pos: np.ndarray, poly: np.ndarray, w: Weights) -> np.ndarray:
    """Minus the gradient of sum(turn * t^2 / l + hinge * max(0, |t| - l / radius_min)^2) over
    the turning angles ``t`` of the string, ``l`` the mean length of the two edges at a vertex
    (discrete integral of curvature squared: favours long gentle bends); each vertex's share
    scaled by its shortest edge squared (a preconditioner: same equilibria, stable steps)."""
    p0, p1, p2 = pos[poly[:-2]], pos[poly[1:-1]], pos[poly[2:]]
    e1, e2 = p1 - p0, p2 - p1
    q1 = np.maximum(np.einsum("ij,ij->i", e1, e1), 1e-12)
    q2 = np.maximum(np.einsum("ij,ij->i", e2, e2), 1e-12)
    r1, r2 = np.sqrt(q1), np.sqrt(q2)
    t = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0], np.einsum("ij,ij->i", e1, e2))
    ell = 0.5 * (r1 + r2)
    over = np.maximum(0.0, np.abs(t) - ell / w.radius_min)
    g = 2 * w.turn * t / ell + 2 * w.hinge * np.sign(t) * over  # dE/dt
    h = -w.turn * (t / ell) ** 2 - 2 * w.hinge * over / w.radius_min  # dE/dl
    j1 = np.stack([-e1[:, 1], e1[:, 0]], 1) * (g / q1)[:, None]  # g times dt/dp0
    j2 = np.stack([-e2[:, 1], e2[:, 0]], 1) * (g / q2)[:, None]  # g times dt/dp2
    u1 = e1 * (0.5 * h / r1)[:, None]  # h times -dl/dp0
    u2 = e2 * (0.5 * h / r2)[:, None]  # h times dl/dp2
    nv = len(pos)
    f = (
        scatter(poly[:-2], u1 - j1, nv)
        + scatter(poly[1:-1], j1 + j2 - u1 + u2, nv)
        - scatter(poly[2:], j2 + u2, nv)
    )
    shortest = np.full(len(pos), np.inf)
    np.minimum.at(shortest, poly[:-1], q1[:1].tolist() + q2.tolist())
    np.minimum.at(shortest, poly[1:], q1.tolist() + q2[-1:].tolist())
    return f * np.minimum(shortest, 1.0)[:, None]


def _cross_force(pos: np.ndarray, occ: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Pull the four neighbours of each crossing towards a right-angled straight cross."""
    f = np.zeros_like(pos)
    if len(occ) == 0:
        return f
    i1, i2 = occ[:, 0], occ[:, 1]
    c = pos[poly[i1]]
    a1, b1, a2, b2 = (pos[poly[i]] for i in (i1 - 1, i1 + 1, i2 - 1, i2 + 1))
    u = b1 - a1
    w = b2 - a2
    u /= np.maximum(np.hypot(*u.T), 1e-300)[:, None]
    w /= np.maximum(np.hypot(*w.T), 1e-300)[:, None]
    sgn = np.where(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0] >= 0, 1.0, -1.0)[:, None]
    bis = u + sgn * np.c_[w[:, 1], -w[:, 0]]  # u and w turned back by 90 deg agree
    bis /= np.maximum(np.hypot(*bis.T), 1e-300)[:, None]
    w2 = sgn * np.c_[-bis[:, 1], bis[:, 0]]
    r = 0.25 * sum(np.hypot(*(p - c).T) for p in (a1, b1, a2, b2))[:, None]
    for idx, target in (
        (i1 - 1, c - r * bis),
        (i1 + 1, c + r * bis),
        (i2 - 1, c - r * w2),
        (i2 + 1, c + r * w2),
    ):
        np.add.at(f, poly[idx], target - pos[poly[idx]])
    return f


def normalise(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Centre and scale to mean edge length 1 (a similarity: the embedding is unchanged)."""
    ln = float(np.hypot(*(pos[b] - pos[a]).T).mean())
    return (pos - pos.mean(axis=0)) / ln
