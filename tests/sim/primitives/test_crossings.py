"""Crossing an endpoint over or under a strand and retracting it, planned on recorded ropes
and run on the simulated arm."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from sim_ropes import recorded

from knotplan.sim.execute import straight_rope
from knotplan.sim.geometry import find_crossings, passage_code, segment_bounds
from knotplan.sim.primitives import PrimitiveError, plan_move
from knotplan.sim.primitives.hand import execute_hand_plan
from knotplan.sim.rope import RopeParams, rope_points
from knotplan.sim.world import SimConfig, connect, create_world


@pytest.mark.slow  # a whole primitive on the arm, about 17 s on a loaded box
def test_cross_endpoint_over_straight_segment_gives_one_crossing() -> None:
    cid = connect()
    try:
        # limp rope: the stiff default cannot close the 14 cm loop this short crossing makes
        # (it gives 2 crossings; docs/simulation.md)
        limp = SimConfig(rope=RopeParams(bend_max_force=0.0))
        sim = create_world(cid, straight_rope(), limp)
        sim.settle(0.5)
        plan = plan_move(rope_points(sim.rope), "C_T+(1,r,U,ccw)")
        execute_hand_plan(sim, plan)
        pts = rope_points(sim.rope)
        crossings = find_crossings(pts)
        assert len(crossings) == 1
        c = crossings[0]
        assert not c.first_over  # the terminal end (second passage) lies on top
        assert c.gap > 0.008
        assert c.eps == 1  # d = r: the new crossing has eps = +1
    finally:
        p.disconnect(cid)


def test_a_tip_curled_onto_its_own_link_is_laid_straight() -> None:
    """The T tip curled back across its own link before the last: the recogniser's chain
    (centres and tips) crosses 1 cm from the tip, the centres do not."""
    from knotplan.sim.primitives.crossings import curled_tip, plan_straighten_tip, retract_reaches

    xs = np.arange(59) * 0.016
    centres = np.stack([xs, np.zeros(59), np.full(59, 0.006)], axis=1)
    centres = np.concatenate([centres, [[xs[-1] + 0.004, 0.014, 0.012]]])  # end link turned up
    chain = np.concatenate([[[-0.008, 0.0, 0.006]], centres, [[xs[-1] - 0.006, -0.004, 0.018]]])
    assert len(segment_bounds(chain)) == 3 and len(segment_bounds(centres)) == 1
    assert not retract_reaches(chain, centres, "T") and curled_tip(chain, centres, "T")
    assert retract_reaches(chain[:-2], centres[:-1], "T")  # without the curl: nothing to miss
    hp = plan_straighten_tip(centres, "T")
    assert hp.grasp_index == len(centres) - 1
    assert hp.carry[-1].x == pytest.approx(centres[-2, 0] + 0.05)  # on, beyond the second link
    # a T tip only its last 4 mm across the I tail is out of reach too, but no curl
    legs = [((0.5, -0.06), (0.5, 0.06)), ((0.5, 0.06), (0.3, 0.06)), ((0.3, 0.06), (0.3, 0.0))]
    legs.append(((0.3, 0.0), (0.496, 0.0)))
    xy = np.concatenate(
        [np.linspace(a, b, 9)[:-1] for a, b in legs[:-1]] + [np.linspace(*legs[-1], 13)]
    )
    centres = np.column_stack([xy, np.full(len(xy), 0.006)])
    chain = np.concatenate([[[0.5, -0.068, 0.006]], centres, [[0.504, 0.0, 0.018]]])
    assert len(segment_bounds(chain)) == 3 and not retract_reaches(chain, centres, "T")
    assert not curled_tip(chain, centres, "T")


def test_lift_other_keeps_clear_of_rope_resting_on_the_strand(monkeypatch) -> None:
    import knotplan.sim.primitives.crossings as prim
    from knotplan.sim.geometry import arclength

    # the T tail lies across segment 3 near its start
    pts = recorded("overhand-seed9-after-step2.json")
    assert passage_code(pts) == "1U- 2L- 1L- 2U-"
    s = arclength(pts)
    under = [c.s_second if c.first_over else c.s_first for c in find_crossings(pts)]

    def clearance() -> float:
        plan = plan_move(pts, "C_T+(3,l,L)")
        return min(abs(s[plan.grasp_index] - u) for u in under)

    assert clearance() >= prim.LIFT_OTHER_UNDER_CLEAR - 0.008  # within half a link
    monkeypatch.setattr(prim, "LIFT_OTHER_UNDER_CLEAR", 0.0)
    monkeypatch.setattr(prim, "LIFT_SQUARE_WEIGHT", 0.0)  # the square lay also moves it off
    monkeypatch.setattr(prim, "LIFT_GRIP_CLEAR", 0.0)  # and so does the grasp clear of the tip
    assert clearance() < 0.06  # without the rule the lift starts next to the tail


@pytest.mark.parametrize(
    "recording",
    ["overhand-seed733-after-step2-relaid.json", "overhand-seed744-after-step2-relaid.json"],
)
def test_lift_other_grasps_clear_of_the_ends_tip(monkeypatch, recording: str) -> None:
    import knotplan.sim.primitives.crossings as prim
    from knotplan.sim.geometry import arclength

    # the T tip lies 3 cm from segment 3, where the cheapest lift would grasp it
    pts = recorded(recording)
    assert passage_code(pts) == "1U- 2L- 1L- 2U-"
    s = arclength(pts)
    tip_tail = pts[s >= s[-1] - prim.LIFT_GRIP_TAIL, :2]

    def gap() -> float:
        plan = plan_move(pts, "C_T+(3,l,L)")
        return float(np.min(np.linalg.norm(tip_tail - pts[plan.grasp_index, :2], axis=1)))

    assert gap() >= prim.LIFT_GRIP_CLEAR - 0.004  # the grasp is at a link centre
    monkeypatch.setattr(prim, "LIFT_GRIP_CLEAR", 0.0)
    assert gap() < 0.035  # without the rule the grasp is next to the tip


def _lay_angle(pts: np.ndarray, plan) -> float:
    """The angle (degrees) at which the strand's V, from 5 cm either side of the grasp to the
    lay point, first crosses the T end's tail walking back from the tip."""
    from knotplan.sim.geometry import arclength, point_at

    s = arclength(pts)
    x, tan = point_at(pts, float(s[plan.grasp_index]))
    lay = np.array([plan.carry[-1].x, plan.carry[-1].y])
    tail = pts[::-1][: np.count_nonzero(s >= s[-1] - 0.08) + 1, :2]  # and the link past 8 cm
    for i in range(len(tail) - 1):
        a, b = tail[i], tail[i + 1]
        for start in (x[:2] - 0.05 * tan[:2], x[:2] + 0.05 * tan[:2]):
            m = np.column_stack([lay - start, a - b])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            u, v = np.linalg.solve(m, a - start)
            if 0 <= u <= 1 and 0 <= v <= 1:
                cos = (
                    abs((lay - start) @ (b - a))
                    / np.linalg.norm(lay - start)
                    / np.linalg.norm(b - a)
                )
                return math.degrees(math.acos(min(1.0, cos)))
    return 0.0


