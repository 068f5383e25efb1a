"""Shape recognition from one depth image: depth + intrinsics + camera pose -> point chain -> state.

Steps (rules, tolerances and the reasons in ``docs/perception.md``):

1. **Height map**: every pixel with a return is back-projected (``K``) and moved into the table
   frame (``pose``); the highest return per cell of a table-aligned grid (cell about one pixel's
   footprint) is kept, the table plane re-estimated from the returns near z = 0, single-cell
   holes filled from their neighbours, and a 3x3 median taken against noise.
2. **Rope mask**: cells higher than ``level`` times the rope diameter; anything taller than
   ``max_height`` is not rope (arm, gripper): refused if it comes near the rope, ignored if not.
3. **Skeleton** (scikit-image) -> a pixel graph -> ends, junctions and the paths between them;
   short spurs are pruned; junctions joined by short paths, and forks joined by a raised path
   (one strand lying on another: a shallow crossing), merged into one cluster.
4. **Crossings**: four stubs are a crossing, paired straight across (opposite in cyclic order),
   over/under from the heights of each strand just outside the other's footprint (the over
   strand raised on both sides). Six or eight stubs are two or three crossings, paired by
   straight continuation (exactly one pairing must exist). An odd count is a rope end lying
   against a strand (exactly one straight reading, nothing raised at the tip). Anything else
   (no or several readings, strands side by side, a height difference below ``height_tol``)
   raises :class:`RecognitionError` naming the pixel.
5. **Chain**: walked from the initial end (the hint's nearest end, else the end nearer the table
   origin), straight chords through crossings, centre heights = surface height - radius, the
   hidden under strand interpolated; then :func:`knotplan.geometry.recognize.recognize`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage.morphology import remove_small_holes, skeletonize

from knotplan.core.diagram import Diagram
from knotplan.geometry.recognize import RecognitionError, recognize

__all__ = ["DepthParams", "DepthResult", "HeightMap", "height_map", "orient", "recognize_depth"]


@dataclass(frozen=True)
class DepthParams:
    """Tolerances of depth recognition (metres unless said otherwise)."""

    radius: float = 0.006  # rope radius
    level: float = 0.8  # rope mask: higher than level x diameter above the table
    max_height: float = 0.06  # anything taller is not rope (arm, gripper)
    arm_clearance: float = 0.02  # a taller object closer than this to the rope is refused
    height_tol: float = 0.003  # least over/under height difference at a crossing
    merge: float = 2.5  # junctions joined by a path shorter than merge x diameter: one cluster
    spur: float = 1.0  # end paths shorter than spur x diameter at a junction are pruned
    max_halfwidth: float = 1.3  # a strand wider than 2 x max_halfwidth x radius: two strands
    stacked: float = (
        1.5  # surface higher than this x diameter, not hanging from a crossing: stacked
    )
    min_cell: float = 0.001  # grid cell bounds
    max_cell: float = 0.003
    hint_radius: float = 0.05  # an initial-end hint must be within this of a rope end


@dataclass(frozen=True)
class HeightMap:
    """Heights above the table on a grid: ``z[i, j]`` at x = x0 + i*cell, y = y0 + j*cell."""

    z: np.ndarray
    x0: float
    y0: float
    cell: float
    K: np.ndarray
    pose: np.ndarray

    def xy(self, ij: np.ndarray) -> np.ndarray:
        ij = np.asarray(ij, dtype=float)
        return np.stack(
            [self.x0 + ij[..., 0] * self.cell, self.y0 + ij[..., 1] * self.cell], axis=-1
        )

    def pixel(self, xy, height: float = 0.0) -> tuple[int, int]:
        """The image pixel (u, v) that sees table point ``xy`` at ``height``."""
        p = np.array([xy[0], xy[1], height, 1.0])
        c = np.linalg.inv(self.pose) @ p
        uvw = self.K @ c[:3]
        if uvw[2] <= 0:
            return (-1, -1)
        return (int(round(uvw[0] / uvw[2])), int(round(uvw[1] / uvw[2])))

    def where(self, ij) -> str:
        """'pixel (u, v)' for grid cell ``ij`` (for error messages)."""
        xy = self.xy(np.asarray(ij, dtype=float))
        u, v = self.pixel(xy, 0.006)
        return f"pixel ({u}, {v})"


@dataclass(frozen=True)
class DepthResult:
    """The recovered centre line (from I), its state, and how the I end was chosen."""

    chain: np.ndarray
    state: Diagram
    initial_end: tuple[float, float]
    end_rule: str
    crossings_px: tuple[tuple[int, int], ...]


# -- 1. height map --------------------------------------------------------------------------------
def _validate(depth, K, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    depth = np.asarray(depth, dtype=np.float32)
    K = np.asarray(K, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    if depth.ndim != 2 or depth.shape[0] < 8 or depth.shape[1] < 8:
        raise RecognitionError(f"depth must be an H x W image, got shape {depth.shape}")
    if K.shape != (3, 3) or pose.shape != (4, 4):
        raise RecognitionError(f"K must be 3x3 and pose 4x4, got {K.shape} and {pose.shape}")
    if not (np.isfinite(K).all() and np.isfinite(pose).all()) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise RecognitionError("K and pose must be finite with positive focal lengths")
    rot = pose[:3, :3]
    if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-3 or np.linalg.det(rot) < 0:
        raise RecognitionError("pose rotation is not a proper rotation matrix")
    depth = np.where(depth > 0, depth, np.float32(0.0))  # NaN > 0 is False: no return
    depth[np.isinf(depth)] = 0.0
    return depth, K, pose


def _table_frame(depth: np.ndarray, K: np.ndarray, pose: np.ndarray, rows, cols):
    """Table-frame x, y, z images of the window ``rows`` x ``cols`` (written out per component:
    a matrix product would start BLAS threads, which cost more than the arithmetic)."""
    zc = depth[rows, cols]
    xc = ((np.arange(cols.start, cols.stop) - K[0, 2]) / K[0, 0])[None, :] * zc
    yc = ((np.arange(rows.start, rows.stop) - K[1, 2]) / K[1, 1])[:, None] * zc
    r, t = pose[:3, :3], pose[:3, 3]
    return [r[k, 0] * xc + r[k, 1] * yc + r[k, 2] * zc + t[k] for k in range(3)]


def height_map(depth, K, pose, params: DepthParams = DepthParams()) -> HeightMap:
    """The table-frame height map of the returns near the rope (step 1)."""
    depth, K, pose = _validate(depth, K, pose)
    valid = depth > 0
    if not valid.any():
        raise RecognitionError("the depth image has no returns")
    full = (slice(0, depth.shape[0]), slice(0, depth.shape[1]))
    height = _table_frame(depth, K, pose, *full)[2]
    table_z = height[valid & (np.abs(height) < 0.01)][::7]  # every 7th: as good a median
    offset = float(np.median(table_z)) if len(table_z) > 100 else 0.0
    thr = params.level * 2 * params.radius
    above = height - offset
    rows, cols = np.nonzero(valid & (above > 0.5 * thr))
    if len(rows) == 0:
        raise RecognitionError(f"no rope in view: no return higher than {0.5 * thr * 1e3:.1f} mm")
    tall = ndimage.binary_dilation(valid & (above >= params.max_height), iterations=8)
    _check_border(valid & (above > thr) & ~tall)
    dist = max(float(pose[2, 3]) - offset, 0.05)
    cell = float(np.clip(dist / K[0, 0], params.min_cell, params.max_cell))
    pad = int(math.ceil(0.04 * K[0, 0] / dist)) + 16  # the 3 cm margin below, with parallax
    win = (
        slice(max(0, rows.min() - pad), min(depth.shape[0], rows.max() + pad + 1)),
        slice(max(0, cols.min() - pad), min(depth.shape[1], cols.max() + pad + 1)),
    )
    x, y, z = (a[valid[win]] for a in _table_frame(depth, K, pose, *win))
    z = z - offset
    up = z > 0.5 * thr
    lo = np.array([x[up].min(), y[up].min()]) - 0.03
    hi = np.array([x[up].max(), y[up].max()]) + 0.03
    shape = tuple(np.ceil((hi - lo) / cell).astype(int) + 1)
    inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    i = np.floor((x[inside] - lo[0]) / cell + 0.5).astype(np.int64)
    j = np.floor((y[inside] - lo[1]) / cell + 0.5).astype(np.int64)
    grid = np.full(shape[0] * shape[1], -np.inf)
    np.maximum.at(grid, i * shape[1] + j, z[inside])
    grid = _fill_holes(grid.reshape(shape))
    grid = ndimage.median_filter(grid.astype(np.float32), size=3, mode="nearest")
    return HeightMap(grid, float(lo[0]), float(lo[1]), cell, K, pose)


def _check_border(rope: np.ndarray, margin: int = 2) -> None:
    """Refuse a rope that leaves the image: the part outside would be read as an end (returns
    within 8 pixels of something taller than the rope, the arm, do not count)."""
    edge = np.zeros(rope.shape, dtype=bool)
    edge[:margin], edge[-margin:], edge[:, :margin], edge[:, -margin:] = True, True, True, True
    hit = np.argwhere(rope & edge)
    if len(hit):
        v, u = hit[0]
        raise RecognitionError(f"the rope leaves the image at pixel ({u}, {v})")


def _fill_holes(z: np.ndarray, passes: int = 2) -> np.ndarray:
    """Cells without a return get the least of their returning 3x3 neighbours (twice), the rest
    0: the least, so a hole at a rope's edge never widens the rope into a neighbouring strand."""
    for _ in range(passes):
        hole = ~np.isfinite(z)
        if not hole.any():
            break
        low = ndimage.minimum_filter(np.where(hole, np.inf, z), size=3, mode="nearest")
        z = np.where(hole & np.isfinite(low), low, z)
    return np.where(np.isfinite(z), z, 0.0)


