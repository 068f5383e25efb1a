"""Crossing an endpoint over or under a strand, and retracting it (``C_I±``, ``C_T±``).

* ``C_I+(k,d,U[,t])`` / ``C_T+(k,d,U[,t])`` — **carry the endpoint over**: grasp the second
  link from that end, lift to ``LIFT`` (5 cm), travel to an approach point ``A`` 6 cm from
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
  beyond the endpoint's own segment, 1.5-4.5 cm from the end (:func:`plan_lift_other`), so
  that the end is left on the other side of segment ``k``. An end too far for that is first
  carried next to segment ``k`` (:func:`plan_endpoint_over` with ``stop``), held by its end
  link, the hand turning so that the end goes tip first (:func:`carry_tip_first`).
* ``C_I-`` / ``C_T-`` — **retract the endpoint** through the crossing nearest to it: if the
  end passes over there it is lifted and carried back across the strand (4 cm beyond); if
  under, the upper strand is lifted and moved past the endpoint (:func:`plan_retract`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knotplan.sim.geometry import arclength, find_crossings, point_at, segment_bounds
from knotplan.sim.motion import HandPose
from knotplan.sim.primitives.common import (
    DEFAULT_VARIANT,
    LIFT,
    SLIDE_OFF,
    HandPlan,
    PrimitiveError,
    Variant,
    carry,
    crossed_links,
    end_info,
    free_width,
    hull_path,
    index_at,
    left,
    path_len,
    resample_dense,
    segments_cross,
    yaw_at,
)

__all__ = [
    "LIFT_OTHER_APPROACH",
    "LIFT_OTHER_DISTINCT",
    "OVER_APPROACH",
    "carry_tip_first",
    "curled_tip",
    "nearest_crossing",
    "plan_draw_on",
    "plan_endpoint_over",
    "plan_lift_other",
    "plan_retract",
    "plan_straighten_tip",
    "plan_unfold_tip",
    "plan_withdraw_tip",
    "retract_reaches",
    "touching_tip",
    "turning",
]

APPROACH = 0.06
#: How far beyond the crossed segment an endpoint carried over is laid (at most half the free
#: width of the face there).
OVER_DEPTH = 0.05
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
#: A lifted strand laid along the end's tail rather than across it more often leaves the
#: rope in another state: lays whose swept arm crosses the tail (its first
#: :data:`LIFT_SQUARE_TAIL` from the tip) at less than :data:`LIFT_SQUARE` degrees cost up to
#: :data:`LIFT_SQUARE_WEIGHT` more, in proportion to the shortfall (:func:`_arm_angle`).
LIFT_SQUARE = 60.0
LIFT_SQUARE_WEIGHT = 0.04
LIFT_SQUARE_TAIL = 0.08
#: Least distance in the plane from the lift point to the end's last :data:`LIFT_GRIP_TAIL`
#: of rope: a tip closer than this is caught as the hand grasps and rises (a finger, opened
#: 15 mm off the strand, lands on it, or it rests on the links next to the grasp, which rise
#: too) and is carried with the strand instead of passed under it. Points closer are used
#: only when no other sweeps cleanly, before :data:`LIFT_OTHER_UNDER_CLEAR` is given up.
#: Not after an approach, which lays the end straight :data:`LIFT_OTHER_APPROACH` from the
#: segment so that it can be lifted there: pushed off, the lift sweeps other rope instead.
LIFT_GRIP_CLEAR = 0.04
LIFT_GRIP_TAIL = 0.05
#: Lift-other choices closer than this in both the lift point and the lay point are one
#: choice when ranking them (:class:`~knotplan.sim.primitives.common.Variant`).
LIFT_OTHER_DISTINCT = 0.01
#: How far short of segment k an end too far for lift-other is laid first.
LIFT_OTHER_APPROACH = 0.035
#: A crossing this close to an end (m, along the rope) is the tip resting on a strand: too
#: close for the recogniser to tell whether the end crosses it (:func:`touching_tip`).
TIP_TOUCH = 0.004
#: How far a tip resting on a strand is drawn back (:func:`plan_withdraw_tip`).
WITHDRAW = 0.025
#: How many end links a fold at a tip takes in, at most (:func:`fold_base`).
FOLD_LINKS = 7
#: A fold at a tip: the rope turns by more than this (degrees) at the fold's first link ...
FOLD_BEND = 40.0
#: ... and by more than this from there to the tip (it doubles back).
FOLD_TURN = 90.0
#: Least distance (m, link centre to link centre) from a tip laid out to the rest of the rope.
UNFOLD_CLEAR = 0.020
#: A tip less than this (m, along the rope) past its nearest crossing is drawn on to it
#: after a refused camera frame (:func:`plan_draw_on`): from above, an end that reaches just
#: past a strand looks the same whether it crosses it or lies against its side.
DRAW_ON_PAST = 0.04
#: How far short of segment k the approach of an over-crossing round the string lays the end
#: (m) before it is carried across (see :func:`knotplan.sim.primitives.dispatch.perform_move`).
OVER_APPROACH = 0.06
#: How far along the upper strand from the crossing a retract of an end lying under it grasps
#: that strand (on the side clearer of other rope): grasped at the crossing, the 2 cm wide
#: fingers pinch the end's tail under it as well and carry it along.
RETRACT_UNDER_GRASP = 0.03
#: Largest turn of the hand between two carry poses of :func:`carry_tip_first` (under the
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


@dataclass(frozen=True)
class _EndView:
    """The rope as seen from the end being carried: its arclengths ``s``, the end's
    arclength and xy, all xy, the rope other than the end's free 10 cm (``others``), the
    end's own stretch (``own``: arclength bounds), the crossing anchoring its tail, the rope
    the dragged strand must not cross (``rest``) and where the tip points (``heading``)."""

    s: np.ndarray
    s_end: float
    e_xy: np.ndarray
    xy: np.ndarray
    others: np.ndarray
    own: tuple[float, float]
    anchor: np.ndarray
    rest: np.ndarray
    heading: np.ndarray

    @classmethod
    def of(cls, points: np.ndarray, end: str, bounds: list) -> _EndView:
        s = arclength(points)
        _, s_end, e_xy = end_info(points, end)
        xy = points[:, :2]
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
        back = point_at(points, 0.03 if end == "I" else s_end - 0.03)[0][:2]
        heading = e_xy - back  # where the tip points
        return cls(s, s_end, e_xy, xy, others, own, anchor, xy[keep], heading)


def plan_endpoint_over(
    points: np.ndarray, end: str, k: int, d: str, t: str, stop: float | None = None
) -> HandPlan:
    """Carry the end over segment ``k`` from side ``d``; with ``stop``, lay it that far short
    of the segment instead (the approach of an under-crossing, no crossing made).

    The crossing point is the best of 15 interior points of segment ``k``
    (:func:`_over_options`): the least tier of room (``stop`` only, :data:`APPROACH_ROOMS`),
    then the least cost. Both hold the end link itself, not the second link. Held by the
    second link, the end link sticks out past the fingers: laid short of the segment it
    trails and folds back onto the tail (the lift then crosses that fold twice), and laid
    across the segment it is caught round a finger's edge by the rising hand, or folds over
    the strand beyond (an extra crossing)."""
    bounds = segment_bounds(points)
    if not 1 <= k <= len(bounds):
        raise PrimitiveError(f"segment {k} does not exist (rope has {len(bounds)} segments)")
    view = _EndView.of(points, end, bounds)
    s0, s1 = bounds[k - 1]
    best: tuple[int, float, list[np.ndarray]] | None = None
    for frac in np.linspace(0.15, 0.85, 15):
        sx = s0 + frac * (s1 - s0)
        if view.own[0] <= sx <= view.own[1]:
            continue
        for option in _over_options(points, view, sx, d, t, stop, len(bounds)):
            if best is None or option[:2] < best[:2]:
                best = option
    if best is None:
        raise PrimitiveError(f"no collision-free approach to segment {k} from end {end}")
    gi = 0 if end == "I" else len(points) - 1
    yaw = yaw_at(points, gi)
    if stop is None:
        return HandPlan(
            gi, yaw, carry(best[2], yaw, LIFT, 0.012), f"carry end {end} over segment {k}"
        )
    poses = carry_tip_first(points[gi, :2], best[2], yaw, end, LIFT, 0.012)
    return HandPlan(gi, yaw, poses, f"carry end {end} next to segment {k}", SLIDE_OFF)


def _over_options(
    points: np.ndarray,
    view: _EndView,
    sx: float,
    d: str,
    t: str,
    stop: float | None,
    n_bounds: int,
) -> list[tuple[int, float, list[np.ndarray]]]:
    """``(tier, cost, waypoints)`` of each way to cross segment ``k`` at arclength ``sx``
    from side ``d``: via the approach point (round the hull for ``t`` when the end has a
    crossing behind it or the direct line is blocked), or straight from the end
    (:func:`_from_the_end`); with ``stop``, only to the lay point short of the segment, its
    tier the first of :data:`APPROACH_ROOMS` it has room for."""
    e_xy, xy, s, others = view.e_xy, view.xy, view.s, view.others
    x3, tan = point_at(points, sx)
    x = x3[:2]
    n = left(tan)
    start = -n if d == "r" else n
    a = x + APPROACH * start
    w = free_width(x, -start, xy, 0.03, s, sx)
    b = x - start * min(OVER_DEPTH, 0.4 * w)
    path = [e_xy, a]
    direct_free = not segments_cross(
        e_xy + 0.02 * (a - e_xy) / (np.linalg.norm(a - e_xy) + 1e-9), a, others
    )
    nudge = stop is not None and direct_free and np.linalg.norm(a - e_xy) < NUDGE
    # with a crossing behind the end, go round the hull even when the direct line is free:
    # the dragged strand then bends in a wide U instead of landing on its own lying part;
    # an end already next to the segment (a retried approach) is only nudged
    routed = bool(t and n_bounds > 1 and not nudge) or not direct_free
    if routed:
        if not t:
            return []
        path = [e_xy, *hull_path(e_xy, a, others, t), a]
        if any(segments_cross(p, q, others) for p, q in zip(path[1:], path[2:], strict=False)):
            return []
    tier = 0
    if stop is None:
        options = [(path, [x, b])]
        if not routed:
            options += _from_the_end(e_xy, x, -start, xy, others, s, sx)
    else:
        # the strand will be lifted across the laid end: keep other rope out of the way
        lay = x + stop * start
        far = (np.abs(s - sx) > 0.06) & ((s < view.own[0]) | (s > view.own[1]))
        room = float(np.min(np.linalg.norm(xy[far] - lay, axis=1)))
        tier = next((i for i, r in enumerate(APPROACH_ROOMS) if room >= r), -1)
        if tier < 0:
            return []
        options = [(path, [lay])]
    out = []
    for route, finish in options:
        # prefer crossing where the face beyond is wide (the laid end keeps clear of its
        # edge); the length is the travel to the approach point, none when carried
        # straight from the end (so the straight carry wins unless it turns)
        cost = path_len(route) - 2.0 * min(w, 0.12)
        # the dragged strand lies roughly along anchor -> via points -> A: penalise every
        # other piece of rope it would cross (the crossing at x is the only one wanted)
        strand = [view.anchor, *route[1:]]
        cost += 1.0 * sum(
            segments_cross(q0, q1, view.rest) for q0, q1 in zip(strand, strand[1:], strict=False)
        )
        if stop is None and not routed:
            cost += TOW_TURN * turning(view.heading, [*route, *finish])
        out.append((tier, cost, [*route[1:], *finish]))
    return out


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
    if dist > 0.035 and segments_cross(e_xy + 0.02 * u, x - 0.015 * u, others):
        return []
    w = free_width(x, u, xy, 0.03, s, sx)
    return [([e_xy], [x, x + u * min(OVER_DEPTH, 0.4 * w)])]


def turning(heading: np.ndarray, poly: Sequence[np.ndarray]) -> float:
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


def carry_tip_first(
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


def _in_triangle(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    def side(p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
        return (p2[0] - p1[0]) * (q[:, 1] - p1[1]) - (p2[1] - p1[1]) * (q[:, 0] - p1[0])

    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    return ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))


@dataclass(frozen=True)
class _Tail:
    """The end whose tail a lifted strand is laid across: the rope resampled densely
    (``dense``, arclengths ``sd``), the end's arclength ``e_s`` and xy, its tail's length, the
    dense points ordered tip first (``from_tip``), the end (``"I"``/``"T"``) and the xy of
    the tail up to :data:`LIFT_SQUARE_TAIL` from the tip, tip first (``near_tip``)."""

    dense: np.ndarray
    sd: np.ndarray
    e_s: float
    e_xy: np.ndarray
    tail_len: float
    from_tip: np.ndarray
    end: str
    near_tip: np.ndarray


def plan_lift_other(
    points: np.ndarray,
    end: str,
    k: int,
    tip: bool = False,
    own_clear: float = OWN_CLEAR,
    variant: Variant = DEFAULT_VARIANT,
) -> HandPlan:
    """Lift a point X of segment k and lay it across the end's tail so the end changes side.

    The strand near X is dragged along into a V whose tip is the lay point L; the V sweeps
    roughly the triangle (X - 5 cm, X + 5 cm along the strand, L). X and L are chosen so
    that this triangle holds the endpoint and no rope other than the end's tail tip and the
    strand at X itself (:func:`_lift_lays`), preferring arms that cross the tail squarely
    (:data:`LIFT_SQUARE`); X is kept :data:`LIFT_GRIP_CLEAR` from the end's tip (not with
    ``tip``) and, after that, :data:`LIFT_OTHER_UNDER_CLEAR` from where segment k lies under
    other rope, each unless no such X sweeps cleanly. L lies beyond a
    point of the tail near the tip (:data:`LIFT_OTHER_DELTAS`); with ``tip`` (after an
    approach), when none of those sweeps cleanly, beyond the tip itself, the tail then
    allowed in the triangle up to where it first leaves it (:func:`_tip_sweeps`): an
    approach can leave a hook at the tip that no point of the tail clears, and the approach
    would then have been made for nothing. On the end's own
    segment X is at least ``own_clear`` along the string from the end: not a point of the
    tail itself. ``variant`` picks the ``rank``-th cheapest of the distinct (X, L) choices
    (:data:`LIFT_OTHER_DISTINCT` apart); :class:`PrimitiveError` if there are not that many.
    """
    bounds = segment_bounds(points)
    if not 1 <= k <= len(bounds):
        raise PrimitiveError(f"segment {k} does not exist")
    dense = resample_dense(points)
    sd = arclength(dense)
    e_s = 0.0 if end == "I" else float(arclength(points)[-1])
    tail = bounds[0] if end == "I" else bounds[-1]
    e_xy = points[0, :2] if end == "I" else points[-1, :2]
    from_tip = np.argsort(np.abs(sd - e_s), kind="stable")  # dense points, tip first
    near_tip = dense[from_tip[np.abs(sd[from_tip] - e_s) <= LIFT_SQUARE_TAIL], :2]
    tip_tail = dense[np.abs(sd - e_s) <= LIFT_GRIP_TAIL, :2]
    view = _Tail(dense, sd, e_s, e_xy, tail[1] - tail[0], from_tip, end, near_tip)
    s0, s1 = bounds[k - 1]
    under = np.array(
        [c.s_second if c.first_over else c.s_first for c in find_crossings(points)] or [np.inf]
    )
    xs = np.linspace(s0 + 0.1 * (s1 - s0), s1 - 0.1 * (s1 - s0), 40)
    if k == (1 if end == "I" else len(bounds)):
        # the end's own segment (a kink under the end): not the tail that was brought round
        xs = xs[np.abs(xs - e_s) > own_clear]
    options: list[tuple[float, np.ndarray, np.ndarray, float]] = []
    for tip_based in (False, True) if tip else (False,):
        for sx in xs:
            # a point with rope resting near it only when nothing else sweeps cleanly
            penalty = 1.0 if np.min(np.abs(under - sx)) < LIFT_OTHER_UNDER_CLEAR else 0.0
            # a point whose grasp would catch the tip only when no other sweeps cleanly
            # (not after an approach: that lays the end near segment k on purpose)
            if not tip and _grip_gap(points, sx, tip_tail) < LIFT_GRIP_CLEAR:
                penalty += 2.0
            for cost, x, lay in _lift_lays(points, view, float(sx), tip_based, penalty):
                options.append((cost, x, lay, float(sx)))
        if options:
            break
    if not options:
        raise PrimitiveError(f"no clean sweep of segment {k} across end {end}")
    ranked = _distinct(sorted(options, key=lambda o: o[0]))
    if variant.rank >= len(ranked):
        raise PrimitiveError(f"segment {k} has {len(ranked)} distinct lifts across end {end}")
    _, x, lay, sx = ranked[variant.rank]
    gi = index_at(points, sx)
    yaw = yaw_at(points, gi)
    return HandPlan(
        gi,
        yaw,
        carry([x, lay], yaw, LIFT_OTHER_Z, LIFT_OTHER_LAY_Z),
        f"lift segment {k} across end {end}",
        quick=True,
    )


def _grip_gap(points: np.ndarray, sx: float, tip_tail: np.ndarray) -> float:
    """Least distance (m, in the plane) from the lift point at arclength ``sx`` to the
    end's last :data:`LIFT_GRIP_TAIL` (``tip_tail``)."""
    x = point_at(points, sx)[0][:2]
    return float(np.min(np.linalg.norm(tip_tail - x, axis=1)))


