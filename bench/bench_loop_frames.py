"""Depth recognition of the closed loop's own camera frames, against the link centres.

The frames the loop meets are harder than renders or settled layouts (short tails pressed
against the crossing just made, tips folded back, strands laid across others), so this bench
re-reads them: every depth frame in the MCAP logs of camera runs
(``bench/bench_execute.py --perception camera --log-dir DIR``) is recognised with
:func:`knotplan.geometry.depth.recognize_depth`, labelled I/T by the true chain's ends, and
compared by canonical code with the link centres logged at the same step. Prints recognised /
refused / wrong with 95 % Wilson intervals, per log folder, and the refusal reasons.

    python bench/bench_execute.py --target overhand --range tune --perception camera \\
        --log-dir loop-tune
    python bench/bench_loop_frames.py loop-tune            # frames of the tuning seeds
    python bench/bench_loop_frames.py loop-tune loop-held  # one line per folder

Keep the folders of tuning seeds and held-out seeds apart: develop on the first only.
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

from knotplan.core.canonical import canonical_code
from knotplan.geometry.depth import orient, recognize_depth
from knotplan.geometry.recognize import RecognitionError, recognize_code
from knotplan.io.mcaplog import read_log
from knotplan.sim.calibrate import wilson


def read_folder(folder: Path) -> tuple[collections.Counter, collections.Counter, list[str]]:
    """(counts, refusal reasons, wrong readings) of every depth frame in ``folder``'s logs."""
    counts: collections.Counter = collections.Counter()
    reasons: collections.Counter = collections.Counter()
    wrong: list[str] = []
    for path in sorted(folder.glob("*.mcap")):
        log = read_log(path)
        points = dict(log.rope_points)
        for step, depth, K, pose, _ in log.depth_frames:
            truth_pts = points[step]
            try:
                truth = recognize_code(truth_pts)
            except RecognitionError:
                counts["truth unreadable"] += 1
                continue
            counts["frames"] += 1
            try:
                res = recognize_depth(depth, K, pose)
            except RecognitionError as exc:
                counts["refused"] += 1
                reasons[str(exc).split(" at ")[0].split(" (")[0][:70]] += 1
                continue
            _, state = orient(res, (truth_pts[0], truth_pts[-1]))
            if canonical_code(state) == truth:
                counts["recognised"] += 1
            else:
                counts["wrong"] += 1
                wrong.append(f"{path.name} step {step}: {canonical_code(state)} (truth {truth})")
    return counts, reasons, wrong


def rate(k: int, n: int) -> str:
    """``k/n = p % [lo, hi]`` with the 95 % Wilson interval."""
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="folders of camera-run MCAP logs")
    args = ap.parse_args()
    for folder in args.folders:
        counts, reasons, wrong = read_folder(folder)
        n = counts["frames"]
        if not n:
            print(f"{folder}: no depth frames")
            continue
        print(
            f"{folder}: recognised {rate(counts['recognised'], n)}, refused {counts['refused']},"
            f" wrong {rate(counts['wrong'], n)} (truth unreadable, not counted:"
            f" {counts['truth unreadable']})"
        )
        for text, k in reasons.most_common():
            print(f"  refused {k:4d}: {text}")
        for w in wrong:
            print(f"  WRONG {w}")


if __name__ == "__main__":
    main()
