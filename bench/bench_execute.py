"""Closed-loop simulated execution for N seeds: success rate, per-step success, wall time per run.

Usage::

    python bench/bench_execute.py                    # overhand + figure-eight, 10 seeds
    python bench/bench_execute.py --target overhand --seeds 3 --log-dir out/
    python bench/bench_execute.py --target figure-eight \
        --moves "R_I+(1,l,-,ccw) C_T+(1,r,U,cw) C_T+(3,r,L,cw) C_T+(3,l,U)"
    python bench/bench_execute.py --target figure-eight --seeds 30 --stop-after 2
    python bench/bench_execute.py --target overhand --range held   # seeds 270..299
    python bench/bench_execute.py --target overhand --range held \
        --costs catalog/costs/rv6sl-calibrated.toml               # the measured costs
    python bench/bench_execute.py --target overhand --range held --perception camera
    python bench/bench_execute.py --target overhand --first-seed 300 --seeds 20 --rehearse

Seed ranges: ``--range tune`` is seeds 0..9, the range the motions were developed on;
``--range held`` is seeds 270..299, which nothing is tuned on. Success rates are printed with
95% Wilson intervals.

Each run is :func:`knotplan.sim.run.run` (straight start, the planner's cheapest executable
plan, the real recogniser after every step compared by canonical code, replanning on a
mismatch, ``--max-retries`` failed attempts allowed, refusals not counted); ``--moves`` runs
the given plan from straight instead (one target; replanning as usual); ``--perception
camera`` reads every state from the simulated overhead depth camera; ``--rehearse`` tries
each under-crossing's variants on a model rope first (:mod:`knotplan.sim.rehearse`). Seeds vary the
rope/table friction by +-10% and the start pose by up to 5 mm / 1 degree. Runs are headless
and write no camera images unless ``--log-dir`` is given. ``--stop-after N`` ends every run
after N executed moves: the rates of those first attempts are exactly what full runs give
(the later moves still shape each primitive), at a fraction of the time; no success rate is
printed then. Every attempt that failed is counted as one that left the rope in the state
before it (the same move is then tried again) or one that changed it to another state
(replanned from there); of the first, those refused before the hand moved (no plan or no
joint path: replanned around, not retried) are counted apart. In a run's trace a step is
``+`` (as expected), ``x`` (failed) or ``r`` (refused).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

from knotplan.core.canonical import canonical_code
from knotplan.core.moves import apply_moves
from knotplan.core.notation import parse_moves
from knotplan.planning.targets import resolve_state
from knotplan.sim.calibrate import wilson
from knotplan.sim.run import PlannedRun, run

#: Named seed ranges: (first seed, count).
RANGES = {"tune": (0, 10), "held": (270, 30)}


def _planned(moves: str, target: str) -> PlannedRun:
    """The given plan from straight, with the state code expected after each move."""
    texts = moves.split()
    steps = apply_moves(resolve_state("straight"), parse_moves(texts))
    expected = tuple(canonical_code(st.state) for st in steps)
    if expected[-1] != canonical_code(resolve_state(target)):
        raise SystemExit(f"--moves does not end in {target}")
    return PlannedRun(tuple(texts), expected)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", action="append", help="target state (repeatable)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--range", choices=sorted(RANGES), help="a named seed range (see above)")
    ap.add_argument("--max-retries", type=int, default=5)
    ap.add_argument("--log-dir", type=Path, help="write one MCAP per run here")
    ap.add_argument("--moves", help="run this plan (space-separated moves) from straight")
    ap.add_argument("--stop-after", type=int, help="end each run after this many moves")
    ap.add_argument("--costs", help="cost model TOML (default: Table I)")
    ap.add_argument(
        "--perception",
        choices=("truth", "camera"),
        default="truth",
        help="read each state from the link centres (default) or the overhead depth camera",
    )
    ap.add_argument(
        "--rehearse", action="store_true", help="rehearse under-crossings on a model rope first"
    )
    args = ap.parse_args()
    if args.range:
        args.first_seed, args.seeds = RANGES[args.range]
    targets = args.target or ["overhand", "figure-eight"]
    if args.moves and len(targets) != 1:
        raise SystemExit("--moves needs exactly one --target")
    if args.log_dir:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    straight = canonical_code(resolve_state("straight"))
    for target in targets:
        ok = 0
        tried: Counter[str] = Counter()
        passed: Counter[str] = Counter()
        unchanged: Counter[str] = Counter()
        refused: Counter[str] = Counter()
        walls = []
        within: Counter[int] = Counter()
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            log = args.log_dir / f"{target}-{seed}.mcap" if args.log_dir else None
            t0 = time.perf_counter()
            res = run(
                None,
                target,
                seed=seed,
                log_path=log,
                max_retries=args.max_retries,
                images=log is not None,
                planned=_planned(args.moves, target) if args.moves else None,
                stop_after=args.stop_after,
                costs=args.costs,
                perception=args.perception,
                rehearse=args.rehearse,
            )
            walls.append(time.perf_counter() - t0)
            ok += res.success
            before, failed = straight, 0
            for st in res.steps:
                tried[st.move] += 1
                passed[st.move] += st.ok
                unchanged[st.move] += not st.ok and st.recognized == before
                refused[st.move] += _refused(st)
                # a refusal on an unchanged rope is no attempt (execute_plan)
                failed += not st.ok and not (_refused(st) and st.recognized == before)
                before = st.recognized
            trace = " ".join(f"{st.move}{_mark(st)}" for st in res.steps)
            # the simulation is deterministic, so a run with at most R failed attempts is also
            # what --max-retries R would have given
            within[failed] += res.success
            print(
                f"{target} seed {seed}: {'ok  ' if res.success else 'FAIL'} "
                f"sim {res.sim_time:5.1f} s wall {walls[-1]:5.1f} s failed {failed}  {trace}",
                flush=True,
            )
        n = args.seeds
        if args.stop_after is None:
            lo, hi = wilson(ok, n)
            print(
                f"{target}: success {ok}/{n} = {ok / n:.0%} (95% {lo:.0%}-{hi:.0%}) on seeds "
                f"{args.first_seed}..{args.first_seed + n - 1}, mean wall "
                f"{sum(walls) / n:.1f} s/run, max {max(walls):.1f} s"
            )
            for r in range(args.max_retries):
                print(f"  with --max-retries {r}: {sum(within[f] for f in range(r + 1))}/{n}")
        for move in tried:
            print(
                f"  step {move}: {passed[move]}/{tried[move]} attempts recognised as expected, "
                f"{unchanged[move]} left the rope in the state before it "
                f"({refused[move]} refused before the hand moved), "
                f"{tried[move] - passed[move] - unchanged[move]} changed it to another"
            )


def _refused(st) -> bool:
    """The step's move was refused before the hand moved (its error is a ``MoveRefused``)."""
    return st.error.startswith("MoveRefused")


def _mark(st) -> str:
    """``+`` as expected, ``r`` refused before the hand moved, ``x`` failed otherwise."""
    return "+" if st.ok else "r" if _refused(st) else "x"


if __name__ == "__main__":
    main()
