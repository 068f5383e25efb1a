"""The rope mask's skeleton as a graph: ends, junction clusters and the paths between them (step 3).

Short spurs are pruned; junctions joined by a short path, and forks joined by a raised path (one
strand lying on another: a shallow crossing), are merged into one cluster.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from skimage.morphology import skeletonize

from knotplan.geometry.depth.heightmap import DepthParams, HeightMap, z_path
from knotplan.geometry.recognize import RecognitionError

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
class Edge:
    a: int  # node ids at both ends
    b: int
    path: list[tuple[int, int]]  # pixels from a to b (node pixels included)

    @property
    def length(self) -> float:
        d = np.diff(np.asarray(self.path, dtype=float), axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


def _trace(adj) -> tuple[list[list[tuple[int, int]]], list[Edge]]:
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
    edges: list[Edge] = []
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
                edges.append(Edge(node_of[q], node_of[cur], path))
    if not nodes and adj:
        raise RecognitionError("the rope forms a closed loop without ends")
    return nodes, edges


@dataclass
class SkeletonGraph:
    hm: HeightMap
    mask: np.ndarray
    nodes: list[list[tuple[int, int]]]
    edges: list[Edge]
    ends: list[int]  # end node ids
    cluster: dict[int, int]  # junction node id -> cluster id
    internal: set[int]  # edges inside a cluster
    branches: dict[int, list[tuple[int, bool]]]  # cluster -> (edge, True if the edge's a end)
    touching: set = field(default_factory=set)  # end nodes of rope ends lying against a strand
    inside: np.ndarray | None = None  # distance of each cell to the mask's edge (cells)

    def copy(self) -> SkeletonGraph:
        """A copy whose node, edge, end and branch lists can be changed (cutting ends off)."""
        return SkeletonGraph(
            self.hm,
            self.mask,
            [list(n) for n in self.nodes],
            list(self.edges),
            list(self.ends),
            dict(self.cluster),
            set(self.internal),
            {c: list(b) for c, b in self.branches.items()},
            set(self.touching),
            self.inside,
        )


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


def _prune_folds(hm: HeightMap, nodes, edges, alive: set[int], params: DepthParams) -> set[int]:
    """Edge ids kept after cutting the spurs of folded tails.

    A rope tail folded back on itself (a hairpin whose arms touch near the bend) skeletonises
    as a fork: the arm to the tip and a spur to the bend both end at the same three-way
    junction. One rope has two ends, so where there are more and a three-way junction has two
    end paths with nothing raised on them or at the junction (no crossing there to read), the
    shorter end path is the spur: it is cut, and the junction becomes a pass.
    """
    alive = set(alive)
    low = params.stacked * 2 * params.radius
    while True:
        deg = _degrees(nodes, edges, alive)
        if int((deg == 1).sum()) <= 2:
            return alive
        forks = [n for n in range(len(nodes)) if deg[n] == 3]
        for n in forks:
            here = [k for k in alive if n in (edges[k].a, edges[k].b)]
            tails = [k for k in here if 1 in (deg[edges[k].a], deg[edges[k].b])]
            if len(tails) != 2:
                continue
            cells = np.vstack([np.asarray(edges[k].path) for k in tails] + [np.asarray(nodes[n])])
            if (z_path(hm, cells) > low).any():
                continue
            alive.discard(min(tails, key=lambda k: edges[k].length))
            break
        else:
            return alive


def build_graph(hm: HeightMap, mask: np.ndarray, params: DepthParams) -> SkeletonGraph:
    skel = skeletonize(mask)
    nodes, edges = _trace(_pixel_graph(skel))
    diam = 2 * params.radius / hm.cell
    alive = _prune(nodes, edges, params.spur * diam)
    alive = _prune_folds(hm, nodes, edges, alive, params)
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
    inside = ndimage.distance_transform_edt(mask)
    return SkeletonGraph(hm, mask, nodes, kept, ends, cluster, internal, branches, set(), inside)


def _overlap(hm: HeightMap, e: Edge, deg: np.ndarray, params: DepthParams) -> bool:
    """Two junctions of three strands joined by a path raised along its length: one strand lies
    on another there (a shallow crossing, whose skeleton splits into two forks)."""
    if deg[e.a] % 2 == 0 or deg[e.b] % 2 == 0:
        return False
    z = z_path(hm, np.asarray(e.path))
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


def outward(e: Edge, is_a: bool) -> np.ndarray:
    return np.asarray(e.path if is_a else e.path[::-1], dtype=float)


def first_beyond(path: np.ndarray, c: np.ndarray, r_exit: float) -> int | None:
    far = np.flatnonzero(np.hypot(*(path - c).T) >= r_exit)
    return int(far[0]) if len(far) else None
