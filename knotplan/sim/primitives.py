"""Deterministic motion primitives computed from the rope's current point chain.

Every primitive is planned as a :class:`HandPlan` — grasp link, hand waypoints while the
link is held (all in the table frame, TCP heights), release — from the point chain and the
segment geometry of :mod:`knotplan.sim.geometry`, then executed by :func:`execute_plan`.

Strategies (``d`` = side, looking forward along I->T, left = ``z x tangent``):

* ``C_I+(k,d,U[,t])`` / ``C_T+(k,d,U[,t])`` — **carry the endpoint over**: grasp the second
  link from that end, lift to ``lift`` (5 cm), travel to an approach point ``A`` 6 cm from
  segment ``k`` on the start side, pass over segment ``k`` and lay the end at ``B`` on the far
  side (half the free width of the face there, at most 5 cm). The crossing point on segment
  ``k`` is chosen among its interior points as the one with the shortest collision-free hand
  path from the end; when the end is in the outer face and ``t`` is given, the path goes
  round the string's convex hull (inflated by 8 cm) counter-clockwise for ``ccw`` (string on
  the left of the motion) or clockwise for ``cw``. A direct path may also go straight from
  the end over segment ``k`` (:func:`_from_the_end`); direct paths pay for turning away
  from where the tip points (:data:`TOW_TURN`).
* ``C_I+(k,d,L[,t])`` / ``C_T+(k,d,L[,t])`` — **lift the other strand**: the endpoint cannot
  pass under with one hand, so a point of segment ``k`` is lifted 3 cm and laid 1.2-3 cm
  beyond the endpoint's own segment, 1.5-4.5 cm from the end (see :func:`_plan_lift_other`),
  so that the end is left on the other side of segment ``k`` (same state, spec note). An end
  too far for that is first carried next to segment ``k``, held by its end link, the hand
  turning so that the end goes tip first (:func:`perform_move`, :func:`_carry_tip_first`).
* ``R_I+(k,d,s[,t])`` on an end segment — **self-cross with the end**: the end of segment
  ``k`` is carried out 10 cm to side ``d`` of its own segment, 0.45 m along it, and laid
  across it. The I end makes the earlier strand the upper one (``s = eps``), the T end the
  later one (``s = -eps``); ``eps = -1`` for ``l``, ``+1`` for ``r``. Dragging the end
  forward folds the dragged rope into a hairpin that becomes the loop. With the end
  underneath, the move is the end's Cross of its own segment under it (:func:`stand_in`):
  the end is brought round on the self-cross path but laid short of its segment, which is
  then lifted across it. A kink whose loop goes round the rest of the string
  (``RM_I+(out)``) is made the same way, the end towed round the rest instead
  (:func:`_plan_kink_round`).
* ``R_I+(k,d,s[,t])`` on an inner segment — **twist**: a point of segment ``k`` is lifted
  15 cm, the hand turned half a turn (the two hanging strands cross once) and laid out to
  side ``d`` (:func:`_plan_twist_kink`).
* ``C_I-`` / ``C_T-`` — **retract the endpoint** through the crossing nearest to it: if the
  end passes over there it is lifted and carried back across the strand (4 cm beyond);
  if under, the upper strand is lifted and moved past the endpoint. ``R_I-`` of a kink at
  an end is that end's retract (:func:`stand_in`); an inner kink is untwisted: the loop's
  middle lifted towards its crossing, turned back half a turn and laid back
  (:func:`_plan_untwist_kink`).

The round kink and both twists seldom come out (:func:`weak_reason`); plans the simulator
makes itself avoid them.

The result is judged afterwards from the recognised state, never assumed.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knotplan.sim.geometry import arclength, find_crossings, passage_code, point_at, segment_bounds
from knotplan.sim.gripper import close_on_link, open_fingers, release
from knotplan.sim.motion import HandPose, MotionError, hand_path, move_hand, run_joint_path
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim

__all__ = [
    "HandPlan",
    "MoveRefused",
    "MoveSpec",
    "PrimitiveError",
    "execute_plan",
    "hand_paths",
    "parse_move",
    "perform_move",
    "plan_is_executable",
    "plan_move",
    "plan_problems",
    "run_hand_plan",
    "self_crossing_end",
    "stand_in",
    "supported",
    "unsupported_reason",
]

GRASP_Z = 0.008  # TCP height when grasping a link lying on the table
LIFT = 0.05
APPROACH = 0.06
CLEAR_Z = 0.10
#: How far beyond the crossed segment an endpoint carried over is laid (at most half the free
#: width of the face there).
OVER_DEPTH = 0.05
#: How far beyond its own segment the end is laid by R_I+ (the kink's tail; a long tail is
#: not pulled out of the crossing by later moves of that end).
SELF_CROSS_TAIL = 0.09
#: How far along its own segment a self-cross lays the end: this, or this share of the
#: segment when shorter (:func:`_self_cross_reach`).
SELF_CROSS_REACH = 0.45
SELF_CROSS_SHARE = 0.7
#: Least distance along its own segment at which a kink at an end lays the end (the
#: self-cross reach): with a shorter reach the dragged rope does not sweep a loop and the kink
#: seldom forms, so such a kink is refused before the hand moves (docs/simulation.md).
KINK_MIN_REACH = 0.3
#: Rope next to the carried end that it does not cross (its own free part).
OWN_CLEAR = 0.1
#: Lift-other (under-crossing) geometry: carry height of the lifted strand, preferred distance
#: from the lifted point to the lay point, how far beyond the end's tail it may be laid (the
#: farthest clean one is preferred: the laid strand must overlap the tail, not just touch it),
#: lay height.
LIFT_OTHER_Z = 0.03
LIFT_OTHER_REACH = 0.04
LIFT_OTHER_BEYOND = (0.03, 0.02, 0.012)
LIFT_OTHER_LAY_Z = 0.015
#: Where on the end's tail (distance from the end) the lifted strand is laid, in order of
#: preference: near the tip, so the sweep is short and the tail is not dragged.
LIFT_OTHER_DELTAS = (0.02, 0.028, 0.036, 0.045, 0.015)
#: Least arclength from the lifted point to a passage where segment k lies under other rope:
#: lifting a strand that rope rests on drags that rope along (e.g. the end's own tail, when
#: it rests on segment k a few centimetres from the lifted point).
LIFT_OTHER_UNDER_CLEAR = 0.06
#: How far short of segment k an end too far for lift-other is laid first.
LIFT_OTHER_APPROACH = 0.035
#: How far along the upper strand from the crossing a retract of an end lying under it grasps
#: that strand (on the side clearer of other rope): grasped at the crossing, the 2 cm wide
#: fingers pinched the end's tail under it as well and carried it along.
RETRACT_UNDER_GRASP = 0.03
#: How far past the tip the open hand slides after laying an end there (see _retreat).
SLIDE_OFF = 0.04
#: Largest turn of the hand between two carry poses of :func:`_carry_tip_first` (under the
#: quarter turn beyond which the motion layer would read the yaw the other way round).
TURN_STEP = math.radians(60)
#: Cost (m of hand path) per radian the towed end's path turns, from where its tip points, in an
#: over-crossing carried straight (see :func:`_from_the_end`).
TOW_TURN = 0.05
#: An end this close to its approach point is moved there directly, whatever the route ``t``.
NUDGE = 0.15
#: Least distance from that lay point to rope other than segment k there and the end's own,
#: in order of preference (a cramped face allows only the smaller ones).
APPROACH_ROOMS = (0.05, 0.035, 0.025)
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


class PrimitiveError(ValueError):
    """The move cannot be planned on this rope (unsupported case or bad geometry)."""


class MoveRefused(PrimitiveError):
    """The move failed before the hand moved (no plan, or no joint path for it): the rope is
    untouched, so on the same rope the same move would fail the same way again."""


@dataclass(frozen=True)
class MoveSpec:
    """A parsed move: kind (``R_I+``, ``C_I+``, ``C_T+``, ``C_I-``, ``C_T-``, ``R_I-``) and
    parameters; ``vs`` is ``v`` (U/L) for Cross and ``s`` (+/-) for R_I."""

    kind: str
    k: int = 0
    d: str = ""
    vs: str = ""
    t: str = ""
    text: str = ""


_MOVE = re.compile(r"^\s*(R_I[+-]|C_[IT][+-])\s*(?:\((.*)\))?\s*$")


def parse_move(text: str) -> MoveSpec:
    """Parse ``R_I+(1,l,-,ccw)``, ``C_T+(3,l,L)``, ``C_T-``, ``R_I-(2)``."""
    m = _MOVE.match(text)
    if not m:
        raise PrimitiveError(f"not a move the simulator knows: {text!r}")
    kind = m.group(1)
    args = [a.strip() for a in (m.group(2) or "").split(",") if a.strip()]
    if kind in ("C_I-", "C_T-"):
        return MoveSpec(kind, text=text)
    if args and not args[0].isdigit():
        raise PrimitiveError(f"{text!r}: the segment must be a whole number")
    if kind == "R_I-":
        if len(args) != 1:
            raise PrimitiveError(f"{text!r}: expected R_I-(k)")
        return MoveSpec(kind, k=int(args[0]), text=text)
    if len(args) < 3:
        raise PrimitiveError(f"{text!r}: expected (k,d,{'s' if kind == 'R_I+' else 'v'}[,t])")
    return MoveSpec(kind, int(args[0]), args[1], args[2], args[3] if len(args) > 3 else "", text)


def stand_in(spec: MoveSpec, n_segments: int) -> MoveSpec:
    """The move whose motion realises ``spec`` on a state with ``n_segments`` segments.

    An ``R_I`` move at an end gives the same state as an end's Cross there (on every state
    of up to three crossings; ``tests/sim/test_sim_primitives.py`` checks up to two), so it
    is done by that Cross's motion:

    * ``R_I+(k,d,s[,t])`` on the I end's segment (``k = 1``) with the I end underneath
      (``s = -eps``) is ``C_I+(1,d,L[,t'])``, ``t'`` the other turn; on the T end's
      (``k = n_segments``) with ``s = eps`` it is ``C_T+(k,d,L[,t])``. With the end on top
      the self-cross does it (:func:`_plan_self_cross`), so ``spec`` is returned as is.
    * ``R_I-(2)`` (a kink at the I end) is ``C_I-``, ``R_I-(n_segments - 1)`` is ``C_T-``.

    Every other move is its own stand-in.

    >>> stand_in(parse_move("R_I+(1,r,-,cw)"), 3).text
    'C_I+(1,r,L,ccw)'
    >>> stand_in(parse_move("R_I-(4)"), 5).text
    'C_T-'
    """
    if spec.kind == "R_I-" and n_segments > 1:
        if spec.k == 2:
            return MoveSpec("C_I-", text="C_I-")
        if spec.k == n_segments - 1:
            return MoveSpec("C_T-", text="C_T-")
    if spec.kind == "R_I+" and _kink_end(spec, n_segments) is None:
        end = "I" if spec.k == 1 else "T" if spec.k == n_segments else ""
        if end:
            t = {"cw": "ccw", "ccw": "cw"}.get(spec.t, "") if end == "I" else spec.t
            text = f"C_{end}+({spec.k},{spec.d},L{',' + t if t else ''})"
            return MoveSpec(f"C_{end}+", spec.k, spec.d, "L", t, text)
    return spec


@dataclass(frozen=True)
class HandPlan:
    """Grasp rope link ``grasp_index`` with tool yaw ``yaw``; move through ``carry`` while
    holding; release at the last carry pose. ``strategy`` names the method used;
    ``slide_off`` (m) is how far past the held end's tip the open hand slides before it
    lifts (see :func:`execute_plan`)."""

    grasp_index: int
    yaw: float
    carry: tuple[HandPose, ...]
    strategy: str
    slide_off: float = 0.0


# ---------------------------------------------------------------------------------------------
# geometry helpers


def _left(t: np.ndarray) -> np.ndarray:
    return np.array([-t[1], t[0]])


def _segments_cross(p1: np.ndarray, p2: np.ndarray, pts: np.ndarray) -> bool:
    """Does the 2D segment p1-p2 cross the polyline ``pts`` (N,2)?"""
    a, b = pts[:-1], pts[1:]
    d = p2 - p1
    e = b - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    r = a - p1
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (r[:, 0] * e[:, 1] - r[:, 1] * e[:, 0]) / den
        v = (r[:, 0] * d[1] - r[:, 1] * d[0]) / den
    return bool(np.any((np.abs(den) > 1e-12) & (u > 0) & (u < 1) & (v >= 0) & (v <= 1)))


def _free_width(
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


def _convex_hull(pts: np.ndarray) -> np.ndarray:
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


def _hull_path(
    start: np.ndarray, goal: np.ndarray, pts: np.ndarray, turn: str, margin: float = 0.08
) -> list[np.ndarray]:
    """Via points from ``start`` to ``goal`` round the inflated hull of ``pts``."""
    circle = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0, 2 * math.pi, 16)])
    hull = _convex_hull((pts[:, None, :] + margin * circle[None, :, :]).reshape(-1, 2))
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


def _path_len(path: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(path, path[1:], strict=False)))


def _yaw_at(points: np.ndarray, index: int) -> float:
    s = arclength(points)
    _, t = point_at(points, float(s[index]))
    return math.atan2(t[1], t[0])


def _index_at(points: np.ndarray, s_query: float) -> int:
    return int(np.argmin(np.abs(arclength(points) - s_query)))


def _carry(waypoints: list[np.ndarray], yaw: float, lift: float, lay_z: float) -> tuple:
    poses = [HandPose(float(w[0]), float(w[1]), lift, yaw) for w in waypoints]
    last = waypoints[-1]
    poses.append(HandPose(float(last[0]), float(last[1]), lay_z, yaw))
    return tuple(poses)


# ---------------------------------------------------------------------------------------------
# planners


def _end_info(points: np.ndarray, end: str) -> tuple[int, float, np.ndarray]:
    """(grasp index, arclength of the end, the end's xy)."""
    n = len(points)
    s = arclength(points)
    if end == "I":
        return 1, 0.0, points[0, :2]
    return n - 2, float(s[-1]), points[-1, :2]


def _plan_endpoint_over(
    points: np.ndarray, end: str, k: int, d: str, t: str, stop: float | None = None
) -> HandPlan:
    """Carry the end over segment ``k`` from side ``d``; with ``stop``, lay it that far short
    of the segment instead (the approach of an under-crossing, no crossing made)."""
    bounds = segment_bounds(points)
    if not 1 <= k <= len(bounds):
        raise PrimitiveError(f"segment {k} does not exist (rope has {len(bounds)} segments)")
    s = arclength(points)
    gi, s_end, e_xy = _end_info(points, end)
    xy = points[:, :2]
    s0, s1 = bounds[k - 1]
    # the end's own free part may not be used as the target
    near = (0.0, 0.1) if end == "I" else (s[-1] - 0.1, s[-1])
    others = xy[(s < near[0]) | (s > near[1])]
    own = (0.0, OWN_CLEAR) if end == "I" else (s[-1] - OWN_CLEAR, s[-1])
    tail = bounds[0] if end == "I" else bounds[-1]
    s_anchor = tail[1] if end == "I" else tail[0]
    anchor = point_at(points, s_anchor)[0][:2]
    # rope the dragged strand must not cross: all but the end's own segment and 3 cm round
    # the anchor crossing (the segment k piece at x is crossed on purpose, after A)
    keep = (s < tail[0] - 0.03) | (s > tail[1] + 0.03)
    rest = xy[keep]
    back = point_at(points, 0.03 if end == "I" else s_end - 0.03)[0][:2]
    heading = e_xy - back  # where the tip points
    best: tuple[int, float, list[np.ndarray]] | None = None
    for frac in np.linspace(0.15, 0.85, 15):
        sx = s0 + frac * (s1 - s0)
        if own[0] <= sx <= own[1]:
            continue
        x3, tan = point_at(points, sx)
        x = x3[:2]
        n = _left(tan)
        start = -n if d == "r" else n
        a = x + APPROACH * start
        w = _free_width(x, -start, xy, 0.03, s, sx)
        b = x - start * min(OVER_DEPTH, 0.4 * w)
        path = [e_xy, a]
        direct_free = not _segments_cross(
            e_xy + 0.02 * (a - e_xy) / (np.linalg.norm(a - e_xy) + 1e-9), a, others
        )
        nudge = stop is not None and direct_free and np.linalg.norm(a - e_xy) < NUDGE
        # with a crossing behind the end, go round the hull even when the direct line is free:
        # the dragged strand then bends in a wide U instead of landing on its own lying part;
        # an end already next to the segment (a retried approach) is only nudged
        routed = bool(t and len(bounds) > 1 and not nudge) or not direct_free
        if routed:
            if not t:
                continue
            path = [e_xy, *_hull_path(e_xy, a, others, t), a]
            if any(_segments_cross(p, q, others) for p, q in zip(path[1:], path[2:], strict=False)):
                continue
        tier = 0
        if stop is None:
            options = [(path, [x, b])]
            if not routed:
                options += _from_the_end(e_xy, x, -start, xy, others, s, sx)
        else:
            # the strand will be lifted across the laid end: keep other rope out of the way
            lay = x + stop * start
            far = (np.abs(s - sx) > 0.06) & ((s < own[0]) | (s > own[1]))
            room = float(np.min(np.linalg.norm(xy[far] - lay, axis=1)))
            tier = next((i for i, r in enumerate(APPROACH_ROOMS) if room >= r), -1)
            if tier < 0:
                continue
            options = [(path, [lay])]
        for route, finish in options:
            # prefer crossing where the face beyond is wide (the laid end keeps clear of its
            # edge); the length is the travel to the approach point, none when carried
            # straight from the end (so the straight carry wins unless it turns)
            cost = _path_len(route) - 2.0 * min(w, 0.12)
            # the dragged strand lies roughly along anchor -> via points -> A: penalise every
            # other piece of rope it would cross (the crossing at x is the only one wanted)
            strand = [anchor, *route[1:]]
            cost += 1.0 * sum(
                _segments_cross(q0, q1, rest) for q0, q1 in zip(strand, strand[1:], strict=False)
            )
            if stop is None and not routed:
                cost += TOW_TURN * _turning(heading, [*route, *finish])
            if best is None or (tier, cost) < best[:2]:
                best = (tier, cost, [*route[1:], *finish])
    if best is None:
        raise PrimitiveError(f"no collision-free approach to segment {k} from end {end}")
    if stop is not None:
        # the approach holds the end link itself: held by the second link, the last one
        # trails and folds back onto the tail, and the lift then crosses that fold twice
        gi = 0 if end == "I" else len(points) - 1
    yaw = _yaw_at(points, gi)
    if stop is None:
        carry = _carry(best[2], yaw, LIFT, 0.012)
        return HandPlan(gi, yaw, carry, f"carry end {end} over segment {k}")
    carry = _carry_tip_first(points[gi, :2], best[2], yaw, end, LIFT, 0.012)
    return HandPlan(gi, yaw, carry, f"carry end {end} next to segment {k}", SLIDE_OFF)


def _from_the_end(
    e_xy: np.ndarray,
    x: np.ndarray,
    beyond: np.ndarray,
    xy: np.ndarray,
    others: np.ndarray,
    s: np.ndarray,
    sx: float,
) -> list[tuple[list[np.ndarray], list[np.ndarray]]]:
    """The over-crossing at ``x`` carried straight from the end, without the approach point:
    ``[(path, finish)]`` when the end lies on the start side and the line from it to ``x``
    meets segment k there at no more than 60 degrees off square, else ``[]``.

    Why: carried by way of the approach point 6 cm off the segment, an end lying inside a
    loop with a short tail is taken to the loop's far side, and its tail drags the loop over
    other rope; towed straight on, it crosses the near side the tip already points at.
    """
    v = x - e_xy
    dist = float(np.linalg.norm(v))
    if dist < 0.01 or float(np.dot(e_xy - x, -beyond)) < 0.01:
        return []
    u = v / dist
    if float(np.dot(u, beyond)) < 0.5:
        return []
    if dist > 0.035 and _segments_cross(e_xy + 0.02 * u, x - 0.015 * u, others):
        return []
    w = _free_width(x, u, xy, 0.03, s, sx)
    return [([e_xy], [x, x + u * min(OVER_DEPTH, 0.4 * w)])]


def _turning(heading: np.ndarray, poly: Sequence[np.ndarray]) -> float:
    """Total turn (rad) of the polyline ``poly`` entered along ``heading`` (legs under 5 mm
    are skipped): how far the towed end's tail must fold."""
    total, prev = 0.0, np.asarray(heading, dtype=float)
    for q0, q1 in zip(poly, poly[1:], strict=False):
        leg = np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float)
        if np.linalg.norm(leg) < 0.005:
            continue
        cos = float(np.dot(prev, leg) / (np.linalg.norm(prev) * np.linalg.norm(leg) + 1e-12))
        total += math.acos(max(-1.0, min(1.0, cos)))
        prev = leg
    return total


def _carry_tip_first(
    grasp: np.ndarray,
    waypoints: Sequence[np.ndarray],
    yaw0: float,
    end: str,
    lift: float,
    lay_z: float,
) -> tuple[HandPose, ...]:
    """Carry poses through ``waypoints`` that turn the held end link (grasped at ``grasp``
    with yaw ``yaw0``) to point along each leg, tip first, the way a towed rope's end lies.

    Held at its grasp yaw instead, the end link keeps pointing where the tail pointed before
    the carry, across the last leg, and the rope behind it is laid in a hook past the hand and
    back, which a later lift across that end crosses twice. The hand turns in steps of at
    most :data:`TURN_STEP` along each leg: the motion layer reads yaws modulo half turns
    (:func:`knotplan.sim.motion.unwrap_yaws`).
    """
    flip = math.pi if end == "I" else 0.0  # the I end's tip points against its tangent
    poses: list[HandPose] = []
    yaw, here = yaw0, np.asarray(grasp, dtype=float)
    for w in waypoints:
        w = np.asarray(w, dtype=float)
        leg = w - here
        turn = 0.0
        if np.linalg.norm(leg) > 1e-6:
            turn = (math.atan2(leg[1], leg[0]) + flip - yaw + math.pi) % (2 * math.pi) - math.pi
        n = max(1, math.ceil(abs(turn) / TURN_STEP))
        for i in range(1, n + 1):
            q = here + leg * i / n
            poses.append(HandPose(float(q[0]), float(q[1]), lift, yaw + turn * i / n))
        yaw, here = yaw + turn, w
    poses.append(HandPose(float(here[0]), float(here[1]), lay_z, yaw))
    return tuple(poses)


def _plan_self_cross(
    points: np.ndarray, end: str, d: str, slide: bool, stop: float | None = None
) -> HandPlan:
    """Carry the end out to side ``d`` of its own segment, 0.45 m along it, and lay it
    across (the end on top); with ``stop``, lay it that far short on side ``d`` instead:
    the approach of a kink with the end underneath, whose strand is then lifted across.
    An end segment too short for :data:`KINK_MIN_REACH` is refused (:class:`PrimitiveError`).
    """
    gi, s_end, e_xy = _end_info(points, end)
    bounds = segment_bounds(points)
    s0, s1 = bounds[0] if end == "I" else bounds[-1]
    reach = _self_cross_reach(points, end)
    if reach < KINK_MIN_REACH:
        raise PrimitiveError(
            f"end {end}'s segment ({s1 - s0:.2f} m) is too short for a kink"
            f" ({KINK_MIN_REACH / SELF_CROSS_SHARE:.2f} m at least)"
        )
    sx = s0 + reach if end == "I" else s1 - reach
    x3, tan = point_at(points, sx)
    x = x3[:2]
    side = _left(tan) * (1 if d == "l" else -1)
    a = x + 0.10 * side
    yaw = _yaw_at(points, gi)
    mid = e_xy + 0.5 * (a - e_xy) + 0.05 * side
    if stop is not None:
        carry = _carry([mid, a, x + stop * side], yaw, LIFT, 0.012)
        return HandPlan(gi, yaw, carry, f"bring end {end} round beside its segment")
    b = x - SELF_CROSS_TAIL * side
    carry = _carry([mid, a, x, b], yaw, LIFT, 0.012)
    return HandPlan(gi, yaw, carry, f"self-cross end {end}", SLIDE_OFF if slide else 0.0)


def _plan_twist_kink(points: np.ndarray, k: int, d: str, sign: str) -> HandPlan:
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
        side = _left(tan) * (1 if d == "l" else -1)
        room = _free_width(x3[:2], side, pts[:, :2], 0.05, s, float(s[i]))
        # the most room (up to what the lay needs), then the point nearest the middle
        key = (round(min(room, 2 * TWIST_LAY), 2), -abs(s[i] - 0.5 * (s0 + s1)))
        if best is None or key > best[0]:
            best = (key, i, x3[:2], side, room)
    if best is None:
        raise PrimitiveError(f"segment {k} is too short for a kink ({s1 - s0:.2f} m)")
    _, gi, x, side, room = best
    if room < TWIST_ROOM:
        raise PrimitiveError(f"no room for a kink on side {d} of segment {k} ({room:.2f} m)")
    yaw = _yaw_at(pts, gi)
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


def _plan_untwist_kink(points: np.ndarray, k: int) -> HandPlan:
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
    gi = _index_at(pts, 0.5 * (s0 + s1))
    p = pts[gi, :2]
    over = p + UNTWIST_OVER * (np.array(loop[0].xy) - p)
    yaw = _yaw_at(pts, gi)
    turn = 1.0 if loop[0].sign > 0 else -1.0
    lift = HandPose(float(p[0]), float(p[1]), 0.03, yaw)
    twist = _twist(over, min(0.5 * (s1 - s0), TWIST_Z), p, yaw, turn)
    return HandPlan(gi, yaw, (lift, *twist), f"untwist the kink of segment {k}")


def _plan_kink_round(
    points: np.ndarray, end: str, d: str, slide: bool, stop: float | None = None
) -> HandPlan:
    """``R_I+`` whose loop goes round the rest of the string (class ``RM_I+(out)``), the end
    on top: carry the end out to side ``-d``, round the rest of the string
    (:data:`ROUND_MARGIN` clear of it) and back across its own segment from side ``d``,
    :data:`ROUND_REST` short of the segment's far end, laying it :data:`ROUND_TAIL` inside
    the loop. With ``stop``, lay it that far short on side ``d`` instead: the approach of
    the same kink with the end underneath. An end segment too short to go round the rest
    is refused (:class:`PrimitiveError`)."""
    gi, s_end, e_xy = _end_info(points, end)
    s = arclength(points)
    s0, s1 = segment_bounds(points)[0 if end == "I" else -1]
    sx = s1 - ROUND_REST if end == "I" else s0 + ROUND_REST
    x3, tan = point_at(points, sx)
    x = x3[:2]
    fwd = tan if end == "I" else -tan  # from x towards the rest of the string
    side = _left(tan) * (1 if d == "l" else -1)
    rest = points[(s >= sx) if end == "I" else (s <= sx), :2]
    b0, a = x - ROUND_MARGIN * side, x + ROUND_MARGIN * side
    # round the far side of the rest: of the two ways round its hull, the one reaching
    # farthest along fwd (the other passes between the end's own segment and x)
    ways = [_hull_path(b0, a, rest, turn, ROUND_MARGIN) for turn in ("ccw", "cw")]
    via = max(ways, key=lambda w: max((float((v - x) @ fwd) for v in w), default=0.0))
    need = _path_len([x, b0, *via, a, x]) + ROUND_TAIL
    if abs(sx - s_end) < need:
        raise PrimitiveError(
            f"end {end}'s segment ({s1 - s0:.2f} m) is too short for a loop round the rest"
            f" of the string ({need + ROUND_REST:.2f} m at least)"
        )
    yaw = _yaw_at(points, gi)
    out = e_xy - ROUND_MARGIN * side
    if stop is not None:
        carry = _carry([out, b0, *via, a, x + stop * side], yaw, LIFT, 0.012)
        return HandPlan(gi, yaw, carry, f"bring end {end} round the string beside its segment")
    carry = _carry([out, b0, *via, a, x, x - ROUND_TAIL * side], yaw, LIFT, 0.012)
    return HandPlan(
        gi, yaw, carry, f"self-cross end {end} round the string", SLIDE_OFF if slide else 0.0
    )


def _round(spec: MoveSpec) -> bool:
    """Whether the ``R_I+`` move ``spec`` makes its loop round the rest of the string (class
    ``RM_I+(out)``: ``t = cw`` with the loop on the left, ``ccw`` on the right)."""
    return spec.kind == "R_I+" and spec.t == ("cw" if spec.d == "l" else "ccw")


def _self_cross_reach(points: np.ndarray, end: str) -> float:
    """How far along its own segment (m) a self-cross lays the end: 0.45 m, at most 70%."""
    s0, s1 = segment_bounds(points)[0 if end == "I" else -1]
    return min(SELF_CROSS_REACH, SELF_CROSS_SHARE * (s1 - s0))


def _in_triangle(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    def side(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
        return (p2[0] - p1[0]) * (q[:, 1] - p1[1]) - (p2[1] - p1[1]) * (q[:, 0] - p1[0])

    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    return ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))


def _plan_lift_other(
    points: np.ndarray, end: str, k: int, tip: bool = False, own_clear: float = OWN_CLEAR
) -> HandPlan:
    """Lift a point X of segment k and lay it across the end's tail so the end changes side.

    The strand near X is dragged along into a V whose tip is the lay point L; the V sweeps
    roughly the triangle (X - 5 cm, X + 5 cm along the strand, L). X and L are chosen so
    that this triangle holds the endpoint and no rope other than the end's tail tip and the
    strand at X itself; X is kept :data:`LIFT_OTHER_UNDER_CLEAR` from where segment k lies
    under other rope unless no such X sweeps cleanly. L lies beyond a point of the tail near
    the tip (:data:`LIFT_OTHER_DELTAS`); with ``tip`` (after an approach), when none of those
    sweeps cleanly, beyond the tip itself, the tail then allowed in the triangle up to where
    it first leaves it (:func:`_tip_sweeps`): the approach can leave a hook at the tip that
    no point of the tail clears, and the approach would then have been made for nothing.
    On the end's own segment X is at least
    ``own_clear`` along the string from the end: not a point of the tail itself.
    """
    bounds = segment_bounds(points)
    if not 1 <= k <= len(bounds):
        raise PrimitiveError(f"segment {k} does not exist")
    dense = resample_dense(points)
    s = arclength(points)
    sd = arclength(dense)
    e_s = 0.0 if end == "I" else float(s[-1])
    tail = bounds[0] if end == "I" else bounds[-1]
    tail_len = tail[1] - tail[0]
    e_xy = points[0, :2] if end == "I" else points[-1, :2]
    s0, s1 = bounds[k - 1]
    under = np.array(
        [c.s_second if c.first_over else c.s_first for c in find_crossings(points)] or [np.inf]
    )
    from_tip = np.argsort(np.abs(sd - e_s), kind="stable")  # dense points, tip first
    xs = np.linspace(s0 + 0.1 * (s1 - s0), s1 - 0.1 * (s1 - s0), 40)
    if k == (1 if end == "I" else len(bounds)):
        # the end's own segment (a kink under the end): not the tail that was brought round
        xs = xs[np.abs(xs - e_s) > own_clear]
    best: tuple[float, np.ndarray, np.ndarray, float] | None = None
    for tip_based in (False, True) if tip else (False,):
        for sx in xs:
            # a point with rope resting near it only when nothing else sweeps cleanly
            penalty = 1.0 if np.min(np.abs(under - sx)) < LIFT_OTHER_UNDER_CLEAR else 0.0
            x3, tan = point_at(points, float(sx))
            x = x3[:2]
            for delta in (0.0,) if tip_based else LIFT_OTHER_DELTAS:
                if delta > tail_len - 0.008:
                    continue
                p_s = e_s + delta if end == "I" else e_s - delta
                p_xy = point_at(points, p_s)[0][:2]
                u = p_xy - x
                dist = float(np.linalg.norm(u))
                if dist < 0.02:
                    continue
                for beyond in LIFT_OTHER_BEYOND:
                    lay = p_xy + beyond * u / dist
                    tri = (x - 0.05 * tan, x + 0.05 * tan, lay)
                    if not _in_triangle(e_xy[None, :], *tri)[0]:
                        continue
                    inside = _in_triangle(dense[:, :2], *tri) & (np.abs(sd - sx) >= 0.06)
                    if tip_based:
                        clean = _tip_sweeps(inside, from_tip)
                    else:
                        clean = not np.any(inside & (np.abs(sd - e_s) >= delta + 0.02))
                    if not clean:
                        continue
                    cost = abs(dist - LIFT_OTHER_REACH) + 0.5 * delta - 0.5 * beyond + penalty
                    if best is None or cost < best[0]:
                        best = (cost, x, lay, float(sx))
        if best is not None:
            break
    if best is None:
        raise PrimitiveError(f"no clean sweep of segment {k} across end {end}")
    _, x, lay, sx = best
    gi = _index_at(points, sx)
    yaw = _yaw_at(points, gi)
    return HandPlan(
        gi,
        yaw,
        _carry([x, lay], yaw, LIFT_OTHER_Z, LIFT_OTHER_LAY_Z),
        f"lift segment {k} across end {end}",
    )


def _tip_sweeps(inside: np.ndarray, from_tip: np.ndarray) -> bool:
    """Whether the rope points ``inside`` the swept triangle are one stretch from the tip:
    walking back from the tip (``from_tip``: dense indices, tip first), the tail may be inside
    until it first leaves, and no rope after that may enter (it would be crossed too)."""
    walk = inside[from_tip]
    left = int(np.argmin(walk)) if not walk.all() else len(walk)
    return not walk[left:].any()


def resample_dense(points: np.ndarray, step: float = 0.004) -> np.ndarray:
    """The chain resampled every ``step`` metres of projected arclength."""
    s = arclength(points)
    q = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(q, s, points[:, k]) for k in range(3)], axis=1)


