"""Following a strand's ridge where the mask or the skeleton loses it.

The rope mask (cells higher than ``level`` diameters) keeps touching strands apart, but a strand
whose top dips below that level for a few millimetres (a settled rope's link joint, a strand
pressed flatter at a bend) is cut in two there: the skeleton then has two ends facing each
other across the cut. :func:`bridge_gaps` follows the ridge across such a cut: two skeleton ends
closer than ``gap`` diameters, each pointing at the other (within ``gap_angle`` degrees), with
the surface between them everywhere higher than ``gap_level`` diameters (the rope is there, only
lower; a gap between two different rope pieces lies at table height), are one strand: the cells
along the line between them are added to the mask; so is the line from an end to a raised
strand it points at (the strand passes under it, pressed down beside it).

:func:`track` follows a strand's top step by step from a junction's exit, straight on by
direction where another strand lies over it, to the exit it reaches: a rope-end reading whose
strand turns more than the straight reading allows is accepted where the ridge confirms it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from skimage.morphology import skeletonize

from knotplan.geometry.depth.heightmap import DepthParams, HeightMap, z_at

__all__ = ["bridge_gaps", "skeleton_ends", "track"]

_RING = np.ones((3, 3), dtype=np.uint8)
_OFFSETS = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)], dtype=float)


def skeleton_ends(skel: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells (N,2) of the skeleton's end pixels and their outward unit directions (N,2).

    The direction of an end points from the mean of the skeleton pixels connected to it within
    ``reach`` cells towards the end: the way the strand was going when it stopped.
    """
    count = ndimage.convolve(skel.astype(np.uint8), _RING, mode="constant")
    ends = np.argwhere(skel & (count == 2))
    dirs = np.zeros((len(ends), 2))
    w = int(math.ceil(reach))
    for k, (i, j) in enumerate(ends):
        lo = (max(0, i - w), max(0, j - w))
        win = skel[lo[0] : i + w + 1, lo[1] : j + w + 1]
        labels, _ = ndimage.label(win, structure=_RING)
        own = np.argwhere(labels == labels[i - lo[0], j - lo[1]]) + lo
        own = own[np.hypot(*(own - (i, j)).T) <= reach]
        d = np.array([i, j], float) - own.mean(axis=0)
        norm = float(np.linalg.norm(d))
        dirs[k] = d / norm if norm > 0 else 0.0
    return ends.astype(float), dirs


def _facing(ends: np.ndarray, dirs: np.ndarray, gap: float, angle: float, near: float) -> list:
    """Pairs (i, j) of ends at most ``gap`` apart, each pointing at the other within ``angle``
    degrees (within 90 degrees, not away, if closer than ``near``: a cut at a sharp bend),
    nearest first."""
    pairs = []
    for i in range(len(ends)):
        v = ends[i + 1 :] - ends[i]
        dist = np.hypot(*v.T)
        for k in np.flatnonzero((dist <= gap) & (dist > 0)):
            u = v[k] / dist[k]
            j = i + 1 + int(k)
            cos = math.cos(math.radians(angle)) if dist[k] >= near else 0.0
            if dirs[i] @ u >= cos and dirs[j] @ -u >= cos:
                pairs.append((float(dist[k]), i, j))
    return [(i, j) for _, i, j in sorted(pairs)]


def _ridge_line(hm: HeightMap, a: np.ndarray, b: np.ndarray, low: float) -> np.ndarray | None:
    """Cells every half cell from ``a`` to ``b`` if the surface within a cell of each stays
    higher than ``low`` (the rope is there, only lower), else None."""
    n = max(2, int(math.ceil(2 * np.hypot(*(b - a)))) + 1)
    line = a + np.linspace(0, 1, n)[:, None] * (b - a)
    near = np.max([z_at(hm, line + off) for off in _OFFSETS], axis=0)
    return line if (near > low).all() else None


