"""Making and undoing kinks (``R_I+``, ``R_I-``).

* ``R_I+(k,d,s[,t])`` on an end segment — **self-cross with the end**: the end of segment
  ``k`` is carried out 10 cm to side ``d`` of its own segment, 0.45 m along it, and laid
  across it (:func:`plan_self_cross`). The I end makes the earlier strand the upper one
  (``s = eps``), the T end the later one (``s = -eps``); ``eps = -1`` for ``l``, ``+1`` for
  ``r``. Dragging the end forward folds the dragged rope into a hairpin that becomes the loop.
  With the end underneath, the move is the end's Cross of its own segment under it (see
  :func:`knotplan.sim.primitives.dispatch.stand_in`): the end is brought round on the
  self-cross path but laid short of its segment, which is then lifted across it. A kink
  whose loop goes round the rest of the string (``RM_I+(out)``, :func:`is_round`) is made
  the same way, the end towed round the rest instead (:func:`plan_kink_round`).
* ``R_I+(k,d,s[,t])`` on an inner segment — **twist**: a point of segment ``k`` is lifted
  15 cm, the hand turned half a turn (the two hanging strands cross once) and laid out to
  side ``d`` (:func:`plan_twist_kink`).
* ``R_I-`` of an inner kink — **untwist**: the loop's middle lifted towards its crossing,
  turned back half a turn and laid back (:func:`plan_untwist_kink`). A kink at an end is
  undone by that end's retract (:mod:`knotplan.sim.primitives.crossings`).
"""

from __future__ import annotations

import math

import numpy as np

from knotplan.core.moves import Move
from knotplan.sim.geometry import arclength, find_crossings, point_at, segment_bounds
from knotplan.sim.motion import HandPose
from knotplan.sim.primitives.common import (
    LIFT,
    SLIDE_OFF,
    HandPlan,
    PrimitiveError,
    carry,
    end_info,
    free_width,
    hull_path,
    index_at,
    left,
    path_len,
    yaw_at,
)

__all__ = [
    "KINK_MIN_REACH",
    "ROUND_REST",
    "is_round",
    "kink_end",
    "plan_kink_round",
    "plan_self_cross",
    "plan_twist_kink",
    "plan_untwist_kink",
    "self_cross_reach",
]

#: How far beyond its own segment the end is laid by R_I+ (the kink's tail; a long tail is
#: not pulled out of the crossing by later moves of that end).
SELF_CROSS_TAIL = 0.09
#: How far along its own segment a self-cross lays the end: this, or this share of the
#: segment when shorter (:func:`self_cross_reach`).
SELF_CROSS_REACH = 0.45
SELF_CROSS_SHARE = 0.7
#: Least distance along its own segment at which a kink at an end lays the end (the
#: self-cross reach): with a shorter reach the dragged rope does not sweep a loop and the kink
#: seldom forms, so such a kink is refused before the hand moves (docs/simulation.md).
KINK_MIN_REACH = 0.3
#: Kinks on inner segments (``R_I+`` away from both ends, ``R_I-`` of an inner kink): the held
#: point is lifted this high and the hand turned half a turn, which twists the two strands
#: hanging from it round each other once (or undoes that), then laid this far out to side
#: ``d``. The least arclength from the held point to a crossing, and the least free room on
#: side ``d`` there (docs/simulation.md).
TWIST_Z = 0.15
TWIST_LAY = 0.08
TWIST_CLEAR = 0.08
TWIST_ROOM = 0.06
#: How far from the loop's middle towards its crossing an inner kink is lifted to be undone.
UNTWIST_OVER = 0.5
#: A kink round the rest of the string (``RM_I+(out)``): how far the carried end keeps from the
#: rest, how much of the end's segment is left beyond the crossing (the rest's own tail) and
#: how far past its segment, inside the loop, the end is laid.
ROUND_MARGIN = 0.07
ROUND_REST = 0.10
ROUND_TAIL = 0.04