def _plan_retract(points: np.ndarray, end: str) -> HandPlan:
    """Undo the end's crossing nearest to it: an end on top is carried back 4 cm past the
    crossing; an end underneath stays, and the strand over it is carried 4 cm past the end.

    That strand is held :data:`RETRACT_UNDER_GRASP` to one side of the crossing, not at it:
    held at the crossing, the fingers come within a centimetre of other rope (the end's own
    tail under it) and carry it along; to the side they stay clear of it."""
    c, _ = _nearest_crossing(points, end)
    if c is None:
        raise PrimitiveError("no crossing to retract through")
    s_c, end_over = (c.s_first, c.first_over) if end == "I" else (c.s_second, not c.first_over)
    x3, tan = point_at(points, s_c)
    x = x3[:2]
    back = -tan if end == "T" else tan  # from the crossing, away from the end's side
    if end_over:
        gi = 1 if end == "I" else len(points) - 2
        target = x + 0.04 * back
        yaw = _yaw_at(points, gi)
        return HandPlan(gi, yaw, _carry([x, target], yaw, LIFT, 0.012), f"retract end {end} over")
    # end under: move the upper strand past the endpoint, grasped RETRACT_UNDER_GRASP from
    # the crossing and carried as the crossing point itself would be
    s_other = c.s_second if end == "I" else c.s_first
    s = arclength(points)
    xy = points[:, :2]

    def room(s_grasp: float) -> float:
        g = point_at(points, s_grasp)[0][:2]
        return float(np.min(np.linalg.norm(xy[np.abs(s - s_grasp) > 0.04] - g, axis=1)))

    s_grasp = max((s_other - RETRACT_UNDER_GRASP, s_other + RETRACT_UNDER_GRASP), key=room)
    g = point_at(points, s_grasp)[0][:2]
    gi = _index_at(points, s_grasp)
    e_xy = points[0, :2] if end == "I" else points[-1, :2]
    u = (e_xy - x) / (np.linalg.norm(e_xy - x) + 1e-9)
    target = e_xy + 0.04 * u
    yaw = _yaw_at(points, gi)
    return HandPlan(
        gi,
        yaw,
        _carry([g, target + (g - x)], yaw, 0.045, 0.012),
        f"retract end {end} by moving the upper strand",
    )


