"""Closed-loop execution of a move plan on the simulated RV-6SL, logged to MCAP.

The loop is generic: after every primitive the rope's point chain (link centres and both
tips: :func:`~knotplan.sim.rope.rope_chain`) is handed to the injected
``recognize_fn(points) -> code`` and compared with the expected state code; on a
mismatch the move is retried when the rope is still in the state before it (e.g. a failed
grasp), otherwise ``replan_fn(code, refused)`` (if given) supplies new moves from the
recognised state. A move refused before the hand moved (:class:`MoveRefused`: no plan or no
joint path on this rope) is not retried, as it would be refused again: the replanner is asked
for a plan that does not start with it. Such a refusal is no attempt on the rope and does not
count against ``max_retries`` (:data:`MAX_REFUSALS` bounds them).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
import pybullet as p

from knotplan.errors import KnotplanError
from knotplan.io.mcaplog import LOG_ERROR, LOG_WARNING, OUTCOME_RECORD, McapLogger
from knotplan.sim.camera import render_jpeg
from knotplan.sim.gripper import GraspError
from knotplan.sim.motion import HandPose, MotionError, move_hand, park
from knotplan.sim.primitives import (
    DEFAULT_VARIANT,
    MoveRefused,
    PrimitiveError,
    Variant,
    draw_on_tip,
    has_variants,
    moved_end,
    perform_move,
    unfold_tip,
    withdraw_touching_tip,
)
from knotplan.sim.rehearse import rehearse
from knotplan.sim.rope import RopeParams, rope_chain, rope_points
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim, connect, create_world

__all__ = [
    "ExecutionError",
    "ExecutionResult",
    "StepResult",
    "PlannedRun",
    "RunSettings",
    "execute_moves",
    "straight_rope",
    "place_chain",
]

RecognizeFn = Callable[[np.ndarray], str]
#: Perception other than the link centres: sim -> (chain read, code or "", capture or None).
ObserveFn = Callable[[Sim], tuple[np.ndarray, str, object]]
#: (recognised code, moves refused on the rope as it lies) -> new moves, or (moves, codes).
ReplanFn = Callable[[str, frozenset[str]], "Sequence[str] | tuple[Sequence[str], Sequence[str]]"]

WORK_CENTRE = (0.55, 0.0)
PARK = HandPose(0.30, 0.0, 0.35, 0.0)
LOG_PERIOD = 0.1  # s of simulated time between /tf and /rope messages
#: Moves refused before the hand moved (no plan, no joint path) that are replanned around on
#: the rope as it lies before the run gives up. Refusals cost no attempt on the rope, only a
#: replan each, so they are bounded apart from ``max_retries``.
MAX_REFUSALS = 4


class ExecutionError(KnotplanError, ValueError):
    """The execution request itself is invalid (bad start state, mismatched lists)."""


@dataclass(frozen=True)
class StepResult:
    """One executed move: what was expected, what was recognised, and when (sim seconds)."""

    index: int
    attempt: int
    move: str
    expected: str
    recognized: str
    ok: bool
    time: float
    wall_time: float
    error: str = ""


@dataclass(frozen=True)
class ExecutionResult:
    """Outcome of :func:`execute_moves`."""

    success: bool
    steps: tuple[StepResult, ...]
    log_path: str | None
    final_code: str
    sim_time: float
    wall_time: float

    def to_dict(self) -> dict:
        """The ``knotplan execute --json`` record (without its ``warnings``)."""
        steps = [
            {
                "move": st.move,
                "expected": st.expected,
                "recognized": st.recognized,
                "ok": st.ok,
                "attempt": st.attempt,
                "time": round(st.time, 3),
                "wall_time": round(st.wall_time, 3),
                "error": st.error,
            }
            for st in self.steps
        ]
        return {
            "success": self.success,
            "steps": steps,
            "final": self.final_code,
            "log": self.log_path,
            "sim_time": round(self.sim_time, 3),
            "wall_time": round(self.wall_time, 3),
        }


def straight_rope(params: RopeParams | None = None) -> np.ndarray:
    """Link centres of a straight rope along +y through the work centre (I at -y)."""
    params = params or RopeParams()
    n = params.n_links
    half = params.pitch * (n - 1) / 2
    return np.stack(
        [np.full(n, WORK_CENTRE[0]), np.linspace(-half, half, n), np.full(n, params.radius)],
        axis=1,
    )


def place_chain(points: np.ndarray, params: RopeParams | None = None) -> np.ndarray:
    """Scale a chain (any units/placement) to the rope length and centre it in the work area.

    x/y are scaled about the centroid so the projected length equals the rope's; heights
    are scaled by the same factor and then at least one rope radius.
    """
    params = params or RopeParams()
    pts = np.asarray(points, dtype=float).copy()
    length = float(np.sum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)))
    if length <= 0:
        raise ExecutionError("start chain has zero length")
    scale = params.pitch * (params.n_links - 1) / length
    c = pts[:, :2].mean(axis=0)
    pts[:, :2] = (pts[:, :2] - c) * scale + np.array(WORK_CENTRE)
    pts[:, 2] = np.maximum(pts[:, 2] * scale, params.radius)
    return pts


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("knotplan", "pybullet", "numpy", "mcap", "zstandard", "pillow"):
        try:
            out[pkg] = importlib_metadata.version(pkg)
        except importlib_metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _link_frames(sim: Sim) -> list[tuple[str, str, tuple, tuple]]:
    frames = []
    for j, name in enumerate(sim.arm.link_names):
        st = p.getLinkState(
            sim.arm.body, j, computeForwardKinematics=True, physicsClientId=sim.client
        )
        frames.append(("world", name, tuple(st[4]), tuple(st[5])))
    return frames


class _Recorder:
    """on_step callback writing /tf and /rope every LOG_PERIOD of simulated time."""

    def __init__(self, logger: McapLogger):
        self.logger = logger
        self.next_t = 0.0

    def __call__(self, sim: Sim) -> None:
        if sim.time + 1e-9 < self.next_t:
            return
        self.next_t = sim.time + LOG_PERIOD
        self.logger.transforms(sim.time, _link_frames(sim))
        self.logger.rope(sim.time, rope_points(sim.rope), sim.rope.params.radius)


@dataclass(frozen=True)
class PlannedRun:
    """The moves to execute and the canonical state code expected after each."""

    moves: tuple[str, ...]
    expected: tuple[str, ...]


@dataclass(frozen=True)
class RunSettings:
    """How a run is executed.

    Attributes:
        seed: seeds the friction and start-pose variation (``numpy.random.default_rng``).
        gui: show the pybullet GUI (default headless).
        max_retries: failed attempts allowed in total before giving up. A move refused
            before the hand moved (:class:`MoveRefused`) is no attempt; it is replanned
            around, up to :data:`MAX_REFUSALS` moves on the rope as it lies.
        images: log a camera JPEG after every step.
        stop_after: end the run after this many executed moves, right or wrong (None: no
            limit). The moves after it are still passed on to each primitive, so the motions
            are those of the full run: the first steps of a plan can be validated alone.
        observe: perception after each move instead of ``recognize_fn`` on the link centres,
            e.g. :class:`knotplan.sim.perception.CameraObserver` (None: the link centres).
        rehearse: before each move that has variants (an under-crossing), rehearse them on
            a model of the rope and make the first that gives the expected state
            (:mod:`knotplan.sim.rehearse`).
    """

    seed: int = 0
    gui: bool = False
    max_retries: int = 2
    images: bool = True
    stop_after: int | None = None
    observe: ObserveFn | None = None
    rehearse: bool = False


@dataclass
class _Loop:
    """The executor's bookkeeping: the plan being run and where it stands."""

    plan: list[str]
    expected: list[str]
    before: str  # the recognised state before the current move
    final: str = ""
    i: int = 0
    failures: int = 0
    attempt: int = 0
    refused: set[str] = field(default_factory=set)  # refused on the rope as it lies