# -- 2./3. mask, skeleton graph -------------------------------------------------------------------
def _rope_mask(hm: HeightMap, params: DepthParams) -> np.ndarray:
    thr = params.level * 2 * params.radius
    mask = hm.z > thr
    tall = hm.z > params.max_height
    if tall.any():
        reach = int(math.ceil(params.arm_clearance / hm.cell))
        near = ndimage.binary_dilation(tall, iterations=reach) & mask & ~tall
        if near.any():
            ij = np.argwhere(near)[0]
            raise RecognitionError(
                f"something taller than {params.max_height * 1e3:.0f} mm (arm or gripper?) "
                f"lies on or next to the rope at {hm.where(ij)}"
            )
        mask &= ~ndimage.binary_dilation(tall, iterations=reach)
    labels, n = ndimage.label(mask)
    if n == 0:
        raise RecognitionError("no rope in view")
    sizes = ndimage.sum_labels(mask, labels, np.arange(1, n + 1))
    least = (2 * params.radius / hm.cell) ** 2 * 2  # smaller blobs: noise
    keep = np.flatnonzero(sizes >= least) + 1
    mask = np.isin(labels, keep)
    # Holes smaller than a rope radius squared are noise (a kink's eye that small is refused by
    # the width check instead).
    return remove_small_holes(mask, max_size=int((params.radius / hm.cell) ** 2))