def _nearest_crossing(pts: np.ndarray, end: str):
    """The crossing nearest ``end`` along the chain ``pts`` and its distance from that end
    (``(None, inf)`` without crossings)."""
    cs = find_crossings(pts)
    if not cs:
        return None, math.inf
    if end == "I":
        c = min(cs, key=lambda c: c.s_first)
        return c, c.s_first
    c = max(cs, key=lambda c: c.s_second)
    return c, float(arclength(pts)[-1]) - c.s_second


def _retract_reaches(chain: np.ndarray, points: np.ndarray, end: str) -> bool:
    """Whether the crossing nearest ``end`` in the recognised ``chain`` (link centres and
    tips) is the one a retract planned on the link centres ``points`` finds (within 2 cm,
    measured from that end).

    A crossing on the end link itself (e.g. the tip curled back over its own link a few
    millimetres from the tip) shows in the chain only, and a retract planned on the link
    centres would undo the next crossing instead."""
    seen, reached = _nearest_crossing(chain, end)[1], _nearest_crossing(points, end)[1]
    return seen == reached or abs(seen - reached) <= 0.02


def _curled_tip(chain: np.ndarray, points: np.ndarray, end: str) -> bool:
    """Whether the crossing nearest ``end`` is the tip curled back onto its own rope (the
    crossing's other passage within 5 cm of that end), out of the link centres' sight
    (:func:`_retract_reaches`)."""
    if _retract_reaches(chain, points, end):
        return False
    c, _ = _nearest_crossing(chain, end)
    if c is None:
        return False
    return c.s_second < 0.05 if end == "I" else c.s_first > float(arclength(chain)[-1]) - 0.05


