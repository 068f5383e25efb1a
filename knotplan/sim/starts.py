"""Calibration starts taken from logged runs: ropes as the arm left them, before a retract.

A retract (``C_I-``, ``C_T-``, ``R_I-``) is only ever asked for by a replan, on a rope the arm
has just made, often by a move that came out wrong; an embedded layout of a state is a
cleaner rope than that. The class of ``C_T-`` after the figure-eight's failed under-crossing,
``CR-(L,out)``, came out 8 of 8 times from its embedded starts, and that very retract 0 of 23
times in full runs. So the calibration measures retracts from **logged ropes**: the link
centres a run logged at the step boundary before a retract, with the state recognised
there; the move is the one the replan asked for.

:func:`harvest` picks them from run logs by a fixed rule; :func:`write_rope` and
:func:`read_rope` are the file format (JSON), whose ``points`` key is the point-chain JSON
that ``knotplan recognize`` reads.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet

from knotplan.core.canonical import from_code
from knotplan.core.moves import apply_move, cost_key
from knotplan.core.notation import parse_move
from knotplan.errors import KnotplanError, MoveError, NotationError
from knotplan.files import write_text_atomic
from knotplan.inputs import check_file_size, load_json_bounded
from knotplan.io.mcaplog import read_log
from knotplan.sim.rope import rope_chain
from knotplan.sim.world import connect, create_world

__all__ = [
    "FORMAT",
    "RETRACTS",
    "LoggedRope",
    "RopeStart",
    "RopeStartError",
    "harvest",
    "logged_retracts",
    "read_rope",
    "relaid_code",
    "write_rope",
]

#: The ``format`` field of a logged-rope file.
FORMAT = "knotplan-logged-rope/1"
#: Move kinds a rope start is harvested for.
RETRACTS = ("C_I-", "C_T-", "R_I-")
#: Largest logged-rope file read (a 60-link rope is about 3 KB).
MAX_ROPE_BYTES = 1 << 20


class RopeStartError(KnotplanError, ValueError):
    """A logged-rope file that cannot be read, or a run log whose seed is not a number."""


@dataclass(frozen=True)
class LoggedRope:
    """A rope a run logged (link centres, metres) and the state recognised on it, with where
    it was logged: the log's file name, the run's seed and the step boundary (the rope
    before step ``step``)."""

    state: str
    points: tuple[tuple[float, float, float], ...]
    log: str
    seed: int
    step: int

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.points, dtype=float)

    @property
    def name(self) -> str:
        """Its file name: ``<log stem>-step<k>.json``."""
        return f"{Path(self.log).stem}-step{self.step}.json"


@dataclass(frozen=True)
class RopeStart:
    """A retract a replan asked for on a logged rope, the move's cost key, and the state the
    run was planned to (its code)."""

    key: str
    move: str
    rope: LoggedRope
    goal: str = ""


def _key_of(state: str, move: str) -> str:
    d, _ = from_code(state)
    step = apply_move(d, parse_move(move))
    return cost_key(d, step.move, step.cost_class)


def _rounded(points: np.ndarray) -> tuple[tuple[float, float, float], ...]:
    return tuple((round(x, 6), round(y, 6), round(z, 6)) for x, y, z in points.tolist())


def logged_retracts(log_paths: Iterable[str | Path]) -> list[RopeStart]:
    """Every logged retract attempt with the rope before it, in the order of ``log_paths``
    and of the steps. The state is the one recognised at the step boundary before it (the
    run's start code for its first step). Attempts whose state or rope was not logged, or
    whose move does not apply to that state, are skipped."""
    out = []
    for path in log_paths:
        log = read_log(path)
        meta = log.metadata.get("knotplan", {})
        frames = dict(log.rope_points)
        state, goal = meta.get("start_code", ""), meta.get("planned_to", "")
        try:
            seed = int(meta.get("seed", -1))
        except ValueError:
            raise RopeStartError(
                f"{path}: the log's seed {meta['seed']!r} is not a number"
            ) from None
        for s in log.steps:
            points = frames.get(s.step - 1)
            if s.move.startswith(RETRACTS) and state and points is not None:
                with contextlib.suppress(MoveError, NotationError):
                    rope = LoggedRope(state, _rounded(points), Path(path).name, seed, s.step)
                    out.append(RopeStart(_key_of(state, s.move), s.move, rope, goal))
            if s.recognized:
                state = s.recognized
    return out


def harvest(
    log_paths: Sequence[str | Path],
    *,
    pairs: int = 2,
    ropes: int = 2,
    accept: Callable[[RopeStart], bool] | None = None,
    asks: Callable[[str, str], str | None] | None = None,
) -> dict[str, list[RopeStart]]:
    """Rope starts per cost key, by a fixed rule.

    Of the logged retract attempts (:func:`logged_retracts`), one per (seed, state, move) is
    kept, the first (runs of one seed under two cost tables share their rope until they part).
    Per cost key, the ``pairs`` (state, move) pairs with the most such attempts (ties: state
    code, then move), and of each the first ``ropes`` attempts that ``accept`` takes (all, if
    None; it is called in that order, only until enough are taken, so it may be slow, e.g.
    :func:`relaid_code` checks).

    With ``asks`` ((state, goal code) -> the first move a replan asks for there, or None):
    at the state of every pair taken, a retract it asks for that is not a pair yet becomes
    one of its key, on the first ``ropes`` ropes logged in that state that ``accept`` takes.
    A cost table's replans ask for retracts the runs logged under another table never made;
    with ``asks`` from the table being measured, its own replans' retracts are priced too.
    """
    first: dict[tuple[int, str, str], RopeStart] = {}
    for start in logged_retracts(log_paths):
        first.setdefault((start.rope.seed, start.rope.state, start.move), start)
    kept = list(first.values())  # in log order, one per (seed, state, move)
    by_key: dict[str, dict[tuple[str, str], list[RopeStart]]] = {}
    for start in kept:
        pair = (start.rope.state, start.move)
        by_key.setdefault(start.key, {}).setdefault(pair, []).append(start)
    chosen = {
        key: sorted(by_key[key].items(), key=lambda kv: (-len(kv[1]), kv[0]))[:pairs]
        for key in sorted(by_key)
    }
    out = {
        key: [s for _, found in ranked for s in _first(found, ropes, accept)]
        for key, ranked in chosen.items()
    }
    if asks is not None:
        states = [s for ranked in chosen.values() for _, found in ranked for s in found]
        for found in _asked(kept, states, asks):
            out.setdefault(found[0].key, []).extend(_first(found, ropes, accept))
    return out


def _asked(kept: list[RopeStart], states: list[RopeStart], asks) -> list[list[RopeStart]]:
    """For each (state, goal) of ``states``: the retract ``asks`` gives there, if it is not a
    logged pair, on every rope logged in that state (one per seed, in log order)."""
    logged = {(s.rope.state, s.move) for s in kept}
    at_state: dict[str, dict[int, LoggedRope]] = {}
    for s in kept:
        at_state.setdefault(s.rope.state, {}).setdefault(s.rope.seed, s.rope)
    out = []
    for state, goal in dict.fromkeys((s.rope.state, s.goal) for s in states):
        move = asks(state, goal)
        if not move or not move.startswith(RETRACTS) or (state, move) in logged:
            continue
        logged.add((state, move))
        key = _key_of(state, move)
        out.append([RopeStart(key, move, rope, goal) for rope in at_state[state].values()])
    return out


def _first(starts: list[RopeStart], n: int, accept) -> list[RopeStart]:
    taken = []
    for s in starts:
        if len(taken) == n:
            break
        if accept is None or accept(s):
            taken.append(s)
    return taken


def relaid_code(points: np.ndarray, recognize_fn: Callable[[np.ndarray], str], seed: int) -> str:
    """What a rope laid along ``points`` reads as after the one-second settle every simulated
    run starts with, on ``seed`` ("" if the recogniser fails): a logged rope laid out again
    is resampled to the rope's links and settles, and a tight crossing can open."""
    client = connect()
    try:
        sim = create_world(client, np.asarray(points, dtype=float), rng=np.random.default_rng(seed))
        sim.settle(1.0)
        try:
            return str(recognize_fn(rope_chain(sim.rope)))
        except KnotplanError:
            return ""
    finally:
        pybullet.disconnect(client)


def write_rope(path: str | Path, rope: LoggedRope) -> Path:
    """Write ``rope`` as a logged-rope file (JSON, one line, atomically)."""
    doc = {
        "format": FORMAT,
        "state": rope.state,
        "log": rope.log,
        "seed": rope.seed,
        "step": rope.step,
        "points": [list(p) for p in rope.points],
    }
    return write_text_atomic(path, json.dumps(doc) + "\n")


def read_rope(path: str | Path) -> LoggedRope:
    """A logged-rope file: its format, fields, a state code and an (N, 3) array of finite
    ``points``; :class:`RopeStartError` otherwise."""
    p = Path(path)
    try:
        check_file_size(p, MAX_ROPE_BYTES, "logged rope")
        doc = load_json_bounded(p.read_bytes(), str(p), RopeStartError)
    except OSError as exc:
        raise RopeStartError(f"{p}: {exc.strerror or exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise RopeStartError(f"{p}: not a logged-rope file (format {FORMAT!r})")
    try:
        pts = np.asarray(doc["points"], dtype=float)
        state, log = str(doc["state"]), str(doc["log"])
        seed, step = int(doc["seed"]), int(doc["step"])
        from_code(state)
    except (KeyError, TypeError, ValueError, NotationError) as exc:
        raise RopeStartError(f"{p}: bad logged-rope field: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.isfinite(pts).all():
        raise RopeStartError(f"{p}: points must be an N x 3 array of finite numbers")
    return LoggedRope(state, _rounded(pts), log, seed, step)