_NB = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def _pixel_graph(skel: np.ndarray) -> dict[tuple[int, int], list[tuple[int, int]]]:
    """Skeleton pixels and neighbours, 8-connected without the diagonal shortcut of an L."""
    on = set(map(tuple, np.argwhere(skel).tolist()))
    adj: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for i, j in on:
        nb = []
        for di, dj in _NB:
            q = (i + di, j + dj)
            if q not in on:
                continue
            if di and dj and ((i + di, j) in on or (i, j + dj) in on):
                continue
            nb.append(q)
        adj[(i, j)] = nb
    return adj


@dataclass
class _Edge:
    a: int  # node ids at both ends
    b: int
    path: list[tuple[int, int]]  # pixels from a to b (node pixels included)

    @property
    def length(self) -> float:
        d = np.diff(np.asarray(self.path, dtype=float), axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


def _trace(adj) -> tuple[list[list[tuple[int, int]]], list[_Edge]]:
    """Nodes (ends: one neighbour; junction pixel clusters: three or more) and the paths."""
    special = [q for q, nb in adj.items() if len(nb) != 2]
    node_of: dict[tuple[int, int], int] = {}
    nodes: list[list[tuple[int, int]]] = []
    for q in sorted(special):
        if q in node_of:
            continue
        comp, stack = [], [q]
        node_of[q] = len(nodes)
        while stack:
            r = stack.pop()
            comp.append(r)
            for s in adj[r]:
                if s not in node_of and len(adj[s]) > 2 and len(adj[r]) > 2:
                    node_of[s] = len(nodes)
                    stack.append(s)
        nodes.append(comp)
    edges: list[_Edge] = []
    seen: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    for q in sorted(node_of):
        for s in adj[q]:
            if (q, s) in seen or node_of.get(s) == node_of[q]:
                continue
            path, prev, cur = [q, s], q, s
            while cur not in node_of:
                nxt = [r for r in adj[cur] if r != prev]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
                path.append(cur)
            seen.add((q, s))
            seen.add((path[-1], path[-2]))
            if cur in node_of:
                edges.append(_Edge(node_of[q], node_of[cur], path))
    if not nodes and adj:
        raise RecognitionError("the rope forms a closed loop without ends")
    return nodes, edges


# -- 4. clusters and crossings --------------------------------------------------------------------
@dataclass
class _Graph:
    hm: HeightMap
    mask: np.ndarray
    nodes: list[list[tuple[int, int]]]
    edges: list[_Edge]
    ends: list[int]  # end node ids
    cluster: dict[int, int]  # junction node id -> cluster id
    internal: set[int]  # edges inside a cluster
    branches: dict[int, list[tuple[int, bool]]]  # cluster -> (edge, True if the edge's a end)
    touching: set = field(default_factory=set)  # end nodes of rope ends lying against a strand


def _degrees(nodes, edges, alive) -> np.ndarray:
    deg = np.zeros(len(nodes), dtype=int)
    for k in alive:
        deg[edges[k].a] += 1
        deg[edges[k].b] += 1
    return deg


def _prune(nodes, edges, spur_cells: float) -> set[int]:
    """Edge ids kept after removing short spurs (end-to-junction paths)."""
    alive = set(range(len(edges)))
    for _ in range(2):
        deg = _degrees(nodes, edges, alive)
        cut = {
            k
            for k in alive
            if edges[k].length < spur_cells
            and sorted((deg[edges[k].a], deg[edges[k].b]))[0] == 1
            and max(deg[edges[k].a], deg[edges[k].b]) >= 3
        }
        if not cut:
            break
        alive -= cut
    return alive


def _build_graph(hm: HeightMap, mask: np.ndarray, params: DepthParams) -> _Graph:
    skel = skeletonize(mask)
    nodes, edges = _trace(_pixel_graph(skel))
    diam = 2 * params.radius / hm.cell
    alive = _prune(nodes, edges, params.spur * diam)
    deg = _degrees(nodes, edges, alive)
    ends = [n for n in range(len(nodes)) if deg[n] == 1]
    junctions = [n for n in range(len(nodes)) if deg[n] >= 2]
    parent = {n: n for n in junctions}

    def find(n):
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    internal: set[int] = set()
    for k in sorted(alive):
        e = edges[k]
        if (
            e.a in parent
            and e.b in parent
            and (e.length < params.merge * diam or _overlap(hm, e, deg, params))
        ):
            ra, rb = find(e.a), find(e.b)
            if ra == rb:
                _refuse_loop(hm, nodes[e.a][0])
            parent[ra] = rb
            internal.add(k)
    cluster = {n: find(n) for n in junctions}
    branches: dict[int, list[tuple[int, bool]]] = {c: [] for c in set(cluster.values())}
    for k in sorted(alive - internal):
        e = edges[k]
        for node, is_a in ((e.a, True), (e.b, False)):
            if node in cluster:
                branches[cluster[node]].append((k, is_a))
    _check_covered(hm, skel, nodes, [edges[k] for k in alive])
    kept = [e if k in alive else None for k, e in enumerate(edges)]
    return _Graph(hm, mask, nodes, kept, ends, cluster, internal, branches)


def _detach_ends(g: _Graph, params: DepthParams) -> None:
    """An odd number of strands meeting: a rope end lying against a strand's side.

    A reading takes one stub as the rope end and pairs the others into strands that each turn by
    less than 60 degrees; exactly one reading must exist. Its end is cut off where it leaves the
    junction (one rope diameter from the strand it touches) if nothing is raised where its tip
    lies (a raised strand there might hide the tip under it, or the end lies on the strand).
    Otherwise the junction is left as it is, to be refused.
    """
    r = params.radius / g.hm.cell
    for cid, br in sorted(g.branches.items()):
        if len(br) % 2 == 0:
            continue
        pix = np.asarray([q for n, c in g.cluster.items() if c == cid for q in g.nodes[n]], float)
        c = pix.mean(axis=0)
        r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
        try:
            paths, exits, pos, dirs = _stubs(g, c, br, r_exit, r)
        except RecognitionError:
            continue
        readings = [
            e
            for e in br
            for m in _matchings([b for b in br if b != e])
            if all(_turn(pos, dirs, a, b) < 60 for a, b in m)
        ]
        if len(readings) != 1:
            continue
        end = readings[0]
        tip = pos[end] - np.linspace(0, 3 * r, 7)[:, None] * dirs[end]
        if _raised_near(g, tip, r, params):
            continue
        g.branches[cid] = [b for b in br if b != end]
        _cut_end(g, end, exits[end])


def _raised_near(g: _Graph, pts: np.ndarray, radius: float, params: DepthParams) -> bool:
    """True if any cell within ``radius`` of the cells ``pts`` is higher than ``stacked``
    diameters (a strand lying on another)."""
    top = params.stacked * 2 * params.radius
    for c in np.atleast_2d(pts):
        lo = np.maximum(np.floor(c - radius).astype(int), 0)
        hi = np.minimum(np.ceil(c + radius).astype(int) + 1, g.hm.z.shape)
        if (g.hm.z[lo[0] : hi[0], lo[1] : hi[1]] > top).any():
            return True
    return False


def _cut_end(g: _Graph, branch: tuple[int, bool], exit_index: int) -> None:
    """Edge ``branch`` starts at a new end node ``exit_index`` cells out of its junction."""
    k, is_a = branch
    e = g.edges[k]
    path = e.path if is_a else e.path[::-1]
    node = len(g.nodes)
    g.nodes.append([path[exit_index]])
    rest = path[exit_index:]
    g.edges[k] = _Edge(node, e.b, rest) if is_a else _Edge(e.a, node, rest[::-1])
    g.ends.append(node)
    g.touching.add(node)


def _overlap(hm: HeightMap, e: _Edge, deg: np.ndarray, params: DepthParams) -> bool:
    """Two junctions of three strands joined by a path raised along its length: one strand lies
    on another there (a shallow crossing, whose skeleton splits into two forks)."""
    if deg[e.a] % 2 == 0 or deg[e.b] % 2 == 0:
        return False
    z = _z_path(hm, np.asarray(e.path))
    return bool(np.mean(z > params.stacked * 2 * params.radius) >= 0.9)


def _refuse_loop(hm: HeightMap, ij) -> None:
    raise RecognitionError(
        f"a loop too small to resolve (a tight kink, or a hole in the rope) at {hm.where(ij)}"
    )


def _check_covered(hm, skel, nodes, edges) -> None:
    """Every skeleton pixel must lie on a traced path (a closed ring has no ends or junctions)."""
    seen = np.zeros(skel.shape, dtype=bool)
    for e in edges:
        seen[tuple(np.asarray(e.path).T)] = True
    for comp in nodes:
        seen[tuple(np.asarray(comp).T)] = True
    spare = skel & ~seen
    if spare.sum() > 2 * (2 * 0.006 / hm.cell):
        raise RecognitionError(
            f"a closed ring of rope without ends at {hm.where(np.argwhere(spare)[0])}"
        )


@dataclass(frozen=True)
class _Crossing:
    centre: np.ndarray  # cell coordinates
    exit_index: dict[tuple[int, bool], int]  # branch -> path index (from the cluster) of its exit
    partner: dict[tuple[int, bool], tuple[int, bool]]
    over: frozenset  # the two branches of the over strand
    z_over: float  # surface height at the centre
    # several crossings in one cluster: entry branch -> (cells, centre heights) to its partner's
    # exit, and the crossing points (cell, surface height)
    inner: dict = field(default_factory=dict)
    points: tuple = ()


def _outward(e: _Edge, is_a: bool) -> np.ndarray:
    return np.asarray(e.path if is_a else e.path[::-1], dtype=float)


def _exit(path: np.ndarray, c: np.ndarray, r_exit: float) -> int | None:
    far = np.flatnonzero(np.hypot(*(path - c).T) >= r_exit)
    return int(far[0]) if len(far) else None


def _crossing(g: _Graph, cid: int, params: DepthParams) -> _Crossing:
    hm, r = g.hm, params.radius / g.hm.cell
    pix = np.asarray([q for n, c in g.cluster.items() if c == cid for q in g.nodes[n]], float)
    c = pix.mean(axis=0)
    br = g.branches[cid]
    if len(br) == 2:
        return _Crossing(c, {b: 0 for b in br}, {br[0]: br[1], br[1]: br[0]}, frozenset(), 0.0)
    if len(br) in (6, 8):
        return _multi_crossing(g, pix, c, br, params)
    if len(br) != 4:
        raise RecognitionError(
            f"{len(br)} strands meet at {hm.where(c)}: strands touching, an end against a strand "
            "or crossings too close together"
        )
    r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
    paths = {b: _outward(g.edges[b[0]], b[1]) for b in br}
    exits, dirs = {}, {}
    for b, path in paths.items():
        k = _exit(path, c, r_exit)
        if k is None:
            raise RecognitionError(f"crossings or ends too close together at {hm.where(c)}")
        exits[b] = k
        far = _exit(path, c, r_exit + r)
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
        [_line_cells(paths[up[0]][exits[up[0]]], c), _line_cells(c, paths[up[1]][exits[up[1]]])]
    )
    bent_ok = (
        cos[up] <= 0.5 and np.mean(_z_at(hm, ridge) > params.stacked * 2 * params.radius) >= 0.9
    )
    if cos[down] > -0.5 or (cos[up] > -0.5 and not bent_ok):
        raise RecognitionError(f"strands do not pass straight through at {hm.where(c)}")
    over = frozenset(up)
    partner = {a: b for a, b in pairs} | {b: a for a, b in pairs}
    z_c = float(hm.z[int(round(c[0])), int(round(c[1]))])
    return _Crossing(c, exits, partner, over, z_c, points=((c, z_c),))


