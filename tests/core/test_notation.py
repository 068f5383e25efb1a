"""Notation parsers and the state code: round trips and one-line errors."""

from __future__ import annotations

import pytest
from hypothesis import given, settings

from knotplan.core.canonical import canonical_code, from_code
from knotplan.core.notation import (
    format_code,
    from_pdata,
    parse_code,
    parse_face_list,
    parse_move,
    parse_moves,
    pdata_text,
)
from knotplan.errors import DiagramError, NotationError

from strategies import states

OVERHAND_PDATA = "1 2 3 4 5 6; 1 2 3 1 2 3; - - - - - -; U L U L U L; 1 2 1 2 1 2"
OVERHAND_FACES = "F1(2b,5f) F2(2f,6f,4f) F3(3f,6b) F4(1,4b,7,3b,5b)"


@pytest.mark.parametrize(
    "text",
    [
        "R_I+(1,l,-,ccw)",
        "C_T+(3,l,L)",
        "C_I+(2,r,U,cw)",
        "R_I-(2)",
        "C_I-",
        "C_T-",
        "R_II+(2,l,4,r,U)",
        "R_II+(1,l,3,l,L,ccw)",
        "R_II-(3,6)",
        "R_III(2,5,8)",
    ],
)
def test_move_text_round_trip(text):
    assert str(parse_move(text)) == text


@pytest.mark.parametrize(
    "text, why",
    [
        ("R_I+(1,x,-)", "d must be"),
        ("R_I+(0,l,-)", "positive"),
        ("C_T+(1,r,Q)", "v must be"),
        ("R_I+(1,l)", "expected"),
        ("C_I-(3)", "takes no"),
        ("Foo(1)", "not a move"),
        ("R_I+(1,l,-,up)", "t must be"),
        ("R_III(1,2)", "expected"),
    ],
)
def test_malformed_moves(text, why):
    with pytest.raises(NotationError, match=why):
        parse_move(text)


def test_parse_moves_splits_sequences():
    moves = parse_moves(["R_I+(1,l,-,ccw) -> C_T+(2,r,U,ccw)", "C_T+(3,l,L)"])
    assert [str(m) for m in moves] == ["R_I+(1,l,-,ccw)", "C_T+(2,r,U,ccw)", "C_T+(3,l,L)"]


def test_overhand_from_paper_notation():
    d = from_pdata(OVERHAND_PDATA, OVERHAND_FACES)
    assert d.face_list_text() == OVERHAND_FACES
    assert pdata_text(d) == OVERHAND_PDATA
    assert format_code(d) == "po:1U2L3U1L2U3L:---:1"


@pytest.mark.parametrize(
    "pdata, why",
    [
        ("1 2 3; 1 2 1; - - -; U L U; 1 2 1", "must be even"),
        ("1 2 3 4; 1 2 1 1; - - - -; U L U L; 1 2 1 2", "passed 3 time"),
        ("1 2; 1 2; - -; U L; 1 2", "passed 1 time"),
        ("1 2; 1 1; - x; U L; 1 2", "sign must be"),
        ("1 2; 1 1; - -; U Q; 1 2", "must be U or L"),
        ("1 2; 1 1; + -; U L; 3 2", "has sign"),
        ("1 2; 1 1; - -; U U; 1 1", "U in both"),
        ("1 2; 1 1; - -; U L; 1 4", "contradicts"),
        ("1 2; 1 1; - -; U L", "5 rows"),
    ],
)
def test_malformed_pdata(pdata, why):
    with pytest.raises(NotationError, match=why):
        from_pdata(pdata, "F1(2f) F2(1,2b,3)")


def test_face_list_must_match_pdata():
    with pytest.raises(DiagramError, match="is not a face"):
        from_pdata(OVERHAND_PDATA, "F1(2b,5f) F2(2f,6f,4f) F3(3f,6b) F4(1,4b,7,3b,5f)")
    with pytest.raises(DiagramError, match="has 3 faces"):
        from_pdata(OVERHAND_PDATA, "F1(2b,5f) F2(2f,6f,4f) F3(1,4b,7,3b,5b)")
    with pytest.raises(NotationError, match="not like"):
        parse_face_list("F1(2x)")
    with pytest.raises(NotationError, match="out of order"):
        parse_face_list("F2(1)")


def test_nonplanar_pdata_is_refused():
    # 1 2 1 2 with these signs/levels gives eps +1 at both crossings: not drawable.
    with pytest.raises(DiagramError, match="not planar"):
        from_pdata("1 2 3 4; 1 2 1 2; + + + +; U U L L; 3 3 4 4", "F1(1) F2(2f) F3(3f)")


def test_pdata_alone_is_ambiguous_in_the_plane():
    with pytest.raises(NotationError, match="A vs C"):
        from_pdata(OVERHAND_PDATA)
    assert from_pdata(OVERHAND_PDATA, surface="sphere").outer is None


@settings(max_examples=200, deadline=None)
@given(states())
def test_code_round_trip(d):
    back, ends = parse_code(format_code(d))
    assert back == d and ends == "oriented"


@settings(max_examples=200, deadline=None)
@given(states())
def test_pdata_and_face_list_round_trip(d):
    surface = d.surface
    faces = d.face_list_text() if surface == "plane" else None
    assert from_pdata(pdata_text(d), faces, surface) == d


@settings(max_examples=150, deadline=None)
@given(states())
def test_unoriented_code_equals_that_of_reversal(d):
    assert canonical_code(d, ends="unoriented") == canonical_code(d.reversed(), ends="unoriented")
    rep, ends = from_code(canonical_code(d, ends="unoriented"))
    assert ends == "unoriented" and rep in (d, d.reversed())


@settings(max_examples=100, deadline=None)
@given(states())
def test_sphere_code_forgets_outer_face(d):
    code = canonical_code(d, surface="sphere")
    assert code.startswith("so:") and code.count(":") == 2


@pytest.mark.parametrize(
    "code, why",
    [
        ("xx:1U1L:-:1", "not a state code"),
        ("po:1U1L:--:1", "2 signs for 1"),
        ("po:2U2L:-:1", "numbered 1..1"),
        ("po:1U1L:-", "ends with its outer"),
        ("po:1U1L:-:9", "does not exist"),
    ],
)
def test_malformed_codes(code, why):
    with pytest.raises(NotationError, match=why):
        parse_code(code)


@settings(max_examples=150, deadline=None)
@given(states())
def test_unoriented_representative_is_the_smaller_tracing(d):
    """The representative is the tracing with the smaller key, and up to 9 crossings the key
    orders the codes' passages and signs as their text does."""
    from knotplan.core.canonical import canonical, tracing_key
    from knotplan.core.notation import format_code

    r = d.reversed()
    rep = canonical(d, d.surface, "unoriented")
    assert tracing_key(rep) == min(tracing_key(d), tracing_key(r))
    head = [format_code(x).rsplit(":", 1)[0] if x.outer is not None else format_code(x)
            for x in (d, r)]  # fmt: skip
    if head[0] != head[1]:
        assert (head[0] < head[1]) == (tracing_key(d) < tracing_key(r))
