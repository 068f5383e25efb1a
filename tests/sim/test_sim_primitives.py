"""Motion primitives on the simulated rope, judged from the projected chain and heights."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from knotplan.sim.execute import (
    ExecutionError,
    PlannedRun,
    RunSettings,
    execute_moves,
    straight_rope,
)
from knotplan.sim.geometry import find_crossings, passage_code, segment_bounds
from knotplan.sim.primitives import PrimitiveError, parse_move, plan_move
from knotplan.sim.primitives import execute_plan as run_hand_plan
from knotplan.sim.rope import RopeParams, rope_points
from knotplan.sim.world import SimConfig, connect, create_world

OVERHAND = ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]
OVERHAND_CODES = ["1U- 1L-", "1U- 2L- 1L- 2U-", "1U- 2L- 3U- 1L- 2U- 3L-"]
FIGURE_EIGHT_PLAN = ("R_I+(1,l,-,ccw)", "C_T+(2,r,L,cw)", "C_T+(2,l,U)", "C_I+(5,r,L)")


def test_parse_move() -> None:
    m = parse_move("C_T+(2,r,U,ccw)")
    assert (m.kind, m.k, m.d, m.vs, m.t) == ("C_T+", 2, "r", "U", "ccw")
    assert parse_move("C_T-").kind == "C_T-"
    with pytest.raises(PrimitiveError):
        parse_move("X(1)")


def test_geometry_of_a_drawn_crossing() -> None:
    corners = np.array([[0, 0, 0.02], [1, 1, 0.02], [1, 0, 0.0], [0, 1, 0.0]])
    (c,) = find_crossings(corners)
    assert c.first_over and c.eps == 1 and c.sign == 1
    assert np.allclose(c.xy, (0.5, 0.5))
    assert passage_code(corners) == "1U+ 1L+"
    assert len(segment_bounds(corners)) == 3


def test_cross_endpoint_over_straight_segment_gives_one_crossing() -> None:
    cid = connect()
    try:
        # limp rope: the stiff default cannot close the 14 cm loop this short crossing makes
        # (it gives 2 crossings; docs/simulation.md)
        limp = SimConfig(rope=RopeParams(bend_max_force=0.0))
        sim = create_world(cid, straight_rope(), limp)
        sim.settle(0.5)
        plan = plan_move(rope_points(sim.rope), "C_T+(1,r,U,ccw)")
        run_hand_plan(sim, plan)
        pts = rope_points(sim.rope)
        crossings = find_crossings(pts)
        assert len(crossings) == 1
        c = crossings[0]
        assert not c.first_over  # the terminal end (second passage) lies on top
        assert c.gap > 0.008
        assert c.eps == 1  # d = r: the new crossing has eps = +1
    finally:
        p.disconnect(cid)


def test_execute_one_move_logs_steps(tmp_path) -> None:
    from knotplan.io.mcaplog import read_log

    log = tmp_path / "one.mcap"
    res = execute_moves(
        straight_rope(),
        PlannedRun(tuple(["R_I+(1,l,-,ccw)"]), tuple(["1U- 1L-"])),
        passage_code,
        settings=RunSettings(seed=1),
        log_path=log,
    )
    # every attempt (a retry too) is logged
    assert res.success and res.steps[-1].recognized == "1U- 1L-"
    n = len(res.steps)
    back = read_log(log)
    assert back.complete and [s.move for s in back.steps] == ["R_I+(1,l,-,ccw)"] * n
    assert back.steps[-1].ok and back.steps[-1].points.shape == (62, 3)  # centres and tips
    assert len(back.images) == n + 1 and back.images[0][1][:2] == b"\xff\xd8"
    assert [k for k, _ in back.rope_points] == list(range(-1, n))
    assert passage_code(back.rope_points[-1][1]) == "1U- 1L-"  # a replay re-recognises
    assert back.metadata["knotplan.outcome"] == {"success": "true", "final": "1U- 1L-"}


def test_stop_after_runs_the_first_moves_as_the_full_plan_would() -> None:
    """The figure-eight plan stopped after its kink: one step, right, no success claimed; and
    not the motion of the kink planned alone, because the later ``C_I+`` still reaches the
    primitive (the hand slides off the kinked I end, an extra leg of sim time)."""
    runs = [
        execute_moves(
            straight_rope(),
            PlannedRun(tuple(moves), tuple([OVERHAND_CODES[0], *[""] * (len(moves) - 1)])),
            passage_code,
            settings=RunSettings(seed=0, images=False, stop_after=1),
            log_path=None,
        )
        for moves in (FIGURE_EIGHT_PLAN, FIGURE_EIGHT_PLAN[:1])
    ]
    with pytest.raises(ExecutionError, match="stop_after"):
        execute_moves(
            straight_rope(),
            PlannedRun(tuple([]), tuple([])),
            passage_code,
            settings=RunSettings(seed=0, stop_after=0),
            log_path=None,
        )
    first, alone = (r.steps for r in runs)
    assert [(s.move, s.recognized, s.ok) for s in first] == [
        (FIGURE_EIGHT_PLAN[0], OVERHAND_CODES[0], True)
    ]
    assert not runs[0].success and runs[1].success
    assert first[0].time > alone[0].time


def test_a_tip_curled_onto_its_own_link_is_laid_straight() -> None:
    """The T tip curled back across its own link before the last: the recogniser's chain
    (centres and tips) crosses 1 cm from the tip, the centres do not."""
    from knotplan.sim.primitives import _curled_tip, _plan_straighten_tip, _retract_reaches

    xs = np.arange(59) * 0.016
    centres = np.stack([xs, np.zeros(59), np.full(59, 0.006)], axis=1)
    centres = np.concatenate([centres, [[xs[-1] + 0.004, 0.014, 0.012]]])  # end link turned up
    chain = np.concatenate([[[-0.008, 0.0, 0.006]], centres, [[xs[-1] - 0.006, -0.004, 0.018]]])
    assert len(segment_bounds(chain)) == 3 and len(segment_bounds(centres)) == 1
    assert not _retract_reaches(chain, centres, "T") and _curled_tip(chain, centres, "T")
    assert _retract_reaches(chain[:-2], centres[:-1], "T")  # without the curl: nothing to miss
    hp = _plan_straighten_tip(centres, "T")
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
    assert len(segment_bounds(chain)) == 3 and not _retract_reaches(chain, centres, "T")
    assert not _curled_tip(chain, centres, "T")


def test_a_kink_at_an_end_is_undone() -> None:
    """``R_I-(2)`` on the kink the overhand starts with: the I end retracted through it."""
    res = _first_attempts(["R_I+(1,l,-,ccw)", "R_I-(2)"], ["1U- 1L-", ""])
    assert res.success and [s.recognized for s in res.steps] == ["1U- 1L-", ""]


@pytest.mark.slow
def test_a_kink_under_the_end_is_made() -> None:
    """``R_I+(3,l,-,ccw)`` after the first kink: the T end is brought round beside its own
    segment (:func:`~knotplan.sim.primitives._plan_self_cross` with ``stop``), then that
    segment is lifted across it; one attempt, no retry."""
    res = _first_attempts(["R_I+(1,l,-,ccw)", "R_I+(3,l,-,ccw)"], ["1U- 1L-", "1U- 1L- 2U- 2L-"])
    assert res.success, res.steps


def _embedded(code: str) -> np.ndarray:
    from knotplan.core.canonical import from_code
    from knotplan.sim.run import start_points

    return start_points(from_code(code)[0])


def test_an_inner_kink_is_planned_as_a_twist() -> None:
    """``R_I+`` on an inner segment: a point of it at least :data:`TWIST_CLEAR` from its
    crossings lifted :data:`TWIST_Z`, turned half a turn (clockwise from above for ``s = +``)
    and laid out to side ``d``; ``R_I-`` of an inner kink lifts the loop's middle and turns
    it back the other way."""
    import math

    from knotplan.sim.geometry import arclength, point_at
    from knotplan.sim.primitives import TWIST_CLEAR, TWIST_Z, _plan_untwist_kink

    pts = _embedded("po:1U1L:-:1")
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
    kinked = _embedded("po:1U2U2L1L:-+:1")
    (loop,) = [c for c in find_crossings(kinked) if c.sign > 0]
    un = plan_move(kinked, "R_I-(3)")
    s, (s0, s1) = arclength(kinked), segment_bounds(kinked)[2]
    assert un.strategy == "untwist the kink of segment 3"
    assert abs(s[un.grasp_index] - 0.5 * (s0 + s1)) < 0.02
    assert un.carry[-1].yaw - un.yaw == pytest.approx(math.pi)  # back from a clockwise twist
    assert max(c.z for c in un.carry) == pytest.approx(min(0.5 * (s1 - s0), TWIST_Z))
    with pytest.raises(PrimitiveError, match="not the loop of a kink"):
        _plan_untwist_kink(kinked, 2)
    assert loop.s_first == pytest.approx(s0) and loop.s_second == pytest.approx(s1)


def test_a_kink_round_the_rest_tows_the_end_round_it() -> None:
    """``RM_I+(out)`` from straight (the T end on top): the hand goes out to the far side,
    past the I end and round it, before it crosses the T end's segment."""
    from knotplan.sim.primitives import ROUND_MARGIN

    pts = straight_rope()
    plan = plan_move(pts, "R_I+(1,l,+,cw)")
    assert plan.strategy == "self-cross end T round the string"
    along = (pts[-1, :2] - pts[0, :2]) / np.linalg.norm(pts[-1, :2] - pts[0, :2])
    reach = min((np.array([c.x, c.y]) - pts[0, :2]) @ along for c in plan.carry)
    assert reach < -0.5 * ROUND_MARGIN  # beyond the I end
    with pytest.raises(PrimitiveError, match="too short for a loop round the rest"):
        plan_move(pts[:12], "R_I+(1,l,+,cw)")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("start", "move", "seed"),
    [("po:1U1L:-:1", "R_I+(2,r,-,cw)", 1), ("po:1U2U2L1L:-+:1", "R_I-(3)", 0)],
)
def test_an_inner_kink_is_twisted_in_and_out(start: str, move: str, seed: int) -> None:
    """The twists on the first kink's embedded state: each seed here is one of those that
    came out (3 of 4 each, ``bench/bench_step.py --from``), so this guards the motion."""
    from knotplan.core.canonical import canonical_code, from_code
    from knotplan.core.moves import apply_move
    from knotplan.core.notation import parse_move as parse_notation
    from knotplan.sim.run import recognize_code

    expected = canonical_code(apply_move(from_code(start)[0], parse_notation(move)).state)
    res = execute_moves(
        _embedded(start),
        PlannedRun(tuple([move]), tuple([expected])),
        recognize_code,
        settings=RunSettings(seed=seed, images=False, max_retries=0),
        log_path=None,
    )
    assert res.success, res.steps