def _over_under(g: _Graph, paths, exits, pairs, c, r, params: DepthParams):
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


def _stubs(g: _Graph, c, br, r_exit: float, r: float):
    """Outward paths, exit indices, exit cells and outward unit directions of branches ``br``."""
    paths = {b: _outward(g.edges[b[0]], b[1]) for b in br}
    exits, pos, dirs = {}, {}, {}
    for b, path in paths.items():
        k = _exit(path, c, r_exit)
        far = _exit(path, c, r_exit + 2 * r)
        if far is None and k is not None and np.hypot(*(path[-1] - path[k])) >= r:
            far = len(path) - 1
        if k is None or far is None:
            raise RecognitionError(f"crossings or ends too close together at {g.hm.where(c)}")
        exits[b], pos[b] = k, path[k]
        seg = path[k : far + 1] - path[k]
        d = np.linalg.svd(seg - seg.mean(axis=0), full_matrices=False)[2][0]  # fitted line
        dirs[b] = d if d @ (path[far] - path[k]) > 0 else -d
    return paths, exits, pos, dirs


def _turn(pos, dirs, a, b) -> float:
    """Degrees a strand turns entering at stub ``a``, running straight to ``b`` and leaving."""
    v = pos[b] - pos[a]
    v = v / (np.linalg.norm(v) or 1.0)
    ang = [
        math.degrees(math.acos(float(np.clip(np.dot(u, w), -1, 1))))
        for u, w in ((-dirs[a], v), (v, dirs[b]))
    ]
    return ang[0] + ang[1]