def _plan_straighten_tip(points: np.ndarray, end: str) -> HandPlan:
    """Undo a tip curled back onto its own rope (:func:`_curled_tip`): held by its end link,
    the tip is laid straight on, 5 cm beyond the second link.

    Only for a curl: a tip whose last millimetres lie across other rope is retracted as
    usual (drawing it back by its end link seldom gives the planned state)."""
    gi, second, back = (0, 1, 3) if end == "I" else (len(points) - 1, len(points) - 2, -4)
    along = points[second, :2] - points[back, :2]  # outwards, towards the tip
    target = points[second, :2] + 0.05 * along / (np.linalg.norm(along) + 1e-12)
    yaw = _yaw_at(points, gi)
    return HandPlan(
        gi, yaw, _carry([points[gi, :2], target], yaw, 0.03, 0.012), f"straighten end {end}"
    )


def supported(move: str, n_segments: int) -> bool:
    """Whether a primitive exists for ``move`` on a state with ``n_segments`` segments.

    Every ``C_I+``/``C_T+`` (U and L, with or without ``t``), ``C_I-``/``C_T-``, ``R_I+``
    and ``R_I-`` is realised; three of them seldom work (:func:`weak_reason`).
    :func:`unsupported_reason` says why any other move has none.
    """
    return unsupported_reason(move, n_segments) is None