def _distinct(options: list) -> list:
    """``(cost, X, L, sx)`` options (cheapest first) without those whose lift point X and lay
    point L are both within :data:`LIFT_OTHER_DISTINCT` of a cheaper one's."""
    kept: list = []
    for o in options:
        if all(
            np.linalg.norm(o[1] - q[1]) >= LIFT_OTHER_DISTINCT
            or np.linalg.norm(o[2] - q[2]) >= LIFT_OTHER_DISTINCT
            for q in kept
        ):
            kept.append(o)
    return kept


def _lift_lays(
    points: np.ndarray, view: _Tail, sx: float, tip_based: bool, penalty: float
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """``(cost, X, L)`` for each lay point L of the strand lifted at arclength ``sx`` whose
    swept triangle holds the end and sweeps cleanly: beyond a point of the tail
    (:data:`LIFT_OTHER_DELTAS` from the tip) or, ``tip_based``, beyond the tip itself, by each
    of :data:`LIFT_OTHER_BEYOND`. The cost prefers a lift of about :data:`LIFT_OTHER_REACH`,
    near the tip, laid far beyond, across the tail rather than along it
    (:data:`LIFT_SQUARE_WEIGHT`), and adds ``penalty``."""
    dense, sd, e_s = view.dense, view.sd, view.e_s
    x3, tan = point_at(points, sx)
    x = x3[:2]
    out = []
    for delta in (0.0,) if tip_based else LIFT_OTHER_DELTAS:
        if delta > view.tail_len - 0.008:
            continue
        p_s = e_s + delta if view.end == "I" else e_s - delta
        p_xy = point_at(points, p_s)[0][:2]
        u = p_xy - x
        dist = float(np.linalg.norm(u))
        if dist < 0.02:
            continue
        for beyond in LIFT_OTHER_BEYOND:
            lay = p_xy + beyond * u / dist
            tri = (x - 0.05 * tan, x + 0.05 * tan, lay)
            if not _in_triangle(view.e_xy[None, :], *tri)[0]:
                continue
            inside = _in_triangle(dense[:, :2], *tri) & (np.abs(sd - sx) >= 0.06)
            if tip_based:
                clean = _tip_sweeps(inside, view.from_tip)
            else:
                clean = not np.any(inside & (np.abs(sd - e_s) >= delta + 0.02))
            if not clean:
                continue
            cost = abs(dist - LIFT_OTHER_REACH) + 0.5 * delta - 0.5 * beyond + penalty
            shortfall = max(0.0, LIFT_SQUARE - _arm_angle(tri, view.near_tip)) / LIFT_SQUARE
            out.append((cost + LIFT_SQUARE_WEIGHT * shortfall, x, lay))
    return out


def _arm_angle(tri: tuple[np.ndarray, np.ndarray, np.ndarray], tail: np.ndarray) -> float:
    """The angle (degrees, 0-90) at which the swept triangle's arms (from the strand's two
    ends to the lay point) first cross the ``tail`` walking back from the tip; 0 when the
    tail does not leave the triangle by an arm there (the strand would lie along it)."""
    first, arm = len(tail), None
    for start in tri[:2]:
        hits = np.flatnonzero(crossed_links(start, tri[2], tail))
        if hits.size and hits[0] < first:
            first, arm = int(hits[0]), tri[2] - start
    if arm is None:
        return 0.0
    link = tail[first + 1] - tail[first]
    cos = abs(float(arm @ link)) / (np.linalg.norm(arm) * np.linalg.norm(link) + 1e-12)
    return math.degrees(math.acos(min(1.0, cos)))


def _tip_sweeps(inside: np.ndarray, from_tip: np.ndarray) -> bool:
    """Whether the rope points ``inside`` the swept triangle are one stretch from the tip:
    walking back from the tip (``from_tip``: dense indices, tip first), the tail may be inside
    until it first leaves, and no rope after that may enter (it would be crossed too)."""
    walk = inside[from_tip]
    left = int(np.argmin(walk)) if not walk.all() else len(walk)
    return not walk[left:].any()


def plan_retract(points: np.ndarray, end: str) -> HandPlan:
    """Undo the end's crossing nearest to it: an end on top is carried back 4 cm past the
    crossing; an end underneath stays, and the strand over it is carried 4 cm past the end.

    That strand is held :data:`RETRACT_UNDER_GRASP` to one side of the crossing, not at it:
    held at the crossing, the fingers come within a centimetre of other rope (the end's own
    tail under it) and carry it along; to the side they stay clear of it."""
    c, _ = nearest_crossing(points, end)
    if c is None:
        raise PrimitiveError("no crossing to retract through")
    s_c, end_over = (c.s_first, c.first_over) if end == "I" else (c.s_second, not c.first_over)
    x3, tan = point_at(points, s_c)
    x = x3[:2]
    back = -tan if end == "T" else tan  # from the crossing, away from the end's side
    if end_over:
        gi = 1 if end == "I" else len(points) - 2
        target = x + 0.04 * back
        yaw = yaw_at(points, gi)
        return HandPlan(gi, yaw, carry([x, target], yaw, LIFT, 0.012), f"retract end {end} over")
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
    gi = index_at(points, s_grasp)
    e_xy = points[0, :2] if end == "I" else points[-1, :2]
    u = (e_xy - x) / (np.linalg.norm(e_xy - x) + 1e-9)
    target = e_xy + 0.04 * u
    yaw = yaw_at(points, gi)
    return HandPlan(
        gi,
        yaw,
        carry([g, target + (g - x)], yaw, 0.045, 0.012),
        f"retract end {end} by moving the upper strand",
    )


def nearest_crossing(pts: np.ndarray, end: str):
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


def retract_reaches(chain: np.ndarray, points: np.ndarray, end: str) -> bool:
    """Whether the crossing nearest ``end`` in the recognised ``chain`` (link centres and
    tips) is the one a retract planned on the link centres ``points`` finds (within 2 cm,
    measured from that end).

    A crossing on the end link itself (e.g. the tip curled back over its own link a few
    millimetres from the tip) shows in the chain only, and a retract planned on the link
    centres would undo the next crossing instead."""
    seen, reached = nearest_crossing(chain, end)[1], nearest_crossing(points, end)[1]
    return seen == reached or abs(seen - reached) <= 0.02


def curled_tip(chain: np.ndarray, points: np.ndarray, end: str) -> bool:
    """Whether the crossing nearest ``end`` is the tip curled back onto its own rope (the
    crossing's other passage within 5 cm of that end), out of the link centres' sight
    (:func:`retract_reaches`)."""
    if retract_reaches(chain, points, end):
        return False
    c, _ = nearest_crossing(chain, end)
    if c is None:
        return False
    return c.s_second < 0.05 if end == "I" else c.s_first > float(arclength(chain)[-1]) - 0.05


def plan_straighten_tip(points: np.ndarray, end: str) -> HandPlan:
    """Undo a tip curled back onto its own rope (:func:`curled_tip`): held by its end link,
    the tip is laid straight on, 5 cm beyond the second link.

    Only for a curl: a tip whose last millimetres lie across other rope is retracted as
    usual (drawing it back by its end link seldom gives the planned state)."""
    second, back = (1, 3) if end == "I" else (len(points) - 2, -4)
    along = points[second, :2] - points[back, :2]  # outwards, towards the tip
    return _lay_end_link(points, end, points[second, :2], along, 0.05, 0.03, "straighten")


def _turn_at(q: np.ndarray, j: int) -> float:
    """The signed turn (degrees) of the chain ``q`` at its point ``j``."""
    a, b = q[j, :2] - q[j - 1, :2], q[j + 1, :2] - q[j, :2]
    return math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))