def _matchings(items: list) -> list[list[tuple]]:
    if not items:
        return [[]]
    a, rest = items[0], items[1:]
    return [[(a, b)] + m for i, b in enumerate(rest) for m in _matchings(rest[:i] + rest[i + 1 :])]


def _multi_crossing(g: _Graph, pix, c, br, params: DepthParams) -> _Crossing:
    """Two or three crossings merged in one cluster: stubs paired by straight continuation.

    Every pairing of the stubs in which each strand turns by less than 60 degrees is a reading;
    exactly one must exist (else refused: two readings). The pairs' chords that intersect are the
    crossings, over/under from the strand heights just outside the other strand's footprint.
    """
    hm, r = g.hm, params.radius / g.hm.cell
    r_exit = max(2 * r, float(np.hypot(*(pix - c).T).max()) + r)
    paths, exits, pos, dirs = _stubs(g, c, br, r_exit, r)
    ok = [m for m in _matchings(sorted(br)) if all(_turn(pos, dirs, a, b) < 60 for a, b in m)]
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
            x = _seg_cross(pos[pairs[i][0]], pos[pairs[i][1]], pos[pairs[j][0]], pos[pairs[j][1]])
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
            z_x = float(_z_at(hm, x[None])[0])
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
    return _Crossing(c, exits, partner, over, z_c, inner, tuple(points))


