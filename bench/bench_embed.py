"""Rope layouts on the fixed sample of docs/geometry.md: shadows meeting both rope bounds.

``sample(shadows(levels(4)[n]), k, seed=11)``, 60 shadows at 3 and 30 at 4 crossings (the sample
the fairing variants are compared on), default path, cold cache: per crossing number how many
shadows meet both bounds, the least and median clearance and bend radius, seconds per shadow.

``--max-length M``: the same with a longer rope allowed (``embed_with_quality(d, max_length=M)``),
also the distribution of the length each shadow needed; ``--all-three``: every shadow at 3
crossings (264) instead of the sample of 60.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from geom_states import levels, sample, shadows  # noqa: E402

from knotplan.embed import ROPE_MAX_LENGTH, embed_with_quality  # noqa: E402
from knotplan.recognize import recognize  # noqa: E402

SAMPLE = {3: 60, 4: 30}  # shadows per crossing number


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-length", type=float, default=None, help="allow a longer rope (m)")
    ap.add_argument("--all-three", action="store_true", help="all 264 shadows at 3 crossings")
    args = ap.parse_args()
    lev = levels(max(SAMPLE))
    for n, k in SAMPLE.items():
        picked = shadows(lev[n]) if args.all_three and n == 3 else sample(shadows(lev[n]), k, 11)
        quality, took = [], []
        for d in picked:
            t0 = time.perf_counter()
            chain, q = embed_with_quality(d, check=False, max_length=args.max_length)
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
        if args.max_length is not None:
            met = np.array([q.length for q in quality if q.rope_like])
            within = [(x, int((met <= x + 5e-4).sum())) for x in (ROPE_MAX_LENGTH, 1.2, 1.5, 2.0)]
            print(
                f"  length of those meeting the bounds: median {np.median(met):.3f},"
                f" p90 {np.percentile(met, 90):.3f}, max {met.max():.3f} m; within "
                + ", ".join(f"{x:.1f} m: {c}" for x, c in within)
                + "; over 1.0 m: "
                + " ".join(f"{x:.3f}" for x in sorted(met[met > ROPE_MAX_LENGTH + 5e-4]))
            )


if __name__ == "__main__":
    main()
