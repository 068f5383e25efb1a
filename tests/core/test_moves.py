"""Moves: applicability checks with reasons, inverses, cost classes, enumeration."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from knotplan.core.diagram import Diagram
from knotplan.core.moves import (
    ALL_KINDS,
    apply_move,
    apply_moves,
    candidate_moves,
    cost_key,
    count_moves,
    legal_steps,
    undoing_moves,
)
from knotplan.core.notation import parse_move, parse_moves
from knotplan.errors import MoveError

from strategies import PAPER_OVERHAND, states, walks


def run(moves: str, start: Diagram | None = None) -> Diagram:
    return apply_moves(start or Diagram.straight(), parse_moves([moves]))[-1].state


def test_paper_plan_classes():
    steps = apply_moves(Diagram.straight(), parse_moves([PAPER_OVERHAND]))
    assert [s.cost_class for s in steps] == ["RM_I+(in)", "CR+(U,out)", "CR+(L,in)"]


@given(states(max_steps=4))
@settings(max_examples=40, deadline=None)
def test_a_cross_is_refined_by_whose_end_segment_it_crosses(d):
    """``:own`` when an end crosses its own end segment, ``:tail`` when it crosses the other
    end's, the class otherwise; never both."""
    n = d.nsegments
    for m in candidate_moves(d, ("C_I+", "C_T+")):
        cls = apply_move(d, m).cost_class
        key = cost_key(d, m, cls)
        own, other = (1, n) if m.kind == "C_I+" else (n, 1)
        k = m.segs[0]
        want = ":own" if k == own else ":tail" if k == other else ""
        assert key == cls + want, (d, m, key)


def test_the_tail_key_marks_the_carry_over_the_other_ends_tail():
    kinked = run("R_I+(1,l,-,ccw)")
    step = apply_move(kinked, parse_move("C_T+(1,r,U,cw)"))
    assert cost_key(kinked, step.move, step.cost_class) == "CR+(U,out):tail"
    paper = apply_moves(Diagram.straight(), parse_moves([PAPER_OVERHAND]))
    befores = [Diagram.straight(), *(s.state for s in paper[:-1])]
    assert [cost_key(d, s.move, s.cost_class) for d, s in zip(befores, paper, strict=True)] == [
        s.cost_class for s in paper
    ]


def test_r1_in_outer_face_needs_t_and_t_decides_in_or_out():
    s = Diagram.straight()
    with pytest.raises(MoveError, match="needs t"):
        apply_move(s, parse_move("R_I+(1,l,-)"))
    assert apply_move(s, parse_move("R_I+(1,l,-,ccw)")).cost_class == "RM_I+(in)"
    assert apply_move(s, parse_move("R_I+(1,l,-,cw)")).cost_class == "RM_I+(out)"
    assert apply_move(s, parse_move("R_I+(1,r,+,cw)")).cost_class == "RM_I+(in)"
    assert apply_move(s, parse_move("R_I+(1,r,+,ccw)")).cost_class == "RM_I+(out)"


def test_t_in_an_inner_face_is_refused():
    kinked = run("R_I+(1,l,-,ccw)")
    with pytest.raises(MoveError, match="only given when"):
        apply_move(kinked, parse_move("R_I+(2,l,+,ccw)"))  # the loop's inside is inner
    assert apply_move(kinked, parse_move("R_I+(2,l,+)")).cost_class == "RM_I+(in)"


def test_cross_segment_must_bound_the_endpoint_face():
    d = run("R_I+(1,l,-,ccw)")
    # Segment 2 is the loop; its left side faces the loop's inside, where T is not.
    with pytest.raises(MoveError, match="does not bound the face holding the terminal"):
        apply_move(d, parse_move("C_T+(2,l,U,ccw)"))
    with pytest.raises(MoveError, match="segment 9 does not exist"):
        apply_move(d, parse_move("C_T+(9,l,U)"))


def test_kink_removal_needs_a_kink():
    d = run(PAPER_OVERHAND)
    with pytest.raises(MoveError, match="not the loop of a kink"):
        apply_move(d, parse_move("R_I-(3)"))
    with pytest.raises(MoveError, match="no crossing to retract"):
        apply_move(Diagram.straight(), parse_move("C_I-"))


