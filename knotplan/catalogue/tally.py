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
            },
        }
