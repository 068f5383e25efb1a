"""Realise a state as a rope-like 3D point chain (and a 2D layout for drawing).

Method (details and guaranteed numbers in ``docs/geometry.md``): the diagram's 4-valent graph
(crossings, the two endpoints, ``SUBDIV`` subdivision vertices per segment) is *thickened*: every
face gets a ring of private corner copies, inner faces a centre vertex, so the result is a
triangulated disk whose boundary is the ring of the outer face. Tutte's barycentric embedding with
that ring on a circle is planar (Floater's theorem) with the rotation given by ``eps`` and the
marked outer face unbounded. A relaxation (springs, strand repulsion, straightening at crossings)
then moves vertices only by steps that keep every triangle positively oriented, so planarity is
kept. The string polyline is smoothed (cubic B-spline), scaled to rope size, resampled, and the
over strand is raised by a smooth bump at every crossing. By default the relaxed drawing behind
that layout is then subdivided and faired at rope scale (rope sliding through crossings, a
curvature-squared energy and a bend-radius hinge, then a polish at the bounds' own scales) for
clearance and bend radius; ``embed_with_quality`` reports what was achieved. The
result is checked by :func:`knotplan.geometry.recognize.recognize`; a chain that does not read
back raises :class:`EmbedError`.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from knotplan.core.diagram import Diagram, dart_forward, dart_segment
from knotplan.errors import KnotplanError
from knotplan.geometry.recognize import RecognitionError, face_dart_at, find_passages, recognize

__all__ = [
    "EmbedError",
    "EmbedWarning",
    "Layout",
    "RopeQuality",
    "chain_metrics",
    "embed",
    "embed_with_quality",
    "layout_2d",
]

SUBDIV = 5  # subdivision vertices per segment in the combinatorial layout
BEND_W = 0.5  # relaxation weights (edge lengths normalised to 1): bending along the string,
REPULSE_W = 0.05  # vertex-edge repulsion,
REPULSE_R = 2.5  # its range,
CROSS_W = 0.5  # pull towards right-angled crossings,
STEP = 0.2  # step per unit force
QUIET = 0.01  # stop when no vertex moved more than this for 3 steps
SPLINE_PER = 12  # B-spline samples per control polygon edge
ROPE_LENGTH = 0.9  # m: target total length (the simulated rope is 0.944 m)
BOX = 0.5  # m: the chain lies within a BOX x BOX square
SPACING = 0.005  # m: point spacing of the output chain
BUMP = 0.012  # m: over strand height above the under strand at a crossing
RADIUS = 0.006  # m: rope radius: the under strand's centre height (rope resting on the table)
ROPE_CLEARANCE = 0.012  # m: rope bound: two rope radii centre to centre (``rope=True`` checks)
ROPE_BEND_RADIUS = 0.015  # m: rope bound on the least bend radius (``rope=True`` checks)
ROPE_MAX_LENGTH = 1.0  # m: a rope layout may grow to this length ...
ROPE_BOX = 0.6  # m: ... and this square
SAME_STRAND_ARC = 0.065  # m: points closer than this along the rope are the same strand (pi*20mm)
CROSS_ZONE = 0.03  # m: arc length either side of a crossing excluded from the clearance check


class EmbedError(KnotplanError):
    """No chain meeting the stated clearance/curvature could be built for this state."""


@dataclass(frozen=True)
class Layout:
    """A smooth 2D curve realising a state, with what a drawing needs.

    ``points`` (M,2) from I to T; ``passage_index[q]`` the index into ``points`` nearest passage
    ``q``; ``passage_xy`` the exact crossing points; ``face_points[i]`` a point inside face
    ``d.faces[i]`` (None for the outer face, drawn beside the curve); units are metres.
    """

    points: np.ndarray
    passage_s: np.ndarray
    passage_xy: np.ndarray
    arc: np.ndarray
    face_points: tuple[tuple[float, float] | None, ...]
    kind: str = ""  # which candidate produced it (see :func:`layout_2d`)


# -- the thickened triangulation ------------------------------------------------------------------
@dataclass
class _Mesh:
    pos: np.ndarray  # (V,2)
    tris: np.ndarray  # (T,3) counter-clockwise
    edges: np.ndarray  # (E,2)
    fixed: np.ndarray  # bool (V,)
    string: list[int]  # string vertices from I to T
    is_cross: np.ndarray  # bool (len(string),): the polyline vertex is a crossing
    centres: dict[int, int]  # raw face index -> centre vertex (inner faces)


def _mesh(d: Diagram, k: int | list[int]) -> _Mesh:
    """Thickened triangulation of the diagram (``k`` subdivision vertices per segment, or one
    count per segment); positions from Tutte's embedding."""
    n, nseg = d.n, d.nsegments
    ks = [k] * nseg if isinstance(k, int) else list(k)
    nv = n + 2
    paths: list[list[int]] = []
    for s in range(1, nseg + 1):
        a = n if s == 1 else d.word[s - 2]
        b = n + 1 if s == nseg else d.word[s - 1]
        paths.append([a, *range(nv, nv + ks[s - 1]), b])
        nv += ks[s - 1]
    string = [v for i, p in enumerate(paths) for v in (p if i == 0 else p[1:])]
    is_cross = np.array([v < n for v in string])
    edges = {tuple(sorted(e)) for p in paths for e in zip(p[:-1], p[1:], strict=True)}
    tris: list[tuple[int, int, int]] = []
    fixed: list[int] = []
    centres: dict[int, int] = {}
    outer_i = d.face_index[d.outer] if d.outer is not None else -1
    ring_out: list[int] = []
    for fi, walk in enumerate(d.faces_raw):
        corners: list[int] = []
        for dd in walk:
            p = paths[dart_segment(dd) - 1]
            corners.extend((p if dart_forward(dd) else p[::-1])[:-1])
        m = len(corners)
        copies = list(range(nv, nv + m))
        nv += m
        centre = -1
        if fi != outer_i:
            centre = nv
            centres[fi] = centre
            nv += 1
        else:
            ring_out = copies
        for i in range(m):
            v0, v1, c0, c1 = corners[i], corners[(i + 1) % m], copies[i], copies[(i + 1) % m]
            tris += [(v0, v1, c0), (c0, v1, c1)]
            edges |= {tuple(sorted(e)) for e in ((v0, c0), (c0, v1), (c0, c1))}
            if centre >= 0:
                tris.append((c0, c1, centre))
                edges.add((c0, centre))
    fixed = np.zeros(nv, dtype=bool)
    fixed[ring_out] = True
    pos = np.zeros((nv, 2))
    ang = -2 * np.pi * np.arange(len(ring_out)) / len(ring_out)
    pos[ring_out] = np.c_[np.cos(ang), np.sin(ang)]
    mesh = _Mesh(pos, np.array(tris), np.array(sorted(edges)), fixed, string, is_cross, centres)
    mesh.pos = _tutte(mesh)
    return mesh