def _first_attempts(moves: list[str], codes: list[str]):
    """``moves`` from straight on seed 0, each tried once (no retry, no replanning)."""
    return execute_moves(
        straight_rope(),
        PlannedRun(tuple(moves), tuple(codes)),
        passage_code,
        settings=RunSettings(seed=0, images=False, max_retries=0),
        log_path=None,
    )


@pytest.mark.slow
def test_overhand_plan_realised(tmp_path) -> None:
    res = execute_moves(
        straight_rope(),
        PlannedRun(tuple(OVERHAND), tuple(OVERHAND_CODES)),
        passage_code,
        settings=RunSettings(seed=0),
        log_path=tmp_path / "overhand.mcap",
    )
    assert res.success, res.steps
    assert [s.recognized for s in res.steps] == OVERHAND_CODES


def test_supported_moves() -> None:
    from knotplan.sim.primitives import supported

    assert supported("R_I+(1,l,-,ccw)", 1) and supported("R_I+(3,r,-)", 3)
    assert supported("R_I+(1,l,+,ccw)", 1)  # straight: done with the T end on top
    assert supported("R_I+(1,l,+,cw)", 1) and supported("R_I+(3,r,-,ccw)", 3)  # out
    assert supported("R_I+(1,l,+,ccw)", 3)  # the I end under its own segment: C_I+(1,l,L,cw)
    assert supported("R_I+(2,r,+,cw)", 3) and not supported("R_I+(4,r,+,cw)", 3)  # inner
    assert not supported("R_I+(2,r,+,ccw)", 3)  # inner, the loop round the rest: no motion
    assert supported("R_I-(2)", 3) and supported("R_I-(4)", 5)  # kinks at the ends
    assert supported("R_I-(3)", 5) and not supported("R_I-(x)", 5)  # inner; not a move
    assert not supported("R_I-(1)", 5)  # an end segment is no kink's loop
    assert supported("C_T+(3,l,L)", 5) and supported("C_I-", 3) and not supported("C_I-", 1)
    assert not supported("R_II+(1,l,2,r,U)", 5)


