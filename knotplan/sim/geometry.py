"""Crossings and segments of a rope's point chain projected on the table.

A small stand-in for ``knotplan.geometry.recognize`` used by the motion primitives to find
"segment k" on the real rope, and by the tests to check over/under from heights.

Conventions follow ``docs/conventions.md``: the chain is ordered from the
initial endpoint ``I``; crossings are numbered by their first passage; segment ``i`` runs from
passage ``i-1`` to passage ``i`` (segment 1 starts at ``I``); left of a segment is left when
looking forward, i.e. the direction ``z x tangent``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Crossing",
    "arclength",
    "find_crossings",
    "passage_code",
    "point_at",
    "segment_bounds",
]


@dataclass(frozen=True)
class Crossing:
    """A crossing of the projected chain.

    ``s_first``/``s_second`` are the arclengths of the two passages (``s_first < s_second``),
    ``first_over`` whether the first passage is the upper strand (from the heights), ``eps``
    the local orientation sign(d_first x d_second), ``sign`` the knot-theory crossing sign,
    ``gap`` the height difference upper - lower (m).
    """

    s_first: float
    s_second: float
    xy: tuple[float, float]
    first_over: bool
    eps: int
    gap: float

    @property
    def sign(self) -> int:
        return self.eps if self.first_over else -self.eps


def arclength(points: np.ndarray) -> np.ndarray:
    """Cumulative arclength (N,) along the projected chain."""
    seg = np.linalg.norm(np.diff(np.asarray(points)[:, :2], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def find_crossings(points: np.ndarray) -> list[Crossing]:
    """All transverse self-intersections of the projected polyline, ordered by first passage."""
    pts = np.asarray(points, dtype=float)
    s = arclength(pts)
    a = pts[:-1, :2]
    d = pts[1:, :2] - a
    m = len(a)
    i, j = np.triu_indices(m, k=2)
    di, dj = d[i], d[j]
    den = di[:, 0] * dj[:, 1] - di[:, 1] * dj[:, 0]
    ok = np.abs(den) > 1e-12
    r = a[j] - a[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[:, 0] * dj[:, 1] - r[:, 1] * dj[:, 0]) / den
        v = (r[:, 0] * di[:, 1] - r[:, 1] * di[:, 0]) / den
    hit = ok & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    out = []
    for k in np.nonzero(hit)[0]:
        ii, jj, uu, vv = int(i[k]), int(j[k]), float(u[k]), float(v[k])
        z1 = pts[ii, 2] + uu * (pts[ii + 1, 2] - pts[ii, 2])
        z2 = pts[jj, 2] + vv * (pts[jj + 1, 2] - pts[jj, 2])
        cross = di[k, 0] * dj[k, 1] - di[k, 1] * dj[k, 0]
        xy = a[ii] + uu * di[k]
        out.append(
            Crossing(
                s_first=float(s[ii] + uu * (s[ii + 1] - s[ii])),
                s_second=float(s[jj] + vv * (s[jj + 1] - s[jj])),
                xy=(float(xy[0]), float(xy[1])),
                first_over=bool(z1 > z2),
                eps=1 if cross > 0 else -1,
                gap=float(abs(z1 - z2)),
            )
        )
    out.sort(key=lambda c: c.s_first)
    return out


def passage_code(points: np.ndarray) -> str:
    """Passages in order along the chain: crossing number, U/L, sign; e.g. ``1U- 1L-``.

    A straight string gives the empty string. This is the P-data (rows 2-4) in one line.
    """
    crossings = find_crossings(points)
    passages = []
    for n, c in enumerate(crossings, start=1):
        sg = "+" if c.sign > 0 else "-"
        passages.append((c.s_first, f"{n}{'U' if c.first_over else 'L'}{sg}"))
        passages.append((c.s_second, f"{n}{'L' if c.first_over else 'U'}{sg}"))
    passages.sort()
    return " ".join(p for _, p in passages)


def segment_bounds(points: np.ndarray) -> list[tuple[float, float]]:
    """Arclength interval of every segment 1..2n+1 (index 0 is segment 1)."""
    s = arclength(points)
    cuts = sorted(
        [c.s_first for c in find_crossings(points)] + [c.s_second for c in find_crossings(points)]
    )
    edges = [0.0, *cuts, float(s[-1])]
    return list(zip(edges[:-1], edges[1:], strict=True))


def point_at(points: np.ndarray, s_query: float) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, unit forward tangent in the table plane) at arclength ``s_query``."""
    pts = np.asarray(points, dtype=float)
    s = arclength(pts)
    s_query = float(np.clip(s_query, 0.0, s[-1]))
    xyz = np.array([np.interp(s_query, s, pts[:, k]) for k in range(3)])
    h = 0.02
    a = np.array([np.interp(max(s_query - h, 0), s, pts[:, k]) for k in range(2)])
    b = np.array([np.interp(min(s_query + h, s[-1]), s, pts[:, k]) for k in range(2)])
    t = b - a
    return xyz, t / (np.linalg.norm(t) + 1e-12)
