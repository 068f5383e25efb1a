"""Kinks: self-cross with an end, the round kink, twist and untwist."""

from __future__ import annotations

import numpy as np
import pytest
from sim_ropes import embedded

from knotplan.sim.execute import straight_rope
from knotplan.sim.geometry import find_crossings, segment_bounds
from knotplan.sim.primitives import PrimitiveError, plan_move


def test_an_inner_kink_is_planned_as_a_twist() -> None:
    """``R_I+`` on an inner segment: a point of it at least :data:`TWIST_CLEAR` from its
    crossings lifted :data:`TWIST_Z`, turned half a turn (clockwise from above for ``s = +``)
    and laid out to side ``d``; ``R_I-`` of an inner kink lifts the loop's middle and turns
    it back the other way."""
    import math

    from knotplan.sim.geometry import arclength, point_at
    from knotplan.sim.primitives.kinks import TWIST_CLEAR, TWIST_Z, plan_untwist_kink

    pts = embedded("po:1U1L:-:1")
    s, (s0, s1) = arclength(pts), segment_bounds(pts)[1]
    for sign, turn in (("+", -math.pi), ("-", math.pi)):
        plan = plan_move(pts, f"R_I+(2,r,{sign},cw)")
        assert plan.strategy == "twist a kink into segment 2"
        assert s0 + TWIST_CLEAR <= s[plan.grasp_index] <= s1 - TWIST_CLEAR
        assert max(c.z for c in plan.carry) == TWIST_Z
        assert plan.carry[-1].yaw - plan.yaw == pytest.approx(turn)
        x, tan = point_at(pts, float(s[plan.grasp_index]))
        right = np.array([tan[1], -tan[0]])
        assert (np.array([plan.carry[-1].x, plan.carry[-1].y]) - x[:2]) @ right > 0.03
    kinked = embedded("po:1U2U2L1L:-+:1")
    (loop,) = [c for c in find_crossings(kinked) if c.sign > 0]
    un = plan_move(kinked, "R_I-(3)")
    s, (s0, s1) = arclength(kinked), segment_bounds(kinked)[2]
    assert un.strategy == "untwist the kink of segment 3"
    assert abs(s[un.grasp_index] - 0.5 * (s0 + s1)) < 0.02
    assert un.carry[-1].yaw - un.yaw == pytest.approx(math.pi)  # back from a clockwise twist
    assert max(c.z for c in un.carry) == pytest.approx(min(0.5 * (s1 - s0), TWIST_Z))
    with pytest.raises(PrimitiveError, match="not the loop of a kink"):
        plan_untwist_kink(kinked, 2)
    assert loop.s_first == pytest.approx(s0) and loop.s_second == pytest.approx(s1)


def test_a_kink_round_the_rest_tows_the_end_round_it() -> None:
    """``RM_I+(out)`` from straight (the T end on top): the hand goes out to the far side,
    past the I end and round it, before it crosses the T end's segment."""
    from knotplan.sim.primitives.kinks import ROUND_MARGIN

    pts = straight_rope()
    plan = plan_move(pts, "R_I+(1,l,+,cw)")
    assert plan.strategy == "self-cross end T round the string"
    along = (pts[-1, :2] - pts[0, :2]) / np.linalg.norm(pts[-1, :2] - pts[0, :2])
    reach = min((np.array([c.x, c.y]) - pts[0, :2]) @ along for c in plan.carry)
    assert reach < -0.5 * ROUND_MARGIN  # beyond the I end
    with pytest.raises(PrimitiveError, match="too short for a loop round the rest"):
        plan_move(pts[:12], "R_I+(1,l,+,cw)")


def test_self_cross_slides_off_only_when_its_end_crosses_again() -> None:
    from knotplan.sim.primitives import plan_move

    pts = straight_rope()
    assert plan_move(pts, "R_I+(1,l,-,ccw)", ["C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]).slide_off == 0
    later = ["C_T+(2,r,L,cw)", "C_I+(4,r,L)", "C_T+(3,l,U)"]
    assert plan_move(pts, "R_I+(1,l,-,ccw)", later).slide_off > 0


def test_a_kink_needs_a_long_enough_end_segment() -> None:
    """Too short a self-cross makes no loop (0 of 16 seeds at 0.2 m or less), so it is refused
    before the hand moves; on or under the end alike."""
    from knotplan.sim.geometry import arclength
    from knotplan.sim.primitives.kinks import KINK_MIN_REACH, SELF_CROSS_SHARE, plan_self_cross

    pts = straight_rope()
    s = arclength(pts)
    long_enough = pts[s <= KINK_MIN_REACH / SELF_CROSS_SHARE + 0.03]
    assert plan_move(long_enough, "R_I+(1,l,-,ccw)").strategy == "self-cross end I"
    short = pts[s <= KINK_MIN_REACH / SELF_CROSS_SHARE - 0.03]
    with pytest.raises(PrimitiveError, match="too short for a kink"):
        plan_move(short, "R_I+(1,l,-,ccw)")
    with pytest.raises(PrimitiveError, match="too short for a kink"):
        plan_self_cross(short, "T", "l", False, stop=0.035)
