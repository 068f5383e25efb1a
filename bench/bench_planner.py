"""Planner benchmarks (issue 6): whole-process and in-process search times.

Run: ``python bench/bench_planner.py`` (add ``--repeat N``). Prints one line per measurement:
median and min over the repeats, and the plan's total cost so a wrong answer shows up.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from knotplan.core.diagram import Diagram
from knotplan.planning.search import knot_goal, plan
from knotplan.planning.targets import load_target


def timed(fn, repeat: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times), out


def whole_process(args: list[str], repeat: int) -> tuple[float, float, object]:
    exe = [sys.executable, "-m", "knotplan.cli", *args]
    return timed(lambda: subprocess.run(exe, check=True, capture_output=True), repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    straight = Diagram.straight()
    rows = []
    med, best, _ = whole_process(["plan", "--to", "overhand"], a.repeat)
    rows.append(("knotplan plan --to overhand (whole process)", med, best, "goal <= 0.5 s"))
    med, best, _ = whole_process(
        ["plan", "--knot", "4_1", "--max-crossings", "6"], max(1, a.repeat // 2)
    )
    rows.append(
        ("knotplan plan --knot 4_1 --max-crossings 6 (whole process)", med, best, "goal <= 5 s")
    )
    overhand, eight = load_target("overhand"), load_target("figure-eight")
    med, best, p = timed(lambda: plan(straight, overhand), a.repeat * 4)
    rows.append(
        (f"in-process search to overhand (total {p[0].total:g})", med, best, "goal <= 10 ms")
    )
    med, best, p = timed(lambda: plan(straight, eight), a.repeat * 4)
    rows.append(
        (f"in-process search to figure-eight (total {p[0].total:g})", med, best, "goal <= 100 ms")
    )
    goal = knot_goal("4_1")
    med, best, p = timed(lambda: plan(straight, goal, max_crossings=6), max(1, a.repeat // 2))
    rows.append(
        (
            f"in-process --knot 4_1 within 6 crossings (total {p[0].total:g})",
            med,
            best,
            "(part of the 5 s)",
        )
    )
    for name, med, best, goal_text in rows:
        print(f"{name:66s} median {med * 1000:9.1f} ms  min {best * 1000:9.1f} ms  {goal_text}")


if __name__ == "__main__":
    main()
