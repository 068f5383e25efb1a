"""Rope layouts on the fixed sample of docs/geometry.md: shadows meeting both rope bounds.

``sample(shadows(levels(4)[n]), k, seed=11)``, 60 shadows at 3 and 30 at 4 crossings (the sample
the fairing variants are compared on), default path, cold cache: per crossing number how many
shadows meet both bounds, the least and median clearance and bend radius, seconds per shadow.

``--max-length M``: the same with a longer rope allowed (``embed_with_quality(d, max_length=M)``),
also the distribution of the length each shadow needed and how many met at the default path's
1.0 m (no growing needed); ``--all-three``: every shadow at 3 crossings (264) instead of the
sample of 60; ``--all-four``: every shadow at 4 crossings (2,490) instead of the sample of 30, in
a seeded random order (so a partial run is a uniform sample). ``--out FILE``: one JSON line per
shadow as it is done (crossings, state code, whether both bounds are met and whether at the
default 1.0 m, length m, clearance and bend radius mm, seconds, whether it reads back).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from geom_states import levels, sample, shadows  # noqa: E402

from knotplan.core.notation import format_code  # noqa: E402
from knotplan.geometry import rope  # noqa: E402
from knotplan.geometry.embed import embed_with_quality  # noqa: E402
from knotplan.geometry.recognize import RecognitionError, recognize  # noqa: E402
from knotplan.geometry.rope import ROPE_MAX_LENGTH  # noqa: E402

SAMPLE = {3: 60, 4: 30}  # shadows per crossing number
WITHIN = (ROPE_MAX_LENGTH, 1.2, 1.5, 2.0, 3.0)  # m: length thresholds of the summary
LIST_OVER = 40  # list the lengths over 1.0 m only if there are at most this many

_grown: list[bool] = []  # set by the wrapper below: the default 1.0 m path missed the bounds
_rope_grow = rope.rope_grow


def _counting_grow(*args, **kwargs):
    """``rope_grow`` runs exactly when no 1.0 m candidate met both bounds (the default path's
    answer, at no extra cost)."""
    _grown.append(True)
    return _rope_grow(*args, **kwargs)


rope.rope_grow = _counting_grow


def measure(d, max_length: float | None) -> dict:
    """One shadow: embed, read back, the rope quality and the time."""
    _grown.clear()
    t0 = time.perf_counter()
    chain, q = embed_with_quality(d, check=False, max_length=max_length)
    took = time.perf_counter() - t0
    try:
        back = recognize(chain, surface=d.surface) == d
    except RecognitionError:
        back = False
    return {
        "crossings": d.n,
        "code": format_code(d),
        "met": q.rope_like,
        "met_default": q.rope_like and not _grown,
        "length_m": round(q.length, 4),
        "clearance_mm": round(q.clearance * 1e3, 2),
        "bend_radius_mm": round(q.bend_radius * 1e3, 2),
        "seconds": round(took, 3),
        "reads_back": back,
    }


def summarise(n: int, rows: list[dict], longer: bool) -> None:
    clear = [r["clearance_mm"] for r in rows]
    bend = [r["bend_radius_mm"] for r in rows]
    took = [r["seconds"] for r in rows]
    print(
        f"{n} crossings: {sum(r['met'] for r in rows)}/{len(rows)} meet both bounds;"
        f" clearance min/median {min(clear):.1f}/{statistics.median(clear):.1f} mm,"
        f" bend radius min/median {min(bend):.1f}/{statistics.median(bend):.1f} mm;"
        f" s/shadow median {statistics.median(took):.2f}, max {max(took):.2f}"
    )
    bad = [r["code"] for r in rows if not r["reads_back"]]
    if bad:
        print(f"  do NOT read back ({len(bad)}): " + " ".join(bad))
    if longer:
        met = np.array([r["length_m"] for r in rows if r["met"]])
        within = [(x, int((met <= x + 5e-4).sum())) for x in WITHIN]
        over = sorted(met[met > ROPE_MAX_LENGTH + 5e-4])
        print(
            f"  length of those meeting the bounds: median {np.median(met):.3f},"
            f" p90 {np.percentile(met, 90):.3f}, max {met.max():.3f} m; within "
            + ", ".join(f"{x:.1f} m: {c}" for x, c in within)
            + f"; met at the default 1.0 m: {sum(r['met_default'] for r in rows)}"
            + (
                f"; over 1.0 m: {' '.join(f'{x:.3f}' for x in over)}"
                if len(over) <= LIST_OVER
                else ""
            )
        )
        missed = [r for r in rows if not r["met"]]
        for r in missed:
            print(f"  missed: {r['code']} ({r['clearance_mm']} / {r['bend_radius_mm']} mm)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-length", type=float, default=None, help="allow a longer rope (m)")
    ap.add_argument("--all-three", action="store_true", help="all 264 shadows at 3 crossings")
    ap.add_argument("--all-four", action="store_true", help="all 2,490 shadows at 4 crossings")
    ap.add_argument("--out", type=Path, default=None, help="one JSON line per shadow to FILE")
    args = ap.parse_args()
    lev = levels(max(SAMPLE))
    out = open(args.out, "w") if args.out else None  # noqa: SIM115
    for n, k in SAMPLE.items():
        every = {3: args.all_three, 4: args.all_four}[n]
        sh = shadows(lev[n])
        picked = (sh if n == 3 else sample(sh, len(sh), 11)) if every else sample(sh, k, 11)
        rows = []
        for d in picked:
            rows.append(measure(d, args.max_length))
            if out:
                print(json.dumps(rows[-1]), file=out, flush=True)
        summarise(n, rows, args.max_length is not None)
    if out:
        out.close()


if __name__ == "__main__":
    main()