def _check_start(start_points: np.ndarray | Sequence) -> np.ndarray:
    pts = np.asarray(start_points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ExecutionError(f"start points must be (N,3), got {pts.shape}")
    return pts


def _open_log(log_path, planned: PlannedRun, settings: RunSettings, metadata) -> McapLogger:
    logger = McapLogger(log_path)
    logger.metadata(
        "knotplan",
        {
            "plan": list(planned.moves),
            "expected": list(planned.expected),
            "seed": str(settings.seed),
            "versions": _versions(),
            "start": "points",
            **(metadata or {}),
        },
    )
    return logger


def _observe(sim: Sim, recognize_fn: RecognizeFn, observe: ObserveFn | None = None):
    """The rope's chain and its recognised code; a degenerate projection (touching strands)
    is let settle and looked at once more. With ``observe``: its chain, code and capture."""
    if observe is not None:
        chain, code, cap = observe(sim)
        if not code:
            sim.settle(2.0, min_time=1.0)
            chain, code, cap = observe(sim)
        return chain, code, cap
    pts = rope_chain(sim.rope)
    code = _recognize(recognize_fn, pts)
    if not code:
        sim.settle(2.0, min_time=1.0)
        pts = rope_chain(sim.rope)
        code = _recognize(recognize_fn, pts)
    return pts, code, None


def _moved_end(sim: Sim, move: str) -> str | None:
    """The end ``move`` carries (None: none, or the move has no primitive)."""
    try:
        return moved_end(sim, move)
    except (KnotplanError, ValueError):  # not a move the arm has
        return None


def _attempt(
    sim: Sim, move: str, rest: Sequence[str], variant: Variant = DEFAULT_VARIANT
) -> tuple[str, bool]:
    """Perform ``move`` (its ``variant``) and park; (error text or "", whether it was refused
    before moving)."""
    try:
        perform_move(sim, move, rest, variant=variant)
        _park(sim)
    except (PrimitiveError, GraspError, IKError, MotionError) as exc:
        _safe_park(sim)
        return f"{type(exc).__name__}: {exc}", isinstance(exc, MoveRefused)
    return "", False


def _variant(sim: Sim, move: str, rest, exp: str, recognize_fn, settings, logger) -> Variant:
    """The variant of ``move`` to make: the first that a rehearsal on a model of the rope
    brings to ``exp`` (``settings.rehearse`` and a move with variants), else its own."""
    if not settings.rehearse or not exp or not _has_variants(sim, move):
        return DEFAULT_VARIANT
    got = rehearse(rope_points(sim.rope), sim.q_cmd, move, rest, exp, recognize_fn)
    if logger is not None:
        logger.log(sim.time, f"{move}: {got.summary()}")
    return got.variant or DEFAULT_VARIANT


def _has_variants(sim: Sim, move: str) -> bool:
    try:
        return has_variants(sim, move)
    except (KnotplanError, ValueError):  # not a move the arm has: it is refused anyway
        return False


def _tidy(sim: Sim, tidy: Callable[[], object]) -> bool:
    """After an unreadable observation: run the hand motion ``tidy`` (None from it: nothing to
    do) and park, so the state can be read again; whether the hand moved. A failed motion
    parks safely."""
    try:
        if tidy() is None:
            return False
        _park(sim)
    except (PrimitiveError, GraspError, IKError, MotionError):
        _safe_park(sim)
    return True


def _log_step(logger, sim: Sim, step: StepResult, pts: np.ndarray, images: bool) -> None:
    logger.step(
        sim.time,
        step=step.index,
        move=step.move,
        expected=step.expected,
        recognized=step.recognized,
        ok=step.ok,
        points=pts,
        attempt=step.attempt,
        wall_time=step.wall_time,
        error=step.error,
    )
    logger.rope_points(sim.time, step.index, pts)
    note = f" ({step.error})" if step.error else ""
    logger.log(
        sim.time,
        f"{step.move}: expected {step.expected!r} got {step.recognized!r}{note}",
        level=LOG_WARNING if not step.ok else 2,
    )
    if images:
        logger.image(sim.time, render_jpeg(sim.client))


def _after_failure(loop: _Loop, refusal: bool, max_retries: int) -> str:
    """What follows a failed step: ``"stop"``, ``"retry"`` (same move) or ``"replan"``."""
    if refusal and loop.final == loop.before:
        # the hand never moved: no attempt on the rope, but the move is replanned around
        loop.refused.add(loop.plan[loop.i])
        return "stop" if len(loop.refused) > MAX_REFUSALS else "replan"
    loop.failures += 1
    if loop.failures > max_retries:
        return "stop"
    if loop.final == loop.before:
        return "retry"  # nothing changed: try the same move again
    loop.refused.clear()
    return "replan"


def _replan(loop: _Loop, replan_fn: ReplanFn | None) -> bool:
    """Ask for new moves from the recognised state; False when there is nothing to run."""
    if replan_fn is None or not loop.final:
        return False
    new = replan_fn(loop.final, frozenset(loop.refused))
    if isinstance(new, tuple):
        moves, expected = list(new[0]), list(new[1])
    else:
        moves = list(new)
        expected = [""] * (len(moves) - 1) + [loop.expected[-1]] if moves else []
    loop.plan, loop.expected, loop.i, loop.attempt = moves, expected, 0, 0
    loop.before = loop.final
    return True


def _read_after(sim: Sim, move: str, end, refusal: bool, recognize_fn, settings, logger):
    """(chain, code, capture) after ``move``; an unreadable state is looked at once more after
    tidying: a tip resting on a strand in the link centres is drawn back off it, and after a
    refused camera frame the tip the move carried (``end``) is laid out straight if folded,
    else drawn on if it reaches just past its crossing (``docs/perception.md``)."""
    seen, code, cap = _observe(sim, recognize_fn, settings.observe)
    if code:
        return seen, code, cap
    if seen is not None and _tidy(sim, lambda: withdraw_touching_tip(sim, seen)):
        return _observe(sim, recognize_fn, settings.observe)
    if seen is not None or refusal or not end:
        return seen, code, cap
    for tidy, what in ((unfold_tip, "laid out"), (draw_on_tip, "drawn on past its crossing")):
        if _tidy(sim, lambda tidy=tidy: tidy(sim, end)):
            if logger is not None:
                logger.log(sim.time, f"camera frame refused after {move}: {end} tip {what}")
            return _observe(sim, recognize_fn, settings.observe)
    return seen, code, cap


def _run_loop(sim, loop: _Loop, recognize_fn, replan_fn, settings, logger, wall0) -> list:
    """Execute, recognise, retry or replan until the plan is done or the budget is spent."""
    steps: list[StepResult] = []
    while loop.i < len(loop.plan):
        move, exp = loop.plan[loop.i], loop.expected[loop.i]
        end = _moved_end(sim, move) if settings.observe is not None else None  # camera only
        rest = loop.plan[loop.i + 1 :]
        variant = _variant(sim, move, rest, exp, recognize_fn, settings, logger)
        error, refusal = _attempt(sim, move, rest, variant)
        seen, loop.final, cap = _read_after(sim, move, end, refusal, recognize_fn, settings, logger)
        pts = rope_chain(sim.rope)  # the truth is logged beside what the camera saw
        ok = not error and loop.final == exp
        step = StepResult(
            len(steps), loop.attempt, move, exp, loop.final, ok, sim.time,
            time.perf_counter() - wall0, error,
        )  # fmt: skip
        steps.append(step)
        if logger is not None:
            _log_step(logger, sim, step, pts, settings.images)
            if cap is not None:
                logger.depth(sim.time, step.index, cap, seen)
        if settings.stop_after is not None and len(steps) >= settings.stop_after:
            loop.i += ok
            if logger is not None:
                logger.log(sim.time, f"stopped after {settings.stop_after} moves (stop_after)")
            break
        if ok:
            loop.before, loop.i, loop.attempt = loop.final, loop.i + 1, 0
            loop.refused.clear()
            continue
        then = _after_failure(loop, refusal, settings.max_retries)
        if then == "retry":
            loop.attempt += 1
        elif then == "stop" or not _replan(loop, replan_fn):
            break
    return steps


def execute_moves(
    start_points: np.ndarray | Sequence,
    planned: PlannedRun,
    recognize_fn: RecognizeFn,
    *,
    settings: RunSettings = RunSettings(),
    replan_fn: ReplanFn | None = None,
    is_goal: Callable[[str], bool] | None = None,
    start_code: str | None = None,
    log_path: str | Path | None = None,
    metadata: dict | None = None,
) -> ExecutionResult:
    """Execute ``planned`` on a simulated rope laid along ``start_points``, checking the
    expected state after each move.

    Args:
        start_points: (N,3) link-centre chain in metres (table frame), e.g.
            :func:`straight_rope` or :func:`place_chain` of an embedded state.
        planned: the moves and the state code expected after each.
        recognize_fn: rope points (N,3) -> state code; exceptions count as recognised "".
        settings: seed, retries, images, stop_after (:class:`RunSettings`).
        replan_fn: (recognised code, moves refused there) -> new moves (or
            ``(moves, expected_codes)``) from it, not starting with a refused move.
        is_goal: recognised code -> goal reached? (default: equals the last expected code).
        start_code: code of the start state (default: ``recognize_fn`` of the start chain).
        log_path: MCAP file to write, or None for no log.
        metadata: extra entries for the log's ``knotplan`` metadata record.

    Success means every move ran and the last recognised state is the goal. A replan that
    returns no moves ends the run (success if the recognised state is the goal).
    """
    if len(planned.moves) != len(planned.expected):
        raise ExecutionError("moves and expected codes differ in length")
    if settings.stop_after is not None and settings.stop_after < 1:
        raise ExecutionError(f"stop_after must be at least 1, got {settings.stop_after}")
    pts0 = _check_start(start_points)
    wall0 = time.perf_counter()
    client = connect(settings.gui)
    logger = None
    try:
        sim = create_world(client, pts0, rng=np.random.default_rng(settings.seed))
        if log_path is not None:
            logger = _open_log(log_path, planned, settings, metadata)
            sim.on_step.append(_Recorder(logger))
        sim.settle(1.0)
        pts = rope_chain(sim.rope)
        code = _recognize(recognize_fn, pts)
        if logger is not None:
            logger.rope_points(sim.time, -1, pts)
            logger.log(sim.time, f"start: {code!r}")
            if settings.images:
                logger.image(sim.time, render_jpeg(client))
        loop = _Loop(list(planned.moves), list(planned.expected), start_code or code, code)
        steps = _run_loop(sim, loop, recognize_fn, replan_fn, settings, logger, wall0)
        goal_test = is_goal or (lambda c: bool(loop.expected) and c == loop.expected[-1])
        success = loop.i >= len(loop.plan) and goal_test(loop.final)
        if logger is not None:
            level = 2 if success else LOG_ERROR
            logger.log(sim.time, f"finished: success={success}", level=level)
            logger.metadata(OUTCOME_RECORD, {"success": str(success).lower(), "final": loop.final})
        return ExecutionResult(
            success, tuple(steps), str(log_path) if log_path else None, loop.final, sim.time,
            time.perf_counter() - wall0,
        )  # fmt: skip
    finally:
        if logger is not None:
            logger.close()
        p.disconnect(client)


def _recognize(fn: RecognizeFn, pts: np.ndarray) -> str:
    try:
        return str(fn(pts))
    except Exception:  # noqa: BLE001 - any recogniser failure is an unrecognised state
        return ""


def _park(sim: Sim) -> None:
    """Straight to :data:`PARK`; by joint interpolation when the straight path has no
    continuous IK solution (J6 near its limit after many turns of the hand)."""
    try:
        move_hand(sim, [PARK])
    except MotionError:
        park(sim, PARK)


def _safe_park(sim: Sim) -> None:
    """Open the hand and move up and away after a failed primitive, ignoring motion errors."""
    from knotplan.sim.gripper import open_fingers

    open_fingers(sim)
    now = sim.tcp_pose()[:3, 3]
    try:
        move_hand(sim, [HandPose(now[0], now[1], 0.12, 0.0), PARK])
    except MotionError:
        try:
            park(sim, PARK)
        except (IKError, MotionError):
            pass
    except IKError:
        pass
    sim.settle(2.0)
