"""Plane drawings of a state's shadow: the thickened mesh, Tutte's embedding, curves, layouts.

The diagram's 4-valent graph (crossings, the two endpoints, ``SUBDIV`` subdivision vertices per
segment) is *thickened*: every face gets a ring of private corner copies, inner faces a centre
vertex, so the result is a triangulated disk whose boundary is the ring of the outer face.
Tutte's barycentric embedding with that ring on a circle is planar (Floater's theorem) with the
rotation given by ``eps`` and the marked outer face unbounded (:func:`build_mesh`). The string
through that mesh is a plane graph (:class:`StringGraph`) which :mod:`knotplan.geometry.relax`
moves about; this module also holds what turns a drawing into a :class:`Layout`: the
right-angled crossings built in (:func:`crossing_x`), B-splines, scaling to rope size within
a square, the over strand's height bump (:func:`crossing_heights`) and the chain's clearance
and bend radius (:func:`chain_metrics`). Units are metres once a drawing is scaled.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from knotplan.core.diagram import Diagram, dart_forward, dart_segment
from knotplan.geometry.recognize import face_dart_at, find_passages

__all__ = [
    "BOX",
    "BUMP",
    "Layout",
    "LayoutBroken",
    "Mesh",
    "StringGraph",
    "bspline",
    "build_mesh",
    "chain_metrics",
    "crossing_heights",
    "crossing_x",
    "face_at",
    "finish_layout",
    "incidence",
    "mesh_string_graph",
    "resample",
    "seg_point_dist",
    "straight_curve",
    "string_graph",
]

SUBDIV = 5  # subdivision vertices per segment in the combinatorial layout
SPLINE_PER = 12  # B-spline samples per control polygon edge
ROPE_LENGTH = 0.9  # m: target total length (the simulated rope is 0.944 m)
BOX = 0.5  # m: the chain lies within a BOX x BOX square
SPACING = 0.005  # m: point spacing of the output chain
BUMP = 0.012  # m: over strand height above the under strand at a crossing
RADIUS = 0.006  # m: rope radius: the under strand's centre height (rope resting on the table)
SAME_STRAND_ARC = 0.065  # m: points closer than this along the rope are the same strand (pi*20mm)
CROSS_ZONE = 0.03  # m: arc length either side of a crossing excluded from the clearance check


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
@dataclass(frozen=True)
class Mesh:
    """The thickened triangulation of a diagram (:func:`build_mesh`): a triangulated disk whose
    boundary ring (``fixed``) is the outer face, and the string through it."""

    pos: np.ndarray  # (V,2)
    tris: np.ndarray  # (T,3) counter-clockwise
    edges: np.ndarray  # (E,2)
    fixed: np.ndarray  # bool (V,)
    string: list[int]  # string vertices from I to T
    is_cross: np.ndarray  # bool (len(string),): the polyline vertex is a crossing
    centres: dict[int, int]  # raw face index -> centre vertex (inner faces)


def build_mesh(d: Diagram, k: int | list[int]) -> Mesh:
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
    mesh = Mesh(pos, np.array(tris), np.array(sorted(edges)), fixed, string, is_cross, centres)
    return dataclasses.replace(mesh, pos=_tutte(mesh))


def _tutte(mesh: Mesh) -> np.ndarray:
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


def seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances (V,E) from points to segments, the parameters and the vectors from them."""
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    den = np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-300)
    t = np.clip(np.einsum("vej,ej->ve", ap, ab) / den, 0.0, 1.0)
    vec = ap - t[..., None] * ab[None]
    return np.hypot(vec[..., 0], vec[..., 1]), t, vec


def incidence(edges: np.ndarray, nv: int) -> np.ndarray:
    """(V,E) booleans: vertex ``v`` is an end of edge ``e``."""
    a, b = edges.T
    ar = np.arange(len(edges))
    inc = np.zeros((nv, len(edges)), dtype=bool)
    inc[a, ar] = inc[b, ar] = True
    return inc


@dataclass(frozen=True)
class StringGraph:
    """The string as a plane graph: polyline of vertex ids (a crossing appears twice)."""

    poly: np.ndarray  # (L,) vertex ids from I to T
    edges: np.ndarray  # (E,2)
    pos: np.ndarray  # (V,2)
    occ: np.ndarray  # (n,2) polyline indices of each crossing's two passages, by crossing
    rest_min: np.ndarray | None = None  # (E,) least rest length of each edge when sliding


def string_graph(poly: np.ndarray, pos: np.ndarray, n: int) -> StringGraph:
    """The string graph of polyline ``poly`` (crossings are vertices 0..n-1, each twice)."""
    occ = np.zeros((n, 2), dtype=np.int64)
    seen = np.zeros(n, dtype=np.int64)
    for i, v in enumerate(poly):
        if v < n:
            occ[v, seen[v]] = i
            seen[v] += 1
    return StringGraph(poly, np.c_[poly[:-1], poly[1:]], pos, occ)


