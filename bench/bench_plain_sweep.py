"""The plain layout of every plane oriented state through N crossings reads back.

``python bench/bench_plain_sweep.py 4``: for each crossing number, how many states were embedded
with the plain layout (``rope=False``), how many recognised back as themselves, and the time.
The default test suite checks a sample (tests/geometry/test_embed.py::test_plain_sweep_sample).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from geom_states import levels  # noqa: E402

from knotplan.geometry.embed import embed_with_quality  # noqa: E402
from knotplan.geometry.recognize import recognize  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("max_crossings", type=int, nargs="?", default=4)
    args = ap.parse_args()
    bad_total = 0
    for n, states in enumerate(levels(args.max_crossings)):
        t0 = time.perf_counter()
        bad = 0
        for d in states:
            chain, _ = embed_with_quality(d, check=False, rope=False)
            bad += recognize(chain, surface=d.surface) != d
        bad_total += bad
        took = time.perf_counter() - t0
        print(f"{n} crossings: {len(states) - bad}/{len(states)} read back, {took:.1f} s")
    sys.exit(1 if bad_total else 0)


if __name__ == "__main__":
    main()