def unsupported_reason(move: str, n_segments: int) -> str | None:
    """Why ``move`` has no primitive on a state with ``n_segments`` segments (None: it has).

    ``R_II`` and ``R_III`` have none, nor a retract with no crossing to retract through,
    nor a kink on an inner segment whose loop goes round the rest of the string (the round
    kink tows an end round it).

    >>> unsupported_reason("R_II+(1,l,2,r,U)", 3)
    "not a move the simulator knows: 'R_II+(1,l,2,r,U)'"
    >>> unsupported_reason("C_T+(3,l,L)", 5) is None
    True
    """
    try:
        named = parse_move(move)
        spec = stand_in(named, n_segments)
    except PrimitiveError as exc:
        return str(exc)
    if _round(named) and 1 < named.k < n_segments:
        return "a kink on an inner segment whose loop goes round the rest of the string has none"
    if spec.kind in ("C_I+", "C_T+"):
        return None if spec.vs in ("U", "L") else f"{move}: v must be U or L"
    if spec.kind in ("C_I-", "C_T-"):
        return None if n_segments > 1 else "there is no crossing to retract an end through"
    if spec.kind == "R_I+":
        if 1 <= spec.k <= n_segments:
            return None
        return f"segment {spec.k} does not exist"
    if spec.kind == "R_I-":
        return None if 1 < spec.k < n_segments else f"segment {spec.k} is not an inner segment"
    return f"{spec.kind} has no primitive"


