"""The chain: walked from the I end through the read junctions, ends extended, smoothed (step 5)."""

from __future__ import annotations

import math

import numpy as np

from knotplan.geometry.depth.heightmap import DepthParams, HeightMap, z_at
from knotplan.geometry.depth.junction import Crossing
from knotplan.geometry.depth.skeleton import SkeletonGraph, outward
from knotplan.geometry.recognize import RecognitionError


def _chord(a: np.ndarray, b: np.ndarray, za: float, zb: float, x: Crossing | None, over, params):
    """Points strictly between ``a`` and ``b`` with centre heights (over / under / pass)."""
    t = np.linspace(0, 1, 7)[1:-1]
    pts = a + t[:, None] * (b - a)
    z = za + t * (zb - za)
    if x is not None and x.over:
        top = x.z_over - params.radius
        z = np.maximum(z, top) if over else np.minimum(z, top - 2 * params.height_tol)
    return pts, z


def walk(g: SkeletonGraph, crossings: dict[int, Crossing], start: int, params: DepthParams):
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
        path = outward(e, from_a)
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
        zs.append(z_at(hm, piece) - r)
        if x is None:
            break
        nxt = x.partner[(k, not from_a)]
        trim0 = x.exit_index[nxt]
        nxt_path = outward(g.edges[nxt[0]], nxt[1])
        b = nxt_path[trim0]
        zb = float(z_at(hm, b[None])[0] - r)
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


def extend_tip(g: SkeletonGraph, cells: np.ndarray, params: DepthParams) -> np.ndarray:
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


def choose_end(hm: HeightMap, g: SkeletonGraph, initial_end, params) -> tuple[int, str]:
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


def smooth(chain: np.ndarray, spacing: float, window: int = 5) -> np.ndarray:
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
