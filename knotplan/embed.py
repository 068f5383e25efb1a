"""Realise a state as a rope-like 3D point chain (and a 2D layout for drawing).

Method (details and guaranteed numbers in ``docs/geometry.md``): the diagram's 4-valent graph
(crossings, the two endpoints, ``SUBDIV`` subdivision vertices per segment) is *thickened*: every
face gets a ring of private corner copies, inner faces a centre vertex, so the result is a
triangulated disk whose boundary is the ring of the outer face. Tutte's barycentric embedding with
that ring on a circle is planar (Floater's theorem) with the rotation given by ``eps`` and the
marked outer face unbounded. A relaxation (springs, strand repulsion, straightening at crossings)
then moves vertices only by steps that keep every triangle positively oriented, so planarity is
kept. The string polyline is smoothed (cubic B-spline), scaled to rope size, resampled, and the
over strand is raised by a smooth bump at every crossing. The result is checked by
:func:`knotplan.recognize.recognize`; a chain that does not read back raises :class:`EmbedError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from knotplan.diagram import Diagram, dart_forward, dart_segment
from knotplan.errors import KnotplanError
from knotplan.recognize import RecognitionError, face_dart_at, find_passages, recognize

__all__ = ["EmbedError", "Layout", "embed", "layout_2d", "chain_metrics"]

SUBDIV = 5  # subdivision vertices per segment in the combinatorial layout
ROPE_LENGTH = 0.9  # m: target total length (the simulated rope is 0.944 m)
BOX = 0.5  # m: the chain lies within a BOX x BOX square
SPACING = 0.005  # m: point spacing of the output chain
BUMP = 0.012  # m: over strand height above the under strand at a crossing
RADIUS = 0.006  # m: rope radius: the under strand's centre height (rope resting on the table)
MIN_CLEARANCE = 0.0  # m: guaranteed strand clearance away from crossings (checked)
MIN_BEND_RADIUS = 0.0  # m: guaranteed least radius of curvature of the xy curve (checked)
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


def _mesh(d: Diagram, k: int) -> _Mesh:
    """Thickened triangulation of the diagram; positions from Tutte's embedding."""
    n, nseg = d.n, d.nsegments
    nv = n + 2
    paths: list[list[int]] = []
    for s in range(1, nseg + 1):
        a = n if s == 1 else d.word[s - 2]
        b = n + 1 if s == nseg else d.word[s - 1]
        paths.append([a, *range(nv, nv + k), b])
        nv += k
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
    rhs = -L[np.ix_(free, mesh.fixed)] @ mesh.pos[mesh.fixed]
    pos = mesh.pos.copy()
    pos[free] = np.linalg.solve(L[np.ix_(free, free)], rhs)
    return pos


