"""Catalogue benchmarks (issue 25): whole ``knotplan build`` runs and catalogue queries.

Run: ``python bench/bench_catalogue.py --max 7 --dir /work/tmp/catbench`` (catalogues stay out
of git: give a directory under /tmp or /work/tmp). For each bound 5..max (from
``--settings-at`` if lower) it prints the whole-process build time, peak RSS and size on disk,
and the ratio to a *plain enumeration* in the same run: the kernel's construction tree and face
labelling alone (every shadow from its ``C_I+`` parent, the outer face named, ``2**n`` states
counted; no costs, knots or storage). On the largest catalogue it times ``stats``,
``query --knot 6_1 --limit 10``, ``query --plan`` and ``plan --knot K --catalog`` for every
knot type the catalogue holds, each a whole process (``--repeat`` runs, median and max), and
``plan_from_straight`` in process. ``--settings-at N`` also builds the sphere, unoriented,
inverse-move, Reidemeister II/III and every-move catalogues through N (all on the kernel) and
prints each time as a ratio to the plane build.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from knotplan.catalogue import kernel as K


def plain_enumeration(n_max: int) -> tuple[float, int]:
    """Seconds and states of the construction tree alone through ``n_max`` crossings."""
    w, e, o = np.zeros((1, 0), np.int8), np.zeros((1, 0), np.int8), np.zeros(1, np.int16)
    K.children(w, e, o)  # compile outside the timing
    t = time.perf_counter()
    states = 1
    for n in range(1, n_max + 1):
        w, e, o, _p = K.children(w, e, o)
        states += len(w) << n
    return time.perf_counter() - t, states


def cli(args: list[str]) -> tuple[float, int, str]:
    """Wall seconds, peak RSS (bytes) and stdout of one ``knotplan`` process."""
    t = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "knotplan.cli", *args], stdout=subprocess.PIPE, text=True
    )
    out = proc.stdout.read()
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"knotplan {' '.join(args)} failed")
    return wall, usage.ru_maxrss * 1024, out


def disk(path: Path) -> int:
    return sum(f.stat().st_size for f in path.iterdir())


def timed(args: list[str], repeat: int) -> tuple[float, float]:
    times = [cli(args)[0] for _ in range(repeat)]
    return statistics.median(times), max(times)


SETTINGS = {
    "sphere": ["--surface", "sphere"],
    "unoriented": ["--ends", "unoriented"],
    "inverse": ["--moves", "R_I+,C_I+,C_T+,R_I-,C_I-,C_T-"],
    "unoriented-inverse": ["--ends", "unoriented", "--moves", "R_I+,C_I+,C_T+,R_I-,C_I-,C_T-"],
    "reidemeister": ["--moves", "R_I+,C_I+,C_T+,R_II+,R_II-,R_III"],
    "every-move": ["--moves", "R_I+,C_I+,C_T+,R_I-,C_I-,C_T-,R_II+,R_II-,R_III"],
}


def bench_settings(root: Path, n: int, plane_wall: float, names: list[str]) -> None:
    """Other build settings at bound ``n``, as ratios to the plane oriented build's time."""
    for name in names:
        extra = SETTINGS[name]
        path = root / f"cat-{n}-{name}.catalogue"
        wall, rss, out = cli(["build", "--max-crossings", str(n), *extra, "--catalog", str(path),
                              "--json"])  # fmt: skip
        summary = json.loads(out)
        print(
            f"{name} through {n} ({summary['builder']}): {summary['states']:,} states, "
            f"{wall:.2f} s, peak RSS {rss / 2**30:.2f} GiB, {disk(path) / 2**20:,.1f} MiB; "
            f"{wall / plane_wall:.2f}x the plane oriented build"
        )


def bench_builds(root: Path, n_min: int, n_max: int) -> tuple[Path, dict[int, float]]:
    path, walls = root, {}
    for n in range(n_min, n_max + 1):
        plain, states = plain_enumeration(n)
        path = root / f"cat-{n}.catalogue"
        wall, rss, out = cli(["build", "--max-crossings", str(n), "--catalog", str(path), "--json"])
        summary = json.loads(out)
        assert summary["states"] == states, "build and plain enumeration disagree"
        print(
            f"build through {n}: {states:,} states, {wall:.2f} s whole process, "
            f"peak RSS {rss / 2**30:.2f} GiB, {disk(path) / 2**20:,.1f} MiB on disk; "
            f"plain enumeration {plain:.3f} s, ratio {wall / plain:,.1f}x"
        )
        walls[n] = wall
    return path, walls


def plan_lookups(path: Path, count: int = 50, seed: int = 0) -> float:
    """Worst in-process time of open + ``plan_from_straight`` over random states."""
    from knotplan.catalogue.read import plan_from_straight, state_code
    from knotplan.catalogue.store import open_catalogue

    rng = np.random.default_rng(seed)
    total = open_catalogue(path).total
    worst = 0.0
    for sid in rng.integers(0, total, count):
        code = state_code(open_catalogue(path), int(sid))
        t = time.perf_counter()
        plan_from_straight(open_catalogue(path), code)
        worst = max(worst, time.perf_counter() - t)
    return worst


def bench_queries(path: Path, repeat: int) -> None:
    cat = ["--catalog", str(path)]
    med, worst = timed(["stats", "--json", *cat], repeat)
    print(f"stats --json: median {med:.2f} s, max {worst:.2f} s")
    med, worst = timed(["query", "--knot", "6_1", "--limit", "10", *cat], repeat)
    print(f"query --knot 6_1 --limit 10: median {med:.2f} s, max {worst:.2f} s")
    med, worst = timed(["query", "--knot", "6_1", "--limit", "1", "--plan", *cat], repeat)
    print(f"query --knot 6_1 --limit 1 --plan: median {med:.2f} s, max {worst:.2f} s")
    print(f"in-process plan_from_straight, 50 seeded random states: max {plan_lookups(path):.3f} s")
    _w, _r, out = cli(["stats", "--json", *cat])
    info = json.loads(out)
    bound = str(info["settings"]["max_crossings"])
    knots = [k for k in info["by_knot"] if k != "unknown"]
    worst_all, slowest = 0.0, ""
    for k in knots:
        med, worst = timed(["plan", "--knot", k, "--max-crossings", bound, *cat], 1)
        if worst > worst_all:
            worst_all, slowest = worst, k
    print(
        f"plan --knot K --max-crossings {bound} --catalog: {len(knots)} knot types, "
        f"slowest {slowest} {worst_all:.2f} s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--max", type=int, default=6, help="largest bound built (5..7)")
    ap.add_argument("--dir", type=Path, required=True, help="where catalogues are written")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--settings-at", type=int, help="also build other settings at this bound")
    ap.add_argument("--settings", default=",".join(SETTINGS), help="which (comma list)")
    ap.add_argument("--no-queries", action="store_true", help="skip the query timings")
    a = ap.parse_args()
    a.dir.mkdir(parents=True, exist_ok=True)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    path, walls = bench_builds(a.dir, min(5, a.settings_at or 5), a.max)
    if not a.no_queries:
        bench_queries(path, a.repeat)
    if a.settings_at:
        bench_settings(a.dir, a.settings_at, walls[a.settings_at], a.settings.split(","))
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
