"""Run the simulated execution of a plan for N seeds; print success rate and wall time per run.

Usage::

    python bench/bench_execute.py --seeds 5                 # the paper's overhand plan
    python bench/bench_execute.py --plan plan.json --seeds 3 --log-dir out/

``plan.json`` is ``{"name": ..., "moves": [...], "expected": [...]}`` (or a list of such
objects); ``expected`` are the state codes the recogniser must return after each move. The
recogniser here is the simulator's projected-crossing stand-in
(:func:`knotplan.sim.geometry.passage_code`, P-data only), so the default plan's expected
codes are written in its ``1U- 1L-`` form.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from knotplan.sim.execute import execute_plan
from knotplan.sim.geometry import passage_code

OVERHAND = {
    "name": "overhand (paper, cost 17)",
    "moves": ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"],
    "expected": ["1U- 1L-", "1U- 2L- 1L- 2U-", "1U- 2L- 3U- 1L- 2U- 3L-"],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", type=Path, help="JSON plan file (default: the overhand plan)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--log-dir", type=Path, help="write one MCAP per run here")
    args = ap.parse_args()
    plans = [OVERHAND]
    if args.plan:
        data = json.loads(args.plan.read_text())
        plans = data if isinstance(data, list) else [data]
    if args.log_dir:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    for plan in plans:
        ok = 0
        t_all = time.perf_counter()
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            log = (
                args.log_dir / f"{plan.get('name', 'plan')[:20]}-{seed}.mcap".replace(" ", "_")
                if args.log_dir
                else None
            )
            res = execute_plan(
                "straight",
                plan["moves"],
                plan["expected"],
                seed=seed,
                log_path=log,
                recognize_fn=passage_code,
                max_retries=0,
            )
            ok += res.success
            last = res.steps[-1] if res.steps else None
            print(
                f"{plan.get('name', 'plan')}  seed {seed}: "
                f"{'ok  ' if res.success else 'FAIL'} steps {len(res.steps)} "
                f"sim {res.sim_time:5.1f} s  wall {res.wall_time:5.1f} s"
                + (
                    ""
                    if res.success or last is None
                    else f"  at {last.move}: got {last.recognized!r} {last.error}"
                )
            )
        n = args.seeds
        print(
            f"{plan.get('name', 'plan')}: success {ok}/{n} = {ok / n:.0%}, "
            f"mean wall {(time.perf_counter() - t_all) / n:.1f} s/run"
        )


if __name__ == "__main__":
    main()