def test_lift_other_lays_the_strand_across_the_tail_not_along_it(monkeypatch) -> None:
    import knotplan.sim.primitives.crossings as prim

    # the figure-eight's under-crossing C_T+(2,r,L,cw) after its approach: the T tip lies
    # by segment 2, which can be laid over the tail at several angles
    pts = recorded("figure-eight-seed12-after-approach.json")
    square = _lay_angle(pts, prim.plan_lift_other(pts, "T", 2, tip=True))
    monkeypatch.setattr(prim, "LIFT_SQUARE_WEIGHT", 0.0)
    shallow = _lay_angle(pts, prim.plan_lift_other(pts, "T", 2, tip=True))
    assert square > shallow


def test_approach_in_a_cramped_face_accepts_less_room(monkeypatch) -> None:
    import knotplan.sim.primitives.crossings as prim

    # the T tip lies in a narrow gap beside segment 3
    pts = recorded("overhand-seed8-after-step2.json")
    with pytest.raises(PrimitiveError):
        plan_move(pts, "C_T+(3,l,L)")  # no clean sweep: an approach is needed first
    plan = prim.plan_endpoint_over(pts, "T", 3, "l", "", stop=prim.LIFT_OTHER_APPROACH)
    assert plan.grasp_index == len(pts) - 1 and plan.slide_off > 0  # held by the end link
    monkeypatch.setattr(prim, "APPROACH_ROOMS", prim.APPROACH_ROOMS[:1])
    with pytest.raises(PrimitiveError):
        prim.plan_endpoint_over(pts, "T", 3, "l", "", stop=prim.LIFT_OTHER_APPROACH)