def _tutte(mesh: _Mesh) -> np.ndarray:
    """Barycentric (uniform weight) positions of the free vertices, boundary fixed."""
    nv = len(mesh.pos)
    L = np.zeros((nv, nv))
    a, b = mesh.edges.T
    np.add.at(L, (a, b), -1.0)
    np.add.at(L, (b, a), -1.0)
    L[np.arange(nv), np.arange(nv)] = -L.sum(axis=1)
    free = ~mesh.fixed
    fix = mesh.pos[mesh.fixed]
    rhs = -(L[np.ix_(free, mesh.fixed)][:, :, None] * fix[None]).sum(axis=1)
    pos = mesh.pos.copy()
    pos[free] = _solve_dd(L[np.ix_(free, free)], rhs)
    return pos


def _solve_dd(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve ``A X = B`` for a diagonally dominant ``A`` (no pivoting needed).

    Plain vectorised Gaussian elimination: for the ~150-unknown Tutte systems it takes a few ms
    and, unlike ``np.linalg.solve``, starts no BLAS threads (which cost 100+ ms on a busy machine).
    """
    A = A.astype(float, copy=True)
    B = B.astype(float, copy=True)
    n = len(A)
    for k in range(n - 1):
        m = A[k + 1 :, k] / A[k, k]
        A[k + 1 :, k:] -= m[:, None] * A[k, k:][None, :]
        B[k + 1 :] -= m[:, None] * B[k][None, :]
    X = np.zeros_like(B)
    for k in range(n - 1, -1, -1):
        X[k] = (B[k] - (A[k, k + 1 :, None] * X[k + 1 :]).sum(axis=0)) / A[k, k]
    return X


def _seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances (V,E) from points to segments, the parameters and the vectors from them."""
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    den = np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-300)
    t = np.clip(np.einsum("vej,ej->ve", ap, ab) / den, 0.0, 1.0)
    vec = ap - t[..., None] * ab[None]
    return np.hypot(vec[..., 0], vec[..., 1]), t, vec


@dataclass
class _Graph:
    """The string as a plane graph: polyline of vertex ids (a crossing appears twice)."""

    poly: np.ndarray  # (L,) vertex ids from I to T
    edges: np.ndarray  # (E,2)
    pos: np.ndarray  # (V,2)
    occ: np.ndarray  # (n,2) polyline indices of each crossing's two passages, by crossing
    rest_min: np.ndarray | None = None  # (E,) least rest length of each edge when sliding


def _graph(poly: np.ndarray, pos: np.ndarray, n: int) -> _Graph:
    """The string graph of polyline ``poly`` (crossings are vertices 0..n-1, each twice)."""
    occ = np.zeros((n, 2), dtype=np.int64)
    seen = np.zeros(n, dtype=np.int64)
    for i, v in enumerate(poly):
        if v < n:
            occ[v, seen[v]] = i
            seen[v] += 1
    return _Graph(poly, np.c_[poly[:-1], poly[1:]], pos, occ)


def _string_graph(mesh: _Mesh, n: int) -> _Graph:
    """Compact ids for the string vertices of the mesh (crossings are vertices 0..n-1)."""
    ids: dict[int, int] = {c: c for c in range(n)}
    for v in mesh.string:
        ids.setdefault(v, len(ids))
    poly = np.array([ids[v] for v in mesh.string])
    pos = np.zeros((len(ids), 2))
    for v, i in ids.items():
        pos[i] = mesh.pos[v]
    return _graph(poly, pos, n)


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


