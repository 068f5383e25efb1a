"""Calibration: the cost of each primitive class measured on the simulated arm.

A **calibration class** is a cost class of :data:`knotplan.planning.costs.CLASSES` that the arm
has a motion for, or a refined key of one (:data:`knotplan.planning.costs.VARIANTS`:
``RM_I+(in):inner``, the twist, is priced apart from the kink at an end). Each has a fixed,
documented list of start states, a state code and one move of that class from it
(:data:`CALIBRATION_CLASSES`). A **trial** lays one start state out as a rope
(:func:`knotplan.sim.run.start_points`; for the retract classes, a rope a full run logged before
such a retract, :mod:`knotplan.sim.starts`), performs the one move on one seed with no retry
(:func:`knotplan.sim.execute.execute_moves`, ``max_retries=0``) and recognises the rope with the
real recogniser; it succeeds when the recognised canonical code is the one the model gives
(:func:`knotplan.core.moves.apply_move`).

Trials are appended to a JSON-lines results file, one line per trial, flushed as it is written;
a calibration run against a file that already holds some trials runs only the missing ones, so a
killed calibration resumes where it stopped (:func:`calibrate`). The rates, their Wilson 95%
intervals and the costs derived from them (:func:`estimate`, :func:`derive_costs`) are written
as a cost model TOML the planner reads (:func:`calibrated_toml`). The formats and the formula
are in ``docs/calibration.md``.

>>> [round(x, 2) for x in wilson(7, 16)]
[0.23, 0.67]
"""

from __future__ import annotations

import json
import math
import multiprocessing
import platform
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
import tomli_w

from knotplan.core.canonical import canonical_code, from_code
from knotplan.core.moves import apply_move, cost_key
from knotplan.core.notation import parse_move
from knotplan.errors import KnotplanError, MoveError, NotationError
from knotplan.files import atomic_output, check_not_input
from knotplan.planning.costs import DEFAULT_NAME, KEYS
from knotplan.planning.shipped import shipped
from knotplan.sim.starts import read_rope

__all__ = [
    "CALIBRATION_CLASSES",
    "MAX_COST",
    "CalibrationClass",
    "CalibrationError",
    "ClassEstimate",
    "Start",
    "Trial",
    "calibrate",
    "calibrated_toml",
    "derive_costs",
    "describe_classes",
    "estimate",
    "parse_class_list",
    "plan_trials",
    "read_results",
    "run_trial",
    "wilson",
]

#: The cost given to a class that never succeeded (p = 0): very large but finite, because the
#: cost parser does not read an infinite or "forbidden" cost yet; flagged ``unmeasurable``.
MAX_COST = 1000.0
#: z of a two-sided 95% interval.
Z95 = 1.959963984540054
#: Packages whose versions are recorded with every trial and in the cost file.
VERSIONED = ("knotplan", "pybullet", "numpy")


class CalibrationError(KnotplanError, ValueError):
    """A calibration request that cannot be run (unknown class, too few seeds, bad file)."""


@dataclass(frozen=True)
class Start:
    """A start state (canonical code) and one move of the class from it; laid out by the
    embedding, or, with ``rope``, the logged rope of that name in ``catalog/calibration/``
    (:mod:`knotplan.sim.starts`)."""

    state: str
    move: str
    rope: str = ""


@dataclass(frozen=True)
class CalibrationClass:
    """A primitive class to measure: the cost class it prices and its start states."""

    name: str
    cost_class: str
    starts: tuple[Start, ...]
    about: str


def _cls(name: str, about: str, *starts: tuple[str, ...]) -> CalibrationClass:
    return CalibrationClass(name, name.split(":")[0], tuple(Start(*s) for s in starts), about)


STRAIGHT = "po:::1"
KINK_I = "po:1U1L:-:1"  # the overhand's first kink, made with the I end
KINK_T = "po:1L1U:-:1"  # its mirror, made with the T end
KINK_R = "po:1U1L:+:1"  # the kink R_I+(1,r,+,cw) makes from straight
KINK_3_1 = "po:1L1U:+:1"  # the trefoil's and 5_2's first kink, R_I+(1,l,+,ccw)
OVERHAND_2 = "po:1U2L1L2U:--:1"  # the overhand after its second move