def test_weak_moves_are_the_twists_and_the_round_kink() -> None:
    """Three primitives seldom work (docs/simulation.md): kinks on inner segments made or
    undone by a twist, and a kink whose loop goes round the rest; no other move is weak."""
    from knotplan.sim.primitives import weak_reason

    assert "inner segment" in weak_reason("R_I+(2,r,+,cw)", 3)
    assert "untwisted" in weak_reason("R_I-(3)", 5)
    assert "RM_I+(out)" in weak_reason("R_I+(1,l,+,cw)", 1)
    assert "RM_I+(out)" in weak_reason("R_I+(3,r,-,ccw)", 3)  # at the T end
    for move, n in [("R_I+(1,l,-,ccw)", 1), ("R_I+(3,r,-)", 3), ("R_I-(2)", 3), ("C_I-", 3)]:
        assert weak_reason(move, n) is None, move
    assert weak_reason("C_T+(3,l,L)", 5) is None and weak_reason("X(1)", 3) is None


def test_an_end_kink_is_made_or_undone_as_an_end_cross() -> None:
    """On every state of up to two crossings, an R_I move at an end and the Cross that
    :func:`stand_in` does instead give the same state; every such move has a stand-in."""
    from knotplan.core.canonical import canonical_code
    from knotplan.core.diagram import Diagram
    from knotplan.core.moves import apply_move, legal_steps
    from knotplan.core.notation import parse_move as parse_notation
    from knotplan.sim.primitives import stand_in

    level, seen, checked = [Diagram.straight()], set(), 0
    for _ in range(3):
        nxt = []
        for d in level:
            for st in legal_steps(d, kinds=("R_I+", "R_I-")):
                m, k = str(st.move), st.move.segs[0]
                sub = stand_in(parse_move(m), d.nsegments)
                ends = (1, d.nsegments) if st.move.kind == "R_I+" else (2, d.nsegments - 1)
                if k not in ends:
                    assert sub.text == m  # an inner kink has no stand-in
                    continue
                checked += sub.text != m  # (the end on top is its own primitive)
                other = apply_move(d, parse_notation(sub.text)).state
                assert canonical_code(other) == canonical_code(st.state), (d, m, sub.text)
            for st in legal_steps(d, kinds=("R_I+", "C_I+", "C_T+")):
                if (c := canonical_code(st.state)) not in seen:
                    seen.add(c)
                    nxt.append(st.state)
        level = nxt
    assert checked > 500


