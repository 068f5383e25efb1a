"""What every motion primitive shares: the hand plan, its errors, grasp heights, 2D geometry.

Moves come in the paper's notation and are parsed by :func:`knotplan.core.notation.parse_move`
(the one move grammar); :func:`as_move` adds what the simulator refuses on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from knotplan.core.moves import Move
from knotplan.core.notation import parse_move
from knotplan.errors import NotationError
from knotplan.sim.geometry import arclength, point_at
from knotplan.sim.motion import HandPose

__all__ = [
    "CLEAR_Z",
    "DEFAULT_VARIANT",
    "GRASP_Z",
    "LIFT",
    "SIM_KINDS",
    "SLIDE_OFF",
    "HandPlan",
    "MoveRefused",
    "PrimitiveError",
    "Variant",
    "as_move",
    "carry",
    "crossed_links",
    "end_info",
    "free_width",
    "hull_path",
    "index_at",
    "left",
    "path_len",
    "resample_dense",
    "segments_cross",
    "yaw_at",
]

GRASP_Z = 0.008  # TCP height when grasping a link lying on the table
LIFT = 0.05
CLEAR_Z = 0.10
#: How far past the tip the open hand slides after laying an end there (see retreat).
SLIDE_OFF = 0.04
#: The move kinds the simulator has primitives for (``R_II`` and ``R_III`` have none).
SIM_KINDS = ("R_I+", "R_I-", "C_I+", "C_T+", "C_I-", "C_T-")


class PrimitiveError(ValueError):
    """The move cannot be planned on this rope (unsupported case or bad geometry)."""


class MoveRefused(PrimitiveError):
    """The move failed before the hand moved (no plan, or no joint path for it): the rope is
    untouched, so on the same rope the same move would fail the same way again."""


def as_move(move: Move | str) -> Move:
    """``move`` as a :class:`~knotplan.core.moves.Move`, parsed if it is text;
    :class:`PrimitiveError` if it does not parse or is of a kind the simulator does not know.

    >>> str(as_move("C_T+(3,l,L)"))
    'C_T+(3,l,L)'
    """
    if isinstance(move, str):
        try:
            parsed = parse_move(move)
        except NotationError as exc:
            raise PrimitiveError(str(exc)) from None
        if parsed.kind not in SIM_KINDS:
            raise PrimitiveError(f"not a move the simulator knows: {move!r}")
        return parsed
    if move.kind not in SIM_KINDS:
        raise PrimitiveError(f"not a move the simulator knows: {str(move)!r}")
    return move


@dataclass(frozen=True)
class Variant:
    """Which of a primitive's ranked motions to make: the ``rank``-th best placement (0: the
    one its geometry prefers). Only the under-crossing has variants so far (the lift point
    and lay point of the strand lifted across the end); other primitives ignore it."""

    rank: int = 0

    def __str__(self) -> str:
        return f"placement {self.rank + 1}"


#: The primitive's own motion.
DEFAULT_VARIANT = Variant()


@dataclass(frozen=True)
class HandPlan:
    """Grasp rope link ``grasp_index`` with tool yaw ``yaw``; move through ``carry`` while
    holding; release at the last carry pose. ``strategy`` names the method used;
    ``slide_off`` (m) is how far past the held end's tip the open hand slides before it
    lifts (see :func:`execute_hand_plan`); ``quick``: the lift and the carry run at
    :data:`~knotplan.sim.primitives.hand.CARRY_SPEED`."""

    grasp_index: int
    yaw: float
    carry: tuple[HandPose, ...]
    strategy: str
    slide_off: float = 0.0
    quick: bool = False


# ---------------------------------------------------------------------------------------------
# geometry helpers


def left(t: np.ndarray) -> np.ndarray:
    """The 2D direction ``t`` turned a quarter turn counter-clockwise (``z x t``)."""
    return np.array([-t[1], t[0]])


def segments_cross(p1: np.ndarray, p2: np.ndarray, pts: np.ndarray) -> bool:
    """Does the 2D segment p1-p2 cross the polyline ``pts`` (N,2)?"""
    return bool(crossed_links(p1, p2, pts).any())


def crossed_links(p1: np.ndarray, p2: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Which links ``pts[i]-pts[i+1]`` of the 2D polyline ``pts`` (N,2) the segment p1-p2
    crosses: a boolean array of N-1."""
    a, b = pts[:-1], pts[1:]
    d = p2 - p1
    e = b - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    r = a - p1
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[:, 0] * e[:, 1] - r[:, 1] * e[:, 0]) / den
        v = (r[:, 0] * d[1] - r[:, 1] * d[0]) / den
    return (np.abs(den) > 1e-12) & (u > 0) & (u < 1) & (v >= 0) & (v <= 1)


