"""Whole-rope refusals after the junctions are read: strands side by side, strands lying on
others."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from knotplan.geometry.depth.heightmap import DepthParams, z_path
from knotplan.geometry.depth.junction import Crossing
from knotplan.geometry.depth.skeleton import SkeletonGraph
from knotplan.geometry.recognize import RecognitionError


def check_widths(g: SkeletonGraph, crossings: dict[int, Crossing], params: DepthParams) -> None:
    """Refuse a strand wider than one rope away from crossings: two strands side by side."""
    dt = g.inside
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


def check_stacked(g: SkeletonGraph, crossings: dict[int, Crossing], params: DepthParams) -> None:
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
        z = z_path(g.hm, path)
        (ea, over_a), (eb, over_b) = (exit_at(g, crossings, k, end) for end in (True, False))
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


def exit_at(
    g: SkeletonGraph, crossings: dict[int, Crossing], k: int, is_a: bool
) -> tuple[int, bool]:
    """(exit index, over?) of edge ``k`` at its ``a`` (or ``b``) end: (0, False) if that end is
    not at a crossing."""
    e = g.edges[k]
    node = e.a if is_a else e.b
    if node not in g.cluster:
        return 0, False
    x = crossings[g.cluster[node]]
    return x.exit_index[(k, is_a)], (k, is_a) in x.over