def test_run_plans_executable_figure_eight() -> None:
    from knotplan.core.diagram import Diagram
    from knotplan.planning.costs import load_costs
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import initial_plan

    p = initial_plan(Diagram.straight(), resolve_state("figure-eight"), load_costs())
    # the cost-18 plan needs R_I+ on an inner segment; the cost-23/25 plans carry the I end
    # over a strand after it made the kink; the cheapest executable plans cost 30, and of
    # those three this one carries its end over at two crossings (the others at three)
    assert p.moves == FIGURE_EIGHT_PLAN


def test_a_knot_type_without_executable_plan_is_planned_to_its_shipped_target() -> None:
    from knotplan.core.diagram import Diagram
    from knotplan.planning.costs import load_costs
    from knotplan.planning.search import knot_goal
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import planned_problems, planning_goal

    cost = load_costs()
    # 4_1: the 12 cheapest plans to any of its states kink an inner segment or carry a
    # kinked end over; the figure-eight target has the executable plan --to takes
    to, first = planning_goal(Diagram.straight(), knot_goal("4_1"), cost)
    assert to == resolve_state("figure-eight") and first.moves == FIGURE_EIGHT_PLAN
    # 3_1 has an executable cheapest plan of its own: it is planned to as a knot type
    goal = knot_goal("3_1")
    to, first = planning_goal(Diagram.straight(), goal, cost)
    assert (
        to is goal and len(first.moves) == 3 and planned_problems(Diagram.straight(), first) == []
    )


def test_equally_cheap_plans_prefer_the_over_crossing_made_early() -> None:
    from knotplan.core.diagram import Diagram
    from knotplan.planning.costs import load_costs
    from knotplan.planning.search import plan
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import crossings_under_carries, feasible, initial_plan

    cost = load_costs()
    plans = plan(Diagram.straight(), resolve_state("figure-eight"), cost=cost, k=12)
    tied = [p for p in plans if feasible(p) and p.total == 30]
    counts = {tuple(str(s.move) for s in p.steps): crossings_under_carries(p) for p in tied}
    assert counts == {
        ("R_I+(1,l,-,ccw)", "C_T+(2,r,L,cw)", "C_I+(4,r,L)", "C_T+(3,l,U)"): 3,
        ("R_I+(1,l,-,ccw)", "C_T+(2,r,L,cw)", "C_T+(2,l,U)", "C_I+(5,r,L)"): 2,
        ("R_I+(1,l,-,ccw)", "C_T+(1,r,U,cw)", "C_T+(3,r,L,cw)", "C_T+(3,l,U)"): 1 + 3,
    }
    # the tie-break never trades cost: the overhand keeps its only cost-17 executable plan
    oh = initial_plan(Diagram.straight(), resolve_state("overhand"), cost)
    assert oh.moves == ("R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)")


def test_a_kinked_end_is_not_carried_over_again() -> None:
    from knotplan.sim.primitives import plan_is_executable, self_crossing_end

    assert self_crossing_end("R_I+(1,r,+,cw)", 1) == "I"
    assert self_crossing_end("R_I+(1,l,+,ccw)", 1) == "T"  # T end on top on a straight rope
    assert (
        self_crossing_end("C_T+(5,l,U)", 5) == "T" and self_crossing_end("C_T+(2,l,U)", 5) is None
    )
    assert not plan_is_executable(["R_I+(1,r,+,cw)", "C_I+(2,l,U,cw)"], [1, 3])
    assert plan_is_executable(["R_I+(1,r,+,cw)", "C_I+(2,l,L,cw)"], [1, 3])  # lift-other: fine
    assert plan_is_executable(["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"], [1, 3, 5])
    assert not plan_is_executable(["R_I+(2,r,+,cw)"], [3])


