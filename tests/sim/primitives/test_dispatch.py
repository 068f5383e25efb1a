"""Which primitive realises a move, which moves the arm cannot be expected to do, and
perform_move's two-motion under-crossing."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from sim_ropes import recorded

from knotplan.sim.geometry import passage_code
from knotplan.sim.primitives import PrimitiveError
from knotplan.sim.rope import rope_points
from knotplan.sim.world import connect, create_world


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
                sub = stand_in(parse_notation(m), d.nsegments)
                ends = (1, d.nsegments) if st.move.kind == "R_I+" else (2, d.nsegments - 1)
                if k not in ends:
                    assert str(sub) == m  # an inner kink has no stand-in
                    continue
                checked += str(sub) != m  # (the end on top is its own primitive)
                other = apply_move(d, parse_notation(str(sub))).state
                assert canonical_code(other) == canonical_code(st.state), (d, m, str(sub))
            for st in legal_steps(d, kinds=("R_I+", "C_I+", "C_T+")):
                if (c := canonical_code(st.state)) not in seen:
                    seen.add(c)
                    nxt.append(st.state)
        level = nxt
    assert checked > 500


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

    overhand = ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]
    assert plan_problems(overhand, [1, 3, 5]) == []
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


def test_a_measured_price_replaces_the_weak_filter_but_not_the_history_rule() -> None:
    from knotplan.sim.primitives import plan_problems

    twist = ["R_I+(1,l,+,ccw)", "R_I+(2,r,+,cw)"]
    assert [i for i, _ in plan_problems(twist, [1, 3])] == [1]
    assert plan_problems(twist, [1, 3], priced={1}) == []
    kinked = ["R_I+(1,r,+,cw)", "C_I+(2,l,U,cw)", "C_T+(2,l,U)"]
    assert [i for i, _ in plan_problems(kinked, [1, 3, 5], priced={0, 1, 2})] == [1]
    assert "not a move" in plan_problems(["R_II+(1,l,2,r,U)"], [1], priced={0})[0][1]


def test_the_models_inner_key_is_the_arms_inner_kink() -> None:
    """``cost_key`` refines a kink move to ``:inner`` exactly where the arm twists or
    untwists an inner segment (or has no motion: the inner round kink), and a Cross to
    ``:own`` exactly where the arm lays an end across its own segment, on every legal kink and
    Cross of every state the paper's moves reach within two crossings."""
    from knotplan.core.diagram import Diagram
    from knotplan.core.moves import apply_move, candidate_moves, cost_key, legal_steps
    from knotplan.sim.primitives import self_crossing_end, stand_in, unsupported_reason
    from knotplan.sim.primitives.common import as_move

    kinds = ("R_I+", "C_I+", "C_T+", "R_I-")
    level, seen = [Diagram.straight()], set()
    for _ in range(2):
        level = [st.state for d in level for st in legal_steps(d, kinds[:3])]
        seen.update(level)
    checked = 0
    for d in seen:
        for m in candidate_moves(d, ("R_I+", "R_I-")):
            key = cost_key(d, m, apply_move(d, m).cost_class)
            spec = stand_in(as_move(str(m)), d.nsegments)
            inner = spec.kind in ("R_I+", "R_I-") and 1 < spec.segs[0] < d.nsegments
            if spec.kind == "R_I+" and unsupported_reason(str(m), d.nsegments):
                assert key == "RM_I+(out):inner"
            assert key.endswith(":inner") == inner, (d, m, key)
            checked += 1
        for m in candidate_moves(d, ("C_I+", "C_T+")):
            key = cost_key(d, m, apply_move(d, m).cost_class)
            assert key.endswith(":own") == bool(self_crossing_end(str(m), d.nsegments)), (d, m)
            checked += 1
    assert checked > 500