def free_width(
    x: np.ndarray, direction: np.ndarray, pts: np.ndarray, skip: float, s: np.ndarray, s_x: float
) -> float:
    """Distance from ``x`` along ``direction`` to the polyline (ignoring ``skip`` around s_x)."""
    best = 0.3
    for i in range(len(pts) - 1):
        if abs(s[i] - s_x) < skip or abs(s[i + 1] - s_x) < skip:
            continue
        a, b = pts[i], pts[i + 1]
        e = b - a
        den = direction[0] * e[1] - direction[1] * e[0]
        if abs(den) < 1e-12:
            continue
        r = a - x
        u = (r[0] * e[1] - r[1] * e[0]) / den
        v = (r[0] * direction[1] - r[1] * direction[0]) / den
        if u > 0 and 0 <= v <= 1:
            best = min(best, u)
    return best


def convex_hull(pts: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (monotone chain) of 2D points."""
    p = sorted(map(tuple, pts))
    if len(p) < 3:
        return np.array(p)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        h: list[tuple[float, float]] = []
        for q in seq:
            while (
                len(h) >= 2
                and (
                    (h[-1][0] - h[-2][0]) * (q[1] - h[-2][1])
                    - (h[-1][1] - h[-2][1]) * (q[0] - h[-2][0])
                )
                <= 0
            ):
                h.pop()
            h.append(q)
        return h

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def hull_path(
    start: np.ndarray, goal: np.ndarray, pts: np.ndarray, turn: str, margin: float = 0.08
) -> list[np.ndarray]:
    """Via points from ``start`` to ``goal`` round the inflated hull of ``pts``."""
    circle = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 16)])
    hull = convex_hull((pts[:, None, :] + margin * circle[None, :, :]).reshape(-1, 2))
    if turn == "cw":
        hull = hull[::-1]
    i0 = int(np.argmin(np.linalg.norm(hull - start, axis=1)))
    i1 = int(np.argmin(np.linalg.norm(hull - goal, axis=1)))
    via = []
    i = i0
    while i != i1:
        i = (i + 1) % len(hull)
        via.append(hull[i])
    return via


def path_len(path: list[np.ndarray]) -> float:
    """Length of the polyline through the points ``path``."""
    return float(sum(np.linalg.norm(b - a) for a, b in zip(path, path[1:], strict=False)))


def yaw_at(points: np.ndarray, index: int) -> float:
    """Heading (rad) of the chain's tangent at point ``index``: the grasp yaw there."""
    s = arclength(points)
    _, t = point_at(points, float(s[index]))
    return math.atan2(t[1], t[0])


def index_at(points: np.ndarray, s_query: float) -> int:
    """Index of the chain point nearest arclength ``s_query``."""
    return int(np.argmin(np.abs(arclength(points) - s_query)))


def carry(waypoints: list[np.ndarray], yaw: float, lift: float, lay_z: float) -> tuple:
    """Carry poses: through the xy ``waypoints`` at height ``lift`` and yaw ``yaw``, then down
    to ``lay_z`` at the last."""
    poses = [HandPose(float(w[0]), float(w[1]), lift, yaw) for w in waypoints]
    last = waypoints[-1]
    poses.append(HandPose(float(last[0]), float(last[1]), lay_z, yaw))
    return tuple(poses)


def end_info(points: np.ndarray, end: str) -> tuple[int, float, np.ndarray]:
    """(grasp index, arclength of the end, the end's xy)."""
    n = len(points)
    s = arclength(points)
    if end == "I":
        return 1, 0.0, points[0, :2]
    return n - 2, float(s[-1]), points[-1, :2]


def resample_dense(points: np.ndarray, step: float = 0.004) -> np.ndarray:
    """The chain resampled every ``step`` metres of projected arclength."""
    s = arclength(points)
    q = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(q, s, points[:, k]) for k in range(3)], axis=1)
