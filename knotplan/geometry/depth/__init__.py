"""Shape recognition from one depth image: depth + intrinsics + camera pose -> point chain -> state.

Steps (rules, tolerances and the reasons in ``docs/perception.md``):

1. **Height map**: every pixel with a return is back-projected (``K``) and moved into the table
   frame (``pose``); the highest return per cell of a table-aligned grid (cell about one pixel's
   footprint) is kept, the table plane re-estimated from the returns near z = 0, single-cell
   holes filled from their neighbours, and a 3x3 median taken against noise.
2. **Rope mask**: cells higher than ``level`` times the rope diameter; anything taller than
   ``max_height`` is not rope (arm, gripper): refused if it comes near the rope, ignored if not.
   Where a strand's top dips below that level, the cut is followed along its ridge
   (:func:`knotplan.geometry.depth.ridge.bridge_gaps`).
3. **Skeleton** (scikit-image) -> a pixel graph -> ends, junctions and the paths between them;
   short spurs are pruned; junctions joined by short paths, and forks joined by a raised path
   (one strand lying on another: a shallow crossing), merged into one cluster.
4. **Crossings**: four stubs are a crossing, paired straight across (opposite in cyclic order),
   over/under from the heights of each strand just outside the other's footprint (the over
   strand raised on both sides). Six or eight stubs are two or three crossings, paired by
   straight continuation (exactly one pairing must exist). An odd count is a rope end lying
   against a strand: its readings (straight, or bent along a ridge the tracker follows, none
   with its tip by a raised strand) at all such junctions are tried together, and all that
   walk must agree on the state. Anything else
   (no or several readings, strands side by side, a height difference below ``height_tol``)
   raises :class:`RecognitionError` naming the pixel.
5. **Chain**: walked from the initial end (the hint's nearest end, else the end nearer the table
   origin), straight chords through crossings, centre heights = surface height - radius, the
   hidden under strand interpolated; then :func:`knotplan.geometry.recognize.recognize`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from knotplan.core.diagram import Diagram
from knotplan.geometry.depth.checks import check_stacked, check_widths
from knotplan.geometry.depth.heightmap import DepthParams, HeightMap, height_map, rope_mask
from knotplan.geometry.depth.junction import detach_end, end_readings, read_crossing
from knotplan.geometry.depth.ridge import bridge_gaps
from knotplan.geometry.depth.skeleton import build_graph
from knotplan.geometry.depth.walk import choose_end, extend_tip, smooth, walk
from knotplan.geometry.layout import resample_count
from knotplan.geometry.recognize import RecognitionError, recognize

__all__ = [
    "DepthParams",
    "DepthResult",
    "HeightMap",
    "RecognitionError",
    "height_map",
    "orient",
    "orient_like",
    "recognize_depth",
]

DEFAULT_PARAMS = DepthParams()
MAX_READINGS = 16  # combinations of rope-end readings tried


@dataclass(frozen=True)
class DepthResult:
    """The recovered centre line (from I), its state, and how the I end was chosen."""

    chain: np.ndarray
    state: Diagram
    initial_end: tuple[float, float]
    end_rule: str
    crossings_px: tuple[tuple[int, int], ...]


def recognize_depth(
    depth,
    K,
    pose,
    *,
    initial_end: tuple[float, float] | None = None,
    params: DepthParams = DEFAULT_PARAMS,
    surface: str = "plane",
) -> DepthResult:
    """The rope's centre line (table frame, from I) and its state, from one depth image.

    ``depth`` (H,W) metres along the optical axis (0: no return), ``K`` 3x3 intrinsics, ``pose``
    4x4 camera-to-table (camera x right, y down, z forward; table top z = 0, z up).
    ``initial_end`` (x, y) in table coordinates picks the I end; without it the end nearer the
    table origin is I. Raises :class:`RecognitionError` (naming a pixel) instead of guessing.
    """
    hm = height_map(depth, K, pose, params)
    g = build_graph(hm, bridge_gaps(hm, rope_mask(hm, params), params), params)
    options = end_readings(g, params)
    combos = list(itertools.islice(itertools.product(*options.values()), MAX_READINGS + 1))
    if len(combos) > MAX_READINGS:
        c = next(iter(options))
        raise RecognitionError(
            f"rope ends against strands at {len(options)} junctions ({hm.where(g.nodes[c][0])} "
            f"and more): more than {MAX_READINGS} readings"
        )
    results, first = [], None
    for combo in combos:
        gc = g.copy()
        for cid, reading in zip(options, combo, strict=True):
            detach_end(gc, cid, reading)
        try:
            results.append(_read(gc, initial_end, params, surface))
        except RecognitionError as exc:
            first = first or exc
    if not results:
        raise first
    s0 = results[0].state
    if any(res.state not in (s0, s0.reversed()) for res in results[1:]):
        c = next(iter(options))
        raise RecognitionError(
            f"a rope end against a strand at {hm.where(g.nodes[c][0])}: {len(results)} readings "
            "of the rope ends give different states"
        )
    return results[0]


def _read(g, initial_end, params: DepthParams, surface: str) -> DepthResult:
    """The chain and state of skeleton graph ``g`` whose rope ends are cut off (step 4, 5)."""
    hm = g.hm
    crossings = {cid: read_crossing(g, cid, params) for cid in sorted(g.branches)}
    start, rule = choose_end(hm, g, initial_end, params)
    check_widths(g, crossings, params)
    check_stacked(g, crossings, params)
    cells, z = walk(g, crossings, start, params)
    other = next(n for n in g.ends if n != start)
    tips = tuple(
        ends[0] if node in g.touching else extend_tip(g, ends, params)
        for node, ends in ((start, cells), (other, cells[::-1]))
    )
    cells = np.vstack([tips[0], cells, tips[1]])
    z = np.r_[z[0], z, z[-1]]
    chain = smooth(np.c_[hm.xy(cells), np.maximum(z, 0.0)], 1.5 * hm.cell)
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
    return _oriented(res, int(np.argmin(d)) in (1, 2))  # the closest match labels both ends


def orient_like(res: DepthResult, previous: np.ndarray | None):
    """(chain, state) with I chosen so that the chain runs as ``previous`` (the last chain
    seen of this rope) does, else as is.

    The two ways are scored by the mean distance between points at equal fractions of the
    two chains' lengths. A primitive moves one end and the rope it carries, and the rest lies
    where it lay, so this holds where the two ends lie close together or both shifted, which
    the ends alone (:func:`orient`) cannot tell apart: after the overhand's second move the
    ends are about 5 cm apart, and an under-crossing that drags the rope moves both."""
    if previous is None or len(previous) < 2:
        return res.chain, res.state
    a, b = resample_count(res.chain, 64), resample_count(previous, 64)
    ahead = np.linalg.norm(a - b, axis=1).mean()
    back = np.linalg.norm(a[::-1] - b, axis=1).mean()
    return _oriented(res, back < ahead)


def _oriented(res: DepthResult, swap: bool):
    """(chain, state) of ``res``, both reversed if ``swap``."""
    return (res.chain[::-1].copy(), res.state.reversed()) if swap else (res.chain, res.state)
