"""Depth image -> table-frame height map -> rope mask (steps 1 and 2 of ``docs/perception.md``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.morphology import remove_small_holes

from knotplan.geometry.recognize import RecognitionError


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
    end_turn: float = 90.0  # degrees: a strand past a rope end against it turns by less
    gap: float = 2.0  # skeleton ends closer than gap x diameter facing each other: one strand
    gap_angle: float = 60.0  # degrees: each end points at the other within this
    gap_level: float = 0.5  # ... if the surface between them is higher than gap_level x diameter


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


def _table_frame(depth: np.ndarray, K: np.ndarray, pose: np.ndarray, rows, cols, axes=(0, 1, 2)):
    """Table-frame coordinate images (``axes`` of x, y, z) of the window ``rows`` x ``cols``
    (written out per component: a matrix product would start BLAS threads, which cost more
    than the arithmetic)."""
    zc = depth[rows, cols]
    xc = ((np.arange(cols.start, cols.stop) - K[0, 2]) / K[0, 0])[None, :] * zc
    yc = ((np.arange(rows.start, rows.stop) - K[1, 2]) / K[1, 1])[:, None] * zc
    r, t = pose[:3, :3], pose[:3, 3]
    return [r[k, 0] * xc + r[k, 1] * yc + r[k, 2] * zc + t[k] for k in axes]


def height_map(depth, K, pose, params: DepthParams = DepthParams()) -> HeightMap:
    """The table-frame height map of the returns near the rope (step 1)."""
    depth, K, pose = _validate(depth, K, pose)
    valid = depth > 0
    if not valid.any():
        raise RecognitionError("the depth image has no returns")
    full = (slice(0, depth.shape[0]), slice(0, depth.shape[1]))
    (height,) = _table_frame(depth, K, pose, *full, axes=(2,))
    table_z = height[valid & (np.abs(height) < 0.01)][::7]  # every 7th: as good a median
    offset = float(np.median(table_z)) if len(table_z) > 100 else 0.0
    thr = params.level * 2 * params.radius
    above = height - offset
    rope = valid & (above > thr)
    rows, cols = np.nonzero(rope)
    if len(rows) == 0:
        raise RecognitionError(f"no rope in view: no return higher than {thr * 1e3:.1f} mm")
    tall = valid & (above >= params.max_height)
    if tall.any():
        tall = ndimage.binary_dilation(tall, iterations=8)
    _check_border(rope & ~tall)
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
    grid = median3(grid.astype(np.float32))
    return HeightMap(grid, float(lo[0]), float(lo[1]), cell, K, pose)


# the median of 9 values in 19 compare-exchanges (Paeth's network, as in Devillard's opt_med9)
_MED9 = (
    (1, 2), (4, 5), (7, 8), (0, 1), (3, 4), (6, 7), (1, 2), (4, 5), (7, 8), (0, 3),
    (5, 8), (4, 7), (3, 6), (1, 4), (2, 5), (4, 7), (4, 2), (6, 4), (4, 2),
)  # fmt: skip


def median3(z: np.ndarray) -> np.ndarray:
    """The 3x3 median of ``z`` (edges repeated), as ``ndimage.median_filter(z, 3,
    mode="nearest")`` but by a sorting network on whole arrays: ten times faster."""
    pad = np.pad(z, 1, mode="edge")
    h, w = z.shape
    v = [pad[i : i + h, j : j + w] for i in range(3) for j in range(3)]
    for a, b in _MED9:
        v[a], v[b] = np.minimum(v[a], v[b]), np.maximum(v[a], v[b])
    return v[4]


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


def rope_mask(hm: HeightMap, params: DepthParams) -> np.ndarray:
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


def z_path(hm: HeightMap, path: np.ndarray) -> np.ndarray:
    return hm.z[path[:, 0], path[:, 1]]


def z_at(hm: HeightMap, cells: np.ndarray) -> np.ndarray:
    ij = np.clip(np.rint(cells).astype(int), 0, np.array(hm.z.shape) - 1)
    return hm.z[ij[:, 0], ij[:, 1]]