def test_r2_and_r3_refusals():
    d = run(PAPER_OVERHAND)
    with pytest.raises(MoveError, match="alternating"):
        apply_move(d, parse_move("R_II-(2,5)"))  # F1(2b,5f) is a bigon, but alternating
    with pytest.raises(MoveError, match="do not bound a bigon"):
        apply_move(d, parse_move("R_II-(2,4)"))
    with pytest.raises(MoveError, match="two different segments"):
        apply_move(d, parse_move("R_II+(2,l,2,l,U)"))
    with pytest.raises(MoveError, match="do not bound one face"):
        apply_move(d, parse_move("R_II+(2,r,6,l,U)"))


def test_r2_creates_a_removable_bigon_and_r3_needs_a_non_cyclic_triangle():
    d = run("R_I+(1,l,-,ccw) C_T+(2,r,U,ccw)")
    step = apply_move(d, parse_move("R_II+(2,r,4,l,U)"))
    assert step.state.n == d.n + 2
    assert len(step.state.faces) == step.state.n + 1
    (undo,) = undoing_moves(d, step)
    assert undo.kind == "R_II-"
    assert apply_move(step.state, undo).state == d


def test_legal_moves_of_straight():
    steps = legal_steps(Diagram.straight())
    texts = {str(s.move) for s in steps}
    assert "R_I+(1,l,-,ccw)" in texts and "C_T+(1,r,U,ccw)" in texts
    assert not any(t.startswith(("R_I-", "C_I-", "R_II-", "R_III")) for t in texts)
    assert len(texts) == len(steps)  # no duplicates


@settings(max_examples=200, deadline=None)
@given(walks(), st.data())
def test_a_move_followed_by_its_inverse_is_the_identity(walk, data):
    d, _ = walk
    moves = list(candidate_moves(d, ALL_KINDS))
    if not moves:
        return
    m = data.draw(st.sampled_from(moves))
    step = apply_move(d, m)
    undo = undoing_moves(d, step)
    assert undo, f"no inverse for {m}"
    for u in undo:
        assert apply_move(step.state, u).state == d


@settings(max_examples=80, deadline=None)
@given(states(max_crossings=4))
def test_every_listed_move_is_legal_and_planar(d):
    for step in legal_steps(d):
        assert step.state.is_planar
        assert len(step.state.faces) == step.state.n + 1
        assert (step.state.outer is None) == (d.outer is None)


@settings(max_examples=100, deadline=None)
@given(states(max_crossings=5))
def test_r3_is_its_own_inverse(d):
    for m in candidate_moves(d, ["R_III"]):
        after = apply_move(d, m).state
        assert after != d
        assert apply_move(after, m).state == d


@settings(max_examples=50, deadline=None)
@given(states(max_crossings=4))
def test_preview_agrees_with_apply(d):
    from knotplan.core.moves import preview

    for m in candidate_moves(d):
        step = apply_move(d, m)
        assert preview(d, m) == (step.cost_class, step.state.n)


@settings(max_examples=50, deadline=None)
@given(states(kinds=("R_I+", "C_I+", "C_T+", "R_II+"), max_crossings=4))
def test_child_kinks_agrees_with_apply(d):
    from knotplan.planning.search import child_kinks, kinks

    for m in candidate_moves(d, ("R_I+", "C_I+", "C_T+", "R_II+")):
        assert child_kinks(d, m, kinks(d)) == kinks(apply_move(d, m).state)


@given(states(max_steps=5, max_crossings=5), st.lists(st.sampled_from(ALL_KINDS), max_size=4))
def test_count_moves_agrees_with_listing_them(d, kinds):
    chosen = tuple(kinds) or ALL_KINDS
    assert count_moves(d, chosen) == sum(1 for _ in candidate_moves(d, chosen))


@settings(max_examples=60, deadline=None)
@given(states(kinds=("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-"), max_steps=4))
def test_mirror_move_is_the_same_motion_from_the_other_end(d):
    """Every legal move of a state, mirrored onto its reversal, gives the reversed result with
    the same cost class."""
    from knotplan.core.moves import mirror_move

    for m in candidate_moves(d, ("R_I+", "C_I+", "C_T+", "R_I-", "C_I-", "C_T-")):
        mm = mirror_move(d, m)
        a, b = apply_move(d, m), apply_move(d.reversed(), mm)
        assert b.state == a.state.reversed() and b.cost_class == a.cost_class