def test_after_an_approach_the_lift_may_sweep_past_a_hooked_tip() -> None:
    import knotplan.sim.primitives.crossings as prim

    pts = recorded("figure-eight-seed12-after-approach.json")  # hook at the T tip
    with pytest.raises(PrimitiveError):
        prim.plan_lift_other(pts, "T", 2)  # no point of the tail clears the hook
    plan = prim.plan_lift_other(pts, "T", 2, tip=True)
    lay = np.array([plan.carry[-1].x, plan.carry[-1].y])
    x = pts[plan.grasp_index, :2]
    tip = pts[-1, :2]
    # laid beyond the tip, seen from the lifted point: the tip ends inside the V
    assert np.dot(lay - tip, tip - x) > 0
    assert 0.012 - 1e-9 <= np.linalg.norm(lay - tip) <= 0.03 + 1e-9


def test_an_over_crossing_tows_the_end_on_instead_of_backing_it_up(monkeypatch) -> None:
    """The T end lies inside the lower loop, its tip pointing at segment 2: the end is carried
    straight on over it, not first backed up to an approach point 6 cm off the segment and
    then carried across the loop (the path that failed on figure-eight seed 9).
    Recorded as the link centres, the chain the run plans on."""
    import knotplan.sim.primitives.crossings as prim

    pts = recorded("figure-eight-seed9-before-step3.json")
    assert passage_code(pts) == "1U- 2U+ 1L- 2L+"
    heading = pts[-1, :2] - pts[-3, :2]

    def turning() -> float:
        plan = plan_move(pts, "C_T+(2,l,U)")
        path = [pts[-1, :2]] + [np.array([c.x, c.y]) for c in plan.carry]
        return prim.turning(heading, path)

    assert turning() < 0.6  # within about 35 degrees of where the tip points
    # held by the end link: held by the second, the end link sticks out past the fingers
    assert plan_move(pts, "C_T+(2,l,U)").grasp_index == len(pts) - 1
    monkeypatch.setattr(prim, "_from_the_end", lambda *args: [])
    monkeypatch.setattr(prim, "TOW_TURN", 0.0)
    assert turning() > 2.0  # backed up to the approach point behind the tip first


def test_an_under_retract_holds_the_upper_strand_clear_of_the_end(monkeypatch) -> None:
    import knotplan.sim.primitives.crossings as prim
    from knotplan.sim.geometry import arclength

    # the figure-eight's first under-crossing went wrong: the T end lies under a strand,
    # 1-2 cm past the crossing
    pts = recorded("figure-eight-seed120-T-end-under.json")
    assert passage_code(pts) == "1U- 2U- 3U+ 1L- 3L+ 2L-"
    s = arclength(pts)
    crossing = np.array(max(find_crossings(pts), key=lambda c: c.s_second).xy)

    def grasp() -> tuple[float, float]:
        """(distance from the fingers' centre to other rope, from the end to where the hand
        motion carries the crossing point)"""
        plan = plan_move(pts, "C_T-")
        assert plan.strategy == "retract end T by moving the upper strand"
        g = pts[plan.grasp_index, :2]
        near = np.abs(s - s[plan.grasp_index]) <= 0.04
        room = np.min(np.linalg.norm(pts[~near, :2] - g, axis=1))
        first, last = (np.array([c.x, c.y]) for c in (plan.carry[0], plan.carry[-1]))
        return float(room), float(np.linalg.norm(crossing + last - first - pts[-1, :2]))

    room, past = grasp()
    assert room > 0.02  # the 2 cm wide fingers hold the upper strand alone
    assert past == pytest.approx(0.04, abs=0.005)  # the crossing point is carried past the end
    monkeypatch.setattr(prim, "RETRACT_UNDER_GRASP", 0.0)
    assert grasp()[0] < 0.01  # held at the crossing, they pinch the T tail as well