def _fold_at(q: np.ndarray) -> int | None:
    """:func:`fold_base` of the chain ``q`` whose tip is its last point, indexed in ``q``."""
    first = len(q) - 1 - FOLD_LINKS
    turns = np.array([_turn_at(q, i) for i in range(first, len(q) - 1)])
    to_tip = np.cumsum(turns[::-1])[::-1]  # the turn from each link on to the tip
    folds = np.flatnonzero((np.abs(turns) > FOLD_BEND) & (np.abs(to_tip) > FOLD_TURN))
    return first + int(folds[0]) if len(folds) else None


def fold_base(points: np.ndarray, end: str) -> int | None:
    """Where ``end``'s tip folds back on itself: the index (in ``points``) of the first link,
    within :data:`FOLD_LINKS` of the end, at which the rope turns by more than
    :data:`FOLD_BEND` degrees and from which it turns by more than :data:`FOLD_TURN` degrees
    up to the tip; None if the tip does not double back."""
    j = _fold_at(points if end == "T" else points[::-1])
    return j if j is None or end == "T" else len(points) - 1 - j


def plan_unfold_tip(points: np.ndarray, end: str) -> HandPlan | None:
    """Lay a tip folded back on itself (:func:`fold_base`) out straight: held by its end link,
    the links beyond the fold are laid on straight from the fold's first link, as far as they
    reach (5 mm more, so they lie taut), along the direction the rope has before the fold, or
    the direction nearest to it (15-degree steps, up to 60 degrees either way) along which the
    laid tip keeps :data:`UNFOLD_CLEAR` from the rest of the rope. None when the tip is not
    folded, or no direction is clear: laying it across a strand would make a crossing.

    The arm's own releases leave the tip it carried folded now and then (a hairpin whose arms
    touch, or the tip curled over its own rope); from above that is two strands side by side,
    which a depth camera cannot read (``docs/perception.md``). Laying the tip out undoes such a
    fold and crosses no other strand."""
    q = points if end == "T" else points[::-1]  # tip last
    j = _fold_at(q)
    if j is None:
        return None
    reach = float(np.hypot(*np.diff(q[j:, :2], axis=0).T).sum()) + 0.005
    rest = q[: j - 2, :2]  # the links before the fold, but the two that lead into it
    dx, dy = q[j, :2] - q[j - 2, :2]  # outwards, the rope before the fold
    for turn in (0, 15, -15, 30, -30, 45, -45, 60, -60):
        a = math.atan2(dy, dx) + math.radians(turn)
        along = np.array([math.cos(a), math.sin(a)])
        laid = q[j, :2] + np.linspace(0.0, reach, 12)[:, None] * along
        gap = np.hypot(*(laid[:, None, :] - rest[None, :, :]).transpose(2, 0, 1)).min()
        if gap >= UNFOLD_CLEAR:
            return _lay_end_link(points, end, q[j, :2], along, reach, 0.03, "unfold")
    return None