def _seg_cross(a0, a1, b0, b1):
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
    line = np.vstack(
        [paths[a][: exits[a]][::-1], _line_cells(pos[a], pos[b]), paths[b][: exits[b]]]
    )
    ext = [paths[q][exits[q] : exits[q] + int(reach)] for q in (a, b)]
    pts = np.vstack([line, *ext])
    pts = pts[np.hypot(*(pts - x).T) < np.hypot(*(pos[a] - x)) + reach]
    off = _seg_dist(pts, pos[pairs[j][0]], pos[pairs[j][1]])
    sel = (off >= r + 1.5e-3 / g.hm.cell) & (off <= r + 5e-3 / g.hm.cell)
    for k, (p, q) in enumerate(pairs):
        if k not in (i, j):
            sel &= _seg_dist(pts, pos[p], pos[q]) > r + 1.5e-3 / g.hm.cell
    if sel.sum() < 2:
        raise RecognitionError(f"crossing at {g.hm.where(x)} is too shallow to read over/under")
    return float(np.median(_z_at(g.hm, pts[sel])))


def _line_cells(a, b) -> np.ndarray:
    n = max(2, int(np.ceil(np.hypot(*(b - a)))) + 1)
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def _seg_dist(pts: np.ndarray, a, b) -> np.ndarray:
    d = b - a
    t = np.clip(((pts - a) @ d) / max(float(d @ d), 1e-12), 0, 1)
    return np.hypot(*(pts - (a + t[:, None] * d)).T)


def _multi_chord(hm: HeightMap, a, b, marks, params: DepthParams):
    """Cells strictly between exits ``a`` and ``b`` and centre heights: interpolated between the
    exits, raised to the surface at a crossing where this strand is over, lowered below it where
    it is under."""
    pts = _line_cells(a, b)[1:-1]
    za, zb = (float(v) - params.radius for v in _z_at(hm, np.vstack([a, b])))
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