#: Every class the arm has a motion for, with its start states (derived from the model: each
#: move applies to its state and is of the class; ``tests/sim/test_calibrate.py`` checks it).
CALIBRATION_CLASSES: tuple[CalibrationClass, ...] = (
    _cls("RM_I+(in)", "a kink made with an end, from straight",
         (STRAIGHT, "R_I+(1,l,-,ccw)"), (STRAIGHT, "R_I+(1,r,+,cw)")),
    _cls("RM_I+(in):inner", "a kink twisted into an inner segment beside a first kink",
         (KINK_I, "R_I+(2,r,+,cw)"), (KINK_R, "R_I+(2,l,-,ccw)")),
    _cls("RM_I+(out)", "a kink whose loop goes round the rest (the end towed round)",
         (STRAIGHT, "R_I+(1,l,+,cw)"), (STRAIGHT, "R_I+(1,r,-,ccw)")),
    _cls("CR+(U,out)", "an end carried over another strand, outer face",
         (KINK_I, "C_T+(2,r,U,ccw)"), (KINK_T, "C_I+(2,l,U,ccw)")),
    _cls("CR+(U,out):own", "an end carried over its own segment (a kink made by crossing)",
         (STRAIGHT, "C_T+(1,r,U,ccw)"), (STRAIGHT, "C_I+(1,l,U,cw)")),
    _cls("CR+(U,out):tail", "an end carried over the other end's tail",
         (KINK_I, "C_T+(1,r,U,cw)"), (KINK_3_1, "C_I+(3,r,U,ccw)")),
    _cls("CR+(L,out)", "an end passed under another strand, outer face",
         (KINK_I, "C_T+(2,r,L,ccw)"), (KINK_T, "C_I+(2,l,L,ccw)")),
    _cls("CR+(L,out):own", "an end passed under its own segment (a kink made by crossing)",
         (STRAIGHT, "C_I+(1,l,L,cw)"), (STRAIGHT, "C_T+(1,r,L,ccw)")),
    _cls("CR+(L,out):tail", "an end passed under the other end's tail (the tail lifted)",
         (KINK_I, "C_T+(1,r,L,cw)"), (KINK_3_1, "C_I+(3,r,L,ccw)")),
    _cls("CR+(U,in)", "an end carried over a strand inside an inner face",
         (OVERHAND_2, "C_T+(3,l,U)"), ("po:1U2U1L2L:-+:2b", "C_T+(2,l,U)")),
    _cls("CR+(L,in)", "an end passed under a strand inside an inner face",
         (OVERHAND_2, "C_T+(3,l,L)"), ("po:1U2L3U1L3L2U:-++:2b", "C_I+(5,r,L)")),
    # The retracts: from ropes full runs logged before a replan asked for them
    # (bench/harvest_ropes.py), except RM_I-(out), which no logged run asked for.
    _cls("RM_I-(in)", "a kink at an end removed by retracting the end",
         ("po:1U1L2L3U3L2U:-++:1", "R_I-(2)", "figure-eight-864-step7.json"),),
    _cls("RM_I-(in):inner", "an inner kink untwisted by one held point",
         ("po:1L2U2L3L3U1U:--+:1", "R_I-(3)", "overhand-899-step7.json"),
         ("po:1U2U3U3L2L1L:-+-:1", "R_I-(4)", "overhand-863-step7.json")),
    _cls("RM_I-(out)", "a kink round the rest removed by retracting the end",
         ("po:1U1L:-:2f", "R_I-(2)"),),
    _cls("CR-(U,out)", "an end that passes over retracted, outer face",
         ("po:1U2U3U1L3L2L:--+:2b", "C_I-", "figure-eight-895-step2.json"),
         ("po:1U2U3U1L3L2L:--+:2b", "C_I-", "figure-eight-914-step2.json"),
         ("po:1U1L2L2U:-+:1", "C_T-", "overhand-899-step8.json"),
         ("po:1U1L2L2U:-+:1", "C_T-", "overhand-903-step9.json")),
    _cls("CR-(L,out)", "an end that passes under retracted, outer face",
         ("po:1L2U3U1U2L3L:--+:3b", "C_T-", "figure-eight-894-step2.json"),
         ("po:1L2U3U1U2L3L:--+:3b", "C_T-", "figure-eight-896-step2.json"),
         ("po:1U2U1L2L:-+:1", "C_T-", "overhand-899-step5.json"),
         ("po:1U2U1L2L:-+:1", "C_T-", "overhand-901-step4.json")),
    _cls("CR-(U,in)", "an end that passes over retracted from an inner face",
         ("po:1U2U3U1L2L3L:-+-:1", "C_I-", "overhand-901-step3.json"),
         ("po:1U2U3U1L2L3L:-+-:1", "C_I-", "overhand-903-step3.json"),
         ("po:1U2L3L1L2U3U:--+:1", "C_T-", "overhand-882-step6.json")),
    _cls("CR-(L,in)", "an end that passes under retracted from an inner face",
         ("po:1L2U3L4U1U2L4L3U:--++:3b", "C_I-", "figure-eight-908-step3.json"),
         ("po:1L2U3L4U1U2L4L3U:--++:3b", "C_I-", "figure-eight-912-step3.json"),
         ("po:1U2U3U1L2L3L:-+-:1", "C_T-", "overhand-901-step3.json"),
         ("po:1U2U3U1L2L3L:-+-:1", "C_T-", "overhand-903-step3.json")),
)  # fmt: skip