def plan_draw_on(points: np.ndarray, end: str) -> HandPlan | None:
    """Draw a tip that reaches just past its nearest crossing (less than :data:`DRAW_ON_PAST`,
    more than :data:`TIP_TOUCH`) on along its own direction until it is that far past: held by
    its end link, slid at lay height, so the strands over and under it are not lifted. The
    end keeps every crossing it has. None when the tip is already far enough past, rests on
    the strand, or its way on crosses other rope or ends within :data:`UNFOLD_CLEAR` of it
    (it would make a crossing or lie against a strand)."""
    c, past = nearest_crossing(points, end)
    if c is None or not TIP_TOUCH <= past < DRAW_ON_PAST:
        return None
    q = points if end == "T" else points[::-1]  # tip last
    along = q[-1, :2] - q[-3, :2]
    along = along / (np.linalg.norm(along) + 1e-12)
    reach = DRAW_ON_PAST - past
    target = q[-1, :2] + reach * along
    rest = q[: -FOLD_LINKS - 1, :2]  # the rope but the end's last links
    if segments_cross(q[-1, :2], target, rest):
        return None
    if np.hypot(*(rest - target).T).min() < UNFOLD_CLEAR:
        return None
    return _lay_end_link(points, end, q[-1, :2], along, reach, 0.012, "draw on")


