"""Reading a junction cluster of the skeleton graph: crossings, rope ends against strands (step 4).

Four stubs are a crossing, paired straight across; six or eight are two or three crossings, paired
by straight continuation (exactly one pairing); an odd count is a rope end lying against a strand.
Over/under from the heights of each strand just outside the other's footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from knotplan.geometry.depth.heightmap import DepthParams, HeightMap, z_at
from knotplan.geometry.depth.ridge import track
from knotplan.geometry.depth.skeleton import Edge, SkeletonGraph, first_beyond, outward
from knotplan.geometry.recognize import RecognitionError


def end_readings(g: SkeletonGraph, params: DepthParams) -> dict[int, list]:
    """The readings of every junction of an odd number of strands: a rope end lying against a
    strand's side (the two merge in the mask).

    A reading takes one stub as the rope end and pairs the others into strands that each turn by
    less than 60 degrees (90 if the ridge tracker confirms the pair); its end is cut off where it
    leaves the junction (one rope diameter from the strand it touches). A junction where some
    reading's tip lies where something is raised (a raised strand there might hide the tip
    under it, or the end lies on the strand) has no readings. Returns cluster id -> [(end
    branch, exit index)], junctions without a reading left out (to be refused).
    """
    r = params.radius / g.hm.cell
    out = {}
    for cid, br in sorted(g.branches.items()):
        if len(br) % 2 == 0:
            continue
        pix = np.asarray([q for n, c in g.cluster.items() if c == cid for q in g.nodes[n]], float)
        c = pix.mean(axis=0)
        r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
        try:
            _, exits, pos, dirs = branch_stubs(g, c, br, r_exit, r)
        except RecognitionError:
            continue
        ridge = {
            b: track(
                g.hm,
                pos[b],
                -dirs[b],
                {o: (pos[o], dirs[o]) for o in br if o != b},
                params,
                4 * r_exit,
            )
            for b in br
        }
        readings = []
        for end in br:
            if not any(
                all(
                    turn_degrees(pos, dirs, a, b) < 60
                    or (
                        turn_degrees(pos, dirs, a, b) < params.end_turn
                        and ridge[a] == b
                        and ridge[b] == a
                    )
                    for a, b in m
                )
                for m in matchings([b for b in br if b != end])
            ):
                continue
            tip = pos[end] - np.linspace(0, 3 * r, 7)[:, None] * dirs[end]
            readings.append((end, exits[end], _raised_near(g, tip, r, params)))
        # an end whose tip may hide under a raised strand makes the junction unreadable
        if readings and not any(raised for *_, raised in readings):
            out[cid] = [(end, k) for end, k, _ in readings]
    return out


def detach_end(g: SkeletonGraph, cid: int, reading) -> None:
    """Apply reading ``(end branch, exit index)`` of junction ``cid`` (see :func:`end_readings`)."""
    end, exit_index = reading
    g.branches[cid] = [b for b in g.branches[cid] if b != end]
    _cut_end(g, end, exit_index)


def _raised_near(g: SkeletonGraph, pts: np.ndarray, radius: float, params: DepthParams) -> bool:
    """True if any cell within ``radius`` of the cells ``pts`` is higher than ``stacked``
    diameters (a strand lying on another)."""
    top = params.stacked * 2 * params.radius
    for c in np.atleast_2d(pts):
        lo = np.maximum(np.floor(c - radius).astype(int), 0)
        hi = np.minimum(np.ceil(c + radius).astype(int) + 1, g.hm.z.shape)
        if (g.hm.z[lo[0] : hi[0], lo[1] : hi[1]] > top).any():
            return True
    return False


def _cut_end(g: SkeletonGraph, branch: tuple[int, bool], exit_index: int) -> None:
    """Edge ``branch`` starts at a new end node ``exit_index`` cells out of its junction."""
    k, is_a = branch
    e = g.edges[k]
    path = e.path if is_a else e.path[::-1]
    node = len(g.nodes)
    g.nodes.append([path[exit_index]])
    rest = path[exit_index:]
    g.edges[k] = Edge(node, e.b, rest) if is_a else Edge(e.a, node, rest[::-1])
    g.ends.append(node)
    g.touching.add(node)


@dataclass(frozen=True)
class Crossing:
    centre: np.ndarray  # cell coordinates
    exit_index: dict[tuple[int, bool], int]  # branch -> path index (from the cluster) of its exit
    partner: dict[tuple[int, bool], tuple[int, bool]]
    over: frozenset  # the two branches of the over strand
    z_over: float  # surface height at the centre
    # several crossings in one cluster: entry branch -> (cells, centre heights) to its partner's
    # exit, and the crossing points (cell, surface height)
    inner: dict = field(default_factory=dict)
    points: tuple = ()


def read_crossing(g: SkeletonGraph, cid: int, params: DepthParams) -> Crossing:
    hm, r = g.hm, params.radius / g.hm.cell
    pix = np.asarray([q for n, c in g.cluster.items() if c == cid for q in g.nodes[n]], float)
    c = pix.mean(axis=0)
    br = g.branches[cid]
    if len(br) == 2:
        return Crossing(c, {b: 0 for b in br}, {br[0]: br[1], br[1]: br[0]}, frozenset(), 0.0)
    if len(br) in (6, 8):
        return _multi_crossing(g, pix, c, br, params)
    if len(br) != 4:
        raise RecognitionError(
            f"{len(br)} strands meet at {hm.where(c)}: strands touching, an end against a strand "
            "or crossings too close together"
        )
    r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
    paths = {b: outward(g.edges[b[0]], b[1]) for b in br}
    exits, dirs = {}, {}
    for b, path in paths.items():
        k = first_beyond(path, c, r_exit)
        if k is None:
            raise RecognitionError(f"crossings or ends too close together at {hm.where(c)}")
        exits[b] = k
        far = first_beyond(path, c, r_exit + r)
        if far is None and _to_end(g, b):
            raise RecognitionError(
                f"a rope end {np.hypot(*(path[-1] - c)) * hm.cell * 1e3:.0f} mm from the crossing "
                f"at {hm.where(c)}: whether it crosses or lies against the strand is unknown"
            )
        dirs[b] = path[far if far is not None else -1] - c
    order = sorted(br, key=lambda b: math.atan2(dirs[b][1], dirs[b][0]))
    pairs = ((order[0], order[2]), (order[1], order[3]))
    up, down = _over_under(g, paths, exits, pairs, c, r, params)
    cos = {
        s: np.dot(dirs[s[0]], dirs[s[1]])
        / (np.linalg.norm(dirs[s[0]]) * np.linalg.norm(dirs[s[1]]))
        for s in pairs
    }
    # the hidden under strand must pass straight through (it is drawn as a chord); the over
    # strand is seen: it may bend (up to 120 degrees) if its raised ridge runs through the centre
    ridge = np.vstack(
        [line_cells(paths[up[0]][exits[up[0]]], c), line_cells(c, paths[up[1]][exits[up[1]]])]
    )
    bent_ok = (
        cos[up] <= 0.5 and np.mean(z_at(hm, ridge) > params.stacked * 2 * params.radius) >= 0.9
    )
    # under a straight over strand the hidden one enters on one side and leaves on the other,
    # so it may bend there too (up to 120 degrees)
    under_ok = cos[down] <= -0.5 or (cos[down] <= 0.5 and cos[up] <= -0.5)
    if not under_ok or (cos[up] > -0.5 and not bent_ok):
        raise RecognitionError(f"strands do not pass straight through at {hm.where(c)}")
    over = frozenset(up)
    partner = {a: b for a, b in pairs} | {b: a for a, b in pairs}
    z_c = float(hm.z[int(round(c[0])), int(round(c[1]))])
    return Crossing(c, exits, partner, over, z_c, points=((c, z_c),))


def _to_end(g: SkeletonGraph, branch: tuple[int, bool]) -> bool:
    """Whether ``branch`` (``(edge, is_a)``: the edge leaves the cluster from its a end if
    ``is_a``) runs to a free rope end."""
    e = g.edges[branch[0]]
    return (e.b if branch[1] else e.a) in g.ends


def _over_under(g: SkeletonGraph, paths, exits, pairs, c, r, params: DepthParams):
    """(over pair, under pair) of a four-strand crossing from the heights just outside each
    other's footprint; refused if they differ by less than ``height_tol`` or the over strand is
    not raised on both sides."""
    hm = g.hm
    h = [_strand_height(g, paths, exits, p, q, c, r) for p, q in (pairs, pairs[::-1])]
    if abs(h[0] - h[1]) < params.height_tol:
        raise RecognitionError(
            f"crossing at {hm.where(c)}: strand heights differ by {abs(h[0] - h[1]) * 1e3:.1f} mm "
            f"< {params.height_tol * 1e3:.1f} mm, over/under unknown"
        )
    up, down = (pairs[0], pairs[1]) if h[0] > h[1] else (pairs[1], pairs[0])
    each = [
        _strand_height(g, paths, exits, (b,), q, c, r, strict=False)
        for q, s in ((down, up), (up, down))
        for b in s
    ]
    # the over strand must be raised on both sides: its lower side above the under strand's
    # lower side (a strand lying along another and leaving on the side it came from is not)
    sides = [[v for v in each[:2] if v is not None], [v for v in each[2:] if v is not None]]
    if all(sides) and min(sides[0]) - min(sides[1]) < params.height_tol:
        raise RecognitionError(
            f"crossing at {hm.where(c)}: one strand is not higher on both sides (a strand lying "
            "along another, or two crossings), over/under unknown"
        )
    return up, down


def branch_stubs(g: SkeletonGraph, c, br, r_exit: float, r: float):
    """Outward paths, exit indices, exit cells and outward unit directions of branches ``br``."""
    paths = {b: outward(g.edges[b[0]], b[1]) for b in br}
    exits, pos, dirs = {}, {}, {}
    for b, path in paths.items():
        k = first_beyond(path, c, r_exit)
        far = first_beyond(path, c, r_exit + 2 * r)
        if far is None and k is not None and np.hypot(*(path[-1] - path[k])) >= r:
            far = len(path) - 1
        if k is None or far is None:
            raise RecognitionError(f"crossings or ends too close together at {g.hm.where(c)}")
        exits[b], pos[b] = k, path[k]
        seg = path[k : far + 1] - path[k]
        d = np.linalg.svd(seg - seg.mean(axis=0), full_matrices=False)[2][0]  # fitted line
        dirs[b] = d if d @ (path[far] - path[k]) > 0 else -d
    return paths, exits, pos, dirs


def turn_degrees(pos, dirs, a, b) -> float:
    """Degrees a strand turns entering at stub ``a``, running straight to ``b`` and leaving."""
    v = pos[b] - pos[a]
    v = v / (np.linalg.norm(v) or 1.0)
    ang = [
        math.degrees(math.acos(float(np.clip(np.dot(u, w), -1, 1))))
        for u, w in ((-dirs[a], v), (v, dirs[b]))
    ]
    return ang[0] + ang[1]


def matchings(items: list) -> list[list[tuple]]:
    if not items:
        return [[]]
    a, rest = items[0], items[1:]
    return [[(a, b)] + m for i, b in enumerate(rest) for m in matchings(rest[:i] + rest[i + 1 :])]


def _multi_crossing(g: SkeletonGraph, pix, c, br, params: DepthParams) -> Crossing:
    """Two or three crossings merged in one cluster: stubs paired by straight continuation.

    Every pairing of the stubs in which each strand turns by less than 60 degrees is a reading;
    exactly one must exist (else refused: two readings). The pairs' chords that intersect are the
    crossings, over/under from the strand heights just outside the other strand's footprint.
    """
    hm, r = g.hm, params.radius / g.hm.cell
    r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
    paths, exits, pos, dirs = branch_stubs(g, c, br, r_exit, r)
    ok = [m for m in matchings(sorted(br)) if all(turn_degrees(pos, dirs, a, b) < 60 for a, b in m)]
    if len(ok) != 1:
        raise RecognitionError(
            f"{len(br)} strands meet at {hm.where(c)}: "
            + ("no" if not ok else f"{len(ok)}")
            + " ways to pair them into straight strands (crossings too close together)"
        )
    pairs = ok[0]
    points, over_at = [], {i: [] for i in range(len(pairs))}
    for i in range(len(pairs)):
        for j in range(i + 1, len(pairs)):
            x = seg_cross(pos[pairs[i][0]], pos[pairs[i][1]], pos[pairs[j][0]], pos[pairs[j][1]])
            if x is None:
                continue
            hi = _chord_height(g, paths, exits, pos, pairs, i, j, x, r)
            hj = _chord_height(g, paths, exits, pos, pairs, j, i, x, r)
            if abs(hi - hj) < params.height_tol:
                raise RecognitionError(
                    f"crossing at {hm.where(x)}: strand heights differ by "
                    f"{abs(hi - hj) * 1e3:.1f} mm < {params.height_tol * 1e3:.1f} mm, "
                    "over/under unknown"
                )
            z_x = float(z_at(hm, x[None])[0])
            over_at[i].append((x, z_x, hi > hj))
            over_at[j].append((x, z_x, hj > hi))
            points.append((x, z_x))
    if not points:
        raise RecognitionError(f"{len(br)} strands meet at {hm.where(c)} without crossing")
    partner = {a: b for a, b in pairs} | {b: a for a, b in pairs}
    inner = {}
    for i, (a, b) in enumerate(pairs):
        for u, v in ((a, b), (b, a)):
            inner[u] = _multi_chord(hm, pos[u], pos[v], over_at[i], params)
    over = frozenset(b for i, pr in enumerate(pairs) if any(o for *_, o in over_at[i]) for b in pr)
    z_c = max(z for _, z in points)
    return Crossing(c, exits, partner, over, z_c, inner, tuple(points))


def seg_cross(a0, a1, b0, b1):
    """The intersection point of segments a0-a1 and b0-b1 (cells), or None."""
    d1, d2 = a1 - a0, b1 - b0
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-9:
        return None
    w = b0 - a0
    t = (w[0] * d2[1] - w[1] * d2[0]) / den
    u = (w[0] * d1[1] - w[1] * d1[0]) / den
    return a0 + t * d1 if 0 < t < 1 and 0 < u < 1 else None


def _chord_height(g, paths, exits, pos, pairs, i, j, x, r) -> float:
    """Median surface height of strand ``pairs[i]`` near crossing point ``x``, just outside the
    footprint of strand ``pairs[j]`` and clear of every other strand of the cluster."""
    a, b = pairs[i]
    reach = 0.015 / g.hm.cell
    line = np.vstack([paths[a][: exits[a]][::-1], line_cells(pos[a], pos[b]), paths[b][: exits[b]]])
    ext = [paths[q][exits[q] : exits[q] + int(reach)] for q in (a, b)]
    pts = np.vstack([line, *ext])
    pts = pts[np.hypot(*(pts - x).T) < np.hypot(*(pos[a] - x)) + reach]
    off = seg_dist(pts, pos[pairs[j][0]], pos[pairs[j][1]])
    sel = (off >= r + 1.5e-3 / g.hm.cell) & (off <= r + 5e-3 / g.hm.cell)
    for k, (p, q) in enumerate(pairs):
        if k not in (i, j):
            sel &= seg_dist(pts, pos[p], pos[q]) > r + 1.5e-3 / g.hm.cell
    if sel.sum() < 2:
        raise RecognitionError(f"crossing at {g.hm.where(x)} is too shallow to read over/under")
    return float(np.median(z_at(g.hm, pts[sel])))


def line_cells(a, b) -> np.ndarray:
    n = max(2, int(np.ceil(np.hypot(*(b - a)))) + 1)
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def seg_dist(pts: np.ndarray, a, b) -> np.ndarray:
    d = b - a
    t = np.clip(((pts - a) @ d) / max(float(d @ d), 1e-12), 0, 1)
    return np.hypot(*(pts - (a + t[:, None] * d)).T)


def _multi_chord(hm: HeightMap, a, b, marks, params: DepthParams):
    """Cells strictly between exits ``a`` and ``b`` and centre heights: interpolated between the
    exits, raised to the surface at a crossing where this strand is over, lowered below it where
    it is under."""
    pts = line_cells(a, b)[1:-1]
    za, zb = (float(v) - params.radius for v in z_at(hm, np.vstack([a, b])))
    t = np.linspace(0, 1, len(pts) + 2)[1:-1]
    z = za + t * (zb - za)
    near = 2.5 * params.radius / hm.cell
    for x, z_x, is_over in marks:
        w = np.hypot(*(pts - x).T) < near
        top = z_x - params.radius
        z[w] = np.maximum(z[w], top) if is_over else np.minimum(z[w], top - 2 * params.height_tol)
    return pts, z


def _strand_height(g, paths, exits, pair, other, c, r, strict: bool = True):
    """Median surface height of strand ``pair`` just outside the footprint of strand ``other``.

    Only the first part of each branch (up to ``r_exit`` + 15 mm from the centre) is used, so a
    loop coming back near the other strand's line does not count.
    """
    a0, a1 = (paths[b][exits[b]] for b in other)
    d = a1 - a0
    n = np.array([-d[1], d[0]]) / (np.linalg.norm(d) or 1.0)
    band_lo, band_hi = r + 1.5e-3 / g.hm.cell, r + 5e-3 / g.hm.cell
    reach = np.hypot(*(paths[pair[0]][exits[pair[0]]] - c)) + 0.015 / g.hm.cell
    pts = []
    for b in pair:
        dist = np.hypot(*(paths[b] - c).T)
        out = np.flatnonzero(dist > reach)
        pts.append(paths[b][: out[0] if len(out) else len(dist)])
    pts = np.vstack(pts)
    off = np.abs((pts - a0) @ n)
    sel = pts[(off >= band_lo) & (off <= band_hi)]
    if len(sel) < 2:
        if not strict:
            return None  # too few cells to tell (only the pooled reading is required)
        raise RecognitionError(f"crossing at {g.hm.where(c)} is too shallow to read over/under")
    ij = np.clip(np.rint(sel).astype(int), 0, np.array(g.hm.z.shape) - 1)
    return float(np.median(g.hm.z[ij[:, 0], ij[:, 1]]))