_BY_NAME = {c.name: c for c in CALIBRATION_CLASSES}


def parse_class_list(text: str | None) -> tuple[CalibrationClass, ...]:
    """Classes named in a comma list (commas inside parentheses belong to the name); all of
    them for None or ""."""
    if not text:
        return CALIBRATION_CLASSES
    names, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            names.append(cur.strip())
            cur = ""
        else:
            cur += ch
    names.append(cur.strip())
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        raise CalibrationError(
            f"unknown calibration class {unknown[0]!r}; use {', '.join(_BY_NAME)}"
        )
    return tuple(_BY_NAME[n] for n in dict.fromkeys(names))


def describe_classes(classes: Sequence[CalibrationClass]) -> list[dict]:
    """The classes as records: name, cost class, what the arm does, start states with the
    code each move should give (``knotplan calibrate --list``)."""
    return [
        {
            "class": c.name,
            "cost_class": c.cost_class,
            "about": c.about,
            "starts": [
                {
                    "state": s.state,
                    "move": s.move,
                    "rope": s.rope,
                    "expected": expected_code(s, c.name),
                }
                for s in c.starts
            ],
        }
        for c in classes
    ]


# -- trials ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trial:
    """One trial: class, start state, move, seed, the code the move should give, and the
    logged rope it starts from ("" for the embedded layout)."""

    cls: str
    state: str
    move: str
    seed: int
    expected: str
    rope: str = ""

    @property
    def key(self) -> tuple[str, str, str, int, str]:
        return (self.cls, self.state, self.move, self.seed, self.rope)


def expected_code(start: Start, key: str) -> str:
    """The canonical code after ``start.move``; the move's cost key
    (:func:`~knotplan.core.moves.cost_key`) must be ``key``."""
    try:
        state, _ = from_code(start.state)
        step = apply_move(state, parse_move(start.move))
    except (MoveError, NotationError) as exc:
        raise CalibrationError(f"{start.state} {start.move}: {exc}") from None
    got = cost_key(state, step.move, step.cost_class)
    if got != key:
        raise CalibrationError(f"{start.state} {start.move} is priced as {got}, not {key}")
    return canonical_code(step.state)


def plan_trials(
    classes: Sequence[CalibrationClass], trials: int, seeds: Sequence[int]
) -> list[Trial]:
    """``trials`` trials per class: trial ``j`` is start ``j mod len(starts)`` on ``seeds[j]``."""
    if trials < 1:
        raise CalibrationError(f"trials must be at least 1, got {trials}")
    if trials > len(seeds):
        raise CalibrationError(f"{trials} trials per class need {trials} seeds, got {len(seeds)}")
    out = []
    for c in classes:
        expected = [expected_code(s, c.name) for s in c.starts]
        for j in range(trials):
            k = j % len(c.starts)
            st = c.starts[k]
            out.append(Trial(c.name, st.state, st.move, seeds[j], expected[k], st.rope))
    return out