def touching_tip(chain: np.ndarray) -> str | None:
    """The end (``"I"``/``"T"``) whose tip rests on a strand in ``chain``: its nearest
    crossing within :data:`TIP_TOUCH` of it, which no recogniser can read as crossing or not;
    None if neither."""
    for end in ("I", "T"):
        if nearest_crossing(chain, end)[1] < TIP_TOUCH:
            return end
    return None


def plan_withdraw_tip(points: np.ndarray, end: str) -> HandPlan:
    """Draw a tip resting on a strand (:func:`touching_tip`) back off it: held by its end
    link, the tip is laid :data:`WITHDRAW` back towards the rope it came from, so that the
    end plainly does not cross that strand and the state can be read again."""
    gi, back = (0, 2) if end == "I" else (len(points) - 1, -3)
    toward = points[back, :2] - points[gi, :2]  # from the tip back along its tail
    return _lay_end_link(points, end, points[gi, :2], toward, WITHDRAW, 0.02, "withdraw")


def _lay_end_link(points, end: str, origin, direction, distance: float, lift: float, verb: str):
    """Hold ``end``'s end link, lift it to ``lift`` and lay it (12 mm) ``distance`` from
    ``origin`` along ``direction``."""
    gi = 0 if end == "I" else len(points) - 1
    target = origin + distance * direction / (np.linalg.norm(direction) + 1e-12)
    yaw = yaw_at(points, gi)
    return HandPlan(gi, yaw, carry([points[gi, :2], target], yaw, lift, 0.012), f"{verb} end {end}")