def weak_reason(move: str, n_segments: int) -> str | None:
    """Why ``move``, which has a primitive, seldom comes out on the arm (None: it is not
    one of those). Plans for ``--to`` and ``--knot`` avoid such moves; a user's plan runs
    them (docs/performance.md: how each was measured).

    >>> weak_reason("R_I-(3)", 5)
    'an inner kink, untwisted by one held point (came out 3 of 16 times)'
    >>> weak_reason("R_I+(1,l,-,ccw)", 1) is None
    True
    """
    if unsupported_reason(move, n_segments) is not None:
        return None
    named = parse_move(move)
    spec = stand_in(named, n_segments)
    if _round(named):  # at an end: elsewhere it is unsupported
        return (
            "a kink whose loop goes round the rest of the string (RM_I+(out)),"
            " the end towed round it (came out 0 of 16 times)"
        )
    if spec.kind == "R_I+" and 1 < spec.k < n_segments:
        return (
            "a kink on an inner segment, twisted in by one held point (beside a first kink"
            " came out 7 of 16 times embedded, 4 of 20 tied by the arm; inside it 0 of 16)"
        )
    if spec.kind == "R_I-" and 1 < spec.k < n_segments:
        return "an inner kink, untwisted by one held point (came out 3 of 16 times)"
    return None


