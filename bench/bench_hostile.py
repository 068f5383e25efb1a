"""Hostile-input benchmarks (issue 26): each case of the issue that used to hang or fill memory,
as a whole ``knotplan`` process: wall time and peak RSS of that process, and its exit status.

Run: ``python bench/bench_hostile.py [--repeat 3] [--timeout 10]``. Prints one line per case:
median and max wall time over the repeats, peak RSS (max), exit status and the first stderr line.
Numbers go to docs/limits.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def kinks(n: int) -> str:
    """The code of ``n`` times R_I+(1,l,-,ccw) from straight."""
    return f"po:{''.join(f'{i}U{i}L' for i in range(1, n + 1))}:{'-' * n}:1"


def run_once(args: list[str]) -> tuple[float, float, int, str]:
    """(seconds, peak RSS in MB, exit status, first stderr line) of one knotplan process."""
    err = tempfile.TemporaryFile()
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "knotplan.cli", *args], stdout=subprocess.DEVNULL, stderr=err
    )
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err.seek(0)
    first = (err.read().decode(errors="replace").strip().splitlines() or [""])[0]
    return wall, usage.ru_maxrss / 1024, os.waitstatus_to_exitcode(status), first[:90]


def inputs(folder: Path) -> dict[str, Path]:
    t = np.linspace(0.0, 1.0, 1_000_000)
    million = folder / "million.csv"
    np.savetxt(million, np.c_[t, 0 * t, 0 * t], delimiter=",", fmt="%.6f")
    hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000, 3), }".ljust(117)
    huge = folder / "huge.npy"
    huge.write_bytes(b"\x93NUMPY\x01\x00" + (118).to_bytes(2, "little") + (hdr + "\n").encode())
    deep = folder / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    return {"million": million, "huge": huge, "deep": deep}


def cases(files: dict[str, Path], folder: Path, timeout: float) -> list[tuple[str, list[str]]]:
    return [
        ("moves on a 1,000-kink state (--json)", ["moves", kinks(1_000), "--json"]),
        ("recognize a 1,000,000-point CSV chain", ["recognize", str(files["million"])]),
        ("recognize a .npy whose header claims 1e11 x 3", ["recognize", str(files["huge"])]),
        ("recognize JSON nested 100,000 deep", ["recognize", str(files["deep"])]),
        ("draw a 2,500-crossing state", ["draw", kinks(2_500), "-o", str(folder / "k.svg")]),
        (
            f"plan --to overhand --moves both -k 10 --timeout {timeout:g}",
            ["plan", "--to", "overhand", "--moves", "both", "-k", "10", "--timeout", str(timeout)],
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=10.0, help="--timeout given to plan")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, args in cases(inputs(folder), folder, a.timeout):
            runs = [run_once(args) for _ in range(a.repeat)]
            walls = [r[0] for r in runs]
            print(
                f"{name}: median {statistics.median(walls):.2f} s, max {max(walls):.2f} s, "
                f"peak RSS {max(r[1] for r in runs):.0f} MB, exit {runs[-1][2]}: {runs[-1][3]}"
            )


if __name__ == "__main__":
    main()
