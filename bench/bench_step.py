"""One primitive, re-run from rope states that earlier runs logged: success per start state.

Usage::

    python bench/bench_execute.py --target figure-eight --seeds 20 --log-dir runs/
    python bench/bench_step.py runs/ --move "C_I+(5,r,L)" --retries 3
    python bench/bench_step.py runs/ --move C_T- --every-attempt --retries 0
    python bench/bench_step.py --from po:1U2U2L1L:-+:1 --cases 4 --move "R_I-(3)" --retries 0
    python bench/bench_step.py runs/ --move "C_T+(3,l,L)" --retries 0 --rehearse --log-out steps/
    python bench/bench_step.py steps/ --continue --move "C_I-" --retries 0
    python bench/bench_step.py runs/ --at-state po:1L2U3U1U2L3L:--+:3b --move C_I- --retries 0

Full runs are chaotic: a change to one primitive changes every later step of every seed, so
20 seeds resolve about +-2 runs per 10. This screens a primitive on fixed rope states
instead. For every log whose initial plan holds ``--move``, the rope at the first step
boundary recognised as the state that move starts from is laid out again (the start frame if
it is the first move), the move is executed with up to ``--retries`` retries on an unchanged
rope and no replanning, and the result is recognised. Seed ``--seed-base + i`` varies
friction and pose of case ``i`` as in ``bench_execute.py``. The tail printed is the moved
end's free length (to its nearest crossing) in the start state, which decides most
endpoint moves. With ``--every-attempt``, every logged attempt of the move is a case
instead, started from the rope at the step boundary before it and judged against that
attempt's expected state: the way to screen moves that only replanning makes, such as the
retracts ``C_I-`` and ``C_T-``. With ``--continue``, the log directory holds the case logs
``--log-out`` wrote, and every case whose move came out goes on with ``--move`` from its last
rope (seed ``--seed-base + n`` for ``case-n``): a plan's moves screened one after another on
the same ropes. With ``--at-state CODE``, the cases are the first rope of each seed's logs
recognised as CODE at a step boundary, whatever move the run made next: a move no logged
run made there (a replan under another cost table) screened on the ropes the runs left.
With ``--from STATE`` (repeatable) instead of a log directory, the cases are ``--cases``
seeds of each state laid out by ``knotplan embed``, as ``knotplan execute --from`` lays it:
the way to screen moves no shipped plan makes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from knotplan.core.canonical import canonical_code, from_code
from knotplan.core.moves import apply_move
from knotplan.core.notation import parse_move
from knotplan.errors import KnotplanError
from knotplan.io.mcaplog import read_log
from knotplan.sim.execute import PlannedRun, RunSettings, execute_moves
from knotplan.sim.geometry import segment_bounds
from knotplan.sim.primitives import self_crossing_end
from knotplan.sim.run import recognize_code, start_points


def start_states(log_dir: Path, move: str) -> list[tuple[str, np.ndarray, str]]:
    """(log name, rope points, expected code after the move) for every log that has one."""
    cases = []
    for path in sorted(log_dir.glob("*.mcap")):
        log = read_log(path)
        meta = log.metadata.get("knotplan", {})
        plan = json.loads(meta.get("plan", "[]"))
        expected = json.loads(meta.get("expected", "[]"))
        if move not in plan:
            continue
        k = plan.index(move)
        frames = dict(log.rope_points)
        if k == 0:
            points = frames.get(-1)
        else:
            before = expected[k - 1]
            hit = next((s for s in log.steps if s.ok and s.recognized == before), None)
            points = frames.get(hit.step) if hit else None
        if points is not None:
            cases.append((path.name, points, expected[k]))
    return cases


def every_attempt(log_dir: Path, move: str) -> list[tuple[str, np.ndarray, str]]:
    """(log name and step, rope points before it, expected code) for every logged attempt."""
    cases = []
    for path in sorted(log_dir.glob("*.mcap")):
        log = read_log(path)
        frames = dict(log.rope_points)
        for step in log.steps:
            points = frames.get(step.step - 1)
            if step.move == move and points is not None:
                cases.append((f"{path.name}:{step.step}", points, step.expected))
    return cases


def continued(log_dir: Path, move: str) -> list[tuple[str, np.ndarray, str]]:
    """(case log name, its last rope, expected code) for every case log of an earlier screen
    (``--log-out``) whose move came out: the plan's next move, on the ropes the previous one
    left."""
    cases = []
    for path in sorted(log_dir.glob("case-*.mcap"), key=case_number):
        log = read_log(path)
        if not log.steps or not log.steps[-1].ok:
            continue
        frames = dict(log.rope_points)
        state, _ = from_code(log.steps[-1].recognized)
        expected = canonical_code(apply_move(state, parse_move(move)).state)
        cases.append((path.name, frames[max(frames)], expected))
    return cases


def at_state(log_dir: Path, move: str, code: str) -> list[tuple[str, np.ndarray, str]]:
    """(log name and step, rope, expected code) for the first step boundary of each seed's
    logs at which the rope was recognised as ``code``: ``move`` screened on every rope the
    runs left in that state, whichever move they made there."""
    expected = canonical_code(apply_move(from_code(code)[0], parse_move(move)).state)
    cases, seeds = [], set()
    for path in sorted(log_dir.glob("*.mcap")):
        log = read_log(path)
        seed = log.metadata.get("knotplan", {}).get("seed")
        frames = dict(log.rope_points)
        hit = next((s for s in log.steps if s.recognized == code and s.step in frames), None)
        if hit is not None and seed not in seeds:
            seeds.add(seed)
            cases.append((f"{path.name}:{hit.step}", frames[hit.step], expected))
    return cases


def case_number(path: Path | str) -> int:
    """``n`` of a case log ``case-n.mcap``."""
    return int(Path(path).stem.split("-")[1])


def embedded(codes: list[str], move: str, n: int) -> list[tuple[str, np.ndarray, str]]:
    """(state and case number, its embedded rope, expected code) ``n`` times per state."""
    cases = []
    for code in codes:
        state, _ = from_code(code)
        expected = canonical_code(apply_move(state, parse_move(move)).state)
        points = start_points(state)
        cases += [(f"{code} #{i}", points, expected) for i in range(n)]
    return cases


def end_tail(points: np.ndarray, move: str) -> float | None:
    """Free length of the end that ``move`` moves, or None (no crossing, or not an end move)."""
    bounds = segment_bounds(points)
    if len(bounds) < 2:
        return None
    end = self_crossing_end(move, len(bounds)) if move.startswith("R_I+") else move[2]
    if end == "T":
        return bounds[-1][1] - bounds[-1][0]
    return bounds[0][1] - bounds[0][0] if end == "I" else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log_dir", type=Path, nargs="?", help="MCAP logs of bench_execute.py --log-dir")
    ap.add_argument("--from", dest="states", action="append", default=[], help="a start state")
    ap.add_argument("--cases", type=int, default=4, help="seeds per --from state")
    ap.add_argument("--move", required=True, help='the move, as in the plan: "C_I+(5,r,L)"')
    ap.add_argument("--retries", type=int, default=3, help="retries on an unchanged rope")
    ap.add_argument("--seed-base", type=int, default=200)
    ap.add_argument(
        "--rehearse", action="store_true", help="rehearse the move's variants on a model first"
    )
    ap.add_argument("--log-out", dest="log_dir_out", type=Path, default=None, help="log each case")
    ap.add_argument(
        "--every-attempt", action="store_true", help="every logged attempt of the move is a case"
    )
    ap.add_argument("--at-state", help="the move on every logged rope recognised as this code")
    ap.add_argument(
        "--continue",
        dest="continue_",
        action="store_true",
        help="the logs are --log-out cases of an earlier screen: go on from their last ropes",
    )
    args = ap.parse_args()
    if (args.log_dir is None) == (not args.states):
        ap.error("give a log directory or --from STATE, not both")
    if args.states:
        try:
            cases = embedded(args.states, args.move, args.cases)
        except KnotplanError as exc:
            raise SystemExit(str(exc)) from None
    elif args.every_attempt:
        cases = every_attempt(args.log_dir, args.move)
    elif args.continue_:
        cases = continued(args.log_dir, args.move)
    elif args.at_state:
        cases = at_state(args.log_dir, args.move, args.at_state)
    else:
        cases = start_states(args.log_dir, args.move)
    if not cases:
        raise SystemExit(f"no case for {args.move}")
    if args.log_dir_out:
        args.log_dir_out.mkdir(parents=True, exist_ok=True)
    ok = first = attempts = 0
    walls = []
    for i, (name, points, expected) in enumerate(cases):
        # a continued case keeps its number, so case n has the same seed in every screen
        seed = args.seed_base + (case_number(name) if args.continue_ else i)
        tail = end_tail(points, args.move)
        t0 = time.perf_counter()
        res = execute_moves(
            points,
            PlannedRun(tuple([args.move]), tuple([expected])),
            recognize_code,
            settings=RunSettings(
                seed=seed,
                max_retries=args.retries,
                images=False,
                rehearse=args.rehearse,
            ),
            log_path=args.log_dir_out / f"case-{i}.mcap" if args.log_dir_out else None,
        )
        walls.append(time.perf_counter() - t0)
        ok += res.success
        first += res.steps[0].ok
        attempts += len(res.steps)
        trace = " ".join("+" if s.ok else "x" for s in res.steps)
        tail_text = f"{tail * 100:4.1f} cm" if tail is not None else "   -   "
        print(
            f"{name:26s} tail {tail_text} {'ok  ' if res.success else 'FAIL'} {trace:10s} "
            f"last {res.steps[-1].recognized}",
            flush=True,
        )
    n = len(cases)
    print(
        f"{args.move}: {ok}/{n} start states done within {args.retries} retries, "
        f"{first}/{n} at the first attempt, {attempts} attempts, "
        f"mean wall {sum(walls) / n:.1f} s/case"
    )


if __name__ == "__main__":
    main()
