"""Does a calibration reproduce a cost table? Rates of a new table against a reference's intervals.

Issue 28 asks that the calibration behind the shipped table rerun from one command and give its
rates within their 95% intervals. This bench reruns it into a fresh records file (``--rerun``:
the reference's classes, trials and seeds, through :func:`knotplan.sim.calibrate.run_calibration`,
the library call behind ``knotplan calibrate``) or takes a table made elsewhere, and prints per
key the reference's count and interval, the new count, and whether the new rate lies inside.

    python bench/bench_calibrate.py --rerun /tmp/repro --jobs 2      # about 11 min on 2 cores
    python bench/bench_calibrate.py --new /tmp/repro/rv6sl-calibrated.toml
    python bench/bench_calibrate.py --new new.toml --reference old.toml
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

from knotplan.sim.calibrate import parse_class_list, run_calibration

SHIPPED = Path(__file__).resolve().parent.parent / "catalog" / "costs" / "rv6sl-calibrated.toml"


def classes_of(path: Path) -> dict[str, dict]:
    """The ``[calibration.classes]`` tables of a calibrated cost file."""
    with path.open("rb") as f:
        return tomllib.load(f)["calibration"]["classes"]


def rerun(reference: dict[str, dict], folder: Path, jobs: int) -> Path:
    """The reference's trials run again into a fresh records file in ``folder``; the new table."""
    trials = {c["trials"] for c in reference.values()}
    seeds = max((c["seeds"] for c in reference.values()), key=len)
    if len(trials) != 1:
        sys.exit(f"the reference mixes trial counts {sorted(trials)}; rerun by hand")
    folder.mkdir(parents=True, exist_ok=True)
    results, output = folder / "rv6sl.jsonl", folder / "rv6sl-calibrated.toml"
    if results.exists():
        sys.exit(f"{results} exists: give an empty folder, so that every trial runs again")
    classes = parse_class_list(",".join(reference))
    run_calibration(classes, trials.pop(), seeds, results, output, jobs=jobs)
    return output


def compare(reference: dict[str, dict], new: dict[str, dict]) -> int:
    """Print a line per reference key; how many new rates lie inside the reference's intervals."""
    inside = 0
    for key, ref in reference.items():
        got = new.get(key)
        if got is None:
            print(f"  {key:18s} not in the new table")
            continue
        ok = ref["ci_low"] <= got["rate"] <= ref["ci_high"]
        inside += ok
        print(
            f"  {key:18s} reference {ref['successes']}/{ref['trials']} "
            f"({100 * ref['ci_low']:.0f}-{100 * ref['ci_high']:.0f}%)  "
            f"new {got['successes']}/{got['trials']}  {'inside' if ok else 'OUTSIDE'}"
        )
    return inside


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, default=SHIPPED, help="table to reproduce")
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--new", type=Path, help="a table calibrated already")
    group.add_argument("--rerun", type=Path, help="empty folder to rerun the calibration in")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    reference = classes_of(args.reference)
    new_path = args.new or rerun(reference, args.rerun, args.jobs)
    inside = compare(reference, classes_of(new_path))
    print(f"{inside}/{len(reference)} new rates inside the reference's 95% intervals")


if __name__ == "__main__":
    main()