def _under_raised(hm, mask, end, d, reach: float, low: float, high: float):
    """The cell where the ray from skeleton ``end`` along ``d`` first reaches a surface higher
    than ``high`` (a raised strand, under which this one passes) within ``reach`` cells, having
    left the mask and never fallen to ``low``; None if it does not."""
    left = False
    for t in np.arange(0.5, reach, 0.5):
        q = end + t * d
        i, j = (int(v) for v in np.rint(q))
        if not (0 <= i < mask.shape[0] and 0 <= j < mask.shape[1]):
            return None
        left |= not mask[i, j]
        if hm.z[i, j] <= low:
            return None
        if left and hm.z[i, j] > high:
            return q
    return None


def bridge_gaps(hm: HeightMap, mask: np.ndarray, params: DepthParams) -> np.ndarray:
    """``mask`` with the cuts of a strand whose top dips below the mask level closed: between
    two skeleton ends facing each other, and from an end to a raised strand it points at (the
    strand passes under it, pressed lower beside it)."""
    diam = 2 * params.radius / hm.cell
    ends, dirs = skeleton_ends(skeletonize(mask), 1.5 * diam)
    low = params.gap_level * 2 * params.radius
    used: set[int] = set()
    lines = []
    for i, j in _facing(ends, dirs, params.gap * diam, params.gap_angle, 0.75 * diam):
        line = None if used & {i, j} else _ridge_line(hm, ends[i], ends[j], low)
        if line is not None:
            used |= {i, j}
            lines.append(line)
    high = params.stacked * 2 * params.radius
    for k in sorted(set(range(len(ends))) - used):
        hit = _under_raised(hm, mask, ends[k], dirs[k], params.gap * diam, low, high)
        if hit is not None:
            lines.append(_ridge_line(hm, ends[k], hit, low))
    lines = [q for q in lines if q is not None]
    if not lines:
        return mask
    out = mask.copy()
    cells = np.unique(np.rint(np.vstack(lines)).astype(int), axis=0)
    out[cells[:, 0], cells[:, 1]] = True
    # a one-cell line is enough for the skeleton; widen it where the rope is (thinning keeps it)
    grown = ndimage.binary_dilation(out & ~mask, structure=_RING) & (hm.z > low)
    return out | grown


def track(hm: HeightMap, start, heading, targets: dict, params: DepthParams, reach: float):
    """Follow the ridge from cell ``start`` along unit ``heading`` through a junction: the key
    of the first of ``targets`` (key -> (cell, outward unit direction)) reached, or None.

    Each step goes one cell ahead and moves sideways (at most half a cell, up to 0.6 radii
    looked at) to the highest surface across the way: the strand's top, where it is its own.
    Where the surface ahead is higher than the strand's own top by more than a radius, another
    strand lies over it: there it goes straight on, by direction only (the hidden part). A
    target is reached within 0.75 radii of its cell, going along its outward direction;
    the track ends without one where the mask ends or after ``reach`` cells.
    """
    r = params.radius / hm.cell
    p = np.asarray(start, dtype=float)
    d = np.asarray(heading, dtype=float)
    side = np.linspace(-0.6 * r, 0.6 * r, max(3, int(2.4 * r) | 1))
    level = float(z_at(hm, p[None])[0])
    for _ in range(int(reach)):
        ahead = p + d
        n = np.array([-d[1], d[0]])
        zs = z_at(hm, ahead + side[:, None] * n)
        if zs.max() > level + params.radius:
            q = ahead  # under another strand: straight on
        else:
            q = ahead + float(np.clip(side[int(np.argmax(zs))], -0.5, 0.5)) * n
            level = 0.8 * level + 0.2 * float(zs.max())
        i, j = (int(v) for v in np.rint(q))
        if not (0 <= i < hm.z.shape[0] and 0 <= j < hm.z.shape[1]):
            return None
        if hm.z[i, j] <= params.gap_level * 2 * params.radius:
            return None  # off the rope
        step = q - p
        d = 0.7 * d + 0.3 * step / (np.linalg.norm(step) or 1.0)
        d = d / (np.linalg.norm(d) or 1.0)
        p = q
        for key, (cell, out) in targets.items():
            if np.hypot(*(p - cell)) < 0.75 * r and d @ out > 0.5:
                return key
    return None