def versions() -> dict[str, str]:
    """Versions of Python and of :data:`VERSIONED` packages."""
    out = {"python": platform.python_version()}
    for pkg in VERSIONED:
        try:
            out[pkg] = importlib_metadata.version(pkg)
        except importlib_metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def run_trial(trial: Trial) -> dict:
    """Run one trial on the simulated arm (real physics, real recogniser); its results record."""
    from knotplan.geometry.recognize import recognize_code
    from knotplan.sim.execute import PlannedRun, RunSettings, execute_moves
    from knotplan.sim.run import start_points

    t0 = time.perf_counter()
    points = (
        logged_rope_points(trial.rope, trial.state)
        if trial.rope
        else start_points(from_code(trial.state)[0])
    )
    res = execute_moves(
        points,
        PlannedRun((trial.move,), (trial.expected,)),
        recognize_code,
        settings=RunSettings(seed=trial.seed, max_retries=0, images=False),
    )
    error = res.steps[0].error if res.steps else "no step was executed"
    rec = {
        "class": trial.cls,
        "state": trial.state,
        "move": trial.move,
        "seed": trial.seed,
        "expected": trial.expected,
        "recognized": res.final_code,
        "success": bool(res.success),
        "refused": error.startswith("MoveRefused"),
        "error": error,
        "sim_seconds": round(res.sim_time, 3),
        "wall_seconds": round(time.perf_counter() - t0, 3),
        "versions": versions(),
    }
    return {**rec, "rope": trial.rope} if trial.rope else rec


def logged_rope_points(name: str, state: str) -> np.ndarray:
    """The link centres of the shipped logged rope ``catalog/calibration/<name>``, which must
    have been recognised as ``state`` when it was logged."""
    rope = read_rope(Path(str(shipped("calibration", name))))
    if rope.state != state:
        raise CalibrationError(f"logged rope {name} is of {rope.state}, not {state}")
    return rope.array


# -- the results file ------------------------------------------------------------------------------

_FIELDS = ("class", "state", "move", "seed", "success", "sim_seconds")