def self_crossing_end(move: str, n_segments: int) -> str | None:
    """The end (``"I"``/``"T"``) that ``move`` lays across its own end segment, if any.

    That end is left with a short tail (:data:`SELF_CROSS_TAIL`) anchored by a kink; carrying
    it over another strand afterwards pulls the kink apart (0 of 11 attempts in the
    figure-eight benchmark), see :func:`plan_is_executable`.
    """
    spec = stand_in(parse_move(move), n_segments)
    if spec.kind == "R_I+":
        return _kink_end(spec, n_segments)
    if spec.kind in ("C_I+", "C_T+"):
        end = spec.kind[2]
        if spec.k == (1 if end == "I" else n_segments):
            return end
    return None


def _kink_end(spec: MoveSpec, n_segments: int) -> str | None:
    """The end whose self-cross realises the ``R_I+`` move ``spec`` (None: no primitive)."""
    eps = -1 if spec.d == "l" else 1
    s = 1 if spec.vs == "+" else -1
    if spec.k == 1 and s == eps:
        return "I"
    if spec.k == n_segments and s == -eps:
        return "T"
    return None


def plan_is_executable(moves: Sequence[str], n_segments: Sequence[int]) -> bool:
    """Whether every move has a primitive that mostly works (:func:`supported`, not
    :func:`weak_reason`) and no end that crossed its own segment is carried over a strand
    later (``n_segments``: before each move)."""
    return not plan_problems(moves, n_segments)


def plan_problems(moves: Sequence[str], n_segments: Sequence[int]) -> list[tuple[int, str]]:
    """``(index, reason)`` for every move of a plan the simulator cannot be expected to do:
    one with no primitive (:func:`unsupported_reason`), one whose primitive seldom works
    (:func:`weak_reason`), or an end carried over a strand (``v = U``) after it crossed its
    own segment (``n_segments``: before each move).

    >>> plan_problems(["R_I+(1,l,+,ccw)", "R_I-(2)"], [1, 3])
    []
    >>> plan_problems(["R_I+(1,l,+,ccw)", "C_T-", "C_T-"], [1, 3, 1])
    [(2, 'there is no crossing to retract an end through')]
    """
    problems: list[tuple[int, str]] = []
    kinked: dict[str, int] = {}
    for i, (move, n) in enumerate(zip(moves, n_segments, strict=True)):
        if (missing := unsupported_reason(move, n)) is not None:
            problems.append((i, missing))
            continue
        if (weak := weak_reason(move, n)) is not None:
            problems.append((i, weak))
        spec = stand_in(parse_move(move), n)
        carried = spec.kind[2] if spec.kind in ("C_I+", "C_T+") and spec.vs == "U" else None
        if carried in kinked:
            problems.append(
                (
                    i,
                    f"end {carried} crossed its own segment at step {kinked[carried] + 1};"
                    " carried over a strand it pulls that kink apart (0 of 11 attempts)",
                )
            )
        if end := self_crossing_end(move, n):
            kinked.setdefault(end, i)
    return problems


def plan_move(points: np.ndarray, move: MoveSpec | str, later: Sequence[str] = ()) -> HandPlan:
    """The hand plan realising ``move`` on the rope whose link centres are ``points``.

    ``later``: the plan's moves after this one. A self-cross whose end crosses again later
    (always by lifting another strand across it, see :func:`plan_is_executable`) ends with
    the open hand sliding off the tip, which straightens and lengthens that end's tail;
    otherwise the hand lifts straight off (a longer tail that does not cross again only gets
    in the way of the other end's moves)."""
    spec = parse_move(move) if isinstance(move, str) else move
    pts = np.asarray(points, dtype=float)
    n_seg = len(segment_bounds(pts))
    spec = stand_in(spec, n_seg)
    if spec.kind in ("C_I+", "C_T+"):
        end = spec.kind[2]
        if spec.vs == "U":
            return _plan_endpoint_over(pts, end, spec.k, spec.d, spec.t)
        if spec.vs == "L":
            return _plan_lift_other(pts, end, spec.k)
        raise PrimitiveError(f"{spec.text}: v must be U or L")
    if spec.kind == "R_I+":
        end = _kink_end(spec, n_seg)
        if end:
            again = any(m.strip().startswith(f"C_{end}+") for m in later)
            if _round(spec):
                return _plan_kink_round(pts, end, spec.d, slide=again)
            return _plan_self_cross(pts, end, spec.d, slide=again)
        if 1 < spec.k < n_seg:
            return _plan_twist_kink(pts, spec.k, spec.d, spec.vs)
        raise PrimitiveError(f"{spec.text}: R_I+ is only realised on an end segment")
    if spec.kind in ("C_I-", "C_T-"):
        return _plan_retract(pts, spec.kind[2])
    if spec.kind == "R_I-":
        return _plan_untwist_kink(pts, spec.k)
    raise PrimitiveError(f"{spec.text}: no physical primitive for {spec.kind}")


# ---------------------------------------------------------------------------------------------
# execution