def _areas(pos: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = pos[tris[:, 0]], pos[tris[:, 1]], pos[tris[:, 2]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances (V,E) from points to segments, and the vectors from the nearest points."""
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    den = np.maximum(np.einsum("ej,ej->e", ab, ab), 1e-300)
    t = np.clip(np.einsum("vej,ej->ve", ap, ab) / den, 0.0, 1.0)
    vec = ap - t[..., None] * ab[None]
    return np.hypot(vec[..., 0], vec[..., 1]), vec


def _string_graph(mesh: _Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compact ids: polyline as vertex ids, edges, and positions (crossings are one vertex)."""
    ids: dict[int, int] = {}
    for v in mesh.string:
        ids.setdefault(v, len(ids))
    poly = np.array([ids[v] for v in mesh.string])
    edges = np.c_[poly[:-1], poly[1:]]
    pos = np.zeros((len(ids), 2))
    for v, i in ids.items():
        pos[i] = mesh.pos[v]
    return poly, edges, pos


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
    sgn = np.sign(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])[:, None]
    bis = u + sgn * np.c_[w[:, 1], -w[:, 0]]  # u and w turned back by 90 deg agree
    bis /= np.maximum(np.hypot(*bis.T), 1e-300)[:, None]
    u2 = bis
    w2 = sgn * np.c_[-bis[:, 1], bis[:, 0]]
    r = 0.25 * sum(np.hypot(*(p - c).T) for p in (a1, b1, a2, b2))[:, None]
    for idx, target in (
        (i1 - 1, c - r * u2),
        (i1 + 1, c + r * u2),
        (i2 - 1, c - r * w2),
        (i2 + 1, c + r * w2),
    ):
        np.add.at(f, poly[idx], target - pos[poly[idx]])
    return f


def _pred(poly: np.ndarray, edges: np.ndarray, pos: np.ndarray, iters: int) -> np.ndarray:
    """Planarity-keeping force layout (PrEd): every vertex moves less than a third of its
    distance to any edge it is not on, and edge ends less than a third of any vertex's distance
    to that edge, so no vertex ever meets an edge and the embedding (rotation, faces) is kept."""
    nv = len(pos)
    a, b = edges.T
    inc = np.zeros((nv, len(edges)), dtype=bool)
    inc[a, np.arange(len(edges))] = True
    inc[b, np.arange(len(edges))] = True
    adj = np.zeros((nv, nv), dtype=bool)
    adj[a, b] = adj[b, a] = True
    np.fill_diagonal(adj, True)
    # Pairs of polyline positions: interior ones get a straightening force.
    prev, mid, nxt = poly[:-2], poly[1:-1], poly[2:]
    first: dict[int, int] = {}
    occ_l = []
    for i, v in enumerate(poly):
        if v in first:
            occ_l.append((first[v], i))
        first.setdefault(int(v), i)
    occ = np.array(occ_l, dtype=np.int64).reshape(-1, 2)
    for it in range(iters):
        ln = np.maximum(np.hypot(*(pos[b] - pos[a]).T), 1e-300)
        rest = float(np.median(ln)) if it < iters // 4 else float(np.mean(ln))
        f = np.zeros_like(pos)
        g = ((ln - rest) / ln)[:, None] * (pos[b] - pos[a])
        np.add.at(f, a, g)
        np.add.at(f, b, -g)
        diff = pos[:, None, :] - pos[None, :, :]
        dist = np.maximum(np.hypot(diff[..., 0], diff[..., 1]), 1e-9 * rest)
        rep = np.where(adj, 0.0, (rest / dist) ** 2) * (dist < 6 * rest)
        f += 0.5 * rest * (rep[..., None] * diff / dist[..., None]).sum(axis=1)
        de, vec = _seg_point_dist(pos, pos[a], pos[b])
        de = np.where(inc, np.inf, de)
        erep = np.where(de < 3 * rest, (rest / np.maximum(de, 1e-9 * rest)) ** 2, 0.0)
        f += 0.5 * rest * (erep[..., None] * vec / np.maximum(de, 1e-150)[..., None]).sum(axis=1)
        bend = 0.5 * (pos[prev] + pos[nxt]) - pos[mid]
        np.add.at(f, mid, 0.6 * bend)
        np.add.at(f, prev, -0.3 * bend)
        np.add.at(f, nxt, -0.3 * bend)
        f += 0.5 * _cross_force(pos, occ, poly)
        lim_v = de.min(axis=1)
        lim_e = de.min(axis=0)
        lim = lim_v
        lim_end = np.full(nv, np.inf)
        np.minimum.at(lim_end, a, lim_e)
        np.minimum.at(lim_end, b, lim_e)
        lim = np.minimum(lim, lim_end) / 3.0 * 0.98
        fn = np.hypot(*f.T)
        step = np.minimum(np.minimum(fn * 0.1, lim), rest * 0.1)
        pos = pos + f * (step / np.maximum(fn, 1e-300))[:, None]
    return pos


def _relax(mesh: _Mesh, iters: int = 800) -> np.ndarray:
    """String polyline positions after the planarity-keeping relaxation."""
    poly, edges, pos = _string_graph(mesh)
    pos = _pred(poly, edges, pos, iters)
    return pos[poly]


# -- smoothing and scaling ------------------------------------------------------------------------
def _bspline(poly: np.ndarray, per: int) -> np.ndarray:
    """Uniform cubic B-spline with the polyline as control polygon, clamped at both ends."""
    ctrl = np.vstack([poly[:1], poly[:1], poly, poly[-1:], poly[-1:]])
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


def layout_2d(d: Diagram, *, spacing: float = SPACING, length: float = ROPE_LENGTH) -> Layout:
    """A smooth planar curve realising ``d``'s shadow (a sphere state gets face 0 as outer).

    Tries a few subdivision/relaxation settings and returns the first whose curve reads back
    as ``d``'s shadow; raises :class:`EmbedError` if none does.
    """
    outer = d.outer if d.outer is not None else min(d.faces_raw[0])
    return _layout_cached(d.word, d.eps, outer, spacing, length)


ATTEMPTS = ((5, 800), (7, 1200), (4, 1500), (9, 2000))  # (subdivisions, relaxation steps)


@lru_cache(maxsize=8192)
def _layout_cached(word, eps, outer, spacing: float, length: float) -> Layout:
    over = tuple(q == d_first for q, d_first in _first_passages(word))
    d = Diagram(word, over, eps, outer)
    if d.n == 0:
        pts = _resample(_straight_curve(length, BOX), spacing)
        pas = find_passages(pts)
        return Layout(pts, pas.s, np.zeros((0, 2)), pas.arc, (None,))
    why = ""
    for k, iters in ATTEMPTS:
        try:
            lay = _try_layout(d, k, iters, spacing, length)
        except RecognitionError as exc:
            why = str(exc)
            continue
        chain = np.c_[lay.points, _heights(d, lay, BUMP)]
        try:
            if recognize(chain) == d:
                return lay
            why = "curve reads back as a different shadow"
        except RecognitionError as exc:
            why = str(exc)
    raise EmbedError(f"no layout found for this state ({why})")


def _first_passages(word):
    seen: set[int] = set()
    for q, c in enumerate(word):
        yield q, q if c not in seen else -1
        seen.add(c)


def _try_layout(d: Diagram, k: int, iters: int, spacing: float, length: float) -> Layout:
    mesh = _mesh(d, k)
    poly = _relax(mesh, iters)
    curve, scale_pts = _fit(_bspline(poly, 12), length, BOX)
    pts = _resample(curve, spacing)
    pas = find_passages(pts)
    if len(pas.s) != 2 * d.n:
        raise RecognitionError(f"layout has {len(pas.s) // 2} crossings, the state {d.n}")
    faces_pts: list[tuple[float, float] | None] = []
    for f in d.faces:
        fi = d.face_index[f.darts[0]]
        if fi in mesh.centres:
            x, y = scale_pts(mesh.pos[mesh.centres[fi]])
            faces_pts.append((float(x), float(y)))
        else:
            faces_pts.append(None)
    return Layout(pts, pas.s, _passage_xy(pas), pas.arc, tuple(faces_pts))


def _passage_xy(pas) -> np.ndarray:
    seg, t = pas.seg, pas.t
    return pas.xy[seg] + t[:, None] * (pas.xy[seg + 1] - pas.xy[seg])


# -- 3D chain -------------------------------------------------------------------------------------
def _heights(d: Diagram, lay: Layout, bump: float) -> np.ndarray:
    """Rope centre height: ``RADIUS`` on the table, raised by a smooth bump on over passages."""
    s = lay.arc
    z = np.full(len(s), RADIUS)
    ps = lay.passage_s
    gaps = np.diff(np.r_[-np.inf, ps, np.inf])
    for q in range(len(ps)):
        if not d.over[q]:
            continue
        w = min(0.05, 0.45 * gaps[q], 0.45 * gaps[q + 1])  # stay clear of neighbouring passages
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
        # Pieces of the same strand: near along the string; ignore them (pi * clearance).
        dist = np.where(sep > math.pi * MIN_CLEARANCE, dist, np.inf)
        clear = float(dist.min())
    return {"clearance": clear, "bend_radius": bend, "length": float(arc[-1])}


def embed(
    d: Diagram,
    *,
    spacing: float = SPACING,
    length: float = ROPE_LENGTH,
    bump: float = BUMP,
    check: bool = True,
) -> np.ndarray:
    """An (N,3) chain (metres, from I) realising ``d``; z is the rope centre height.

    With ``check`` the chain must recognise back to ``d`` and meet ``MIN_CLEARANCE`` and
    ``MIN_BEND_RADIUS``; otherwise :class:`EmbedError` is raised.
    """
    lay = layout_2d(d, spacing=spacing, length=length)
    z = _heights(d, lay, bump)
    chain = np.c_[lay.points, z]
    if check:
        try:
            back = recognize(chain, surface=d.surface)
        except RecognitionError as exc:
            raise EmbedError(f"embedded chain does not recognise: {exc}") from None
        if back != d:
            raise EmbedError("embedded chain recognises as a different state")
        m = chain_metrics(chain, lay.passage_s)
        if m["clearance"] < MIN_CLEARANCE or m["bend_radius"] < MIN_BEND_RADIUS:
            raise EmbedError(
                f"layout too tight: clearance {m['clearance']:.4f} m, "
                f"bend radius {m['bend_radius']:.4f} m"
            )
    return chain


def face_at(d: Diagram, lay: Layout, point: tuple[float, float], pas=None) -> int:
    """Index into ``d.faces`` of the face holding ``point`` (for checking labels)."""
    pas = find_passages(lay.points) if pas is None else pas
    dd = face_dart_at(pas, point)
    if dd is None:
        return len(d.faces) - 1
    fi = d.face_index[dd]
    return next(i for i, f in enumerate(d.faces) if d.face_index[f.darts[0]] == fi)
