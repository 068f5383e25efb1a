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
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
import pybullet as p

from knotplan.errors import KnotplanError
from knotplan.io.mcaplog import LOG_ERROR, LOG_WARNING, OUTCOME_RECORD, McapLogger
from knotplan.sim.camera import render_jpeg
from knotplan.sim.gripper import GraspError
from knotplan.sim.motion import HandPose, MotionError, move_hand, park
from knotplan.sim.primitives import MoveRefused, PrimitiveError, perform_move
from knotplan.sim.rope import RopeParams, rope_chain, rope_points
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim, connect, create_world

__all__ = [
    "ExecutionError",
    "ExecutionResult",
    "StepResult",
    "execute_plan",
    "straight_rope",
    "place_chain",
]

RecognizeFn = Callable[[np.ndarray], str]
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
    """Outcome of :func:`execute_plan`."""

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


def _start_points(start: np.ndarray | Sequence | str, embed_fn: Callable | None) -> np.ndarray:
    if isinstance(start, str):
        if start in ("", "straight"):
            return straight_rope()
        if embed_fn is None:
            raise ExecutionError(f"start state {start!r} needs embed_fn to lay it out")
        return place_chain(np.asarray(embed_fn(start), dtype=float))
    pts = np.asarray(start, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ExecutionError(f"start points must be (N,3), got {pts.shape}")
    return pts


def execute_plan(
    start_points_or_state: np.ndarray | Sequence | str,
    moves: Sequence[str],
    expected_codes: Sequence[str],
    *,
    seed: int,
    log_path: str | Path | None,
    gui: bool = False,
    recognize_fn: RecognizeFn,
    replan_fn: ReplanFn | None = None,
    max_retries: int = 2,
    embed_fn: Callable[[str], np.ndarray] | None = None,
    start_code: str | None = None,
    costs: dict | None = None,
    images: bool = True,
    is_goal: Callable[[str], bool] | None = None,
    metadata: dict | None = None,
    stop_after: int | None = None,
) -> ExecutionResult:
    """Execute ``moves`` on a simulated rope, checking ``expected_codes`` after each.

    Args:
        start_points_or_state: (N,3) link-centre chain in metres (table frame), or a state
            code laid out by ``embed_fn`` (``"straight"`` needs none).
        moves, expected_codes: the plan and the state code expected after each move.
        seed: seeds the friction and start-pose variation (``numpy.random.default_rng``).
        log_path: MCAP file to write, or None for no log.
        recognize_fn: rope points (N,3) -> state code; exceptions count as recognised "".
        replan_fn: (recognised code, moves refused there) -> new moves (or
            ``(moves, expected_codes)``) from it, not starting with a refused move.
        max_retries: failed attempts allowed in total before giving up. A move refused
            before the hand moved (:class:`MoveRefused`) is no attempt; it is replanned
            around, up to :data:`MAX_REFUSALS` moves on the rope as it lies.
        start_code: code of the start state (default: ``recognize_fn`` of the start chain).
        is_goal: recognised code -> goal reached? (default: equals the last expected code).
        metadata: extra string-valued entries for the log's ``knotplan`` metadata record.
        stop_after: end the run after this many executed moves, right or wrong (None: no
            limit). The moves after it are still passed on to each primitive, so the motions
            are those of the full run: the first steps of a plan can be validated alone.

    Success means every move ran and the last recognised state is the goal. A replan that
    returns no moves ends the run (success if the recognised state is the goal).
    """
    if len(moves) != len(expected_codes):
        raise ExecutionError("moves and expected_codes differ in length")
    if stop_after is not None and stop_after < 1:
        raise ExecutionError(f"stop_after must be at least 1, got {stop_after}")
    pts0 = _start_points(start_points_or_state, embed_fn)
    rng = np.random.default_rng(seed)
    wall0 = time.perf_counter()
    client = connect(gui)
    logger = McapLogger(log_path) if log_path is not None else None
    try:
        sim = create_world(client, pts0, rng=rng)
        if logger is not None:
            logger.metadata(
                "knotplan",
                {
                    "plan": list(moves),
                    "expected": list(expected_codes),
                    "seed": str(seed),
                    "costs": costs or {},
                    "versions": _versions(),
                    "start": str(start_points_or_state)
                    if isinstance(start_points_or_state, str)
                    else "points",
                    **(metadata or {}),
                },
            )
            sim.on_step.append(_Recorder(logger))
        sim.settle(1.0)
        pts = rope_chain(sim.rope)
        code = _recognize(recognize_fn, pts)
        before = start_code if start_code is not None else code
        if logger is not None:
            logger.rope_points(sim.time, -1, pts)
            logger.log(sim.time, f"start: {code!r}")
            if images:
                logger.image(sim.time, render_jpeg(client))
        plan, expected = list(moves), list(expected_codes)
        steps: list[StepResult] = []
        i, failures, attempt = 0, 0, 0
        refused: set[str] = set()  # moves refused on the rope as it lies since it last changed
        final = code
        while i < len(plan):
            move, exp = plan[i], expected[i]
            error, refusal = "", False
            try:
                perform_move(sim, move, plan[i + 1 :])
                _park(sim)
            except (PrimitiveError, GraspError, IKError, MotionError) as exc:
                error, refusal = f"{type(exc).__name__}: {exc}", isinstance(exc, MoveRefused)
                _safe_park(sim)
            pts = rope_chain(sim.rope)
            final = _recognize(recognize_fn, pts)
            if not final:  # degenerate projection (touching strands): let it settle, look again
                sim.settle(2.0, min_time=1.0)
                pts = rope_chain(sim.rope)
                final = _recognize(recognize_fn, pts)
            ok = not error and final == exp
            steps.append(
                StepResult(
                    len(steps),
                    attempt,
                    move,
                    exp,
                    final,
                    ok,
                    sim.time,
                    time.perf_counter() - wall0,
                    error,
                )
            )
            if logger is not None:
                logger.step(
                    sim.time,
                    step=len(steps) - 1,
                    move=move,
                    expected=exp,
                    recognized=final,
                    ok=ok,
                    points=pts,
                    attempt=attempt,
                    wall_time=time.perf_counter() - wall0,
                    error=error,
                )
                logger.rope_points(sim.time, len(steps) - 1, pts)
                logger.log(
                    sim.time,
                    f"{move}: expected {exp!r} got {final!r}" + (f" ({error})" if error else ""),
                    level=LOG_WARNING if not ok else 2,
                )
                if images:
                    logger.image(sim.time, render_jpeg(client))
            if stop_after is not None and len(steps) >= stop_after:
                if ok:
                    i += 1
                if logger is not None:
                    logger.log(sim.time, f"stopped after {stop_after} moves (stop_after)")
                break
            if ok:
                before, i, attempt = final, i + 1, 0
                refused.clear()
                continue
            if refusal and final == before:
                # the hand never moved: no attempt on the rope, but the move is replanned around
                refused.add(move)
                if len(refused) > MAX_REFUSALS:
                    break
            else:
                failures += 1
                if failures > max_retries:
                    break
                if final == before:
                    attempt += 1  # nothing changed: try the same move again
                    continue
                refused.clear()
            if replan_fn is None or not final:
                break
            new = replan_fn(final, frozenset(refused))
            if isinstance(new, tuple):
                new_moves, new_expected = list(new[0]), list(new[1])
            else:
                new_moves = list(new)
                new_expected = [""] * (len(new_moves) - 1) + [expected[-1]] if new_moves else []
            plan, expected, i, attempt, before = new_moves, new_expected, 0, 0, final
        goal_test = is_goal or (lambda c: bool(expected) and c == expected[-1])
        success = i >= len(plan) and goal_test(final)
        if logger is not None:
            logger.log(sim.time, f"finished: success={success}", level=2 if success else LOG_ERROR)
            logger.metadata(OUTCOME_RECORD, {"success": str(success).lower(), "final": final})
        return ExecutionResult(
            success,
            tuple(steps),
            str(log_path) if log_path else None,
            final,
            sim.time,
            time.perf_counter() - wall0,
        )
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