def test_an_approach_turns_the_hand_to_carry_the_end_tip_first() -> None:
    """The planned yaws of an approach round the hull: steps of at most TURN_STEP, read by
    the motion layer as planned, the last along the last leg (T end: its tangent)."""
    import math

    import knotplan.sim.primitives.crossings as prim
    from knotplan.sim.motion import unwrap_yaws

    pts = recorded("figure-eight-seed219-after-kink.json")
    plan = prim.plan_endpoint_over(pts, "T", 2, "r", "cw", stop=prim.LIFT_OTHER_APPROACH)
    yaws = [plan.yaw, *(c.yaw for c in plan.carry)]
    steps = np.abs(np.diff(yaws))
    assert steps.max() <= prim.TURN_STEP + 1e-9
    assert abs(yaws[-1] - yaws[0]) > math.pi  # round the hull: more than a half turn
    # the motion layer keeps every yaw as planned (no half turn read the other way)
    assert [c.yaw for c in unwrap_yaws(plan.yaw, plan.carry)] == pytest.approx(yaws[1:])
    leg = _last_leg(plan)
    assert math.cos(plan.carry[-1].yaw - math.atan2(leg[1], leg[0])) > 0.99  # tip first


def _last_leg(hand) -> np.ndarray:
    """The last leg (over 2 cm) of a hand plan's carry."""
    legs = [np.array([c.x, c.y]) for c in hand.carry]
    return legs[-1] - next(q for q in reversed(legs) if np.linalg.norm(q - legs[-1]) > 0.02)


@pytest.mark.slow
def test_an_approach_lays_the_end_tip_first(monkeypatch) -> None:
    """Carried next to a segment, the T end points along the last leg of the carry; held at
    its grasp yaw it lay across that leg, hooked back past the hand. Four seeded replays of
    the approach on the rope of figure-eight seed 219 after its kink (the laid end is
    sensitive to the last digit of the start, hence several and their mean)."""
    import math

    import knotplan.sim.primitives.common as common
    import knotplan.sim.primitives.crossings as prim

    pts0 = recorded("figure-eight-seed219-after-kink.json")

    def end_angle(seed: int) -> float:
        """Degrees between the laid end link and the carry's last leg."""
        client = p.connect(p.DIRECT)
        try:
            sim = create_world(client, pts0, rng=np.random.default_rng(seed))
            sim.settle(1.0)
            hand = prim.plan_endpoint_over(
                rope_points(sim.rope), "T", 2, "r", "cw", stop=prim.LIFT_OTHER_APPROACH
            )
            execute_hand_plan(sim, hand)
            after = rope_points(sim.rope)
        finally:
            p.disconnect(client)
        leg, tail = _last_leg(hand), after[-1, :2] - after[-2, :2]
        cos = np.dot(leg, tail) / np.linalg.norm(leg) / np.linalg.norm(tail)
        return math.degrees(math.acos(float(np.clip(cos, -1, 1))))

    assert np.mean([end_angle(seed) for seed in range(4)]) < 60
    monkeypatch.setattr(
        prim,
        "carry_tip_first",
        lambda grasp, waypoints, yaw0, end, lift, lay_z: common.carry(
            list(waypoints), yaw0, lift, lay_z
        ),
    )
    assert np.mean([end_angle(seed) for seed in range(4)]) > 75  # across the leg


