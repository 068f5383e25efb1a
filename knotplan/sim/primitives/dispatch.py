"""Which primitive realises a move, whether the arm can be expected to do it, and doing it.

:func:`stand_in` maps a move to the one whose motion realises it, :func:`unsupported_reason`
and :func:`weak_reason` say which moves have no primitive or one that seldom works,
:func:`plan_problems` judges a whole plan, :func:`plan_move` computes the hand plan and
:func:`perform_move` plans and executes it on the simulated rope. The result is judged
afterwards from the recognised state, never assumed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Collection, Sequence

import numpy as np

from knotplan.core.moves import Move
from knotplan.sim.geometry import passage_code, segment_bounds
from knotplan.sim.motion import MotionError
from knotplan.sim.primitives.common import (
    DEFAULT_VARIANT,
    HandPlan,
    MoveRefused,
    PrimitiveError,
    Variant,
    as_move,
)
from knotplan.sim.primitives.crossings import (
    LIFT_OTHER_APPROACH,
    OVER_APPROACH,
    curled_tip,
    plan_draw_on,
    plan_endpoint_over,
    plan_lift_other,
    plan_retract,
    plan_straighten_tip,
    plan_unfold_tip,
    plan_withdraw_tip,
    touching_tip,
)
from knotplan.sim.primitives.hand import hand_paths, run_hand_plan
from knotplan.sim.primitives.kinks import (
    ROUND_REST,
    is_round,
    kink_end,
    plan_kink_round,
    plan_self_cross,
    plan_twist_kink,
    plan_untwist_kink,
    self_cross_reach,
)
from knotplan.sim.rope import rope_chain, rope_points
from knotplan.sim.rv6sl import IKError
from knotplan.sim.world import Sim

__all__ = [
    "draw_on_tip",
    "moved_end",
    "perform_move",
    "plan_is_executable",
    "plan_move",
    "plan_problems",
    "self_crossing_end",
    "stand_in",
    "supported",
    "unfold_tip",
    "unsupported_reason",
    "weak_reason",
    "withdraw_touching_tip",
]


def stand_in(move: Move, n_segments: int) -> Move:
    """The move whose motion realises ``move`` on a state with ``n_segments`` segments.

    An ``R_I`` move at an end gives the same state as an end's Cross there (on every state
    of up to three crossings; ``tests/sim/test_sim_primitives.py`` checks up to two), so it
    is done by that Cross's motion:

    * ``R_I+(k,d,s[,t])`` on the I end's segment (``k = 1``) with the I end underneath
      (``s = -eps``) is ``C_I+(1,d,L[,t'])``, ``t'`` the other turn; on the T end's
      (``k = n_segments``) with ``s = eps`` it is ``C_T+(k,d,L[,t])``. With the end on top
      the self-cross does it (:func:`~knotplan.sim.primitives.kinks.plan_self_cross`), so
      ``move`` is returned as is.
    * ``R_I-(2)`` (a kink at the I end) is ``C_I-``, ``R_I-(n_segments - 1)`` is ``C_T-``.

    Every other move is its own stand-in.

    >>> from knotplan.core.notation import parse_move
    >>> str(stand_in(parse_move("R_I+(1,r,-,cw)"), 3))
    'C_I+(1,r,L,ccw)'
    >>> str(stand_in(parse_move("R_I-(4)"), 5))
    'C_T-'
    """
    if move.kind == "R_I-" and n_segments > 1:
        if move.segs[0] == 2:
            return Move("C_I-")
        if move.segs[0] == n_segments - 1:
            return Move("C_T-")
    if move.kind == "R_I+" and kink_end(move, n_segments) is None:
        k = move.segs[0]
        end = "I" if k == 1 else "T" if k == n_segments else ""
        if end:
            t = {"cw": "ccw", "ccw": "cw"}.get(move.t or "") if end == "I" else move.t
            return Move(f"C_{end}+", (k,), move.sides, "L", t)
    return move


def supported(move: str, n_segments: int) -> bool:
    """Whether a primitive exists for ``move`` on a state with ``n_segments`` segments.

    Every ``C_I+``/``C_T+`` (U and L, with or without ``t``), ``C_I-``/``C_T-``, ``R_I+``
    and ``R_I-`` is realised; three of them seldom work (:func:`weak_reason`).
    :func:`unsupported_reason` says why any other move has none.
    """
    return unsupported_reason(move, n_segments) is None


def unsupported_reason(move: str, n_segments: int) -> str | None:
    """Why ``move`` has no primitive on a state with ``n_segments`` segments (None: it has).

    Text that is no move (:func:`knotplan.core.notation.parse_move`) has none; ``R_II`` and
    ``R_III`` have none, nor a retract with no crossing to retract through, nor a kink on an
    inner segment whose loop goes round the rest of the string (the round kink tows an end
    round it).

    >>> unsupported_reason("R_II+(1,l,2,r,U)", 3)
    "not a move the simulator knows: 'R_II+(1,l,2,r,U)'"
    >>> unsupported_reason("C_T+(3,l,L)", 5) is None
    True
    """
    try:
        named = as_move(move)
    except PrimitiveError as exc:
        return str(exc)
    spec = stand_in(named, n_segments)
    if is_round(named) and 1 < named.segs[0] < n_segments:
        return "a kink on an inner segment whose loop goes round the rest of the string has none"
    if spec.kind in ("C_I-", "C_T-"):
        return None if n_segments > 1 else "there is no crossing to retract an end through"
    if spec.kind == "R_I+" and not 1 <= spec.segs[0] <= n_segments:
        return f"segment {spec.segs[0]} does not exist"
    if spec.kind == "R_I-" and not 1 < spec.segs[0] < n_segments:
        return f"segment {spec.segs[0]} is not an inner segment"
    return None


def weak_reason(move: str, n_segments: int) -> str | None:
    """Why ``move``, which has a primitive, seldom comes out on the arm (None: it is not
    one of those). Plans for ``--to`` and ``--knot`` avoid such moves unless a calibrated cost
    model prices them (:func:`plan_problems`); a user's plan runs them (docs/performance.md:
    how each was measured).

    >>> weak_reason("R_I-(3)", 5)
    'an inner kink, untwisted by one held point (came out 3 of 16 times)'
    >>> weak_reason("R_I+(1,l,-,ccw)", 1) is None
    True
    """
    if unsupported_reason(move, n_segments) is not None:
        return None
    named = as_move(move)
    spec = stand_in(named, n_segments)
    if is_round(named):  # at an end: elsewhere it is unsupported
        return (
            "a kink whose loop goes round the rest of the string (RM_I+(out)),"
            " the end towed round it (came out 0 of 16 times)"
        )
    if spec.kind == "R_I+" and 1 < spec.segs[0] < n_segments:
        return (
            "a kink on an inner segment, twisted in by one held point (beside a first kink"
            " came out 7 of 16 times embedded, 4 of 20 tied by the arm; inside it 0 of 16)"
        )
    if spec.kind == "R_I-" and 1 < spec.segs[0] < n_segments:
        return "an inner kink, untwisted by one held point (came out 3 of 16 times)"
    return None


def self_crossing_end(move: str, n_segments: int) -> str | None:
    """The end (``"I"``/``"T"``) that ``move`` lays across its own end segment, if any.

    That end is left with a short tail (:data:`~knotplan.sim.primitives.kinks.SELF_CROSS_TAIL`)
    anchored by a kink; carrying it over another strand afterwards pulls the kink apart (0 of
    11 attempts in the figure-eight benchmark), see :func:`plan_is_executable`.
    """
    spec = stand_in(as_move(move), n_segments)
    if spec.kind == "R_I+":
        return kink_end(spec, n_segments)
    if spec.kind in ("C_I+", "C_T+"):
        end = spec.kind[2]
        if spec.segs[0] == (1 if end == "I" else n_segments):
            return end
    return None


def plan_is_executable(
    moves: Sequence[str], n_segments: Sequence[int], priced: Collection[int] = ()
) -> bool:
    """Whether every move has a primitive that mostly works (:func:`supported`, not
    :func:`weak_reason` unless its index is in ``priced``) and no end that crossed its own
    segment is carried over a strand later (``n_segments``: before each move)."""
    return not plan_problems(moves, n_segments, priced)


def plan_problems(
    moves: Sequence[str], n_segments: Sequence[int], priced: Collection[int] = ()
) -> list[tuple[int, str]]:
    """``(index, reason)`` for every move of a plan the simulator cannot be expected to do:
    one with no primitive (:func:`unsupported_reason`), one whose primitive seldom works
    (:func:`weak_reason`) unless its index is in ``priced`` (a cost model measured on the
    arm prices it, so the plan's cost already holds how seldom), or an end carried over a
    strand (``v = U``) after it crossed its own segment (``n_segments``: before each move).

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
        if i not in priced and (weak := weak_reason(move, n)) is not None:
            problems.append((i, weak))
        spec = stand_in(as_move(move), n)
        carried = spec.kind[2] if spec.kind in ("C_I+", "C_T+") and spec.mark == "U" else None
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


def plan_move(
    points: np.ndarray,
    move: Move | str,
    later: Sequence[str] = (),
    variant: Variant = DEFAULT_VARIANT,
) -> HandPlan:
    """The hand plan realising ``move`` on the rope whose link centres are ``points``
    (``variant``: which of its ranked motions, see :class:`Variant`).

    ``later``: the plan's moves after this one. A self-cross whose end crosses again later
    (always by lifting another strand across it, see :func:`plan_is_executable`) ends with
    the open hand sliding off the tip, which straightens and lengthens that end's tail;
    otherwise the hand lifts straight off (a longer tail that does not cross again only gets
    in the way of the other end's moves)."""
    pts = np.asarray(points, dtype=float)
    n_seg = len(segment_bounds(pts))
    spec = stand_in(as_move(move), n_seg)
    if spec.kind in ("C_I+", "C_T+"):
        end = spec.kind[2]
        if spec.mark == "U":
            return plan_endpoint_over(pts, end, spec.segs[0], spec.sides[0], spec.t or "")
        return plan_lift_other(pts, end, spec.segs[0], variant=variant)
    if spec.kind == "R_I+":
        end = kink_end(spec, n_seg)
        if end:
            again = any(str(m).strip().startswith(f"C_{end}+") for m in later)
            if is_round(spec):
                return plan_kink_round(pts, end, spec.sides[0], slide=again)
            return plan_self_cross(pts, end, spec.sides[0], slide=again)
        if 1 < spec.segs[0] < n_seg:
            return plan_twist_kink(pts, spec.segs[0], spec.sides[0], spec.mark)
        raise PrimitiveError(f"{spec}: R_I+ is only realised on an end segment")
    if spec.kind in ("C_I-", "C_T-"):
        return plan_retract(pts, spec.kind[2])
    return plan_untwist_kink(pts, spec.segs[0])  # R_I- (as_move admits no other kind)


def perform_move(
    sim: Sim,
    move: Move | str,
    later: Sequence[str] = (),
    *,
    speed_scale: float = 0.15,
    variant: Variant = DEFAULT_VARIANT,
) -> list[HandPlan]:
    """Plan and execute ``move`` on the simulated rope, in one or two hand motions.

    An under-crossing (``v = L``) whose end is too far from segment ``k`` for the lifted
    strand to reach it is done in two (:func:`_under_crossing`): the end is first carried, by
    the route an over-crossing would take but held by its end link, to
    :data:`~knotplan.sim.primitives.crossings.LIFT_OTHER_APPROACH` short of the segment (no
    crossing made), then the strand is lifted across it; if the approach changed the rope's
    crossings anyway, :class:`PrimitiveError` is raised instead of lifting. An over-crossing
    round the string (``v = U`` with ``t``) is done in two the same way, the second motion
    carrying the end across (:func:`_routed_over_crossing`). ``later`` and
    ``variant`` as in :func:`plan_move`. Returns the hand plans executed.

    The move is done by its :func:`stand_in`, counting segments on the recogniser's chain
    (with tips); a kink under an end is always made in two (the self-cross path stopped
    short, then the lift). A retract whose nearest crossing is the tip curled back onto its
    own rope, which the link centres do not show, straightens the tip instead
    (:func:`~knotplan.sim.primitives.crossings.curled_tip`).

    Raises :class:`MoveRefused` when the move has no primitive (:func:`unsupported_reason`)
    or fails before the hand first moves (planning or inverse kinematics): the rope is
    untouched, so retrying the move on it would fail the same way.
    """
    text = move if isinstance(move, str) else str(move)
    # the segments of the state the move was planned on: those of the chain the recogniser
    # read (with both tips), which the link centres alone can miss at a tip
    chain = rope_chain(sim.rope)
    n_seg = len(segment_bounds(chain))
    if (reason := unsupported_reason(text, n_seg)) is not None:
        raise MoveRefused(f"{text} refused ({reason})")
    named = as_move(move)
    spec = stand_in(named, n_seg)
    if spec.kind in ("C_I-", "C_T-"):
        pts = rope_points(sim.rope)
        if curled_tip(chain, pts, spec.kind[2]):
            with _refusal(text):
                first = plan_straighten_tip(pts, spec.kind[2])
                paths = hand_paths(sim, first)
            run_hand_plan(sim, first, paths, speed_scale=speed_scale)
            return [first]
    done: list[HandPlan] = []
    if spec.kind in ("C_I+", "C_T+") and spec.mark == "L":
        done, first = _under_crossing(sim, text, named, spec, speed_scale, variant)
    elif spec.kind in ("C_I+", "C_T+") and spec.t and n_seg > 1:
        done, first = _routed_over_crossing(sim, text, spec, speed_scale)
    else:
        with _refusal(text):
            first = plan_move(rope_points(sim.rope), spec, later, variant)
    # after an approach the hand has moved: a failure to plan the lift is no refusal
    with contextlib.nullcontext() if done else _refusal(text):
        paths = hand_paths(sim, first)
    run_hand_plan(sim, first, paths, speed_scale=speed_scale)
    return [*done, first]


def _stand_in_on(sim: Sim, move: Move | str) -> tuple[Move, int]:
    """(:func:`stand_in` of ``move`` on the rope as it lies, its number of segments), counted
    on the recogniser's chain as :func:`perform_move` counts them."""
    n_seg = len(segment_bounds(rope_chain(sim.rope)))
    return stand_in(as_move(move), n_seg), n_seg


def has_variants(sim: Sim, move: Move | str) -> bool:
    """Whether ``move``'s motion on the rope as it lies has ranked variants
    (:class:`Variant`): an under-crossing, by lifting the other strand."""
    spec, _ = _stand_in_on(sim, move)
    return spec.kind in ("C_I+", "C_T+") and spec.mark == "L"


def moved_end(sim: Sim, move: Move | str) -> str | None:
    """The end (``"I"``/``"T"``) that ``move``'s motion carries on the rope as it lies now
    (its :func:`stand_in`'s), or None (an inner segment's twist or untwist)."""
    spec, n_seg = _stand_in_on(sim, move)
    if spec.kind in ("C_I+", "C_I-", "C_T+", "C_T-"):
        return spec.kind[2]
    return kink_end(spec, n_seg) if spec.kind == "R_I+" else None


def unfold_tip(sim: Sim, end: str, *, speed_scale: float = 0.15) -> HandPlan | None:
    """Lay ``end``'s tip out straight (:func:`~knotplan.sim.primitives.crossings.plan_unfold_tip`);
    the hand plan run, or None when no way to lay it is clear of the rope. Planning and
    motion errors propagate."""
    return _run_tidy(sim, plan_unfold_tip(rope_points(sim.rope), end), speed_scale)


def draw_on_tip(sim: Sim, end: str, *, speed_scale: float = 0.15) -> HandPlan | None:
    """Draw ``end``'s tip on past its nearest crossing
    (:func:`~knotplan.sim.primitives.crossings.plan_draw_on`); the hand plan run, or None when
    it is far enough past or its way on is not clear. Planning and motion errors propagate."""
    return _run_tidy(sim, plan_draw_on(rope_points(sim.rope), end), speed_scale)


def withdraw_touching_tip(
    sim: Sim, chain: np.ndarray, *, speed_scale: float = 0.15
) -> HandPlan | None:
    """Draw a tip that rests on a strand in the seen ``chain`` back off it
    (:func:`~knotplan.sim.primitives.crossings.plan_withdraw_tip`); the hand plan run, or None
    when no tip rests on a strand. Planning and motion errors propagate."""
    end = touching_tip(chain)
    if end is None:
        return None
    return _run_tidy(sim, plan_withdraw_tip(rope_points(sim.rope), end), speed_scale)


def _run_tidy(sim: Sim, plan: HandPlan | None, speed_scale: float) -> HandPlan | None:
    """Run the tidying hand ``plan`` (None: nothing to do) and return it."""
    if plan is not None:
        run_hand_plan(sim, plan, hand_paths(sim, plan), speed_scale=speed_scale)
    return plan


def _under_crossing(
    sim: Sim, text: str, named: Move, spec: Move, speed_scale: float, variant: Variant
) -> tuple[list[HandPlan], HandPlan]:
    """The under-crossing ``spec`` (the stand-in of ``named``): the hand plans already run
    (the approach, if one was needed) and the lift still to run. A kink under the end
    (``named`` an ``R_I+`` on the end's own segment) always starts with the approach: that
    brings the end round beside the segment, making the loop."""
    if named.kind != "R_I+":
        with contextlib.suppress(PrimitiveError):
            return [], plan_move(rope_points(sim.rope), spec, variant=variant)
    end, k, d = spec.kind[2], spec.segs[0], spec.sides[0]
    pts = rope_points(sim.rope)
    with _refusal(text):
        if is_round(named):
            approach = plan_kink_round(pts, end, d, False, LIFT_OTHER_APPROACH)
        elif named.kind == "R_I+":
            approach = plan_self_cross(pts, end, d, False, LIFT_OTHER_APPROACH)
        else:
            approach = plan_endpoint_over(pts, end, k, d, spec.t or "", stop=LIFT_OTHER_APPROACH)
        paths = hand_paths(sim, approach)
    run_hand_plan(sim, approach, paths, speed_scale=speed_scale)
    after = rope_points(sim.rope)
    if passage_code(after) != passage_code(pts):
        # segment k is no longer the segment the move names: lifting it would drag some
        # other strand across (e.g. when the approach pulled a tail out of its crossing)
        raise PrimitiveError(f"the approach to segment {k} changed the crossings") from None
    if named.kind != "R_I+":
        return [approach], plan_lift_other(after, end, k, tip=True, variant=variant)
    # the strand the end now lies beside, not the tail dragged round into the loop
    s0, s1 = segment_bounds(pts)[0 if end == "I" else -1]
    reach = s1 - s0 - ROUND_REST if is_round(named) else self_cross_reach(pts, end)
    return [approach], plan_lift_other(
        after, end, k, tip=True, own_clear=0.6 * reach, variant=variant
    )


def _routed_over_crossing(
    sim: Sim, text: str, spec: Move, speed_scale: float
) -> tuple[list[HandPlan], HandPlan]:
    """The over-crossing ``spec`` round the string (``t`` given): the approach already run and
    the carry across segment ``k`` still to run.

    The end is first carried round, held by its end link and turned tip first, to
    :data:`~knotplan.sim.primitives.crossings.OVER_APPROACH` short of segment ``k`` (the
    approach of an under-crossing); then it is grasped again by its second link and carried
    straight across. Carried round in one motion by its second link at the grasp yaw, the
    end link arrives pointing back the way it came and the tip is laid in a loop over its
    own rope. Where there is no room to lay the end short of ``k``, or no joint path for the
    approach, it is carried round in that one motion."""
    end, k, d, t = spec.kind[2], spec.segs[0], spec.sides[0], spec.t or ""
    pts = rope_points(sim.rope)
    with _refusal(text):
        try:
            approach = plan_endpoint_over(pts, end, k, d, t, stop=OVER_APPROACH)
            paths = hand_paths(sim, approach)
        except (PrimitiveError, IKError, MotionError):  # carry it in one motion instead
            return [], plan_endpoint_over(pts, end, k, d, t)
    run_hand_plan(sim, approach, paths, speed_scale=speed_scale)
    after = rope_points(sim.rope)
    if passage_code(after) != passage_code(pts):
        raise PrimitiveError(f"the approach to segment {k} changed the crossings") from None
    return [approach], plan_endpoint_over(after, end, k, d, "")


@contextlib.contextmanager
def _refusal(text: str):
    """Turn a planning or inverse-kinematics failure of the move ``text`` into
    :class:`MoveRefused`."""
    try:
        yield
    except (PrimitiveError, IKError, MotionError) as exc:
        raise MoveRefused(f"{text} refused ({type(exc).__name__}: {exc})") from exc