def _relax(
    g: _Graph, pos: np.ndarray, iters: int, w: Weights = Weights(), rest: np.ndarray | None = None
) -> np.ndarray:
    """Planarity-keeping force layout (PrEd) of the string graph; returns vertex positions.

    Forces (edge lengths normalised to mean 1 every step): springs (rest lengths ``rest``, which
    slide between segments if ``w.slide``), bending along the string (midpoint pull; turning
    energy and bend-radius hinge, :func:`_turn_force`), vertex-edge repulsion between pieces that
    are not neighbours, right-angled crossings. Every vertex moves less than a third of its
    distance to any edge it is not on, and edge ends less than a third of any vertex's distance
    to that edge, so no vertex ever meets an edge and the embedding (rotation system, faces,
    outer face) is kept. Stops early when nothing moves.
    """
    poly, edges = g.poly, g.edges
    nv, ne = len(pos), len(edges)
    a, b = edges.T
    ar = np.arange(ne)
    inc = np.zeros((nv, ne), dtype=bool)
    inc[a, ar] = inc[b, ar] = True
    quiet_pair = inc
    if w.skip:
        sep = np.full((nv, ne), np.iinfo(np.int64).max)
        for i, v in enumerate(poly):
            sep[v] = np.minimum(sep[v], np.abs(ar - i))
            sep[v] = np.minimum(sep[v], np.abs(ar + 1 - i))
        quiet_pair = sep <= w.skip
    # Bending: each interior point pulled to its neighbours' midpoint, the reaction split
    # between the neighbours so that the forces sum to zero.
    prev, mid, nxt = poly[:-2], poly[1:-1], poly[2:]
    tgt = np.r_[mid, prev, nxt]
    wgt = np.r_[np.ones(len(mid)), np.full(2 * len(mid), -0.5)] * w.bend

    def scatter(idx: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Sum rows of ``v`` into vertex rows ``idx`` (bincount: no BLAS threads)."""
        return np.stack(
            [np.bincount(idx, v[:, 0], minlength=nv), np.bincount(idx, v[:, 1], minlength=nv)], 1
        )

    pos = _normalise(pos, a, b)
    rest = np.ones(ne) if rest is None else rest
    seg = np.cumsum(poly[:-1] < len(g.occ))
    quiet = 0
    for _ in range(iters):
        ev = pos[b] - pos[a]
        ln = np.maximum(np.hypot(ev[:, 0], ev[:, 1]), 1e-12)
        if w.slide:
            rest = _slide(rest, ln, seg, w.slide, g.rest_min)
        g_s = ((ln - rest) / ln)[:, None] * ev
        bend = 0.5 * (pos[prev] + pos[nxt]) - pos[mid]
        f = scatter(a, g_s) - scatter(b, g_s) + scatter(tgt, wgt[:, None] * np.tile(bend, (3, 1)))
        de, t, vec = _seg_point_dist(pos, pos[a], pos[b])
        de = np.where(inc, np.inf, de)
        dsafe = np.maximum(de, 1e-12)
        rw = np.where((de < w.radius) & ~quiet_pair, (w.radius / dsafe - 1.0) ** 2 / dsafe, 0.0)
        wv = rw[..., None] * vec  # (V,E,2): push on the vertex, away from the edge
        on_b = (t[..., None] * wv).sum(axis=0)
        f += w.repulse * (wv.sum(axis=1) - scatter(a, wv.sum(axis=0) - on_b) - scatter(b, on_b))
        f += w.cross * _cross_force(pos, g.occ, poly)
        if w.turn or w.hinge:
            f += _turn_force(pos, poly, w, scatter)
        lim_e = de.min(axis=0)
        lim = np.minimum(de.min(axis=1), np.where(inc, lim_e, np.inf).min(axis=1))
        fn = np.maximum(np.hypot(f[:, 0], f[:, 1]), 1e-300)
        step = np.minimum(np.minimum(STEP * fn, 0.98 * lim / 3.0), 0.2)
        pos = _normalise(pos + f * (step / fn)[:, None], a, b)
        quiet = quiet + 1 if step.max() < w.quiet else 0
        if quiet >= 3:
            break
    return pos


def _slide(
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


def _turn_force(pos: np.ndarray, poly: np.ndarray, w: Weights, scatter) -> np.ndarray:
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
    f = (
        scatter(poly[:-2], u1 - j1)
        + scatter(poly[1:-1], j1 + j2 - u1 + u2)
        - scatter(poly[2:], j2 + u2)
    )
    shortest = np.full(len(pos), np.inf)
    np.minimum.at(shortest, poly[:-1], q1[:1].tolist() + q2.tolist())
    np.minimum.at(shortest, poly[1:], q1.tolist() + q2[-1:].tolist())
    return f * np.minimum(shortest, 1.0)[:, None]


def _normalise(pos: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Centre and scale to mean edge length 1 (a similarity: the embedding is unchanged)."""
    ln = float(np.hypot(*(pos[b] - pos[a]).T).mean())
    return (pos - pos.mean(axis=0)) / ln


# -- crossing surgery: a right-angled X inside a small disk round every crossing ---------------
def _crossing_x(g: _Graph, pos: np.ndarray, per: int = 6) -> np.ndarray:
    """The string polyline with each crossing replaced by a transversal right-angled X.

    Inside a disk of radius ``r`` (under half the distance from the crossing to any edge not at
    it, and under the incident edges' lengths) the four incident edges are replaced: from where
    each meets the circle a polar curve (radius ``r`` to ``r/2``, angle interpolated, cyclic order
    kept, so the four curves are disjoint) runs to one end of two perpendicular diameters of the
    ``r/2`` disk. The diameters cross once, at right angles, in the interior of a segment of
    each; nothing else enters the disk. So the polyline has exactly the state's crossings, with
    the same rotation system, and no vertex on the other strand.
    """
    poly, edges = g.poly, g.edges
    a, b = edges.T
    n = len(g.occ)
    xy = pos[poly]
    if n == 0:
        return xy
    inc = np.zeros((len(pos), len(edges)), dtype=bool)
    inc[a, np.arange(len(edges))] = inc[b, np.arange(len(edges))] = True
    de, _, _ = _seg_point_dist(pos[:n], pos[a], pos[b])
    de = np.where(inc[:n], np.inf, de)
    pieces: dict[int, np.ndarray] = {}  # polyline index of a passage -> replacement points
    skip = np.zeros(len(poly), dtype=bool)
    for c in range(n):
        i1, i2 = g.occ[c]
        p = pos[c]
        nbrs = [poly[i1 - 1], poly[i1 + 1], poly[i2 - 1], poly[i2 + 1]]  # in1, out1, in2, out2
        lens = [float(np.hypot(*(pos[v] - p))) for v in nbrs]
        r = min(0.45 * float(de[c].min()), 0.6 * min(lens))
        alpha = np.array([math.atan2(*(pos[v] - p)[::-1]) for v in nbrs])
        order = [int(k) for k in np.argsort(alpha)]  # ccw order of the four rays
        rank = {k: order.index(k) for k in range(4)}
        if (rank[0] - rank[1]) % 4 != 2:
            raise _LayoutBroken("the drawing does not cross at a crossing")
        # Inner ends: ranks rotated by theta + j*pi/2 (j = ccw rank), theta the best fit.
        j = np.array([rank[k] for k in range(4)])
        theta = math.atan2(np.sin(alpha - j * np.pi / 2).sum(), np.cos(alpha - j * np.pi / 2).sum())
        a0 = alpha[order[0]]
        lift_a = a0 + np.mod(alpha - a0, 2 * np.pi)  # increasing along ccw rank
        b0 = theta + np.round((a0 - theta) / (2 * np.pi)) * 2 * np.pi
        lift_b = b0 + j * np.pi / 2
        tt = np.linspace(0.0, 1.0, per)
        ends = []
        for k in range(4):
            rho = r * (1 - 0.5 * tt)
            phi = lift_a[k] + tt * (lift_b[k] - lift_a[k])
            ends.append(p + np.c_[rho * np.cos(phi), rho * np.sin(phi)])  # outer -> inner
        # Diameter points: not the centre itself (the crossing is inside a segment).
        u = np.array([-0.5, -0.3, -0.1, 0.1, 0.3, 0.5]) * r
        for (k_in, k_out), i in (((0, 1), i1), ((2, 3), i2)):
            d = (ends[k_out][-1] - ends[k_in][-1]) / r
            diam = p + u[:, None] * d[None, :]
            pieces[i] = np.vstack([ends[k_in], diam[1:-1], ends[k_out][::-1]])
        skip[[i1, i2]] = True
    out = []
    for i in range(len(poly)):
        out.append(pieces[i] if skip[i] else xy[i : i + 1])
    return np.vstack(out)


class _LayoutBroken(Exception):
    """Internal: a candidate layout is unusable (numerically degenerate); try the next one."""


# -- smoothing and scaling ------------------------------------------------------------------------
def _bspline(poly: np.ndarray, per: int) -> np.ndarray:
    """Uniform cubic B-spline with the polyline as control polygon, through both end points.

    Reflected ghost points (``2 P0 - P1``) make it start at ``P0`` with zero curvature (a tripled
    end point would put a curvature spike there).
    """
    ctrl = np.vstack([2 * poly[:1] - poly[1:2], poly, 2 * poly[-1:] - poly[-2:-1]])
    u = np.linspace(0, 1, per, endpoint=False)
    basis = (
        np.stack(
            [(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3], axis=1
        )
        / 6.0
    )
    segs = [basis @ ctrl[i : i + 4] for i in range(len(ctrl) - 3)]
    return np.vstack([*segs, poly[-1:]])


def _resample(curve: np.ndarray, spacing: float) -> np.ndarray:
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(curve, axis=0).T))]
    m = max(2, int(math.ceil(arc[-1] / spacing)) + 1)
    s = np.linspace(0.0, arc[-1], m)
    return np.c_[np.interp(s, arc, curve[:, 0]), np.interp(s, arc, curve[:, 1])]


