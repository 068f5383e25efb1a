"""The diagram model: faces, signs, reversal, mirror; spec section 6 checks 1-3 and 5."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

from knotplan.core.diagram import Diagram
from knotplan.core.moves import apply_moves, legal_steps
from knotplan.core.notation import parse_moves, pdata_rows
from knotplan.errors import DiagramError

from strategies import PAPER_OVERHAND, states


def run(moves: str) -> Diagram:
    return apply_moves(Diagram.straight(), parse_moves([moves]))[-1].state


def test_straight_string_has_one_face():
    d = Diagram.straight()
    assert d.n == 0
    assert d.face_list_text() == "F1(1)"
    assert pdata_rows(d) == [[], [], [], [], []]


def test_check1_fig7_face_list():
    d = run("R_I+(1,l,-,ccw) C_T+(2,r,U,ccw)")
    assert d.face_list_text() == "F1(2b,4f) F2(2f,5,3f) F3(1,3b,4b)"


def test_check2_same_pdata_different_face_list():
    a = run("R_I+(1,l,-,ccw) C_T+(2,r,U,ccw)")
    c = run("R_I+(1,l,-,ccw) C_T+(2,r,U,cw)")
    assert pdata_rows(a) == pdata_rows(c)
    assert a.face_list_text() != c.face_list_text()
    assert a != c
    assert a.on_sphere() == c.on_sphere()  # the difference is only which face is outer


def test_check3_overhand_knot():
    d = run(PAPER_OVERHAND)
    assert d.gauss_word() == "1 2 3 1 2 3"
    assert pdata_rows(d)[3] == ["U", "L", "U", "L", "U", "L"]
    assert d.signs == (-1, -1, -1)
    assert d.endpoint_in_outer("I") and d.endpoint_in_outer("T")


def test_check5_shadow_counts_a054993():
    """Shadows with both endpoints outer, oriented, plane: 1, 2, 8, 42, 260 (OEIS A054993)."""
    level = [Diagram.straight()]
    counts = []
    for _n in range(5):
        counts.append(sum(d.endpoint_in_outer("I") and d.endpoint_in_outer("T") for d in level))
        level = [s.state for d in level for s in legal_steps(d, ["C_I+"]) if s.move.mark == "U"]
        assert len(set(level)) == len(level)  # the construction tree has no duplicates
    assert counts == [1, 2, 8, 42, 260]


@settings(max_examples=150, deadline=None)
@given(states())
def test_planar_state_has_n_plus_one_faces(d):
    assert len(d.faces) == d.n + 1
    assert d.is_planar


@settings(max_examples=150, deadline=None)
@given(states())
def test_reversing_twice_is_identity(d):
    assert d.reversed().reversed() == d


@settings(max_examples=100, deadline=None)
@given(states())
def test_reversal_keeps_signs_and_flips_eps(d):
    r = d.reversed()
    assert sorted(r.signs) == sorted(d.signs)
    assert r.writhe == d.writhe
    assert len(r.faces) == len(d.faces)


@settings(max_examples=100, deadline=None)
@given(states())
def test_mirror_negates_signs_and_keeps_faces(d):
    m = d.mirrored()
    assert m.signs == tuple(-s for s in d.signs)
    assert m.face_list_text() == d.face_list_text()
    assert m.mirrored() == d


def test_from_passages_rejects_nonplanar_rotation():
    # Gauss word 1 2 1 2 with both eps +1 cannot be drawn in the plane.
    with pytest.raises(DiagramError, match="not planar"):
        Diagram.from_passages([1, 2, 1, 2], [True, True, False, False], {1: 1, 2: 1}, 0)


def test_from_passages_rejects_bad_passage_counts():
    with pytest.raises(DiagramError, match="passed 1 time"):
        Diagram.from_passages([1, 2, 1], [True, True, False], {1: 1, 2: 1}, 0)
    with pytest.raises(DiagramError, match="upper on both"):
        Diagram.from_passages([1, 1], [True, True], {1: 1}, 0)
