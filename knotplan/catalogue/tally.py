"""Counts a build keeps while it writes (``knotplan stats`` reads them from the manifest)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: progress(phase, done, total, states_so_far): called often during a build.
Progress = Callable[[str, int, int, int], None]

_ENDS = ("inner", "outer")


class Tally:
    """Per-crossing state and shadow counts, endpoint-face counts and knot type counts."""

    def __init__(self, knots: tuple[str, ...] | None = None) -> None:
        """``knots``: the knot names in id order (default: every name the knot table can
        give, so that ids agree between tasks run in different processes)."""
        if knots is None:
            from knotplan.knots.fastknot import knot_names

            knots = knot_names()
        self.by_crossings: dict[int, int] = {}
        self.shadows_by_crossings: dict[int, int] = {}
        self.by_endpoints: dict[tuple[bool, bool], int] = {}
        self.knots: list[str] = list(knots)
        self._index: dict[str, int] = {k: i for i, k in enumerate(self.knots)}
        self.knot_counts = np.zeros(len(self.knots), np.int64)
        self.cheapest: dict[tuple[int, int], tuple[float, int]] = {}

    def cheapest_seen(self, n: int, knots: np.ndarray, costs: np.ndarray, ids: np.ndarray) -> None:
        """Remember, per knot id, the cheapest (cost, id) among these kink-free states."""
        keep = (knots >= 0) & np.isfinite(costs)
        if not keep.any():
            return
        k, c, i = knots[keep], costs[keep], ids[keep]
        order = np.lexsort((i, c, k))
        k, c, i = k[order], c[order], i[order]
        first = np.concatenate(([True], k[1:] != k[:-1]))
        for kk, cc, ii in zip(k[first], c[first], i[first], strict=True):
            self._best(int(kk), n, (float(cc), int(ii)))

    def _best(self, knot: int, n: int, value: tuple[float, int]) -> None:
        old = self.cheapest.get((knot, n))
        if old is None or value < old:
            self.cheapest[knot, n] = value

    def merge(self, other: Tally) -> None:
        """Add another tally's counts (same knot ids, as every task uses the default list)."""
        for mine, theirs in (
            (self.by_crossings, other.by_crossings),
            (self.shadows_by_crossings, other.shadows_by_crossings),
            (self.by_endpoints, other.by_endpoints),
        ):
            for k, v in theirs.items():
                mine[k] = mine.get(k, 0) + v
        for name in other.knots[len(self.knots) :]:
            self.knot_index(name)
        if other.knots != self.knots[: len(other.knots)]:
            raise ValueError("tallies with different knot ids")
        self.knot_counts[: len(other.knots)] += other.knot_counts
        for (knot, n), value in other.cheapest.items():
            self._best(knot, n, value)

    def knot_index(self, name: str) -> int:
        if name not in self._index:
            self._index[name] = len(self.knots)
            self.knots.append(name)
            self.knot_counts = np.concatenate((self.knot_counts, [0]))
        return self._index[name]

    def shadow(self, n: int, count: int = 1) -> None:
        self.shadows_by_crossings[n] = self.shadows_by_crossings.get(n, 0) + count

    def states(self, n: int, count: int, i_outer: bool, t_outer: bool) -> None:
        self.by_crossings[n] = self.by_crossings.get(n, 0) + count
        key = (bool(i_outer), bool(t_outer))
        self.by_endpoints[key] = self.by_endpoints.get(key, 0) + count

    def knots_seen(self, ids: np.ndarray) -> None:
        """Count knot ids (``-1`` = not closable is ignored)."""
        ids = ids[ids >= 0]
        if ids.size:
            self.knot_counts += np.bincount(ids, minlength=len(self.knots))[: len(self.knots)]

    def _cheapest_json(self) -> dict[str, dict[str, list]]:
        """{knot: {crossings: [cost, state id]}}: the cheapest kink-free state per level."""
        out: dict[str, dict[str, list]] = {}
        for (knot, n), (cost, sid) in sorted(self.cheapest.items()):
            out.setdefault(self.knots[knot], {})[str(n)] = [cost, sid]
        return out

    def as_json(self) -> dict:
        order = sorted(range(len(self.knots)), key=lambda i: (-self.knot_counts[i], self.knots[i]))
        return {
            "knots": self.knots,
            "stats": {
                "by_crossings": {str(n): c for n, c in sorted(self.by_crossings.items())},
                "shadows_by_crossings": {
                    str(n): c for n, c in sorted(self.shadows_by_crossings.items())
                },
                "by_knot": {
                    self.knots[i]: int(self.knot_counts[i]) for i in order if self.knot_counts[i]
                },
                "by_endpoints": {
                    f"I {_ENDS[i]}, T {_ENDS[t]}": c
                    for (i, t), c in sorted(self.by_endpoints.items())
                },
                "cheapest_kink_free": self._cheapest_json(),
            },
        }