def read_results(path: str | Path) -> list[dict]:
    """The trial records of a results file (none if it does not exist). A last line cut off by
    a kill is ignored; any other line that is not a trial record is an error naming the line."""
    p = Path(path)
    if not p.exists():
        return []
    try:
        lines = p.read_text(encoding="utf-8").split("\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"cannot read results file {p}: {exc}") from None
    records = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or any(f not in rec for f in _FIELDS):
                raise ValueError("not a trial record")
        except (ValueError, RecursionError) as exc:
            if i == len(lines):  # the unterminated last line of a killed run
                continue
            raise CalibrationError(f"{p}, line {i}: {exc}") from None
        records.append(rec)
    return records


def _key(rec: dict) -> tuple[str, str, str, int, str]:
    return (rec["class"], rec["state"], rec["move"], int(rec["seed"]), rec.get("rope", ""))


def _open_for_append(path: Path):
    """Append mode, after cutting an unterminated last line (a trial killed mid-write)."""
    if path.exists() and path.stat().st_size:
        data = path.read_bytes()
        if not data.endswith(b"\n"):
            path.write_bytes(data[: data.rfind(b"\n") + 1])
    return path.open("a", encoding="utf-8")


def _record_of(fut, trial: Trial) -> dict:
    """The record a worker returned; a trial that raised stops the calibration, naming it
    (the trials recorded so far stay in the file)."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - any worker failure, pickling included
        rope = f" on rope {trial.rope}" if trial.rope else ""
        what = f"{trial.cls} {trial.state} {trial.move}{rope} seed {trial.seed}"
        raise CalibrationError(f"trial {what} failed: {type(exc).__name__}: {exc}") from None


def calibrate(
    trials: Sequence[Trial],
    results: str | Path,
    *,
    jobs: int = 1,
    run_fn: Callable[[Trial], dict] = run_trial,
    on_result: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run the trials not yet in ``results`` in ``jobs`` worker processes, appending each
    record to the file as it arrives (flushed); the records of all ``trials``, in their order.

    ``run_fn`` runs one trial in a worker (a picklable top-level function); ``on_result`` is
    called in this process with every record, old ones first (for a progress display).
    """
    if jobs < 1:
        raise CalibrationError(f"jobs must be at least 1, got {jobs}")
    path = Path(results)
    done = {_key(r): r for r in read_results(path)}
    todo = [t for t in trials if t.key not in done]
    for t in trials:
        if t.key in done and on_result is not None:
            on_result(done[t.key])
    if todo:
        ctx = multiprocessing.get_context("spawn")  # no fork of a process holding threads
        with _open_for_append(path) as out, ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
            futures = {pool.submit(run_fn, t): t for t in todo}
            for fut in as_completed(futures):
                rec = _record_of(fut, futures[fut])
                out.write(json.dumps(rec, sort_keys=True) + "\n")
                out.flush()
                done[_key(rec)] = rec
                if on_result is not None:
                    on_result(rec)
    return [done[t.key] for t in trials]


# -- derivation ------------------------------------------------------------------------------------


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a success rate (95% by default); (0, 1) for no trials."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends
    high = 1.0 if successes == n else min(1.0, centre + half)
    return (low, high)


@dataclass(frozen=True)
class ClassEstimate:
    """What was measured for one calibration class, and the cost derived from it."""

    name: str
    cost_class: str
    trials: int
    successes: int
    rate: float
    ci_low: float
    ci_high: float
    mean_seconds: float
    mean_wall_seconds: float
    seeds: tuple[int, ...]
    starts: tuple[tuple[str, str, str, int, int], ...]  # (state, move, rope, trials, successes)
    cost: float = MAX_COST
    cost_low: float = MAX_COST
    cost_high: float = MAX_COST
    unmeasurable: bool = True

    @property
    def expected_seconds(self) -> float:
        """Mean simulated seconds per attempt / p: the expected time to a success."""
        return self.mean_seconds / self.rate if self.successes else math.inf


def _mean(xs: Sequence[float]) -> float:
    return sum(xs) / len(xs) if xs else 0.0


def _start_of(rec: dict) -> tuple[str, str, str]:
    return (rec["state"], rec["move"], rec.get("rope", ""))


def estimate(classes: Sequence[CalibrationClass], records: Iterable[dict]) -> list[ClassEstimate]:
    """Rate, Wilson interval and mean seconds per class from its trial records (costs unset)."""
    by_class: dict[str, list[dict]] = {}
    for rec in records:
        by_class.setdefault(rec["class"], []).append(rec)
    out = []
    for c in classes:
        recs = by_class.get(c.name, [])
        if not recs:
            continue
        ok = sum(bool(r["success"]) for r in recs)
        starts = tuple(
            (s.state, s.move, s.rope, len(rs), sum(bool(r["success"]) for r in rs))
            for s in c.starts
            if (rs := [r for r in recs if _start_of(r) == (s.state, s.move, s.rope)])
        )
        lo, hi = wilson(ok, len(recs))
        out.append(
            ClassEstimate(
                c.name, c.cost_class, len(recs), ok, ok / len(recs), lo, hi,
                _mean([float(r["sim_seconds"]) for r in recs]),
                _mean([float(r.get("wall_seconds", 0.0)) for r in recs]),
                tuple(sorted({int(r["seed"]) for r in recs})), starts,
            )
        )  # fmt: skip
    return out


def _capped(seconds: float, p: float, unit: float) -> float:
    return MAX_COST if p <= 0 else min(MAX_COST, seconds / p / unit)


def derive_costs(estimates: Sequence[ClassEstimate]) -> tuple[list[ClassEstimate], float | None]:
    """Costs in units of the cheapest measured class's expected seconds to a success (so that
    class costs 1, as ``RM_I+(in)`` does in Table I), and that unit (None if nothing succeeded).

    cost = (mean seconds per attempt / p) / unit, capped at :data:`MAX_COST`; ``cost_low`` /
    ``cost_high`` use the upper / lower end of p's interval with the same unit.
    """
    finite = [e.expected_seconds for e in estimates if e.successes and e.mean_seconds > 0]
    unit = min(finite) if finite else None
    out = []
    for e in estimates:
        if unit is None or not e.successes:
            out.append(e)
            continue
        out.append(
            ClassEstimate(
                **{
                    **e.__dict__,
                    "cost": _capped(e.mean_seconds, e.rate, unit),
                    "cost_low": _capped(e.mean_seconds, e.ci_high, unit),
                    "cost_high": _capped(e.mean_seconds, e.ci_low, unit),
                    "unmeasurable": False,
                }
            )
        )
    return out, unit


METHOD = (
    "cost = (mean simulated seconds per attempt / success rate) / unit, the expected time to a "
    "success when a failed attempt is retried, in units of the cheapest measured class's "
    "expected time (which so costs 1, as RM_I+(in) does in Table I); success rate p with a "
    f"Wilson 95% interval; p = 0 gives {MAX_COST:g} (unmeasurable). One attempt per trial "
    "(max_retries = 0), no replanning; a refused move is a failure. A refined key "
    "(class:inner, class:own, class:tail) is priced apart from its class; classes not "
    "measured come from base."
)


def _class_table(e: ClassEstimate) -> dict:
    return {
        "cost_class": e.cost_class,
        "rate": round(e.rate, 4),
        "ci_low": round(e.ci_low, 4),
        "ci_high": round(e.ci_high, 4),
        "trials": e.trials,
        "successes": e.successes,
        "seeds": list(e.seeds),
        "mean_seconds": round(e.mean_seconds, 3),
        "mean_wall_seconds": round(e.mean_wall_seconds, 3),
        "cost": round(e.cost, 3),
        "cost_low": round(e.cost_low, 3),
        "cost_high": round(e.cost_high, 3),
        "unmeasurable": e.unmeasurable,
        "starts": [
            {"state": s, "move": m, **({"rope": r} if r else {}), "trials": n, "successes": k}
            for s, m, r, n, k in e.starts
        ],
    }


def calibrated_toml(
    estimates: Sequence[ClassEstimate],
    unit: float | None,
    *,
    command: str,
    name: str = "calibrated",
    date: str | None = None,
) -> str:
    """The cost model TOML: ``[costs]`` for the measured classes (the rest from Table I via
    ``base``), and ``[calibration]`` with the method, the versions and every class measured."""
    costs = {e.name: round(e.cost, 3) for e in estimates if e.name in KEYS}
    meta: dict = {
        "date": date or time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command,
        "method": METHOD,
        "max_cost": MAX_COST,
        "versions": versions(),
    }
    if unit is not None:
        meta["unit_seconds"] = round(unit, 3)
    meta["classes"] = {e.name: _class_table(e) for e in estimates}
    doc = {
        "name": name,
        "base": DEFAULT_NAME,
        "costs": {c: costs[c] for c in KEYS if c in costs},
        "calibration": meta,
    }
    return tomli_w.dumps(doc)


@dataclass(frozen=True)
class Calibration:
    """The outcome of :func:`run_calibration`: the estimates, their unit and the files."""

    estimates: tuple[ClassEstimate, ...]
    unit_seconds: float | None
    results: str
    output: str
    new_trials: int

    def to_dict(self) -> dict:
        """The ``knotplan calibrate --json`` record."""
        return {
            "results": self.results,
            "output": self.output,
            "new_trials": self.new_trials,
            "unit_seconds": self.unit_seconds,
            "max_cost": MAX_COST,
            "classes": {e.name: _class_table(e) for e in self.estimates},
        }


def parse_seeds(text: str) -> range:
    """``A..B`` (both included) as ``range(A, B + 1)``."""
    a, sep, b = text.partition("..")
    try:
        lo, hi = int(a), int(b)
    except ValueError:
        lo, hi = 0, -1
    if not sep or lo < 0 or hi < lo:
        raise CalibrationError(f"seeds must be A..B with 0 <= A <= B, got {text!r}")
    return range(lo, hi + 1)


def run_calibration(
    classes: Sequence[CalibrationClass],
    trials: int,
    seeds: Sequence[int],
    results: str | Path,
    output: str | Path,
    *,
    jobs: int = 1,
    command: str = "",
    on_result: Callable[[dict], None] | None = None,
    run_fn: Callable[[Trial], dict] = run_trial,
) -> Calibration:
    """Plan the trials, run the missing ones (:func:`calibrate`, with ``run_fn``), derive the
    costs and write the cost model TOML to ``output`` (atomically; never onto ``results``),
    named after the file (``rv6sl-calibrated.toml``: ``name = "rv6sl-calibrated"``)."""
    check_not_input(output, (results,))
    planned = plan_trials(classes, trials, seeds)
    before = len(read_results(results))
    records = calibrate(planned, results, jobs=jobs, run_fn=run_fn, on_result=on_result)
    estimates, unit = derive_costs(estimate(classes, records))
    text = calibrated_toml(estimates, unit, command=command, name=Path(output).stem)
    with atomic_output(output, inputs=(results,)) as f:
        f.write(text)
    new = len(read_results(results)) - before
    return Calibration(tuple(estimates), unit, str(results), str(output), new)
