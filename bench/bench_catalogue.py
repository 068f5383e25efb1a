"""Time a catalogue build: seconds and states/s per crossing level, peak RSS, file size.

Usage: python bench/bench_catalogue.py [max_crossings=5] [builder=auto|fast|generic] [path]
Writes to a temporary file unless a path is given. Numbers go to docs/performance.md.
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from knotplan.catalogue.store import BuildSettings, build_catalogue


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    builder = sys.argv[2] if len(sys.argv) > 2 else "auto"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(sys.argv[3]) if len(sys.argv) > 3 else Path(tmp) / "bench.sqlite"
        t0 = time.perf_counter()
        summary = build_catalogue(BuildSettings(n), path, builder=builder)
        wall = time.perf_counter() - t0
        size = path.stat().st_size
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"build through {n} crossings ({summary['builder']}): {summary['states']:,} states, "
        f"{wall:.1f} s, {summary['states'] / wall:,.0f} states/s overall"
    )
    for level, rec in summary.get("levels", {}).items():
        rate = rec["states"] / rec["seconds"] if rec["seconds"] else float("nan")
        print(
            f"  n={level}: {rec['shadows']:>8,} shadows {rec['states']:>11,} states "
            f"{rec['seconds']:>8.2f} s {rate:>10,.0f} states/s"
        )
    print(f"peak RSS {peak_mb:,.0f} MB, catalogue {size / 2**20:,.1f} MiB")
    print(
        json.dumps(
            {
                "n": n,
                "seconds": round(wall, 2),
                "peak_rss_mb": round(peak_mb),
                "size_bytes": size,
                **summary,
            },
            default=str,
        )
    )


if __name__ == "__main__":
    main()