def perform_move(
    sim: Sim, move: MoveSpec | str, later: Sequence[str] = (), *, speed_scale: float = 0.15
) -> list[HandPlan]:
    """Plan and execute ``move`` on the simulated rope, in one or two hand motions.

    An under-crossing (``v = L``) whose end is too far from segment ``k`` for the lifted
    strand to reach it is done in two: the end is first carried, by the route an over-
    crossing would take but held by its end link, to :data:`LIFT_OTHER_APPROACH` short of
    the segment (no crossing made), then the strand is lifted across it; if the approach
    changed the rope's crossings anyway, :class:`PrimitiveError` is raised instead of
    lifting. ``later`` as in :func:`plan_move`. Returns the hand plans executed.

    The move is done by its :func:`stand_in`, counting segments on the recogniser's chain
    (with tips); a kink under an end is always made in two (the self-cross path stopped
    short, then the lift). A retract whose nearest crossing is the tip curled back onto its
    own rope, which the link centres do not show, straightens the tip instead
    (:func:`_curled_tip`, :func:`_plan_straighten_tip`).

    Raises :class:`MoveRefused` when the move has no primitive (:func:`unsupported_reason`)
    or fails before the hand first moves (planning or inverse kinematics): the rope is
    untouched, so retrying it on the same rope fails the same way.
    """
    from knotplan.sim.rope import rope_chain, rope_points

    text = move if isinstance(move, str) else move.text
    # the segments of the state the move was planned on: those of the chain the recogniser
    # read (with both tips), which the link centres alone can miss at a tip
    chain = rope_chain(sim.rope)
    n_seg = len(segment_bounds(chain))
    if (reason := unsupported_reason(text, n_seg)) is not None:
        raise MoveRefused(f"{text} refused ({reason})")
    named = parse_move(text) if isinstance(move, str) else move
    spec = stand_in(named, n_seg)
    if spec.kind in ("C_I-", "C_T-"):
        pts = rope_points(sim.rope)
        if _curled_tip(chain, pts, spec.kind[2]):
            with _refusal(named):
                first = _plan_straighten_tip(pts, spec.kind[2])
                paths = hand_paths(sim, first)
            run_hand_plan(sim, first, paths, speed_scale=speed_scale)
            return [first]
    done = []
    if spec.kind in ("C_I+", "C_T+") and spec.vs == "L":
        first = None
        # a kink under the end (R_I+ on its own segment) always starts with the approach:
        # that brings the end round beside the segment, making the loop
        if named.kind != "R_I+":
            with contextlib.suppress(PrimitiveError):
                first = plan_move(rope_points(sim.rope), spec)
        if first is None:
            end = spec.kind[2]
            pts = rope_points(sim.rope)
            with _refusal(named):
                if _round(named):
                    approach = _plan_kink_round(pts, end, spec.d, False, LIFT_OTHER_APPROACH)
                elif named.kind == "R_I+":
                    approach = _plan_self_cross(pts, end, spec.d, False, LIFT_OTHER_APPROACH)
                else:
                    approach = _plan_endpoint_over(
                        pts, end, spec.k, spec.d, spec.t, stop=LIFT_OTHER_APPROACH
                    )
                paths = hand_paths(sim, approach)
            run_hand_plan(sim, approach, paths, speed_scale=speed_scale)
            done.append(approach)
            after = rope_points(sim.rope)
            if passage_code(after) != passage_code(pts):
                # segment k is no longer the segment the move names: lifting it would drag
                # some other strand across (e.g. when the approach pulled a tail out of its
                # crossing)
                raise PrimitiveError(
                    f"the approach to segment {spec.k} changed the crossings"
                ) from None
            if named.kind == "R_I+":
                # the strand the end now lies beside, not the tail dragged round into the loop
                s0, s1 = segment_bounds(pts)[0 if end == "I" else -1]
                reach = s1 - s0 - ROUND_REST if _round(named) else _self_cross_reach(pts, end)
                clear = 0.6 * reach
                first = _plan_lift_other(after, end, spec.k, tip=True, own_clear=clear)
            else:
                first = _plan_lift_other(after, end, spec.k, tip=True)
    else:
        with _refusal(named):
            first = plan_move(rope_points(sim.rope), spec, later)
    # after an approach the hand has moved: a failure to plan the lift is no refusal
    with contextlib.nullcontext() if done else _refusal(named):
        paths = hand_paths(sim, first)
    run_hand_plan(sim, first, paths, speed_scale=speed_scale)
    return [*done, first]


@contextlib.contextmanager
def _refusal(spec: MoveSpec):
    """Turn a planning or inverse-kinematics failure of ``spec`` into :class:`MoveRefused`."""
    try:
        yield
    except (PrimitiveError, IKError, MotionError) as exc:
        raise MoveRefused(f"{spec.text} refused ({type(exc).__name__}: {exc})") from exc


def execute_plan(sim: Sim, plan: HandPlan, *, speed_scale: float = 0.15) -> None:
    """Approach, grasp, carry, lay, release, retreat; then let the rope settle.

    Raises:
        knotplan.sim.gripper.GraspError, knotplan.sim.rv6sl.IKError,
        knotplan.sim.motion.MotionError: the physical execution failed.
    """
    run_hand_plan(sim, plan, hand_paths(sim, plan), speed_scale=speed_scale)


def hand_paths(sim: Sim, plan: HandPlan) -> list[np.ndarray]:
    """The joint paths of ``plan`` (to the grasp, then each held leg), all planned from the
    arm's commanded pose before the hand moves (:func:`_wrist_paths`)."""
    from knotplan.sim.rope import rope_points

    g = rope_points(sim.rope)[plan.grasp_index]
    approach = [
        HandPose(g[0], g[1], CLEAR_Z, plan.yaw),
        HandPose(g[0], g[1], GRASP_Z + 0.03, plan.yaw),
        HandPose(g[0], g[1], GRASP_Z, plan.yaw),
    ]
    lift = [HandPose(g[0], g[1], plan.carry[0].z, plan.yaw)]
    return _wrist_paths(sim.q_cmd, [approach, lift, list(plan.carry)])


def run_hand_plan(
    sim: Sim, plan: HandPlan, paths: list[np.ndarray], *, speed_scale: float = 0.15
) -> None:
    """Execute ``plan`` along its joint ``paths`` (:func:`hand_paths`): grasp, carry, lay,
    release, retreat, settle."""
    from knotplan.sim.rope import relax_bending, rope_points

    open_fingers(sim, 0.015)
    to_grasp, *held = paths
    run_joint_path(sim, to_grasp, speed_scale=speed_scale)
    grasp = close_on_link(sim, plan.grasp_index)
    try:
        for path in held:
            run_joint_path(sim, path, speed_scale=speed_scale)
    finally:
        if sim.rope.params.bend_max_force > 0:
            relax_bending(sim.rope)  # the laid shape is kept, not sprung back
        release(sim, grasp)  # never leave the weld behind, also when a motion fails
    move_hand(sim, _retreat(rope_points(sim.rope), plan), speed_scale=speed_scale)
    sim.settle(3.0)


def _wrist_paths(q: np.ndarray, legs: Sequence[Sequence[HandPose]]) -> list[np.ndarray]:
    """Joint paths of the hand motion's ``legs`` (approach, then the held legs), all planned
    before the hand moves.

    The grasp yaw is free up to half turns (the gripper is symmetric). J6 winds up over many
    moves (every yaw follows the previous one), and near its +-360 deg limit a path needs a
    2 pi jump: so when the paths with the plain yaw fail, the yaw half a turn towards J6 = 0,
    then the other way, is tried (without it every retry fails the same way, before the
    rope is touched).

    Raises:
        knotplan.sim.rv6sl.IKError, knotplan.sim.motion.MotionError: no turn works.
    """
    unwind = -1 if q[5] > 0 else 1
    err: Exception | None = None
    for turn in (0, unwind, -unwind):
        try:
            paths = [hand_path(q, legs[0], turn=turn)]
            for leg in legs[1:]:
                paths.append(hand_path(paths[-1][-1], leg))
            return paths
        except (IKError, MotionError) as exc:
            err = exc
    assert err is not None
    raise err


def _retreat(points: np.ndarray, plan: HandPlan) -> list[HandPose]:
    """Hand path after the fingers open: up to :data:`CLEAR_Z`, sliding off the tip first
    when ``plan.slide_off`` is set (an end laid in open space: self-cross, approach).

    A rope end trailing at an angle through the open fingers can wedge between them and be
    lifted with the hand; sliding past the tip frees it and leaves the end's tail straight.
    Not after an over-crossing: there the slide pushes the end on across the narrow face
    beyond.
    """
    last = plan.carry[-1]
    path = []
    if plan.slide_off > 0:
        i_end = plan.grasp_index <= 1  # held by the I end's first or second link
        tip = points[0 if i_end else -1, :2]
        u = tip - points[1 if i_end else -2, :2]
        x, y = (float(v) for v in tip + plan.slide_off * u / (np.linalg.norm(u) + 1e-9))
        path.append(HandPose(x, y, last.z + 0.004, last.yaw))
        last = path[-1]
    path.append(HandPose(last.x, last.y, CLEAR_Z, last.yaw))
    return path