def mesh_string_graph(mesh: Mesh, n: int) -> StringGraph:
    """Compact ids for the string vertices of the mesh (crossings are vertices 0..n-1)."""
    ids: dict[int, int] = {c: c for c in range(n)}
    for v in mesh.string:
        ids.setdefault(v, len(ids))
    poly = np.array([ids[v] for v in mesh.string])
    pos = np.zeros((len(ids), 2))
    for v, i in ids.items():
        pos[i] = mesh.pos[v]
    return string_graph(poly, pos, n)


# -- crossing surgery: a right-angled X inside a small disk round every crossing ---------------
def crossing_x(g: StringGraph, pos: np.ndarray, per: int = 6) -> np.ndarray:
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
    inc = incidence(edges, len(pos))
    de, _, _ = seg_point_dist(pos[:n], pos[a], pos[b])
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
            raise LayoutBroken("the drawing does not cross at a crossing")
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


class LayoutBroken(Exception):
    """A candidate layout is unusable (numerically degenerate): the caller tries the next one.

    Never reaches a user: :mod:`knotplan.geometry.embed` and :mod:`knotplan.geometry.rope`
    catch it and fall back to another candidate or raise their own error."""


# -- smoothing and scaling ------------------------------------------------------------------------
def bspline(poly: np.ndarray, per: int) -> np.ndarray:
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


def resample(curve: np.ndarray, spacing: float) -> np.ndarray:
    """Points evenly spaced along the polyline ``curve`` (ends kept), at most ``spacing`` apart."""
    arc = _arc(curve)
    return _evenly(curve, arc, max(2, int(math.ceil(arc[-1] / spacing)) + 1))


def resample_count(curve: np.ndarray, m: int) -> np.ndarray:
    """``m`` points evenly spaced along the polyline ``curve`` (xy; ends kept)."""
    xy = np.asarray(curve, dtype=float)[:, :2]
    return _evenly(xy, _arc(xy), m)


def _arc(xy: np.ndarray) -> np.ndarray:
    """Arclength at each point of the polyline ``xy`` (N,2), from 0."""
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]


def _evenly(curve: np.ndarray, arc: np.ndarray, m: int) -> np.ndarray:
    s = np.linspace(0.0, arc[-1], m)
    return np.c_[np.interp(s, arc, curve[:, 0]), np.interp(s, arc, curve[:, 1])]


def _fit(curve: np.ndarray, length: float, box: float):
    """Scale to ``length`` (or smaller to fit the ``box`` square), centre; also the map used."""
    arc = float(np.hypot(*np.diff(curve, axis=0).T).sum())
    ext = float(np.ptp(curve, axis=0).max())
    scale = min(length / arc, 0.96 * box / ext)
    shift = -0.5 * scale * (curve.min(axis=0) + curve.max(axis=0))
    return curve * scale + shift, lambda p: np.asarray(p) * scale + shift


def straight_curve(length: float, box: float) -> np.ndarray:
    """The crossing-free state: a gentle S within the box (a straight rope would not fit)."""
    t = np.linspace(-1, 1, 400)
    curve = np.c_[t, 0.35 * np.sin(np.pi * t)]
    return _fit(curve, length, box)[0]


def finish_layout(
    d: Diagram, curve: np.ndarray, name: str, spacing: float, length: float, box: float, exact: bool
) -> Layout:
    """Scale ``curve`` to ``length`` within ``box``, resample, locate the passages."""
    curve, _ = _fit(curve, length, box)
    pts = _densify(curve, spacing) if exact else resample(curve, spacing)
    pas = find_passages(pts)
    if len(pas.s) != 2 * d.n:
        raise LayoutBroken(f"layout has {len(pas.s) // 2} crossings, the state {d.n}")
    pts = _refine_near(pts, pas.arc, pas.s, _bump_widths(pas.s))
    pas = find_passages(pts)  # the same polyline, more points: the same passages
    return Layout(pts, pas.s, _passage_xy(pas), pas.arc, (None,) * len(d.faces), name)


def _densify(curve: np.ndarray, spacing: float) -> np.ndarray:
    """Keep every vertex (the shape is exact) and split edges longer than ``spacing``."""
    seg = np.diff(curve, axis=0)
    k = np.maximum(1, np.ceil(np.hypot(*seg.T) / spacing).astype(int))
    t = np.concatenate([np.arange(m) / m for m in k])
    base = np.repeat(np.arange(len(seg)), k)
    return np.vstack([curve[base] + t[:, None] * seg[base], curve[-1:]])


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
    arc = _arc(xy)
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


def face_at(d: Diagram, lay: Layout, point: tuple[float, float], pas=None) -> int:
    """Index into ``d.faces`` of the face holding ``point`` (for checking labels)."""
    pas = find_passages(lay.points) if pas is None else pas
    dd = face_dart_at(pas, point)
    if dd is None:
        return len(d.faces) - 1
    fi = d.face_index[dd]
    return next(i for i, f in enumerate(d.faces) if d.face_index[f.darts[0]] == fi)
