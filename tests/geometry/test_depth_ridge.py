"""The pieces of depth recognition that need no rendering: the 3x3 median and the ridge tracker."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from knotplan.geometry.depth import DepthParams, HeightMap
from knotplan.geometry.depth.heightmap import median3
from knotplan.geometry.depth.ridge import bridge_gaps, track


def test_median3_is_the_3x3_median() -> None:
    rng = np.random.default_rng(0)
    for shape in ((1, 1), (2, 5), (9, 8), (60, 71)):
        z = rng.standard_normal(shape).astype(np.float32)
        assert np.array_equal(median3(z), ndimage.median_filter(z, size=3, mode="nearest"))


def _strands(cell=0.0015, n=120) -> np.ndarray:
    """A height map: a strand along i on the table (top 12 mm) and one along j raised over it
    (top 24 mm), crossing at the centre; round profiles 12 mm wide."""
    ax = (np.arange(n) - n / 2) * cell
    x, y = np.meshgrid(ax, ax, indexing="ij")
    lying = 0.006 + np.sqrt(np.clip(0.006**2 - y**2, 0, None))
    lying[np.abs(y) > 0.006] = 0.0
    over = 0.018 + np.sqrt(np.clip(0.006**2 - x**2, 0, None))
    over[np.abs(x) > 0.006] = 0.0
    return np.maximum(lying, over)


def _hm(z, cell=0.0015) -> HeightMap:
    return HeightMap(z.astype(np.float32), 0.0, 0.0, cell, np.eye(3), np.eye(4))


def test_track_goes_straight_under_a_raised_strand() -> None:
    hm = _hm(_strands())
    c, r = 60.0, 0.006 / 0.0015
    targets = {"far": (np.array([c + 3 * r, c]), np.array([1.0, 0.0])),
               "side": (np.array([c, c + 3 * r]), np.array([0.0, 1.0]))}  # fmt: skip
    start = np.array([c - 3 * r, c])
    assert track(hm, start, np.array([1.0, 0.0]), targets, DepthParams(), 10 * r) == "far"
    # over the raised strand's top: along its ridge, to the other side
    start = np.array([c, c - 3 * r])
    targets["side"] = (np.array([c, c + 3 * r]), np.array([0.0, 1.0]))
    assert track(hm, start, np.array([0.0, 1.0]), targets, DepthParams(), 10 * r) == "side"


def test_bridge_gaps_joins_a_cut_strand_not_two_pieces() -> None:
    profile = _strands()[0]  # across the strand lying along i: its round top
    rows = np.arange(120)[:, None]
    cut = (rows >= 58) & (rows < 62)
    for low, pieces in ((0.7, 1), (0.0, 2)):  # top at 8.4 mm there (cut in the mask), or table
        hm = _hm(np.where(cut, low, 1.0) * profile[None, :])
        mask = hm.z > 0.0096
        assert ndimage.label(mask)[1] == (2 if low else 2)  # the mask is cut either way
        assert ndimage.label(bridge_gaps(hm, mask, DepthParams()))[1] == pieces
