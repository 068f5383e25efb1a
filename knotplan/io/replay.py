"""Replay of a run's MCAP log: the timeline, with the rope recognised again at every step.

:func:`replay_log` reads a log with the damage-tolerant reader
(:func:`knotplan.io.mcaplog.read_log`), recognises every step again — from the logged depth
frame where the run used camera perception (``/depth``, ``/depth_info``), else from the
logged link centres with the point-chain recogniser — and says, step by step, whether that
agrees with what the run logged (``links`` is always the link-centre reading, the truth).
The run's outcome is read from the ``knotplan.outcome`` metadata record.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from knotplan.errors import KnotplanError
from knotplan.files import write_bytes_atomic
from knotplan.geometry.recognize import recognize_code
from knotplan.io.mcaplog import OUTCOME_RECORD, LogReadResult, read_log


class ReplayError(KnotplanError):
    """A file that is not a readable knotplan log."""


@dataclass(frozen=True)
class Replay:
    """What a log says of its run, and whether recognising it again agrees."""

    log: str
    read: LogReadResult = field(repr=False)
    start: str | None
    steps: tuple[dict[str, Any], ...]
    finished: str | None
    frames: tuple[str, ...]

    @property
    def consistent(self) -> bool:
        return all(r["consistent"] for r in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """The ``knotplan replay --json`` record."""
        return {
            "log": self.log,
            "complete": self.read.complete,
            "error": self.read.error,
            "stopped_at": self.read.stopped_at,
            "messages": self.read.message_count,
            "start": self.start,
            "steps": list(self.steps),
            "consistent": self.consistent,
            "finished": self.finished,
            "frames": list(self.frames),
            "metadata": dict(self.read.metadata.get("knotplan", {})),
        }


def _again(fn: Callable[[np.ndarray], str], points: np.ndarray) -> str:
    try:
        return fn(points)
    except KnotplanError as exc:
        return f"<{exc}>"


def _depth_codes(log: LogReadResult) -> dict[int, str]:
    """Step -> code re-recognised from the logged depth frame, I/T oriented by the chain the
    run recovered from it (or, where that frame was refused, the last one before)."""
    from knotplan.core.canonical import canonical_code
    from knotplan.geometry.depth import orient_like, recognize_depth

    codes: dict[int, str] = {}
    previous = None
    for step, depth, K, pose, chain in log.depth_frames:
        if chain is not None and len(chain):
            previous = chain
        try:
            res = recognize_depth(depth, K, pose)
        except KnotplanError:
            codes[step] = ""  # refused, as the run's "" (unrecognised)
            continue
        codes[step] = canonical_code(orient_like(res, previous)[1])
    return codes


def _step_rows(log: LogReadResult, fn: Callable[[np.ndarray], str]) -> tuple[dict, ...]:
    rows = []
    depth = _depth_codes(log)
    for st in log.steps:
        links = _again(fn, st.points) if len(st.points) else ""
        re_code = depth.get(st.step, links)
        rows.append(
            {
                "step": st.step,
                "attempt": st.attempt,
                "move": st.move,
                "expected": st.expected,
                "recognized": st.recognized,
                "rerecognized": re_code,
                "from": "depth" if st.step in depth else "links",
                "links": links,
                "consistent": re_code == st.recognized,
                "ok": st.ok,
                "time": round(st.time, 3),
                "error": st.error,
            }
        )
    return tuple(rows)


def write_frames(log: LogReadResult, folder: str | Path) -> tuple[str, ...]:
    """Write the log's camera JPEGs into ``folder``; their paths."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for n, (t, jpeg) in enumerate(log.images):
        f = write_bytes_atomic(out / f"frame_{n:03d}_{t:07.2f}s.jpg", jpeg)
        paths.append(str(f))
    return tuple(paths)


def is_knotplan_log(log: LogReadResult) -> bool:
    """Whether a log read back holds anything knotplan writes (its run record, steps, rope)."""
    return "knotplan" in log.metadata or bool(log.steps) or bool(log.rope_points)


def _finished(log: LogReadResult) -> str | None:
    outcome = log.metadata.get(OUTCOME_RECORD)
    if outcome is None or "success" not in outcome:
        return None
    return f"finished: success={outcome['success'] == 'true'}"


def replay_log(
    path: str | Path,
    *,
    frames_dir: str | Path | None = None,
    recognize_fn: Callable[[np.ndarray], str] = recognize_code,
) -> Replay:
    """Replay the log at ``path``; raises :class:`ReplayError` if it is not a readable log."""
    if not Path(path).is_file():
        raise ReplayError(f"{path}: no such log file")
    log = read_log(path)
    if log.message_count == 0 and not log.complete and not log.metadata:
        raise ReplayError(f"{path}: not a readable MCAP log ({log.error})")
    if log.complete and not is_knotplan_log(log):
        raise ReplayError(
            f"{path}: not a knotplan log (no knotplan metadata, steps or rope points"
            f" in {log.message_count} messages)"
        )
    start = next((_again(recognize_fn, p) for k, p in log.rope_points if k == -1), None)
    frames = write_frames(log, frames_dir) if frames_dir else ()
    return Replay(str(path), log, start, _step_rows(log, recognize_fn), _finished(log), frames)