def _fit(curve: np.ndarray, length: float, box: float):
    """Scale to ``length`` (or smaller to fit the ``box`` square), centre; also the map used."""
    arc = float(np.hypot(*np.diff(curve, axis=0).T).sum())
    ext = float(np.ptp(curve, axis=0).max())
    scale = min(length / arc, 0.96 * box / ext)
    shift = -0.5 * scale * (curve.min(axis=0) + curve.max(axis=0))
    return curve * scale + shift, lambda p: np.asarray(p) * scale + shift


def _straight_curve(length: float, box: float) -> np.ndarray:
    """The crossing-free state: a gentle S within the box (a straight rope would not fit)."""
    t = np.linspace(-1, 1, 400)
    curve = np.c_[t, 0.35 * np.sin(np.pi * t)]
    return _fit(curve, length, box)[0]


def layout_2d(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    rope: bool = True,
    max_length: float | None = None,
) -> Layout:
    """A smooth planar curve realising ``d``'s shadow (a sphere state gets face 0 as outer).

    ``rope`` (default): the plain layout's drawing faired at rope scale (:func:`_rope_layout`),
    grown up to ``max_length`` (default ``max(ROPE_MAX_LENGTH, length)``) to meet the rope bounds.
    Plain: candidates, best first, the first that reads back as ``d``'s shadow wins: the relaxed
    layout smoothed by a B-spline; the same with right-angled crossings built in; the relaxed
    polyline with built-in crossings; Tutte's polyline with built-in crossings. The last two are
    correct by construction (see :func:`_crossing_x`).
    """
    outer = d.outer if d.outer is not None else min(d.faces_raw[0])
    top = _max_length(length, max_length) if rope else ROPE_MAX_LENGTH
    return _layout_cached(d.word, d.eps, outer, spacing, length, rope, top)


def _max_length(length: float, max_length: float | None) -> float:
    """How long a rope layout may grow: ``max_length``, by default ``max(ROPE_MAX_LENGTH,
    length)``; :class:`EmbedError` if it is not a finite number of at least ``length``."""
    if max_length is None:
        return max(ROPE_MAX_LENGTH, length)
    if not (math.isfinite(max_length) and max_length >= length):
        raise EmbedError(f"max length {max_length} m must be a number of at least {length} m")
    return float(max_length)


@lru_cache(maxsize=8192)
def _layout_cached(
    word,
    eps,
    outer,
    spacing: float,
    length: float,
    rope: bool = False,
    max_length: float = ROPE_MAX_LENGTH,
) -> Layout:
    if not rope:
        return _plain_cached(word, eps, outer, spacing, length)[0]
    lay, g, pos = _plain_cached(word, eps, outer, spacing, length)
    over = tuple(q == d_first for q, d_first in _first_passages(word))
    d = Diagram(word, over, eps, outer)
    return _rope_layout(d, lay, g, pos, spacing, length, max_length)