def test_a_tip_resting_on_a_strand_is_drawn_back_off_it() -> None:
    """The I tip ends 0.5 mm past a strand (too close to read as crossing or not): that end is
    found, and the withdrawal lays its end link 2.5 cm back along its tail, off the strand;
    a tip 2 cm past the strand is a crossing, not a touch."""
    from knotplan.sim.primitives.crossings import WITHDRAW, plan_withdraw_tip, touching_tip

    def rope(past: float) -> np.ndarray:
        legs = [((0.45 + past, 0.0), (0.30, 0.0)), ((0.30, 0.0), (0.30, 0.15))]
        legs += [((0.30, 0.15), (0.45, 0.15)), ((0.45, 0.15), (0.45, -0.10))]
        xy = np.concatenate([np.linspace(a, b, 11)[:-1] for a, b in legs] + [[legs[-1][1]]])
        z = np.full(len(xy), 0.006)
        z[:2] = 0.018  # the tip lies on the strand
        return np.column_stack([xy, z])

    assert touching_tip(rope(0.0005)) == "I"
    assert touching_tip(rope(0.02)) is None
    pts = rope(0.0005)
    hp = plan_withdraw_tip(pts, "I")
    assert hp.grasp_index == 0
    laid = np.array([hp.carry[-1].x, hp.carry[-1].y])
    assert laid == pytest.approx(pts[0, :2] + [-WITHDRAW, 0.0])  # back along the tail


def _tail(turns: tuple[float, ...]) -> np.ndarray:
    """A T tail along x that turns by ``turns`` (degrees) at links 56, 57, ... in turn."""
    pts = [np.array([x, 0.0, 0.006]) for x in np.arange(57) * 0.016]
    heading = 0.0
    for deg in turns:
        heading += math.radians(deg)
        pts.append(pts[-1] + 0.016 * np.array([math.cos(heading), math.sin(heading), 0.0]))
    return np.array(pts)


def test_a_fold_is_found_where_the_tip_doubles_back() -> None:
    from knotplan.sim.primitives.crossings import fold_base

    pts = _tail((60, 60, 60))  # a hairpin, 28 mm across
    assert fold_base(pts, "T") == 56
    assert fold_base(pts[::-1].copy(), "I") == len(pts) - 1 - 56
    assert fold_base(pts, "I") is None  # the I end runs straight
    assert fold_base(_tail((60, 0, 0)), "T") is None  # a bend, not a fold
    assert fold_base(_tail((20, 20, 20, 20, 20)), "T") is None  # a gentle curve


def test_a_folded_tip_is_laid_out_along_its_tail() -> None:
    """Held by its end link, the links beyond the fold are laid on from the fold's first link
    along the rope's direction before it, as far as they reach (5 mm more: taut), whichever
    end it is; turned to the nearest clear direction past a strand; not at all when hemmed in."""
    from knotplan.sim.primitives.crossings import plan_unfold_tip

    pts = _tail((60, 60, 60))
    reach = 3 * 0.016 + 0.005
    hp = plan_unfold_tip(pts, "T")
    assert hp.grasp_index == len(pts) - 1
    assert [hp.carry[-1].x, hp.carry[-1].y] == pytest.approx([pts[56, 0] + reach, 0.0])
    hp = plan_unfold_tip(pts[::-1].copy(), "I")
    assert hp.grasp_index == 0
    assert [hp.carry[-1].x, hp.carry[-1].y] == pytest.approx([pts[56, 0] + reach, 0.0])
    assert plan_unfold_tip(pts, "I") is None  # nothing folded there
    # a strand across the way, 32 mm beyond the fold: laid at the nearest clear turn, 45 degrees
    wall = np.stack([np.full(21, pts[56, 0] + 0.032), np.linspace(-0.1, 0.0, 21), np.zeros(21)], 1)
    hp = plan_unfold_tip(np.concatenate([wall, pts]), "T")
    laid = np.array([hp.carry[-1].x, hp.carry[-1].y]) - pts[56, :2]
    assert math.degrees(math.atan2(laid[1], laid[0])) == pytest.approx(45)
    assert np.hypot(*laid) == pytest.approx(reach)
    # hemmed in on every side it could turn to: not laid (it would cross a strand)
    ring = pts[56, :2] + 0.03 * np.stack(
        [np.cos(np.linspace(-2, 2, 30)), np.sin(np.linspace(-2, 2, 30))], 1
    )
    assert plan_unfold_tip(np.concatenate([np.c_[ring, np.zeros(30)], pts]), "T") is None


