"""Pick logged ropes before retracts as calibration starts, and write them to a folder.

Usage::

    python bench/harvest_ropes.py catalog/calibration LOGDIR [LOGDIR ...] [--pairs 2 --ropes 2]
    python bench/harvest_ropes.py catalog/calibration LOGDIR ... --costs rv6sl-calibrated

LOGDIR holds MCAP logs of full runs (``bench/bench_execute.py --log-dir``). The rule is
:func:`knotplan.sim.starts.harvest`: per cost key of a retract, the ``--pairs`` (state, move)
pairs the logged replans asked for most often, and of each the first ``--ropes`` ropes (one
per seed) that read as the logged state with the recogniser and also after being laid out
again and settled on each of the seeds ``--check-seeds`` (:func:`relaid_code`). Each rope is
written as ``<log>-step<k>.json``. With ``--costs``, at each pair's state the retract that a
closed-loop replan under that table asks for first (``knotplan.sim.run.replan_within``, to
the state the run was planned to) is a pair too, if the logs did not have it. The rows
printed are the starts for ``knotplan.sim.calibrate.CALIBRATION_CLASSES``. A file of that
name with other points is an error, not overwritten.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from knotplan.core.canonical import from_code
from knotplan.geometry.recognize import recognize_code
from knotplan.planning.costs import load_costs
from knotplan.sim.run import replan_within
from knotplan.sim.starts import RopeStart, harvest, read_rope, relaid_code, write_rope


def replan_asks(costs: str):
    """(state, goal code) -> the first move of the closed loop's replan under ``costs``."""
    model = load_costs(costs)

    def asks(state: str, goal: str) -> str | None:
        planned = replan_within(state, from_code(goal)[0], model, 30.0) if goal else None
        return planned.moves[0] if planned and planned.moves else None

    return asks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder to write the rope files to")
    ap.add_argument("log_dirs", type=Path, nargs="+", help="folders of MCAP run logs")
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--ropes", type=int, default=2)
    ap.add_argument("--check-seeds", default="0,1", help="seeds the relaid rope is read on")
    ap.add_argument("--costs", help="also the retracts this table's replans ask for")
    args = ap.parse_args()
    seeds = [int(s) for s in args.check_seeds.split(",")]
    paths = sorted(p for d in args.log_dirs for p in d.glob("*.mcap"))

    def accept(s: RopeStart) -> bool:
        pts, state = s.rope.array, s.rope.state
        ok = recognize_code(pts) == state
        ok = ok and all(relaid_code(pts, recognize_code, seed) == state for seed in seeds)
        print(f"  {'take' if ok else 'skip'} {s.key} {state} {s.move} {s.rope.name}", flush=True)
        return ok

    asks = replan_asks(args.costs) if args.costs else None
    found = harvest(paths, pairs=args.pairs, ropes=args.ropes, accept=accept, asks=asks)
    args.out.mkdir(parents=True, exist_ok=True)
    for key, starts in found.items():
        print(f"{key}:")
        for s in starts:
            path = args.out / s.rope.name
            if path.exists() and read_rope(path) != s.rope:
                raise SystemExit(f"{path} exists with another rope")
            write_rope(path, s.rope)
            print(f'    ("{s.rope.state}", "{s.move}", "{s.rope.name}"),')


if __name__ == "__main__":
    main()