@lru_cache(maxsize=8192)
def _plain_cached(
    word, eps, outer, spacing: float, length: float
) -> tuple[Layout, _Graph | None, np.ndarray | None]:
    """The plain layout, with the string graph and the positions it was drawn from."""
    over = tuple(q == d_first for q, d_first in _first_passages(word))
    d = Diagram(word, over, eps, outer)
    if d.n == 0:
        pts = _resample(_straight_curve(length, BOX), spacing)
        pas = find_passages(pts)
        return Layout(pts, pas.s, np.zeros((0, 2)), pas.arc, (None,), "straight"), None, None
    g = _string_graph(_mesh(d, SUBDIV), d.n)
    why = ""
    pos = g.pos
    for steps in RELAX_STAGES:
        pos = _relax(g, pos, steps)
        for name in CANDIDATES:
            try:
                lay = _candidate(d, g, pos, name, spacing, length)
                if recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d:
                    return lay, g, pos
                why = f"{name}: curve reads back as a different shadow"
            except (RecognitionError, _LayoutBroken) as exc:
                why = f"{name}: {exc}"
    try:  # last resort: Tutte's drawing itself (exact, but often with tiny features)
        lay = _candidate(d, g, g.pos, "tutte-x", spacing, length)
        if recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d:
            return lay, g, g.pos
    except (RecognitionError, _LayoutBroken) as exc:
        why = f"tutte-x: {exc}"
    raise EmbedError(f"no layout found for this state ({why})")


CANDIDATES = ("smooth", "smooth-x", "relaxed-x")
RELAX_STAGES = (100, 200, 400)  # relaxation steps before each round of candidates