def test_plan_problems_name_each_move_the_arm_cannot_do() -> None:
    from knotplan.sim.primitives import plan_problems, unsupported_reason

    assert plan_problems(OVERHAND, [1, 3, 5]) == []
    ((i, why),) = plan_problems(["R_I+(1,l,+,ccw)", "R_I+(2,r,+,cw)"], [1, 3])
    assert i == 1 and "inner segment" in why and "came out" in why
    ((i, why),) = plan_problems(["R_I+(1,l,+,cw)"], [1])  # the loop round the rest: out
    assert i == 0 and "RM_I+(out)" in why
    ((i, why),) = plan_problems(["R_I+(1,r,+,cw)", "C_I+(2,l,U,cw)", "C_T+(2,l,U)"], [1, 3, 5])
    assert i == 1 and "end I crossed its own segment at step 1" in why
    ((i, why),) = plan_problems(["R_I+(1,l,+,ccw)", "R_II+(1,l,2,r,U)"], [1, 3])
    assert i == 1 and "not a move" in why
    assert unsupported_reason("R_I-(3)", 5) is None and "inner" in unsupported_reason("R_I-(1)", 5)
    assert unsupported_reason("C_I-", 1) and unsupported_reason("C_T+(9,l,U)", 5) is None
    assert "not a move" in unsupported_reason("X(1)", 3)


def test_a_given_plan_is_checked_against_the_states_it_expects() -> None:
    from knotplan.core.canonical import canonical_code
    from knotplan.core.diagram import Diagram
    from knotplan.planning.costs import load_costs
    from knotplan.planning.search import plan
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import PlannedRun, planned_problems

    (p18,) = plan(Diagram.straight(), resolve_state("figure-eight"), cost=load_costs())
    assert p18.total == 18
    moves = tuple(str(st.move) for st in p18.steps)
    codes = tuple(canonical_code(st.state) for st in p18.steps)
    # the paper-cost cheapest figure-eight: its second move kinks the loop, an inner segment
    assert [i for i, _ in planned_problems(Diagram.straight(), PlannedRun(moves, codes))] == [1]


