"""Recognise the string state of a 3D point chain (the paper's point chain model).

The chain is projected onto the table (xy); the crossings of the projected polyline are found by
uniform-grid bucketing of segment bounding boxes (vectorised, O(N + pairs)); passages are ordered by
arc length, over/under comes from the interpolated heights, ``eps`` from the 2D directions and the
outer face from a ray cast from beyond the chain. Rules and tolerances: ``docs/geometry.md``.

>>> import numpy as np
>>> t = np.linspace(0, 1, 50)
>>> recognize(np.c_[t, 0 * t, 0 * t]).face_list_text()
'F1(1)'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from knotplan.core.diagram import Diagram, dart
from knotplan.errors import KnotplanError
from knotplan.inputs import check_file_size, load_json_bounded
from knotplan.limits import MAX_CHAIN_POINTS, MAX_INPUT_BYTES

__all__ = [
    "PointChainError",
    "RecognitionError",
    "Passages",
    "find_passages",
    "face_dart_at",
    "load_points",
    "recognize",
]

HEIGHT_TOL = 2e-3  # m: least height difference between the two strands at a crossing
MIN_GAP = 1e-3  # m: least arc length (xy) between two passages, or a passage and an endpoint
TOUCH_TOL = 1e-6  # m: strands closer than this in the projection without crossing "touch"
MIN_ANGLE = 1.0  # degrees: least angle between strands at a crossing, and for a fold-back


class RecognitionError(KnotplanError):
    """A point chain whose projection is degenerate: no state can be read from it reliably."""


class PointChainError(RecognitionError):
    """Input that is not a point chain: wrong shape, too few points, NaN, unreadable file."""


@dataclass(frozen=True)
class Passages:
    """Crossings of a projected chain, one row per passage in order along the chain.

    ``seg`` polyline segment index, ``t`` parameter on it, ``s`` arc length (xy), ``other`` the
    row of the same crossing's other passage, ``cross`` a crossing id (row of its first passage).
    """

    seg: np.ndarray
    t: np.ndarray
    s: np.ndarray
    other: np.ndarray
    cross: np.ndarray
    xy: np.ndarray  # the (cleaned) projected chain the rows refer to
    arc: np.ndarray  # cumulative arc length at each point of ``xy``


# -- input ----------------------------------------------------------------------------------------
def _as_chain(points: np.ndarray) -> np.ndarray:
    """Validate an (N,3) finite float array with at least two points."""
    try:
        a = np.asarray(points, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise PointChainError(f"point chain is not a numeric array: {exc}") from None
    if a.ndim != 2 or a.shape[1] != 3:
        raise PointChainError(f"point chain must have shape (N, 3), got {a.shape}")
    if len(a) > MAX_CHAIN_POINTS:
        raise _too_many(len(a))
    if len(a) < 2:
        raise PointChainError(f"point chain needs at least 2 points, got {len(a)}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        raise PointChainError(f"point {int(np.argmax(bad))} is not finite (NaN or inf)")
    return a


def _merge_close(a: np.ndarray, tol: float) -> np.ndarray:
    """Drop points closer than ``tol`` in xy to the previous kept point (the first one stays)."""
    step = np.hypot(*(a[1:, :2] - a[:-1, :2]).T)
    if (step >= tol).all():
        return a
    keep = [0]
    for k in range(1, len(a)):
        if math.hypot(*(a[k, :2] - a[keep[-1], :2])) >= tol:
            keep.append(k)
    if len(keep) > 1 and math.hypot(*(a[-1, :2] - a[keep[-1], :2])) < tol:
        keep[-1] = len(a) - 1  # keep the real terminal endpoint
    if len(keep) < 2:
        raise PointChainError("point chain has zero length in the table plane")
    return a[keep]


def load_points(path: str | Path) -> np.ndarray:
    """Read an (N,3) chain from ``.csv`` (header optional), ``.npy`` (no pickles) or ``.json``.

    Files over MAX_INPUT_BYTES, JSON nested deeper than MAX_JSON_DEPTH and chains of more than
    MAX_CHAIN_POINTS points are refused before anything large is allocated.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix not in (".npy", ".json", ".csv", ".txt"):
            raise PointChainError(f"{path}: unknown point file type {suffix!r} (csv, npy, json)")
        check_file_size(path, MAX_INPUT_BYTES, "point chain")
        if suffix == ".npy":
            data = _read_npy(path)
        elif suffix == ".json":
            obj = load_json_bounded(path.read_bytes(), str(path), PointChainError)
            data = obj.get("points") if isinstance(obj, dict) else obj
            if data is None:
                raise PointChainError(f"{path}: JSON object has no 'points'")
        else:
            data = _read_csv(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PointChainError(f"{path}: {exc.strerror or exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise PointChainError(f"{path}: cannot read points: {exc}") from None
    if isinstance(data, list) and len(data) > MAX_CHAIN_POINTS:
        raise _too_many(len(data))
    return _as_chain(data)


def _too_many(n: int) -> PointChainError:
    return PointChainError(
        f"point chain has {n:,} points, more than the limit of {MAX_CHAIN_POINTS:,}"
    )


def _read_npy(path: Path) -> np.ndarray:
    """An .npy array whose header (shape, dtype) is checked before the data is read."""
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            readers = {
                (1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0,
            }
            if version not in readers:
                raise PointChainError(f"{path}: unsupported .npy version {version}")
            shape, _fortran, dtype = readers[version](f)
        except PointChainError:
            raise
        except Exception as exc:  # numpy's header parser raises many types on bad headers
            raise PointChainError(
                f"{path}: not a valid .npy header ({type(exc).__name__})"
            ) from None
    if dtype.hasobject:
        raise PointChainError(f"{path}: .npy holds Python objects (never unpickled)")
    count = math.prod(shape)
    if count > 3 * MAX_CHAIN_POINTS:
        raise _too_many(count // 3 if len(shape) == 2 else count)
    if count * dtype.itemsize > path.stat().st_size:
        raise PointChainError(f"{path}: .npy header claims more data than the file holds")
    return np.load(path, allow_pickle=False)


def _read_csv(text: str) -> list[list[float]]:
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if len(rows) > MAX_CHAIN_POINTS:
            raise _too_many(len(rows))
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c for c in line.replace(",", " ").replace(";", " ").split()]
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            if rows:
                raise PointChainError(f"line {n}: not numbers: {line[:40]!r}") from None
            continue  # a header line
    return rows


# -- crossings ------------------------------------------------------------------------------------
def _cross2(ax, ay, bx, by):
    return ax * by - ay * bx


def _candidate_pairs(xy: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """Segment pairs (i < j-1) whose padded bounding boxes share a grid cell."""
    a, b = xy[:-1], xy[1:]
    m = len(a)
    lo = np.minimum(a, b) - pad
    hi = np.maximum(a, b) + pad
    ext = float(np.max(hi.max(axis=0) - lo.min(axis=0)))
    seglen = np.hypot(*(b - a).T)
    h = max(float(seglen.mean()), ext / max(1.0, math.sqrt(m)) * 0.25, 1e-300)
    origin = lo.min(axis=0)
    while True:
        i0 = np.floor((lo - origin) / h).astype(np.int64)
        i1 = np.floor((hi - origin) / h).astype(np.int64)
        nx, ny = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        cnt = nx * ny
        if cnt.sum() <= 8 * m + 64:
            break
        h *= 2.0
    seg = np.repeat(np.arange(m), cnt)
    start = np.cumsum(cnt) - cnt
    local = np.arange(int(cnt.sum())) - np.repeat(start, cnt)
    cx = i0[seg, 0] + local // ny[seg]
    cy = i0[seg, 1] + local % ny[seg]
    key = cx * (int(i1[:, 1].max()) + 2) + cy
    order = np.argsort(key, kind="stable")
    key, seg = key[order], seg[order]
    total = len(key)
    newgrp = np.r_[True, key[1:] != key[:-1]]
    gstart = np.flatnonzero(newgrp)
    gend = np.r_[gstart[1:], total]
    end_of = np.repeat(gend, np.diff(np.r_[gstart, total]))
    npair = end_of - 1 - np.arange(total)
    first = np.repeat(np.arange(total), npair)
    pstart = np.cumsum(npair) - npair
    second = first + 1 + (np.arange(int(npair.sum())) - np.repeat(pstart, npair))
    si, sj = seg[first], seg[second]
    i, j = np.minimum(si, sj), np.maximum(si, sj)
    keep = j - i >= 2
    code = np.unique(i[keep] * m + j[keep])
    return code // m, code % m


def _seg_dist(p, r, q, s):
    """Distance between segments p+t*r and q+u*s that do not intersect, with the parameters."""
    best = np.full(len(p), np.inf)
    bt, bu = np.zeros(len(p)), np.zeros(len(p))
    for swap in (False, True):
        a, d, o, e = (q, s, p, r) if swap else (p, r, q, s)
        for end in (0.0, 1.0):
            pt = o + end * e
            dd = np.einsum("ij,ij->i", d, d)
            t = np.clip(np.einsum("ij,ij->i", pt - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
            dist = np.hypot(*(a + t[:, None] * d - pt).T)
            better = dist < best
            best = np.where(better, dist, best)
            tt, uu = (np.full(len(p), end), t) if swap else (t, np.full(len(p), end))
            bt, bu = np.where(better, tt, bt), np.where(better, uu, bu)
    return best, bt, bu


def find_passages(
    xy: np.ndarray,
    *,
    min_gap: float = MIN_GAP,
    touch_tol: float = TOUCH_TOL,
    min_angle: float = MIN_ANGLE,
) -> Passages:
    """All transversal self-crossings of the 2D polyline ``xy``, checked for degeneracy.

    Vertex/segment side tests treat an exact zero as "left", consistently for every segment, so a
    crossing through a vertex is counted once and a touch at a vertex 0 or 2 times (then caught by
    ``min_gap``). Raises :class:`RecognitionError` on touching, collinear or too-close pieces.
    """
    xy = np.asarray(xy, dtype=float)
    seglen = np.hypot(*(xy[1:] - xy[:-1]).T)
    arc = np.r_[0.0, np.cumsum(seglen)]
    sin_min = math.sin(math.radians(min_angle))
    _check_fold_back(xy, seglen, min_angle)
    i, j = _candidate_pairs(xy, touch_tol)
    P = xy
    ri = P[i + 1] - P[i]
    rj = P[j + 1] - P[j]
    # Side of each endpoint of one segment w.r.t. the other: same operands for shared vertices.
    o_j0 = _cross2(ri[:, 0], ri[:, 1], *(P[j] - P[i]).T) >= 0
    o_j1 = _cross2(ri[:, 0], ri[:, 1], *(P[j + 1] - P[i]).T) >= 0
    o_i0 = _cross2(rj[:, 0], rj[:, 1], *(P[i] - P[j]).T) >= 0
    o_i1 = _cross2(rj[:, 0], rj[:, 1], *(P[i + 1] - P[j]).T) >= 0
    hit = (o_j0 != o_j1) & (o_i0 != o_i1)
    # Near-parallel pieces: the side tests above are at the mercy of rounding, so such a pair
    # counts only if the pieces really meet (then it is a degenerate crossing, refused below).
    den_all = _cross2(ri[:, 0], ri[:, 1], rj[:, 0], rj[:, 1])
    flat = hit & (np.abs(den_all) < sin_min * seglen[i] * seglen[j])
    if flat.any():
        dist, _, _ = _seg_dist(P[i[flat]], ri[flat], P[j[flat]], rj[flat])
        hit[np.flatnonzero(flat)[dist >= touch_tol]] = False
    ci, cj, ri_h, rj_h = i[hit], j[hit], ri[hit], rj[hit]
    den = den_all[hit]
    qp = P[cj] - P[ci]
    lens = seglen[ci] * seglen[cj]
    bad = np.abs(den) < sin_min * lens
    if bad.any():
        k = int(np.argmax(bad))
        raise RecognitionError(
            f"strands cross at an angle below {min_angle} deg near point {int(ci[k])} "
            f"(near-collinear pieces {int(ci[k])} and {int(cj[k])})"
        )
    t = np.clip(_cross2(qp[:, 0], qp[:, 1], rj_h[:, 0], rj_h[:, 1]) / den, 0.0, 1.0)
    u = np.clip(_cross2(qp[:, 0], qp[:, 1], ri_h[:, 0], ri_h[:, 1]) / den, 0.0, 1.0)
    s1 = arc[ci] + t * seglen[ci]
    s2 = arc[cj] + u * seglen[cj]
    _check_touching(P, i[~hit], j[~hit], arc, seglen, s1, s2, touch_tol, min_gap)
    return _along_the_chain(np.r_[ci, cj], np.r_[t, u], np.r_[s1, s2], P, arc, min_gap)


def _check_fold_back(xy: np.ndarray, seglen: np.ndarray, min_angle: float) -> None:
    """Fold-back: neighbouring pieces anti-parallel within ``min_angle`` overlap in the
    projection, so no crossing there can be read; :class:`RecognitionError` if any do."""
    sin_min = math.sin(math.radians(min_angle))
    d = xy[1:] - xy[:-1]
    if len(d) >= 2:
        dots = np.einsum("ij,ij->i", d[:-1], d[1:])
        crs = np.abs(_cross2(d[:-1, 0], d[:-1, 1], d[1:, 0], d[1:, 1]))
        fold = (dots < 0) & (crs <= sin_min * seglen[:-1] * seglen[1:])
        if fold.any():
            k = int(np.argmax(fold)) + 1
            raise RecognitionError(
                f"chain folds back on itself at point {k} (turn within {min_angle} deg of 180)"
            )


def _along_the_chain(
    seg: np.ndarray, par: np.ndarray, s: np.ndarray, P: np.ndarray, arc: np.ndarray, min_gap: float
) -> Passages:
    """The passages in order along the chain: ``seg``/``par``/``s`` hold the first passage of
    each crossing, then the second (same order); checked to lie ``min_gap`` apart."""
    ncross = len(seg) // 2
    order = np.lexsort((par, seg))
    rank = np.empty(2 * ncross, dtype=np.int64)
    rank[order] = np.arange(2 * ncross)
    other_raw = np.r_[np.arange(ncross, 2 * ncross), np.arange(ncross)]
    other = rank[other_raw[order]]
    s_sorted = s[order]
    _check_gaps(s_sorted, arc[-1], P, seg[order], min_gap)
    cross = np.minimum(np.arange(2 * ncross), other)
    return Passages(seg[order], par[order], s_sorted, other, cross, P, arc)


def _check_touching(P, i, j, arc, seglen, s1, s2, touch_tol, min_gap) -> None:
    """Raise if two non-crossing pieces come within ``touch_tol`` away from any crossing."""
    if len(i) == 0:
        return
    dist, t, u = _seg_dist(P[i], P[i + 1] - P[i], P[j], P[j + 1] - P[j])
    near = dist < touch_tol
    if not near.any():
        return
    a = arc[i[near]] + t[near] * seglen[i[near]]
    b = arc[j[near]] + u[near] * seglen[j[near]]
    local = np.abs(b - a) < min_gap  # a tight bend, not two strands
    if len(s1):
        at_x = (np.abs(a[:, None] - s1[None]) < min_gap) & (np.abs(b[:, None] - s2[None]) < min_gap)
        local |= at_x.any(axis=1)
    if (~local).any():
        k = int(np.flatnonzero(~local)[0])
        x, y = P[i[near][k]]
        raise RecognitionError(
            f"strands touch without crossing near ({x:.4g}, {y:.4g}): closer than {touch_tol:g}"
        )


def _check_gaps(s: np.ndarray, length: float, P: np.ndarray, seg: np.ndarray, min_gap: float):
    if len(s) == 0:
        return
    gaps = np.diff(np.r_[0.0, s, length])
    if (gaps >= min_gap).all():
        return
    k = int(np.argmin(gaps))
    if k == 0 or k == len(s):
        raise RecognitionError(
            f"a crossing lies {gaps[k]:.3g} from an endpoint along the chain "
            f"(< min_gap {min_gap:g})"
        )
    x, y = P[seg[k]]
    raise RecognitionError(
        f"two crossings lie {gaps[k]:.3g} apart along the chain near ({x:.4g}, {y:.4g}) "
        f"(< min_gap {min_gap:g}): touching strands or a triple point"
    )


# -- faces ----------------------------------------------------------------------------------------
def face_dart_at(pas: Passages, point: tuple[float, float]) -> int | None:
    """A dart of the face holding ``point`` (not on the chain), or None if it is unbounded.

    Casts a ray from ``point`` towards -x; the first piece hit has the point on its +x side.
    """
    xy = pas.xy
    x0, y0 = float(point[0]), float(point[1])
    above = xy[:, 1] > y0
    k = np.flatnonzero(above[:-1] != above[1:])
    if len(k) == 0:
        return None
    a, b = xy[k], xy[k + 1]
    t = (y0 - a[:, 1]) / (b[:, 1] - a[:, 1])
    x = a[:, 0] + t * (b[:, 0] - a[:, 0])
    left = x < x0
    if not left.any():
        return None
    k, t, x = k[left], t[left], x[left]
    best = int(np.argmax(x))
    s_hit = pas.arc[k[best]] + t[best] * (pas.arc[k[best] + 1] - pas.arc[k[best]])
    segment = 1 + int(np.searchsorted(pas.s, s_hit))
    going_up = xy[k[best] + 1, 1] > xy[k[best], 1]
    return dart(segment, not going_up)  # +x side is the right side of an upward piece


def _outer_dart(pas: Passages) -> int:
    """A dart of the unbounded face: ray from beyond the rightmost point, avoiding crossings."""
    xy = pas.xy
    span = float(np.ptp(xy[:, 1])) or 1.0
    k = int(np.argmax(xy[:, 0]))
    far = float(xy[:, 0].max()) + 1.0 + float(np.ptp(xy[:, 0]))
    ys = np.unique(xy[:, 1])
    cands = [xy[k, 1] + f * span for f in (1e-3, -1e-3, 1e-2, -1e-2, 0.1, -0.1)]
    cands += list((ys[1:] + ys[:-1]) / 2)[:50]
    for y0 in cands:
        above = xy[:, 1] > y0
        hits = np.flatnonzero(above[:-1] != above[1:])
        if len(hits) == 0:
            continue
        a, b = xy[hits], xy[hits + 1]
        x = a[:, 0] + (y0 - a[:, 1]) / (b[:, 1] - a[:, 1]) * (b[:, 0] - a[:, 0])
        xs = np.sort(x)
        if len(xs) > 1 and xs[-1] - xs[-2] < 1e-9 * (1.0 + abs(xs[-1])):
            continue  # the ray meets a crossing point: ambiguous side, try another height
        d = face_dart_at(pas, (far, y0))
        if d is not None:
            return d
    if len(pas.s) == 0:
        return 0
    raise RecognitionError("cannot find the outer face (all trial rays are degenerate)")


# -- recognition ----------------------------------------------------------------------------------
def recognize(
    points: np.ndarray,
    *,
    tol: float = HEIGHT_TOL,
    surface: str = "plane",
    min_gap: float = MIN_GAP,
    touch_tol: float = TOUCH_TOL,
    min_angle: float = MIN_ANGLE,
) -> Diagram:
    """The state of an (N,3) chain ordered from the initial endpoint (z = height, metres).

    Raises :class:`PointChainError` for bad input and :class:`RecognitionError` for degenerate
    geometry (see ``docs/geometry.md``); never guesses.
    """
    if surface not in ("plane", "sphere"):
        raise PointChainError(f"surface must be 'plane' or 'sphere', not {surface!r}")
    a = _merge_close(_as_chain(points), touch_tol)
    pas = find_passages(a[:, :2], min_gap=min_gap, touch_tol=touch_tol, min_angle=min_angle)
    z = a[pas.seg, 2] + pas.t * (a[pas.seg + 1, 2] - a[pas.seg, 2])
    dz = z - z[pas.other]
    low = np.abs(dz) < tol
    if low.any():
        q = int(np.argmax(low))
        x, y = a[pas.seg[q], :2]
        raise RecognitionError(
            f"crossing near ({x:.4g}, {y:.4g}): strand heights differ by {abs(dz[q]):.3g} "
            f"< tol {tol:g}, over/under unknown"
        )
    xy = a[:, :2]
    direc = xy[pas.seg + 1] - xy[pas.seg]
    eps: dict[int, int] = {}
    for q in range(len(pas.s)):
        o = int(pas.other[q])
        if q < o:
            c = _cross2(direc[q, 0], direc[q, 1], direc[o, 0], direc[o, 1])
            eps[q] = 1 if c > 0 else -1
    word = [int(c) for c in pas.cross]
    over = [bool(v) for v in dz > 0]
    outer = None if surface == "sphere" else _outer_dart(pas)
    return Diagram.from_passages(word, over, eps, outer)


def recognize_code(points: np.ndarray) -> str:
    """Canonical code of the state recognised from a chain (raises on failure)."""
    from knotplan.core.canonical import canonical_code

    return canonical_code(recognize(np.asarray(points, dtype=float)))