def _candidate(
    d: Diagram, g: _Graph, pos: np.ndarray, name: str, spacing: float, length: float
) -> Layout:
    """One candidate layout (see :func:`layout_2d`), scaled to ``length`` within ``BOX``."""
    if name == "smooth":
        curve = _bspline(pos[g.poly], SPLINE_PER)
    elif name == "smooth-x":
        curve = _bspline(_crossing_x(g, pos, 4), SPLINE_PER // 2)
    else:
        curve = _crossing_x(g, pos)
    exact = name.endswith("-x") and not name.startswith("smooth")
    return _finish(d, curve, name, spacing, length, BOX, exact)


def _finish(
    d: Diagram, curve: np.ndarray, name: str, spacing: float, length: float, box: float, exact: bool
) -> Layout:
    """Scale ``curve`` to ``length`` within ``box``, resample, locate the passages."""
    curve, _ = _fit(curve, length, box)
    pts = _densify(curve, spacing) if exact else _resample(curve, spacing)
    pas = find_passages(pts)
    if len(pas.s) != 2 * d.n:
        raise _LayoutBroken(f"layout has {len(pas.s) // 2} crossings, the state {d.n}")
    pts = _refine_near(pts, pas.arc, pas.s, _bump_widths(pas.s))
    pas = find_passages(pts)  # the same polyline, more points: the same passages
    return Layout(pts, pas.s, _passage_xy(pas), pas.arc, (None,) * len(d.faces), name)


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
ROPE_GROW_STEP = 1.15  # ... and is faired anew at lengths this ratio apart (:func:`_rope_grow`)
ROPE_ALLOT_POWER = 2.0  # spare length per segment ~ (plain length - least share) ** this


def _fine_graph(d: Diagram, g0: _Graph, pos0: np.ndarray, pitch: float, length: float) -> _Graph:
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
    g = _graph(np.array(ids), pos, n)
    need = np.array([_segment_need(d, j) for j in range(len(counts))])
    unit = length / counts.sum()  # metres per mean edge length
    g.rest_min = np.repeat(need / counts / unit, counts)
    return g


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


def _rope_polylines(d: Diagram, g0: _Graph, pos0: np.ndarray, length: float):
    """The drawing ``pos0`` of ``g0`` faired at rope scale, then polished at the bounds' own
    scales (``ROPE_STAGES``): yields the string polyline after each stage, and last the polished
    one after the constraint repair (:func:`_repair`)."""
    g = _fine_graph(d, g0, pos0, ROPE_PITCH, length)
    pos, rest = g.pos, None
    for steps, w in ROPE_STAGES:
        pos = _relax(g, pos, steps, w, rest)
        rest = _edge_lengths(g, pos)
        yield pos[g.poly]
    yield _repair(g, pos, length)[g.poly]


ROPE_REPAIR_ITERS = 200  # most constraint-repair iterations after the fairing
ROPE_REPAIR_MARGIN = (1.08, 1.1)  # repair targets: clearance and bend radius bounds times these
ROPE_REPAIR_ZONE = 0.025  # m: pairs this close (arc) to a crossing are not pushed apart
ROPE_REPAIR_SAME = 0.055  # m: pairs this close along the rope are not pushed apart
ROPE_REPAIR_SLIDE = 0.2  # rate of the rope sliding through crossings during the repair
ROPE_REPAIR_STALL = 20  # stop after this many iterations without less total violation


def _repair(
    g: _Graph, pos: np.ndarray, length: float, iters: int = ROPE_REPAIR_ITERS
) -> np.ndarray:
    """Constraint projection (position-based dynamics, Jacobi) after the fairing, towards the
    rope bounds at ``length``: vertex-edge pairs of different strands closer than the clearance
    target away from crossings are pushed apart, vertices whose circumradius (with their two
    neighbours) is under the bend target straightened, edges held at rest lengths that slide
    through crossings (:func:`_slide`); crossings pinned. Every step is capped like
    :func:`_relax`'s (a third of the distance to the nearest edge), so the plane drawing cannot
    change. Stops when both targets hold or the total violation stalls. Returns the positions."""
    poly, edges = g.poly, g.edges
    n = len(g.occ)
    nv, ne = len(pos), len(edges)
    a, b = edges.T
    ar = np.arange(ne)
    inc = np.zeros((nv, ne), dtype=bool)
    inc[a, ar] = inc[b, ar] = True
    pos = _normalise(pos, a, b)
    rest = np.hypot(*(pos[b] - pos[a]).T)
    arc = np.r_[0.0, np.cumsum(rest)]
    arc_v = np.zeros(nv)
    arc_v[poly] = arc
    cs = arc[g.occ.ravel()]
    mid = 0.5 * (arc[:-1] + arc[1:])
    inv = np.ones(nv)
    inv[:n] = 0.0  # crossings stay put (pinned: measured better than free)
    w0, w1, w2 = inv[poly[:-2]], inv[poly[1:-1]], inv[poly[2:]]
    seg = np.cumsum(poly[:-1] < n)
    rest = rest / rest.mean()

    def scatter(idx, v):
        return np.stack(
            [np.bincount(idx, v[:, 0], minlength=nv), np.bincount(idx, v[:, 1], minlength=nv)], 1
        )

    def unit_of(p):
        ext = float(np.ptp(p, axis=0).max())
        return min(length / arc[-1], 0.96 * _rope_box(length) / max(ext, 1e-12))

    unit = unit_of(pos)
    zone = ROPE_REPAIR_ZONE / unit
    away_v = np.abs(arc_v[:, None] - cs[None]).min(axis=1, initial=np.inf) > zone
    away_v[:n] = False
    away_e = np.abs(mid[:, None] - cs[None]).min(axis=1, initial=np.inf) > zone
    pair = away_v[:, None] & away_e[None] & ~inc
    pair &= np.abs(arc_v[:, None] - mid[None]) > ROPE_REPAIR_SAME / unit
    best, stall = -1e300, 0
    for _ in range(iters):
        unit = unit_of(pos)
        ct = ROPE_CLEARANCE * ROPE_REPAIR_MARGIN[0] / unit
        rt = ROPE_BEND_RADIUS * ROPE_REPAIR_MARGIN[1] / unit
        de, t, vec = _seg_point_dist(pos, pos[a], pos[b])
        de = np.where(inc, np.inf, de)
        # clearance: vertex v and the edge's nearest point q each move half the deficit
        deficit = np.where(pair & (de < ct), ct - de, 0.0)
        push = (0.5 * deficit / np.maximum(de, 1e-12))[..., None] * vec
        disp = push.sum(axis=1)
        disp -= scatter(a, ((1 - t)[..., None] * push).sum(axis=0))
        disp -= scatter(b, (t[..., None] * push).sum(axis=0))
        # bend: the sagitta h of p1 over the chord p0-p2 reduced to that of radius rt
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
        disp += scatter(poly[1:-1], (w1 * lam)[:, None] * nrm)
        disp -= scatter(poly[:-2], (0.5 * w0 * lam)[:, None] * nrm)
        disp -= scatter(poly[2:], (0.5 * w2 * lam)[:, None] * nrm)
        # edge lengths, the rope sliding through crossings towards equal tension
        ev = pos[b] - pos[a]
        ln = np.maximum(np.hypot(*ev.T), 1e-12)
        rest = _slide(rest, ln, seg, ROPE_REPAIR_SLIDE, g.rest_min)
        wa, wb = inv[a], inv[b]
        corr = ((ln - rest) / ln / np.maximum(wa + wb, 1e-12))[:, None] * ev
        disp += scatter(a, wa[:, None] * corr) - scatter(b, wb[:, None] * corr)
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
        lim_e = de.min(axis=0)
        lim = np.minimum(de.min(axis=1), np.where(inc, lim_e, np.inf).min(axis=1))
        dn = np.maximum(np.hypot(*disp.T), 1e-300)
        step = np.minimum(np.minimum(dn, 0.98 * lim / 3.0), 0.1)
        pos = pos + disp * (step / dn)[:, None]
    return pos


def _edge_lengths(g: _Graph, pos: np.ndarray) -> np.ndarray:
    """Edge lengths normalised to mean 1 (the rest lengths a later fairing stage starts from)."""
    ln = np.hypot(*(pos[g.edges[:, 1]] - pos[g.edges[:, 0]]).T)
    return ln / ln.mean()


def _reads_back(d: Diagram, lay: Layout) -> bool:
    try:
        return recognize(np.c_[lay.points, crossing_heights(d, lay, BUMP)]) == d
    except RecognitionError:
        return False


def _rope_layout(
    d: Diagram,
    base: Layout,
    g0: _Graph | None,
    pos0: np.ndarray | None,
    spacing: float,
    length: float,
    max_length: float = ROPE_MAX_LENGTH,
) -> Layout:
    """The first rope candidate that reads back and meets ``ROPE_CLEARANCE``/``ROPE_BEND_RADIUS``
    (grown once up to ``ROPE_MAX_LENGTH`` within ``ROPE_BOX`` if that is what it takes); else,
    if ``max_length`` allows more, the shortest layout that meets both found by
    :func:`_rope_grow`; else the best one that reads back; if none does, the best of the
    B-splines of every faired polyline with closer control points (``ROPE_SPLINE_FALLBACK``);
    ``base`` (whose corners can bend at a fraction of a millimetre) only if none of those
    reads back either."""
    if g0 is None or pos0 is None:
        return base
    best, best_q = None, -math.inf
    polys: list[np.ndarray] = []  # the faired polylines, for the spline fallback below
    fits: list[tuple[float, np.ndarray]] = []  # (length the candidate needs, its curve)
    top = min(ROPE_MAX_LENGTH, max_length)
    for cand, curve, lay, q in _rope_candidates(d, g0, pos0, spacing, length, top):
        polys.append(cand)
        if q >= 1.0:
            return lay
        if lay is not None:
            fits.append((float(lay.arc[-1]) / q, curve))
        if q > best_q:
            best, best_q = lay, q
    if max_length > top:
        lay, q = _rope_grow(d, g0, pos0, spacing, max_length, fits)
        if lay is not None and (q >= 1.0 or q > best_q):
            return lay
    for step in ROPE_SPLINE_FALLBACK if best is None else ():
        for poly in polys or [pos0[g0.poly]]:
            lay, q = _rope_fit(d, _bspline(_resample(poly, step), 4), spacing, length)
            if lay is not None and q > best_q:
                best, best_q = lay, q
        if best is not None:
            break
    return base if best is None else best


def _rope_candidates(
    d: Diagram,
    g0: _Graph,
    pos0: np.ndarray,
    spacing: float,
    length: float,
    max_length: float,
    tries: int = 2,
):
    """Each candidate polyline of the drawing faired at ``length`` (:func:`_rope_polylines`),
    its B-spline curve, and that curve's rope fit (:func:`_rope_fit`): ``(poly, curve, lay, q)``."""
    for poly in _rope_polylines(d, g0, pos0, length):
        curve = _bspline(_resample(poly, ROPE_SPLINE_STEP), 4)
        yield (poly, curve, *_rope_fit(d, curve, spacing, length, max_length, tries))


def _rope_grow(
    d: Diagram,
    g0: _Graph,
    pos0: np.ndarray,
    spacing: float,
    max_length: float,
    fits: list[tuple[float, np.ndarray]],
) -> tuple[Layout | None, float]:
    """The shortest rope layout up to ``max_length`` meeting both bounds (or the best one): the
    candidate curves ``fits`` (each with the length it needs, ``length / quality``, as both
    bounds scale with the layout) grown to that length and on (:func:`_rope_fit`), shortest need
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
                for _, curve, lay, q in _rope_candidates(d, g0, pos0, spacing, level, level, 1)
                if lay is not None
            ]
        shorter = False
        for want, curve in sorted(fits, key=lambda x: x[0]):
            start = min(max_length, want * ROPE_GROW_MARGIN)
            if start >= met:
                break
            lay, q = _rope_fit(d, curve, spacing, start, max_length, 5)
            if lay is None:
                continue
            if q >= 1.0 and lay.arc[-1] < met:
                best, best_q, met, shorter = lay, q, float(lay.arc[-1]), True
            elif math.isinf(met) and q > best_q:
                best, best_q = lay, q
        if level is not None and shorter:
            break
    return best, best_q


def _rope_fit(
    d: Diagram,
    curve: np.ndarray,
    spacing: float,
    length: float,
    max_length: float = ROPE_MAX_LENGTH,
    tries: int = 2,
) -> tuple[Layout | None, float]:
    """``curve`` as a rope layout of ``length``, grown towards ``max_length`` by the missing ratio
    while a bound is missed (``tries`` layouts at most); the best that reads back and its
    :func:`_quality`."""
    best, best_q = None, -math.inf
    for _ in range(tries):
        try:
            lay = _finish(d, curve, "rope", spacing, length, _rope_box(length), False)
        except (_LayoutBroken, RecognitionError):
            break
        if not _reads_back(d, lay):
            break
        q = _quality(d, lay)
        if q > best_q:
            best, best_q = lay, q
        if q >= 1.0 or length >= max_length:
            break
        length = min(max_length, length / q * 1.01)
    return best, best_q


def _rope_box(length: float) -> float:
    """The square a rope layout of ``length`` lies in: ``ROPE_BOX`` up to ``ROPE_MAX_LENGTH``,
    beyond that growing in proportion (a longer rope needs a larger table)."""
    return ROPE_BOX * max(1.0, length / ROPE_MAX_LENGTH)


def _quality(d: Diagram, lay: Layout) -> float:
    """min(clearance / ROPE_CLEARANCE, bend radius / ROPE_BEND_RADIUS): >= 1 is rope-like."""
    m = chain_metrics(np.c_[lay.points, crossing_heights(d, lay, BUMP)], lay.passage_s)
    return min(m["clearance"] / ROPE_CLEARANCE, m["bend_radius"] / ROPE_BEND_RADIUS)


def _densify(curve: np.ndarray, spacing: float) -> np.ndarray:
    """Keep every vertex (the shape is exact) and split edges longer than ``spacing``."""
    seg = np.diff(curve, axis=0)
    k = np.maximum(1, np.ceil(np.hypot(*seg.T) / spacing).astype(int))
    t = np.concatenate([np.arange(m) / m for m in k])
    base = np.repeat(np.arange(len(seg)), k)
    return np.vstack([curve[base] + t[:, None] * seg[base], curve[-1:]])


def _first_passages(word):
    seen: set[int] = set()
    for q, c in enumerate(word):
        yield q, q if c not in seen else -1
        seen.add(c)


def _passage_xy(pas) -> np.ndarray:
    seg, t = pas.seg, pas.t
    return pas.xy[seg] + t[:, None] * (pas.xy[seg + 1] - pas.xy[seg])


# -- 3D chain -------------------------------------------------------------------------------------
def _bump_widths(ps: np.ndarray) -> np.ndarray:
    """Half-width of each passage's height bump: 50 mm, less to stay clear of its neighbours."""
    gaps = np.diff(np.r_[-np.inf, ps, np.inf])
    return np.minimum(0.05, 0.45 * np.minimum(gaps[:-1], gaps[1:]))


def _refine_near(pts: np.ndarray, arc: np.ndarray, ps: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Split the edges near each passage to a spacing of w/6 so that the bump is resolved.

    Points are added on the polyline (its shape, hence its crossings, is unchanged).
    """
    if len(ps) == 0:
        return pts
    lo, hi = arc[:-1], arc[1:]
    gap = np.maximum(0.0, np.maximum(lo[:, None] - ps[None], ps[None] - hi[:, None]))
    h = np.where(gap < 1.5 * w[None], w[None] / 6.0, np.inf).min(axis=1)
    k = np.maximum(1, np.ceil((hi - lo) / np.minimum(h, 1e9)).astype(int))
    if (k == 1).all():
        return pts
    seg = np.diff(pts, axis=0)
    t = np.concatenate([np.arange(m) / m for m in k])
    base = np.repeat(np.arange(len(seg)), k)
    return np.vstack([pts[base] + t[:, None] * seg[base], pts[-1:]])


def crossing_heights(d: Diagram, lay: Layout, bump: float) -> np.ndarray:
    """Rope centre height: ``RADIUS`` on the table, raised by a smooth bump on over passages."""
    s = lay.arc
    z = np.full(len(s), RADIUS)
    ps = lay.passage_s
    for q, w in enumerate(_bump_widths(ps)):
        if not d.over[q]:
            continue
        x = np.clip(np.abs(s - ps[q]) / w, 0.0, 1.0)
        z = np.maximum(z, RADIUS + bump * 0.5 * (1 + np.cos(np.pi * x)))
    return z


def chain_metrics(points: np.ndarray, passage_s: np.ndarray) -> dict[str, float]:
    """Least strand clearance away from crossings and least bend radius of the xy curve (m)."""
    xy = np.asarray(points, dtype=float)[:, :2]
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    d1 = np.gradient(xy, arc, axis=0)
    d2 = np.gradient(d1, arc, axis=0)
    curv = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    bend = float(1.0 / max(curv[2:-2].max(initial=0.0), 1e-12))
    away = np.ones(len(xy), dtype=bool)
    for s in passage_s:
        away &= np.abs(arc - s) > CROSS_ZONE
    idx = np.flatnonzero(away)
    clear = math.inf
    if len(idx) > 1:
        p = xy[idx]
        dist = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        sep = np.abs(arc[idx][:, None] - arc[idx][None, :])
        # Pieces of the same strand are near along the string: ignore them.
        dist = np.where(sep > SAME_STRAND_ARC, dist, np.inf)
        clear = float(dist.min())
    return {"clearance": clear, "bend_radius": bend, "length": float(arc[-1])}


@dataclass(frozen=True)
class RopeQuality:
    """What an embedded chain achieves (metres): see :func:`chain_metrics`."""

    clearance: float
    bend_radius: float
    length: float

    @property
    def rope_like(self) -> bool:
        """Whether the rope bounds ``ROPE_CLEARANCE`` and ``ROPE_BEND_RADIUS`` hold."""
        return self.clearance >= ROPE_CLEARANCE and self.bend_radius >= ROPE_BEND_RADIUS

    def __str__(self) -> str:
        met = "met" if self.rope_like else "NOT met"
        return (
            f"clearance {self.clearance * 1e3:.1f} mm, bend radius {self.bend_radius * 1e3:.1f} mm,"
            f" length {self.length:.3f} m (rope bounds {ROPE_CLEARANCE * 1e3:.0f} mm /"
            f" {ROPE_BEND_RADIUS * 1e3:.0f} mm {met})"
        )


class EmbedWarning(UserWarning):
    """The default embedding of a state is correct but misses the rope bounds."""


def embed_with_quality(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    bump: float = BUMP,
    check: bool = True,
    rope: bool | None = None,
    max_length: float | None = None,
) -> tuple[np.ndarray, RopeQuality]:
    """An (N,3) chain (metres, from I) realising ``d`` (z the rope centre height), and its quality.

    ``rope=None`` (default): the rope layout (:func:`layout_2d`), the bounds reported, not
    enforced; ``rope=True``: the same, but :class:`EmbedError` unless ``RopeQuality.rope_like``;
    ``rope=False``: the plain layout (recognition only, faster). With ``check`` the chain must
    recognise back to ``d``, else :class:`EmbedError`.

    ``max_length`` (m, default ``max(ROPE_MAX_LENGTH, length)``): how long a rope layout may grow
    to meet the bounds. Beyond ``ROPE_MAX_LENGTH`` (for a longer rope) a layout that misses them
    at 1.0 m is grown to the shortest length found (a search, not a proven minimum) at which
    it meets both (within a square of ``ROPE_BOX`` per metre); ``RopeQuality.length`` reports
    the length used. :class:`EmbedError` if ``max_length`` is not a finite number of at least
    ``length``.
    """
    top = _max_length(length, max_length)
    lay = layout_2d(d, spacing=spacing, length=length, rope=rope is not False, max_length=top)
    chain = np.c_[lay.points, crossing_heights(d, lay, bump)]
    if check:
        try:
            back = recognize(chain, surface=d.surface)
        except RecognitionError as exc:
            raise EmbedError(f"embedded chain does not recognise: {exc}") from None
        if back != d:
            raise EmbedError("embedded chain recognises as a different state")
    quality = RopeQuality(**chain_metrics(chain, lay.passage_s))
    if rope and not quality.rope_like:
        raise EmbedError(f"layout too tight: {quality}")
    return chain, quality


def embed(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    bump: float = BUMP,
    check: bool = True,
    rope: bool | None = None,
    max_length: float | None = None,
) -> np.ndarray:
    """The chain of :func:`embed_with_quality`; by default an :class:`EmbedWarning` says the
    achieved clearance and bend radius when the rope bounds are not met."""
    chain, quality = embed_with_quality(
        d,
        spacing=spacing,
        length=length,
        bump=bump,
        check=check,
        rope=rope,
        max_length=max_length,
    )
    if rope is None and not quality.rope_like:
        warnings.warn(f"embed {d.word}: {quality}", EmbedWarning, stacklevel=2)
    return chain


def face_at(d: Diagram, lay: Layout, point: tuple[float, float], pas=None) -> int:
    """Index into ``d.faces`` of the face holding ``point`` (for checking labels)."""
    pas = find_passages(lay.points) if pas is None else pas
    dd = face_dart_at(pas, point)
    if dd is None:
        return len(d.faces) - 1
    fi = d.face_index[dd]
    return next(i for i, f in enumerate(d.faces) if d.face_index[f.darts[0]] == fi)