def _check_widths(g: _Graph, crossings: dict[int, _Crossing], params: DepthParams) -> None:
    """Refuse a strand wider than one rope away from crossings: two strands side by side."""
    dt = ndimage.distance_transform_edt(g.mask)
    cell, r = g.hm.cell, params.radius / g.hm.cell
    limit = params.max_halfwidth * r + 0.5
    win = max(3, int(round(2 * r)))
    centres = [x.centre for x in crossings.values() if x.over]
    for k, e in enumerate(g.edges):
        if e is None or k in g.internal or len(e.path) < win:
            continue
        path = np.asarray(e.path)
        w = ndimage.median_filter(dt[path[:, 0], path[:, 1]], size=win, mode="nearest")
        keep = np.ones(len(path), dtype=bool)
        for c in centres:
            keep &= np.hypot(*(path - c).T) > 3 * r
        bad = keep & (w > limit)
        if bad.any():
            q = path[np.flatnonzero(bad)[len(np.flatnonzero(bad)) // 2]]
            raise RecognitionError(
                f"strand {2 * w.max() * cell * 1e3:.0f} mm wide at {g.hm.where(q)}: two strands "
                "side by side (touching), or a loop too tight to resolve"
            )


def _hanging(z: np.ndarray, tol: float) -> int:
    """How many of heights ``z`` (from a crossing outwards) descend from it: none rises more
    than ``tol`` above the lowest before it."""
    bad = np.flatnonzero(z > np.minimum.accumulate(z) + tol)
    return int(bad[0]) if len(bad) else len(z)


def _check_stacked(g: _Graph, crossings: dict[int, _Crossing], params: DepthParams) -> None:
    """Refuse a strand higher than ``stacked`` diameters that is not an over strand hanging from
    its crossing: such a strand lies on another one, which it hides.

    An over strand is held up only at the crossing, so from the crossing's exit it descends
    (never rises by more than ``height_tol``) as far as it is raised; a strand lying on another
    is supported along its length, so it is raised anywhere, flat or rising.
    """
    top = params.stacked * 2 * params.radius
    for k, e in enumerate(g.edges):
        if e is None or k in g.internal:
            continue
        path = np.asarray(e.path)
        z = _z_path(g.hm, path)
        (ea, over_a), (eb, over_b) = (_exit_at(g, crossings, k, end) for end in (True, False))
        lo = ea + (_hanging(z[ea:], params.height_tol) if over_a else 0)
        hi = (
            len(path)
            - eb
            - (_hanging(z[: len(path) - eb][::-1], params.height_tol) if over_b else 0)
        )
        # within a crossing the over strand is what is seen; beyond the hanging stretches, a
        # raised cell is a strand lying on another
        stacked = np.flatnonzero(z[lo:hi] > top) + lo if hi > lo else np.array([], dtype=int)
        if len(stacked) >= 3:
            raise RecognitionError(
                f"a strand lies on another along its length at {g.hm.where(path[stacked[0]])}: "
                "stacked strands cannot be told apart from above"
            )


def _exit_at(g: _Graph, crossings: dict[int, _Crossing], k: int, is_a: bool) -> tuple[int, bool]:
    """(exit index, over?) of edge ``k`` at its ``a`` (or ``b``) end: (0, False) if that end is
    not at a crossing."""
    e = g.edges[k]
    node = e.a if is_a else e.b
    if node not in g.cluster:
        return 0, False
    x = crossings[g.cluster[node]]
    return x.exit_index[(k, is_a)], (k, is_a) in x.over


def _z_path(hm: HeightMap, path: np.ndarray) -> np.ndarray:
    return hm.z[path[:, 0], path[:, 1]]


# -- 5. the chain ---------------------------------------------------------------------------------
def _z_at(hm: HeightMap, cells: np.ndarray) -> np.ndarray:
    ij = np.clip(np.rint(cells).astype(int), 0, np.array(hm.z.shape) - 1)
    return hm.z[ij[:, 0], ij[:, 1]]


def _chord(a: np.ndarray, b: np.ndarray, za: float, zb: float, x: _Crossing | None, over, params):
    """Points strictly between ``a`` and ``b`` with centre heights (over / under / pass)."""
    t = np.linspace(0, 1, 7)[1:-1]
    pts = a + t[:, None] * (b - a)
    z = za + t * (zb - za)
    if x is not None and x.over:
        top = x.z_over - params.radius
        z = np.maximum(z, top) if over else np.minimum(z, top - 2 * params.height_tol)
    return pts, z


def _walk(g: _Graph, crossings: dict[int, _Crossing], start: int, params: DepthParams):
    """Cells (M,2) and centre heights (M,) from end node ``start`` to the other end."""
    hm, r = g.hm, params.radius
    k = next(i for i, e in enumerate(g.edges) if e and i not in g.internal and start in (e.a, e.b))
    from_a = g.edges[k].a == start
    cells, zs, used, trim0 = [], [], set(), 0
    while True:
        if k in used:
            raise RecognitionError(
                f"the rope path repeats itself at {hm.where(g.edges[k].path[0])}"
            )
        used.add(k)
        e = g.edges[k]
        path = _outward(e, from_a)
        arrive = e.b if from_a else e.a
        if arrive in g.cluster:
            x = crossings[g.cluster[arrive]]
            trim1 = x.exit_index[(k, not from_a)]
        else:
            x, trim1 = None, 0
        piece = path[trim0 : len(path) - trim1]
        if len(piece) == 0:
            raise RecognitionError(f"crossings too close together at {hm.where(path[0])}")
        cells.append(piece)
        zs.append(_z_at(hm, piece) - r)
        if x is None:
            break
        nxt = x.partner[(k, not from_a)]
        trim0 = x.exit_index[nxt]
        nxt_path = _outward(g.edges[nxt[0]], nxt[1])
        b = nxt_path[trim0]
        zb = float(_z_at(hm, b[None])[0] - r)
        if x.inner:
            pts, z = x.inner[(k, not from_a)]
        else:
            pts, z = _chord(piece[-1], b, float(zs[-1][-1]), zb, x, nxt in x.over, params)
        cells.append(pts)
        zs.append(z)
        k, from_a = nxt
    alive = {i for i, e in enumerate(g.edges) if e is not None} - g.internal
    if used != alive:
        rest = g.edges[min(alive - used)]
        where = hm.where(rest.path[len(rest.path) // 2])
        raise RecognitionError(f"part of the rope is not reached from its ends at {where}")
    return np.vstack(cells), np.concatenate(zs)


def _tip(g: _Graph, cells: np.ndarray, params: DepthParams) -> np.ndarray:
    """Where the rope ends beyond the skeleton's last cell (marching along the end direction)."""
    r = params.radius / g.hm.cell
    back = cells[min(len(cells) - 1, int(round(1.5 * r)))]
    d = cells[0] - back
    d = d / (np.linalg.norm(d) or 1.0)
    p = cells[0].copy()
    for _ in range(int(4 * r) + 2):
        q = p + 0.5 * d
        i, j = int(round(q[0])), int(round(q[1]))
        if not (0 <= i < g.mask.shape[0] and 0 <= j < g.mask.shape[1]) or not g.mask[i, j]:
            break
        p = q
    thr_half = math.sqrt(max(0.0, 1.0 - (2 * params.level - 1) ** 2)) * r
    return p + (r - thr_half) * d


def _choose_end(hm: HeightMap, g: _Graph, initial_end, params) -> tuple[int, str]:
    if len(g.ends) != 2:
        where = ", ".join(hm.where(g.nodes[n][0]) for n in g.ends[:4])
        raise RecognitionError(
            f"found {len(g.ends)} rope ends, not 2 ({where or 'none'}): a strand broken by missing "
            "pixels, an end hidden under the rope, or more than one rope"
        )
    xy = [hm.xy(np.asarray(g.nodes[n][0], float)) for n in g.ends]
    if initial_end is not None:
        hint = np.asarray(initial_end, dtype=float)[:2]
        dist = [float(np.hypot(*(p - hint))) for p in xy]
        best = int(np.argmin(dist))
        if dist[best] > params.hint_radius:
            raise RecognitionError(
                f"no rope end within {params.hint_radius * 1e3:.0f} mm of the initial-end hint "
                f"({hint[0]:.3f}, {hint[1]:.3f}); the ends are at "
                + " and ".join(f"({p[0]:.3f}, {p[1]:.3f})" for p in xy)
            )
        return g.ends[best], "the end nearest the given hint"
    key = [(round(float(np.hypot(*p)), 4), float(p[0]), float(p[1])) for p in xy]
    return g.ends[
        0 if key[0] <= key[1] else 1
    ], "no hint: the end nearer the table origin (the robot base)"


def _smooth(chain: np.ndarray, spacing: float, window: int = 5) -> np.ndarray:
    """The chain without the pixel staircase: a moving average (ends kept), resampled every
    ``spacing`` along its length."""
    step = np.linalg.norm(np.diff(chain[:, :2], axis=0), axis=1)
    chain = chain[np.r_[True, step > 1e-9]]
    if len(chain) > window:
        kernel = np.ones(window) / window
        pad = window // 2
        ext = np.vstack([np.repeat(chain[:1], pad, 0), chain, np.repeat(chain[-1:], pad, 0)])
        avg = np.stack([np.convolve(ext[:, k], kernel, mode="valid") for k in range(3)], axis=1)
        avg[0], avg[-1] = chain[0], chain[-1]
        chain = avg
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(chain[:, :2], axis=0), axis=1))]
    s = np.linspace(0.0, arc[-1], max(2, int(arc[-1] / spacing) + 1))
    return np.stack([np.interp(s, arc, chain[:, k]) for k in range(3)], axis=1)


def recognize_depth(
    depth,
    K,
    pose,
    *,
    initial_end: tuple[float, float] | None = None,
    params: DepthParams = DepthParams(),
    surface: str = "plane",
) -> DepthResult:
    """The rope's centre line (table frame, from I) and its state, from one depth image.

    ``depth`` (H,W) metres along the optical axis (0: no return), ``K`` 3x3 intrinsics, ``pose``
    4x4 camera-to-table (camera x right, y down, z forward; table top z = 0, z up).
    ``initial_end`` (x, y) in table coordinates picks the I end; without it the end nearer the
    table origin is I. Raises :class:`RecognitionError` (naming a pixel) instead of guessing.
    """
    hm = height_map(depth, K, pose, params)
    g = _build_graph(hm, _rope_mask(hm, params), params)
    _detach_ends(g, params)
    crossings = {cid: _crossing(g, cid, params) for cid in sorted(g.branches)}
    start, rule = _choose_end(hm, g, initial_end, params)
    _check_widths(g, crossings, params)
    _check_stacked(g, crossings, params)
    cells, z = _walk(g, crossings, start, params)
    other = next(n for n in g.ends if n != start)
    tips = tuple(
        ends[0] if node in g.touching else _tip(g, ends, params)
        for node, ends in ((start, cells), (other, cells[::-1]))
    )
    cells = np.vstack([tips[0], cells, tips[1]])
    z = np.r_[z[0], z, z[-1]]
    chain = _smooth(np.c_[hm.xy(cells), np.maximum(z, 0.0)], 1.5 * hm.cell)
    state = recognize(chain, surface=surface)
    px = tuple(hm.pixel(hm.xy(q), zq) for x in crossings.values() for q, zq in x.points)
    return DepthResult(chain, state, (float(chain[0, 0]), float(chain[0, 1])), rule, px)


def orient(res: DepthResult, ends: tuple[np.ndarray, np.ndarray] | None):
    """(chain, state) with I chosen by the previous I and T positions ``ends`` (else as is)."""
    if ends is None:
        return res.chain, res.state
    a, b = res.chain[0, :2], res.chain[-1, :2]
    pi, pt = (np.asarray(e, dtype=float)[:2] for e in ends)
    d = [np.hypot(*(a - pi)), np.hypot(*(a - pt)), np.hypot(*(b - pi)), np.hypot(*(b - pt))]
    swap = int(np.argmin(d)) in (1, 2)  # the closest match labels both ends
    return (res.chain[::-1].copy(), res.state.reversed()) if swap else (res.chain, res.state)
