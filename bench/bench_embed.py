"""Rope layouts on the fixed sample of docs/geometry.md: shadows meeting both rope bounds.

``sample(shadows(levels(4)[n]), k, seed=11)``, 60 shadows at 3 and 30 at 4 crossings (the sample
the fairing variants are compared on), default path, cold cache: per crossing number how many
shadows meet both bounds, the least and median clearance and bend radius, seconds per shadow.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from geom_states import levels, sample, shadows  # noqa: E402

from knotplan.embed import embed_with_quality  # noqa: E402
from knotplan.recognize import recognize  # noqa: E402

SAMPLE = {3: 60, 4: 30}  # shadows per crossing number


def main() -> None:
    lev = levels(max(SAMPLE))
    for n, k in SAMPLE.items():
        quality, took = [], []
        for d in sample(shadows(lev[n]), k, seed=11):
            t0 = time.perf_counter()
            chain, q = embed_with_quality(d, check=False)
            took.append(time.perf_counter() - t0)
            assert recognize(chain, surface=d.surface) == d, d
            quality.append(q)
        clear = [q.clearance * 1e3 for q in quality]
        bend = [q.bend_radius * 1e3 for q in quality]
        print(
            f"{n} crossings: {sum(q.rope_like for q in quality)}/{len(quality)} meet both bounds;"
            f" clearance min/median {min(clear):.1f}/{statistics.median(clear):.1f} mm,"
            f" bend radius min/median {min(bend):.1f}/{statistics.median(bend):.1f} mm;"
            f" s/shadow median {statistics.median(took):.2f}, max {max(took):.2f}"
        )


if __name__ == "__main__":
    main()