def plan_self_cross(
    points: np.ndarray, end: str, d: str, slide: bool, stop: float | None = None
) -> HandPlan:
    """Carry the end out to side ``d`` of its own segment, 0.45 m along it, and lay it
    across (the end on top); with ``stop``, lay it that far short on side ``d`` instead:
    the approach of a kink with the end underneath, whose strand is then lifted across.
    An end segment too short for :data:`KINK_MIN_REACH` is refused (:class:`PrimitiveError`).
    """
    gi, s_end, e_xy = end_info(points, end)
    bounds = segment_bounds(points)
    s0, s1 = bounds[0] if end == "I" else bounds[-1]
    reach = self_cross_reach(points, end)
    if reach < KINK_MIN_REACH:
        raise PrimitiveError(
            f"end {end}'s segment ({s1 - s0:.2f} m) is too short for a kink"
            f" ({KINK_MIN_REACH / SELF_CROSS_SHARE:.2f} m at least)"
        )
    sx = s0 + reach if end == "I" else s1 - reach
    x3, tan = point_at(points, sx)
    x = x3[:2]
    side = left(tan) * (1 if d == "l" else -1)
    a = x + 0.10 * side
    yaw = yaw_at(points, gi)
    mid = e_xy + 0.5 * (a - e_xy) + 0.05 * side
    if stop is not None:
        poses = carry([mid, a, x + stop * side], yaw, LIFT, 0.012)
        return HandPlan(gi, yaw, poses, f"bring end {end} round beside its segment")
    b = x - SELF_CROSS_TAIL * side
    poses = carry([mid, a, x, b], yaw, LIFT, 0.012)
    return HandPlan(gi, yaw, poses, f"self-cross end {end}", SLIDE_OFF if slide else 0.0)


def self_cross_reach(points: np.ndarray, end: str) -> float:
    """How far along its own segment (m) a self-cross lays the end: 0.45 m, at most 70%."""
    s0, s1 = segment_bounds(points)[0 if end == "I" else -1]
    return min(SELF_CROSS_REACH, SELF_CROSS_SHARE * (s1 - s0))


def plan_kink_round(
    points: np.ndarray, end: str, d: str, slide: bool, stop: float | None = None
) -> HandPlan:
    """``R_I+`` whose loop goes round the rest of the string (class ``RM_I+(out)``), the end
    on top: carry the end out to side ``-d``, round the rest of the string
    (:data:`ROUND_MARGIN` clear of it) and back across its own segment from side ``d``,
    :data:`ROUND_REST` short of the segment's far end, laying it :data:`ROUND_TAIL` inside
    the loop. With ``stop``, lay it that far short on side ``d`` instead: the approach of
    the same kink with the end underneath. An end segment too short to go round the rest
    is refused (:class:`PrimitiveError`)."""
    gi, s_end, e_xy = end_info(points, end)
    s = arclength(points)
    s0, s1 = segment_bounds(points)[0 if end == "I" else -1]
    sx = s1 - ROUND_REST if end == "I" else s0 + ROUND_REST
    x3, tan = point_at(points, sx)
    x = x3[:2]
    fwd = tan if end == "I" else -tan  # from x towards the rest of the string
    side = left(tan) * (1 if d == "l" else -1)
    rest = points[(s >= sx) if end == "I" else (s <= sx), :2]
    b0, a = x - ROUND_MARGIN * side, x + ROUND_MARGIN * side
    # round the far side of the rest: of the two ways round its hull, the one reaching
    # farthest along fwd (the other passes between the end's own segment and x)
    ways = [hull_path(b0, a, rest, turn, ROUND_MARGIN) for turn in ("ccw", "cw")]
    via = max(ways, key=lambda w: max((float((v - x) @ fwd) for v in w), default=0.0))
    need = path_len([x, b0, *via, a, x]) + ROUND_TAIL
    if abs(sx - s_end) < need:
        raise PrimitiveError(
            f"end {end}'s segment ({s1 - s0:.2f} m) is too short for a loop round the rest"
            f" of the string ({need + ROUND_REST:.2f} m at least)"
        )
    yaw = yaw_at(points, gi)
    out = e_xy - ROUND_MARGIN * side
    if stop is not None:
        poses = carry([out, b0, *via, a, x + stop * side], yaw, LIFT, 0.012)
        return HandPlan(gi, yaw, poses, f"bring end {end} round the string beside its segment")
    poses = carry([out, b0, *via, a, x, x - ROUND_TAIL * side], yaw, LIFT, 0.012)
    return HandPlan(
        gi, yaw, poses, f"self-cross end {end} round the string", SLIDE_OFF if slide else 0.0
    )


def is_round(move: Move) -> bool:
    """Whether the ``R_I+`` ``move`` makes its loop round the rest of the string (class
    ``RM_I+(out)``: ``t = cw`` with the loop on the left, ``ccw`` on the right)."""
    return move.kind == "R_I+" and move.t == ("cw" if move.sides[0] == "l" else "ccw")


