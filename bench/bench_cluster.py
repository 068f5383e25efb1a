"""Projection of an 8-crossing build from a measured sample of its tasks (issue 25).

Run: ``python bench/bench_cluster.py --dir /work/tmp/c8sample --sample 12``. Builds levels
0..7 with the in-process runner (the level-8 tasks need level 7's costs), cuts level 8 into its
tasks exactly as a cluster build would, runs an evenly spaced sample of them here one at a
time, and stops (the partial catalogue is deleted). Prints per-task seconds and bytes, and the
projected level-8 work (task-seconds) and size, with 95% intervals over the sample; the time on
W workers is about task-seconds / W plus levels 0..7.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from knotplan.catalogue.build import build_catalogue
from knotplan.catalogue.store import BuildSettings
from knotplan.catalogue.task import local_runner, run_task


class SampleDone(Exception):
    """Raised by the sampling runner once the sample of level 8 is measured."""


def interval(xs: list[float]) -> tuple[float, float]:
    """Mean and half-width of a 95% interval (normal approximation; t for small samples)."""
    from statistics import NormalDist

    m = statistics.fmean(xs)
    if len(xs) < 2:
        return m, float("nan")
    t = {2: 12.71, 3: 4.30, 4: 3.18, 5: 2.78, 6: 2.57, 8: 2.36, 10: 2.26, 12: 2.20, 16: 2.13}
    q = t.get(len(xs), NormalDist().inv_cdf(0.975))
    return m, q * statistics.stdev(xs) / len(xs) ** 0.5


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dir", type=Path, required=True)
    ap.add_argument("--sample", type=int, default=12)
    a = ap.parse_args()
    a.dir.mkdir(parents=True, exist_ok=True)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    measured: list[tuple[float, int, int]] = []
    info: dict = {}
    t_start = time.perf_counter()

    def runner(tasks):
        if tasks[0].n < 8:
            yield from local_runner(tasks)
            return
        info["tasks"] = len(tasks)
        info["shadows"] = tasks[-1].stop
        info["levels_0_7"] = time.perf_counter() - t_start
        step = max(1, len(tasks) // a.sample)
        for t in tasks[::step][: a.sample]:
            t0 = time.perf_counter()
            r = run_task(t)
            size = sum(f["bytes"] for f in r["files"].values())
            measured.append((time.perf_counter() - t0, (t.stop - t.start) << t.n, size))
        raise SampleDone

    try:
        build_catalogue(BuildSettings(8), a.dir / "c8.catalogue", runner=runner)
    except SampleDone:
        pass
    secs = [s for s, _n, _b in measured]
    per_state = [b / n for _s, n, b in measured]
    m_s, h_s = interval(secs)
    m_b, h_b = interval(per_state)
    states = info["shadows"] << 8
    print(f"levels 0..7 in this process: {info['levels_0_7']:.1f} s")
    print(f"level 8: {info['shadows']:,} shadows, {states:,} states, {info['tasks']} tasks")
    for s, n, b in measured:
        print(f"  task: {n:,} states {s:.2f} s {b / 2**20:.1f} MiB")
    print(
        f"task seconds: {m_s:.2f} +- {h_s:.2f} (95%), projected level 8 work "
        f"{m_s * info['tasks'] / 3600:.2f} +- {h_s * info['tasks'] / 3600:.2f} task-hours"
    )
    print(
        f"bytes per state: {m_b:.2f} +- {h_b:.2f}, projected level 8 size "
        f"{m_b * states / 2**30:.1f} +- {h_b * states / 2**30:.1f} GiB"
    )
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
