"""Median time to recognise a 2,000-point chain with 10 crossings (goal <= 20 ms)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from knotplan.geometry.recognize import recognize


def chain(n_points: int = 2000, loops: int = 10) -> np.ndarray:
    """A trochoid with ``loops`` loops (one crossing each); one strand of each raised 12 mm."""
    t = np.linspace(-np.pi, np.pi * (2 * loops - 1), n_points)
    x, y = (t - 2 * np.sin(t)) * 0.01, -2 * np.cos(t) * 0.01
    phase = np.mod(t + np.pi, 2 * np.pi) - np.pi
    z = np.where(phase < 0, 0.018, 0.006)
    return np.c_[x, y, z]


def main() -> None:
    pts = chain()
    d = recognize(pts)
    assert d.n == 10, d.n
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        recognize(pts)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times) * 1e3
    print(f"recognize: {len(pts)} points, {d.n} crossings, median {med:.2f} ms (goal <= 20 ms)")


if __name__ == "__main__":
    main()