def kink_end(move: Move, n_segments: int) -> str | None:
    """The end whose self-cross realises the ``R_I+`` ``move`` (None: no end does; the move is
    a twist of an inner segment or an end's Cross under its own segment)."""
    k, eps = move.segs[0], -1 if move.sides[0] == "l" else 1
    s = 1 if move.mark == "+" else -1
    if k == 1 and s == eps:
        return "I"
    if k == n_segments and s == -eps:
        return "T"
    return None


def plan_twist_kink(points: np.ndarray, k: int, d: str, sign: str) -> HandPlan:
    """Make a kink on inner segment ``k``: lift a point of it :data:`TWIST_Z`, turn the hand
    half a turn (clockwise seen from above for ``sign = +``) and lay it out to side ``d``.

    The turn crosses the two strands hanging from the hand once, the sign of that crossing
    set by the turn; laying the point out opens the loop on side ``d``. The point is the one
    of the segment, :data:`TWIST_CLEAR` from its crossings, with the most room on side ``d``.
    """
    pts = np.asarray(points, dtype=float)
    s = arclength(pts)
    s0, s1 = segment_bounds(pts)[k - 1]
    best = None
    for i in range(len(pts)):
        if not (s0 + TWIST_CLEAR <= s[i] <= s1 - TWIST_CLEAR):
            continue
        x3, tan = point_at(pts, float(s[i]))
        side = left(tan) * (1 if d == "l" else -1)
        room = free_width(x3[:2], side, pts[:, :2], 0.05, s, float(s[i]))
        # the most room (up to what the lay needs), then the point nearest the middle
        key = (round(min(room, 2 * TWIST_LAY), 2), -abs(s[i] - 0.5 * (s0 + s1)))
        if best is None or key > best[0]:
            best = (key, i, x3[:2], side, room)
    if best is None:
        raise PrimitiveError(f"segment {k} is too short for a kink ({s1 - s0:.2f} m)")
    _, gi, x, side, room = best
    if room < TWIST_ROOM:
        raise PrimitiveError(f"no room for a kink on side {d} of segment {k} ({room:.2f} m)")
    yaw = yaw_at(pts, gi)
    turn = -1.0 if sign == "+" else 1.0
    out = x + min(TWIST_LAY, 0.6 * room) * side
    return HandPlan(gi, yaw, _twist(x, TWIST_Z, out, yaw, turn), f"twist a kink into segment {k}")


def _twist(
    over: np.ndarray, height: float, lay: np.ndarray, yaw: float, turn: float
) -> tuple[HandPose, ...]:
    """Hand poses of a twist: up to ``height`` above ``over``, half a turn there in three
    steps (``turn`` -1: clockwise seen from above), down at ``lay``."""
    poses = [
        HandPose(float(over[0]), float(over[1]), height, yaw + turn * j * math.pi / 3)
        for j in range(4)
    ]
    poses += [
        HandPose(float(lay[0]), float(lay[1]), z, yaw + turn * math.pi) for z in (0.03, 0.012)
    ]
    return tuple(poses)


def plan_untwist_kink(points: np.ndarray, k: int) -> HandPlan:
    """Undo the kink whose loop is inner segment ``k``: lift the loop's middle to
    :data:`UNTWIST_OVER` of the way to its crossing, half the loop's length high (at most
    :data:`TWIST_Z`), where the loop's two strands hang from the hand crossed once, turn the
    hand half a turn the way that uncrosses them (counter-clockwise seen from above for a
    crossing of sign +, which a clockwise twist makes), and lay it back where it was."""
    pts = np.asarray(points, dtype=float)
    bounds = segment_bounds(pts)
    if not 1 < k < len(bounds):
        raise PrimitiveError(f"segment {k} is not an inner segment")
    s0, s1 = bounds[k - 1]
    loop = [
        c for c in find_crossings(pts) if abs(c.s_first - s0) < 1e-6 and abs(c.s_second - s1) < 1e-6
    ]
    if not loop:
        raise PrimitiveError(f"segment {k} is not the loop of a kink")
    gi = index_at(pts, 0.5 * (s0 + s1))
    p = pts[gi, :2]
    over = p + UNTWIST_OVER * (np.array(loop[0].xy) - p)
    yaw = yaw_at(pts, gi)
    turn = 1.0 if loop[0].sign > 0 else -1.0
    lift = HandPose(float(p[0]), float(p[1]), 0.03, yaw)
    twist = _twist(over, min(0.5 * (s1 - s0), TWIST_Z), p, yaw, turn)
    return HandPlan(gi, yaw, (lift, *twist), f"untwist the kink of segment {k}")