def test_lift_other_variants_are_ranked_and_distinct() -> None:
    from knotplan.sim.primitives import Variant
    from knotplan.sim.primitives.crossings import LIFT_OTHER_DISTINCT, plan_lift_other

    pts = recorded("overhand-seed9-after-step2.json")
    plans = [plan_lift_other(pts, "T", 3, variant=Variant(r)) for r in range(5)]
    assert plans[0] == plan_move(pts, "C_T+(3,l,L)")  # rank 0 is the primitive's own motion

    def ends(hp) -> tuple[np.ndarray, np.ndarray]:  # lift point X and lay point L
        return np.array([hp.carry[0].x, hp.carry[0].y]), np.array([hp.carry[-1].x, hp.carry[-1].y])

    for i, later in enumerate(plans[1:], start=1):
        x, lay = ends(later)
        for earlier in plans[:i]:
            x0, lay0 = ends(earlier)
            apart = max(np.linalg.norm(x - x0), np.linalg.norm(lay - lay0))
            assert apart >= LIFT_OTHER_DISTINCT
    with pytest.raises(PrimitiveError, match="distinct lifts"):
        plan_lift_other(pts, "T", 3, variant=Variant(10_000))


def _under_and_past(past: float, lead: np.ndarray | None = None) -> np.ndarray:
    """A rope along x (after ``lead``, if given) that bends round and comes back down across
    itself at x = 0.44, its T tip ``past`` (m) beyond the strand it crosses."""
    along = np.column_stack([np.arange(0.30, 0.6, 0.016), np.zeros(19)])
    t = np.linspace(-math.pi / 2, math.pi / 2, 12)[1:-1]
    bend = np.column_stack([0.6 + 0.075 * np.cos(t), 0.075 + 0.075 * np.sin(t)])
    back = np.column_stack([np.arange(0.6, 0.45, -0.016), np.full(10, 0.15)])
    down = np.arange(0.15, -past + 0.0155, -0.016)
    down = np.column_stack([np.full(len(down) + 1, 0.44), np.append(down, -past)])
    xy = np.concatenate([p for p in (lead, along, bend, back, down) if p is not None])
    return np.column_stack([xy, np.full(len(xy), 0.006)])


def test_a_tip_just_past_its_crossing_is_drawn_on_along_its_own_direction() -> None:
    """Held by its end link and slid at lay height, the tip goes on to DRAW_ON_PAST past the
    strand; not when it is that far already, nor when its way on ends by other rope."""
    from knotplan.sim.primitives.crossings import DRAW_ON_PAST, nearest_crossing, plan_draw_on

    pts = _under_and_past(0.012)
    assert nearest_crossing(pts, "T")[1] == pytest.approx(0.012, abs=1e-6)
    hp = plan_draw_on(pts, "T")
    assert hp.grasp_index == len(pts) - 1
    assert all(pose.z == pytest.approx(0.012) for pose in hp.carry)
    assert [hp.carry[-1].x, hp.carry[-1].y] == pytest.approx([0.44, -DRAW_ON_PAST])
    hp = plan_draw_on(pts[::-1].copy(), "I")  # the same rope the other way round
    assert hp.grasp_index == 0 and [hp.carry[-1].x, hp.carry[-1].y] == pytest.approx(
        [0.44, -DRAW_ON_PAST]
    )
    assert plan_draw_on(_under_and_past(DRAW_ON_PAST + 0.004), "T") is None  # far enough
    # the rope starts along y = -0.05, 1 cm from where the tip would go: left as it is
    lead = np.column_stack([np.linspace(0.50, 0.30, 13), np.full(13, -0.05)])
    assert plan_draw_on(_under_and_past(0.012, lead[:-1]), "T") is None