@pytest.mark.slow  # a real-physics run of 10-15 s: the slow step
def test_the_lift_follows_an_approach_only_if_that_kept_the_crossings(monkeypatch) -> None:
    import knotplan.sim.primitives.dispatch as prim

    seen: list[str] = []
    real = prim.plan_lift_other

    def spy(points, *args, **kwargs):
        seen.append(passage_code(points))
        return real(points, *args, **kwargs)

    approach = prim.plan_endpoint_over

    def over(points, end, k, d, t, stop=None):
        return approach(points, end, k, d, t)  # the end laid across segment k, not short of it

    monkeypatch.setattr(prim, "plan_lift_other", spy)
    cases = [
        # the T end 50 cm away is carried round the string next to segment 2, then lifted across
        ("figure-eight-seed0-after-step1.json", "C_T+(2,r,L,cw)", True),
        # an approach that crossed segment 2 (as one that pulls a tail out of its crossing or
        # lays it across other rope does): no lift
        ("figure-eight-seed0-after-step1.json", "C_T+(2,r,L,cw)", False),
    ]
    for name, move, kept in cases:
        seen.clear()
        monkeypatch.setattr(prim, "plan_endpoint_over", approach if kept else over)
        cid = connect()
        try:
            sim = create_world(cid, recorded(name), rng=np.random.default_rng(200))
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


def _perform_on(recording: str, move: str, seed: int):
    """``move`` on the simulated arm from a recorded rope (settled 1 s, friction and pose from
    ``seed``): the hand plans it ran and the link centres after it."""
    import knotplan.sim.primitives.dispatch as prim

    cid = connect()
    try:
        sim = create_world(cid, recorded(recording), rng=np.random.default_rng(seed))
        sim.settle(1.0)
        plans = prim.perform_move(sim, move)
        return plans, rope_points(sim.rope)
    finally:
        p.disconnect(cid)


@pytest.mark.slow  # a real-physics run of about 30 s: the slow step
def test_an_over_crossing_round_the_string_lays_the_end_short_of_the_segment_first() -> None:
    """``C_T+(2,r,U,ccw)``, the overhand's second move, on the rope of tuning seed 19 after
    its kink: the T end is carried round by its end link to beside segment 2, then grasped
    again by it and carried across; the crossing is made and no other."""
    plans, points = _perform_on("overhand-seed19-after-step1.json", "C_T+(2,r,U,ccw)", 209)
    n, after = len(points), passage_code(points)
    assert [h.grasp_index for h in plans] == [n - 1, n - 1]
    assert [h.strategy for h in plans] == [
        "carry end T next to segment 2",
        "carry end T over segment 2",
    ]
    assert after == "1U- 2L- 1L- 2U-"


@pytest.mark.slow  # two real-physics moves of about 20 s each: the slow step
@pytest.mark.parametrize(
    ("recording", "seed"),
    [
        ("overhand-seed727-after-step1.json", 201),  # the end rose with the hand
        ("overhand-seed742-after-step1.json", 216),  # the end link folded over the loop
    ],
)
def test_an_end_carried_across_the_kinks_loop_is_left_lying_across_it(
    recording: str, seed: int
) -> None:
    """``C_T+(2,r,U,ccw)`` on two logged ropes (the chain with its tips) where it failed
    while the end was held by its second link and the fingers opened fully 12 mm above the
    table: the end then rose with the hand, caught round a finger, or its end link folded
    over the loop's far side. Held by its end link and let go as now, it lies across the
    loop and nothing is lifted."""
    _, after = _perform_on(recording, "C_T+(2,r,U,ccw)", seed)
    assert after[:, 2].max() < 0.03
    assert passage_code(after) == "1U- 2L- 1L- 2U-"


@pytest.mark.slow  # two real-physics lifts of about 20 s each: the slow step
@pytest.mark.parametrize(
    "recording",
    ["overhand-seed733-after-step2-relaid.json", "overhand-seed744-after-step2-relaid.json"],
)
def test_a_strand_lifted_clear_of_the_tip_passes_over_it(recording: str) -> None:
    """``C_T+(3,l,L)`` on two ropes left by the over-crossing on tuning seeds, with the T tip
    3 cm from segment 3. Grasped where the lift is cheapest, next to the tip, the hand
    caught the tip and carried it along (the rope left as it was, or the end pulled back out
    of the loop, on each of seeds 1..4); grasped 4 cm from it (``LIFT_GRIP_CLEAR``), the strand
    passes over the end."""
    _, after = _perform_on(recording, "C_T+(3,l,L)", 1)
    assert passage_code(after) == "1U- 2L- 3U- 1L- 2U- 3L-"
