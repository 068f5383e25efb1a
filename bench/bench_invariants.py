"""Time Jones + identification per diagram on random 6-crossing planar closures.

Usage: PYTHONPATH=. python bench/bench_invariants.py [n_crossings] [count]. Diagrams are random
sphere-realisable Gauss codes with random over/under and signs, kink-free (so nothing reduces
away). Prints microseconds per diagram: cold on distinct closures (caches cleared, every call a
miss: kink check + canonical key + vectorised state sum + table lookup), cold on the sampled
stream (repeats hit the cache), warm (everything cached).
"""

from __future__ import annotations

import random
import sys
import time

from knotplan.knots import invariants as inv


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 6
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
    rng = random.Random(1)
    stream = [inv.random_planar_diagram(rng, n, kink_free=True) for _ in range(count)]
    unique = {inv.canonical_key(*d): d for d in stream}
    diagrams = list(unique.values())
    inv.knot_type(*diagrams[0])  # load KnotInfo and build the table outside the timing
    timings = {}
    runs = (
        ("cold, all distinct closures", diagrams),
        ("cold, sampled stream", stream),
        ("warm, sampled stream", stream),
    )
    for label, batch in runs:
        if label.startswith("cold"):
            for cache in (
                inv._reduced_key,
                inv._jones_terms_canonical,
                inv._alexander_terms_canonical,
            ):
                cache.cache_clear()
        t0 = time.perf_counter()
        for d in batch:
            inv.jones_polynomial(*d)
            inv.knot_type(*d)
        timings[label] = (time.perf_counter() - t0) / len(batch)
    known = sum(inv.knot_type(*d) is not None for d in diagrams)
    print(f"n={n} stream={len(stream)} distinct_closures={len(diagrams)} identified={known}")
    for label, sec in timings.items():
        print(f"jones+knot_type {label}: {sec * 1e6:.1f} us/diagram")


if __name__ == "__main__":
    main()