def test_retreat_slides_off_the_tip_only_when_asked() -> None:
    from knotplan.sim.motion import HandPose
    from knotplan.sim.primitives import HandPlan, _retreat

    pts = np.stack([np.linspace(0.0, 0.5, 30), np.zeros(30), np.full(30, 0.006)], axis=1)
    lay = (HandPose(0.5, 0.0, 0.012, 0.0),)
    path = _retreat(pts, HandPlan(28, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(0.54) and path[0].z < 0.02 and path[-1].z > 0.05
    path = _retreat(pts, HandPlan(29, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(0.54)  # held by the end link: on along the last link
    path = _retreat(pts, HandPlan(0, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(-0.04)  # the I end, held by its end link
    path = _retreat(pts, HandPlan(28, 0.0, lay, "over"))
    assert len(path) == 1 and path[0].x == 0.5  # straight up


@pytest.mark.slow
@pytest.mark.parametrize(("target", "seed"), [("overhand", 0), ("figure-eight", 2)])
def test_closed_loop_run(tmp_path, target, seed) -> None:
    """Full closed-loop run with the real recogniser, as `knotplan execute` does.

    The figure-eight ties in about half the seeds (docs/performance.md); seed 2 ties (with
    one failed step before the approach went tip first, none since). Seed 0, used before, no
    longer ties since the under-retract grasps the strand clear of the crossing (a416403)."""
    from knotplan.sim.run import run

    res = run(None, target, seed=seed, log_path=tmp_path / "run.mcap", images=False)
    trace = [(s.move, s.recognized, s.ok) for s in res.steps]
    assert res.success, trace
    if target == "overhand":  # the headline run: every step recognised as expected
        assert all(s.ok for s in res.steps), trace


@pytest.mark.slow
def test_a_knot_type_is_tied_through_its_shipped_target(tmp_path) -> None:
    """``knotplan execute --knot 4_1``: none of the cheapest plans to a 4_1 state is
    executable, so the run plans to the figure-eight target (seed 0 ties it, as
    ``--to figure-eight`` does); before, it started on an inner kink and ended in 3 moves."""
    from knotplan.sim.run import run

    res = run(None, knot="4_1", seed=0, log_path=tmp_path / "run.mcap", images=False)
    assert res.success, [(s.move, s.recognized, s.ok) for s in res.steps]
    assert res.steps[0].move == FIGURE_EIGHT_PLAN[0]


@pytest.mark.slow
def test_an_overhand_tied_in_the_simulator_is_untied() -> None:
    """The overhand's plan, then the planner's plan back to straight from it
    (``C_T- C_T- R_I-(2)``, the last move a kink at the I end removed): seed 2 runs all six
    moves as planned."""
    from knotplan.core.canonical import canonical_code
    from knotplan.core.moves import apply_moves
    from knotplan.core.notation import parse_moves
    from knotplan.planning.search import plan
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import PlannedRun, run

    untie = plan(resolve_state("overhand"), resolve_state("straight"), moves="inverse")[0]
    moves = [*OVERHAND, *(str(st.move) for st in untie.steps)]
    assert moves[3:] == ["C_T-", "C_T-", "R_I-(2)"]
    steps = apply_moves(resolve_state("straight"), parse_moves(moves))
    planned = PlannedRun(tuple(moves), tuple(canonical_code(st.state) for st in steps))
    res = run(None, "straight", seed=2, log_path=None, images=False, planned=planned)
    trace = [(s.move, s.recognized, s.ok) for s in res.steps]
    assert res.success and [s.move for s in res.steps] == moves and all(s.ok for s in res.steps), (
        trace
    )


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
    from knotplan.sim.primitives import KINK_MIN_REACH, SELF_CROSS_SHARE, _plan_self_cross

    pts = straight_rope()
    s = arclength(pts)
    long_enough = pts[s <= KINK_MIN_REACH / SELF_CROSS_SHARE + 0.03]
    assert plan_move(long_enough, "R_I+(1,l,-,ccw)").strategy == "self-cross end I"
    short = pts[s <= KINK_MIN_REACH / SELF_CROSS_SHARE - 0.03]
    with pytest.raises(PrimitiveError, match="too short for a kink"):
        plan_move(short, "R_I+(1,l,-,ccw)")
    with pytest.raises(PrimitiveError, match="too short for a kink"):
        _plan_self_cross(short, "T", "l", False, stop=0.035)


def test_replan_below_the_goal_uses_the_increasing_moves() -> None:
    """From a state on the way (a retried step) the remaining plan comes back at once."""
    from knotplan.planning.costs import load_costs
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import replan

    r = replan("po:1U1L:-:1", resolve_state("figure-eight"), load_costs())
    assert r.moves == ("C_T+(2,r,L,cw)", "C_T+(2,l,U)", "C_I+(5,r,L)")
    assert r.expected[-1] == "po:1L2U3L4U2L1U4L3U:--++:1"


@pytest.mark.parametrize(
    ("code", "retracts"),
    [
        ("po:1U1L2L2U:-+:1", 1),  # a kink in the T tail (figure-eight seed 16)
        ("po:1L2U3L4L2L1U4U3U:--+-:1", 2),  # the T end over instead of under (seed 17)
        ("po:1U2L3L2U1L3U:--+:2b", 3),  # only back to straight leads on (seed 10)
        ("po:1U2U3L4L4U3U1L2L:+-+-:1", 4),  # the same, from four crossings (seed 5, e7ab568)
        ("po:1U2U3U4U5U6U1L6L5L7L3L2L7U4L:--++-++:2b", 5),  # seven crossings (seed 23)
    ],
)
def test_replan_retracts_first_where_the_full_search_is_slow(code: str, retracts: int) -> None:
    """The inverse-move search from these states outlives its time limit (here 1 s; it took
    over 20 s in the runs); retracting the wrong crossings and then the paper's moves gives
    an executable plan in milliseconds."""
    from knotplan.core.canonical import canonical_code, from_code
    from knotplan.core.moves import apply_move
    from knotplan.core.notation import parse_move
    from knotplan.planning.costs import load_costs
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import replan_within, retract_first

    goal = resolve_state("figure-eight")
    r = replan_within(code, goal, load_costs(), seconds=1.0)
    assert r == retract_first(from_code(code)[0], goal, load_costs())
    assert all(m in ("C_I-", "C_T-") for m in r.moves[:retracts])
    assert not any(m.endswith("-") for m in r.moves[retracts:])
    assert r.expected[-1] == "po:1L2U3L4U2L1U4L3U:--++:1"
    if "R_I+(1,l,-,ccw)" in r.moves:  # back to straight: the first plan, as tie-broken there
        assert r.moves[retracts:] == FIGURE_EIGHT_PLAN
    # every code follows from the one before by its move
    state = from_code(code)[0]
    for move, expected in zip(r.moves, r.expected, strict=True):
        state = apply_move(state, parse_move(move)).state
        assert canonical_code(state) == expected


def _recorded(name: str) -> np.ndarray:
    """Link centres of a simulated rope recorded in a benchmark run (``tests/sim/data``)."""
    import json
    from pathlib import Path

    return np.array(json.loads((Path(__file__).parent / "data" / name).read_text())["points"])


def test_lift_other_keeps_clear_of_rope_resting_on_the_strand(monkeypatch) -> None:
    import knotplan.sim.primitives as prim
    from knotplan.sim.geometry import arclength

    # the T tail lies across segment 3 near its start
    pts = _recorded("overhand-seed9-after-step2.json")
    assert passage_code(pts) == "1U- 2L- 1L- 2U-"
    s = arclength(pts)
    under = [c.s_second if c.first_over else c.s_first for c in find_crossings(pts)]

    def clearance() -> float:
        plan = plan_move(pts, "C_T+(3,l,L)")
        return min(abs(s[plan.grasp_index] - u) for u in under)

    assert clearance() >= prim.LIFT_OTHER_UNDER_CLEAR - 0.008  # within half a link
    monkeypatch.setattr(prim, "LIFT_OTHER_UNDER_CLEAR", 0.0)
    assert clearance() < 0.06  # without the rule the lift starts next to the tail


def test_approach_in_a_cramped_face_accepts_less_room(monkeypatch) -> None:
    import knotplan.sim.primitives as prim

    # the T tip lies in a narrow gap beside segment 3
    pts = _recorded("overhand-seed8-after-step2.json")
    with pytest.raises(PrimitiveError):
        plan_move(pts, "C_T+(3,l,L)")  # no clean sweep: an approach is needed first
    plan = prim._plan_endpoint_over(pts, "T", 3, "l", "", stop=prim.LIFT_OTHER_APPROACH)
    assert plan.grasp_index == len(pts) - 1 and plan.slide_off > 0  # held by the end link
    monkeypatch.setattr(prim, "APPROACH_ROOMS", prim.APPROACH_ROOMS[:1])
    with pytest.raises(PrimitiveError):
        prim._plan_endpoint_over(pts, "T", 3, "l", "", stop=prim.LIFT_OTHER_APPROACH)


def test_after_an_approach_the_lift_may_sweep_past_a_hooked_tip() -> None:
    import knotplan.sim.primitives as prim

    pts = _recorded("figure-eight-seed12-after-approach.json")  # hook at the T tip
    with pytest.raises(PrimitiveError):
        prim._plan_lift_other(pts, "T", 2)  # no point of the tail clears the hook
    plan = prim._plan_lift_other(pts, "T", 2, tip=True)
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
    import knotplan.sim.primitives as prim

    pts = _recorded("figure-eight-seed9-before-step3.json")
    assert passage_code(pts) == "1U- 2U+ 1L- 2L+"
    heading = pts[-1, :2] - pts[-3, :2]

    def turning() -> float:
        plan = plan_move(pts, "C_T+(2,l,U)")
        path = [pts[-1, :2]] + [np.array([c.x, c.y]) for c in plan.carry]
        return prim._turning(heading, path)

    assert turning() < 0.6  # within about 35 degrees of where the tip points
    monkeypatch.setattr(prim, "_from_the_end", lambda *args: [])
    monkeypatch.setattr(prim, "TOW_TURN", 0.0)
    assert turning() > 2.0  # backed up to the approach point behind the tip first


def test_the_lift_follows_an_approach_only_if_that_kept_the_crossings(monkeypatch) -> None:
    import knotplan.sim.primitives as prim

    seen: list[str] = []
    real = prim._plan_lift_other

    def spy(points, *args, **kwargs):
        seen.append(passage_code(points))
        return real(points, *args, **kwargs)

    approach = prim._plan_endpoint_over

    def over(points, end, k, d, t, stop=None):
        return approach(points, end, k, d, t)  # the end laid across segment k, not short of it

    monkeypatch.setattr(prim, "_plan_lift_other", spy)
    cases = [
        # the T end 50 cm away is carried round the string next to segment 2, then lifted across
        ("figure-eight-seed0-after-step1.json", "C_T+(2,r,L,cw)", True),
        # an approach that crossed segment 2 (as one that pulls a tail out of its crossing or
        # lays it across other rope does: figure-eight seed 7 at 1bf1d5c): no lift
        ("figure-eight-seed0-after-step1.json", "C_T+(2,r,L,cw)", False),
    ]
    for name, move, kept in cases:
        seen.clear()
        monkeypatch.setattr(prim, "_plan_endpoint_over", approach if kept else over)
        cid = connect()
        try:
            sim = create_world(cid, _recorded(name), rng=np.random.default_rng(200))
            sim.settle(1.0)
            before = passage_code(rope_points(sim.rope))
            if kept:
                prim.perform_move(sim, move)
                assert seen == [before, before]  # planned before and after the approach
            else:
                with pytest.raises(PrimitiveError, match="changed the crossings"):
                    prim.perform_move(sim, move)
                assert seen == [before]
                assert passage_code(rope_points(sim.rope)) != before
        finally:
            p.disconnect(cid)


def test_an_under_retract_holds_the_upper_strand_clear_of_the_end(monkeypatch) -> None:
    import knotplan.sim.primitives as prim
    from knotplan.sim.geometry import arclength

    # the figure-eight's first under-crossing went wrong: the T end lies under a strand,
    # 1-2 cm past the crossing
    pts = _recorded("figure-eight-seed120-T-end-under.json")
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

    import knotplan.sim.primitives as prim
    from knotplan.sim.motion import unwrap_yaws

    pts = _recorded("figure-eight-seed219-after-kink.json")
    plan = prim._plan_endpoint_over(pts, "T", 2, "r", "cw", stop=prim.LIFT_OTHER_APPROACH)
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

    import knotplan.sim.primitives as prim

    pts0 = _recorded("figure-eight-seed219-after-kink.json")

    def end_angle(seed: int) -> float:
        """Degrees between the laid end link and the carry's last leg."""
        client = p.connect(p.DIRECT)
        try:
            sim = create_world(client, pts0, rng=np.random.default_rng(seed))
            sim.settle(1.0)
            hand = prim._plan_endpoint_over(
                rope_points(sim.rope), "T", 2, "r", "cw", stop=prim.LIFT_OTHER_APPROACH
            )
            run_hand_plan(sim, hand)
            after = rope_points(sim.rope)
        finally:
            p.disconnect(client)
        leg, tail = _last_leg(hand), after[-1, :2] - after[-2, :2]
        cos = np.dot(leg, tail) / np.linalg.norm(leg) / np.linalg.norm(tail)
        return math.degrees(math.acos(float(np.clip(cos, -1, 1))))

    assert np.mean([end_angle(seed) for seed in range(4)]) < 60
    monkeypatch.setattr(
        prim,
        "_carry_tip_first",
        lambda grasp, waypoints, yaw0, end, lift, lay_z: prim._carry(
            list(waypoints), yaw0, lift, lay_z
        ),
    )
    assert np.mean([end_angle(seed) for seed in range(4)]) > 75  # across the leg


def _run_replanning(points, move: str, expected: str, replan_fn, seed: int = 0, **kw):
    """One move on ``points``, recognised by its passage code alone, replanned by
    ``replan_fn``: the closed loop's bookkeeping without the planner."""
    return execute_moves(
        points,
        PlannedRun(tuple([move]), tuple([expected])),
        lambda pts: passage_code(pts) or "straight",
        settings=RunSettings(seed=seed, images=False, **kw),
        log_path=None,
        replan_fn=replan_fn,
    )


def test_a_refused_move_is_replanned_around_not_retried() -> None:
    """A move that fails before the hand moves is refused (:class:`MoveRefused`): here the
    arm cannot reach the rope laid at the far edge of the table, then the replanned move names
    a segment the rope does not have. Neither is retried on the same rope; the replanner is
    asked each time for a plan that starts with none of the moves refused so far."""
    calls: list[tuple[str, frozenset[str]]] = []

    def replan_fn(code: str, refused: frozenset[str]):
        calls.append((code, refused))
        return (["C_T+(3,l,U)"], ["1U- 1L-"]) if len(calls) == 1 else ((), ())

    far = straight_rope() + np.array([0.43, 0.0, 0.0])  # x = 0.98 m, beyond the arm's reach
    res = _run_replanning(far, "C_T+(1,r,U,ccw)", "1L- 1U-", replan_fn, seed=1)
    assert not res.success
    assert [(s.move, s.attempt, s.recognized) for s in res.steps] == [
        ("C_T+(1,r,U,ccw)", 0, "straight"),
        ("C_T+(3,l,U)", 0, "straight"),
    ]
    assert res.steps[0].error.startswith("MoveRefused: C_T+(1,r,U,ccw) refused (IKError")
    assert "PrimitiveError: segment 3 does not exist" in res.steps[1].error
    assert calls == [
        ("straight", frozenset({"C_T+(1,r,U,ccw)"})),
        ("straight", frozenset({"C_T+(1,r,U,ccw)", "C_T+(3,l,U)"})),
    ]


def test_refusals_are_no_attempts_but_are_bounded() -> None:
    """A refused move costs no attempt on the rope (``max_retries=0`` still replans around
    it); :data:`MAX_REFUSALS` different refusals on the same rope end the run."""
    from knotplan.sim.execute import MAX_REFUSALS

    calls: list[frozenset[str]] = []

    def replan_fn(code: str, refused: frozenset[str]):
        calls.append(refused)
        return [f"C_T+({3 + len(calls)},l,U)"], ["never"]

    res = _run_replanning(straight_rope(), "C_T+(3,l,U)", "never", replan_fn, max_retries=0)
    assert not res.success
    assert [s.move for s in res.steps] == [f"C_T+({k},l,U)" for k in range(3, 4 + MAX_REFUSALS)]
    assert all(s.error.startswith("MoveRefused") for s in res.steps)
    assert len(calls) == MAX_REFUSALS and len(calls[-1]) == MAX_REFUSALS


def test_replanning_around_a_refused_move() -> None:
    """The replanner leaves out plans that start with a refused move: at two crossings of the
    figure-eight the other end makes the next crossing instead, at the same cost (figure-eight
    seed 232 at ccc3e53 lost its run to four IK failures of ``C_T+(2,l,U)`` there); a retract
    first is not the refused one."""
    from knotplan.core.canonical import from_code
    from knotplan.planning.costs import load_costs
    from knotplan.planning.targets import resolve_state
    from knotplan.sim.run import replan, retract_first

    goal, cost, code = resolve_state("figure-eight"), load_costs(), "po:1U2U1L2L:-+:2b"
    assert replan(code, goal, cost).moves == ("C_T+(2,l,U)", "C_I+(5,r,L)")
    assert replan(code, goal, cost, frozenset({"C_T+(2,l,U)"})).moves == (
        "C_I+(4,r,L)",
        "C_T+(3,l,U)",
    )
    first = retract_first(from_code(code)[0], goal, cost)
    other = retract_first(from_code(code)[0], goal, cost, avoid=frozenset({first.moves[0]}))
    assert other is not None and other.moves[0] != first.moves[0]
