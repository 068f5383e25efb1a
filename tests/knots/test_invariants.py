"""Tests for knotplan.knots.invariants: conventions, fast vs reference, KnotInfo, naming."""

from __future__ import annotations

import json
import random

import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from knotplan.knots import invariants as inv
from knotplan.knots.invariants import (
    KnotNameError,
    alexander_polynomial,
    braid_to_diagram,
    canonical_key,
    determinant,
    is_planar,
    jones_polynomial,
    jones_polynomial_reference,
    kauffman_bracket,
    kauffman_bracket_reference,
    knot_type,
    knotinfo_diagram,
    mirror_diagram,
    parse_knot_name,
    pd_to_diagram,
    random_planar_diagram,
    reduce_kinks,
)
from knotplan.knots.knottable import (
    Laurent,
    knot_table,
    knotinfo_record,
    parse_terms,
    prime_names,
    symmetrize_alexander,
)

LEFT_TREFOIL = ([0, 1, 2, 0, 1, 2], [True, False, True, False, True, False], [-1, -1, -1])


def jones_str(diagram: tuple) -> str:
    return str(jones_polynomial(*diagram))


def add_kink(diagram: tuple, pos: int, first_over: bool, sign: int) -> tuple:
    """Insert a Reidemeister-I kink (new crossing passed twice in a row) before passage pos."""
    word, over, signs = diagram
    new = len(signs)
    w = [*word[:pos], new, new, *word[pos:]]
    o = [*over[:pos], first_over, not first_over, *over[pos:]]
    return inv._relabel(w, o, [*signs, sign])


def concat(d1: tuple, d2: tuple) -> tuple:
    """Connected sum: concatenate the two open strings (closure = d1 # d2)."""
    n1 = len(d1[2])
    return inv._relabel([*d1[0], *(c + n1 for c in d2[0])], [*d1[1], *d2[1]], [*d1[2], *d2[2]])


def switch(diagram: tuple, c: int) -> tuple:
    """Crossing change at crossing c: over/under swapped, sign negated."""
    word, over, sign = diagram
    return (
        word,
        tuple(b != (x == c) for x, b in zip(word, over, strict=True)),
        tuple(-x if i == c else x for i, x in enumerate(sign)),
    )


def rotate(diagram: tuple, k: int) -> tuple:
    """Same closed diagram, cut at another point."""
    word, over, sign = diagram
    return inv._relabel([*word[k:], *word[:k]], [*over[k:], *over[:k]], sign)


def close_to_knot(braid: list[int]) -> list[int]:
    """Append generators until the braid's permutation is one cycle (closure is a knot)."""
    braid = list(braid)
    strands = max((abs(g) for g in braid), default=1) + 1
    while True:
        perm = list(range(strands))  # perm[p]: where the strand starting at position p ends
        for g in braid:
            i = abs(g) - 1
            perm = [i + 1 if x == i else i if x == i + 1 else x for x in perm]
        cycle, x = {0}, perm[0]
        while x != 0:
            cycle.add(x)
            x = perm[x]
        if len(cycle) == strands:
            return braid
        i = next(i for i in range(strands - 1) if (i in cycle) != (i + 1 in cycle))
        braid.append(i + 1 if len(braid) % 2 else -(i + 1))


braids = (
    st.integers(2, 4)
    .flatmap(
        lambda k: st.lists(
            st.integers(1, k - 1).flatmap(lambda i: st.sampled_from((i, -i))),
            min_size=k - 1,
            max_size=7,
        )
    )
    .map(close_to_knot)
)


def braid_knot(word: list[int]) -> tuple:
    return braid_to_diagram(word)


# --- conventions ------------------------------------------------------------------------------


def test_brief_left_trefoil_is_m3_1() -> None:
    assert jones_str(LEFT_TREFOIL) == "-t^(-4)+t^(-3)+t^(-1)"
    kt = knot_type(*LEFT_TREFOIL)
    assert kt is not None and kt.name == "m3_1" and not kt.is_amphichiral
    assert kt.mirror_name == "3_1"


def test_positive_trefoil_is_knotinfo_3_1() -> None:
    positive = braid_to_diagram([1, 1, 1])
    assert set(positive[2]) == {1}
    assert jones_str(positive) == "t+t^3-t^4"
    assert parse_terms(knotinfo_record("3_1").jones) == jones_polynomial(*positive).terms
    assert set(knotinfo_diagram("3_1")[2]) == {1}  # KnotInfo's PD for 3_1 is all-positive
    assert knot_type(*positive).name == "3_1"


def _quarter(lau: Laurent) -> dict[int, int]:
    return {e * 4 // lau.scale: c for e, c in lau.terms}


def _jones_legs(legs: tuple, fixed: tuple, m: int, w: int) -> dict[int, int]:
    return _quarter(inv._jones_from_bracket(inv._bracket_fast_legs(legs, fixed, m), w))


@settings(max_examples=60, deadline=None)
@given(braids, st.data())
def test_skein_relation(braid: list[int], data: st.DataObject) -> None:
    """t^-1 V(L+) - t V(L-) = (t^1/2 - t^-1/2) V(L0): pins the Jones normalisation absolutely."""
    d = braid_knot(braid)
    c = data.draw(st.integers(0, len(d[2]) - 1))
    plus = d if d[2][c] > 0 else switch(d, c)
    minus = switch(plus, c)
    word = d[0]
    legs = inv._legs(*plus)
    l0, l1, l2, l3 = legs[c]  # positive crossing: (u_in, o_out, u_out, o_in)
    rest = legs[:c] + legs[c + 1 :]
    m = 2 * len(word)
    v0 = _jones_legs(rest, ((l0, l1), (l2, l3)), m, sum(plus[2]) - 1)
    assert v0 == _quarter(
        inv._jones_from_bracket(
            inv._bracket_reference_legs(rest, ((l0, l1), (l2, l3)), m), sum(plus[2]) - 1
        )
    )
    lhs: dict[int, int] = {}
    for poly, shift, k in (
        (_quarter(jones_polynomial(*plus)), -4, 1),
        (_quarter(jones_polynomial(*minus)), 4, -1),
        (v0, 2, -1),
        (v0, -2, 1),
    ):
        for e, coef in poly.items():
            lhs[e + shift] = lhs.get(e + shift, 0) + k * coef
    assert not any(lhs.values())


# --- fast vs reference, planarity, Reidemeister invariance ------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 7))
def test_fast_matches_reference_on_random_planar(seed: int, n: int) -> None:
    diagram = random_planar_diagram(random.Random(seed), n)
    assert kauffman_bracket(*diagram) == kauffman_bracket_reference(*diagram)
    assert jones_polynomial(*diagram) == jones_polynomial_reference(*diagram)


@settings(max_examples=60, deadline=None)
@given(braids)
def test_fast_matches_reference_on_braid_closures(braid: list[int]) -> None:
    diagram = braid_knot(braid)
    assert is_planar(*diagram)
    assert kauffman_bracket(*diagram) == kauffman_bracket_reference(*diagram)
    assert jones_polynomial(*diagram) == jones_polynomial_reference(*diagram)


def test_nonplanar_gauss_code_detected() -> None:
    assert not is_planar([0, 1, 0, 1], [True, False, False, True], [1, 1])
    assert is_planar(*LEFT_TREFOIL)
    # same Gauss code, but over/under relabelled so the rotation system is non-planar
    assert not is_planar([0, 1, 2, 0, 1, 2], [True, False, True, False, True, False], [-1, 1, -1])


@settings(max_examples=40, deadline=None)
@given(braids, st.data())
def test_reidemeister_moves_on_braids(braid: list[int], data: st.DataObject) -> None:
    """R2 (σσ^-1), R3 (braid relation), conjugation and stabilisation keep every invariant."""
    d = braid_knot(braid)
    strands = max(abs(g) for g in braid) + 1
    ref = (jones_polynomial(*d), alexander_polynomial(*d), knot_type(*d, max_crossings=9))
    pos = data.draw(st.integers(0, len(braid)))
    i = data.draw(st.integers(1, strands - 1))
    s = data.draw(st.sampled_from((1, -1)))
    variants = [
        [*braid[:pos], s * i, -s * i, *braid[pos:]],
        [*braid[pos:], *braid[:pos]],
        [*braid, s * strands],
    ]
    if strands >= 3:
        variants.append([*braid[:pos], 1, 2, 1, -2, -1, -2, *braid[pos:]])
    for word in variants:
        v = braid_to_diagram(word)
        assert (
            jones_polynomial(*v),
            alexander_polynomial(*v),
            knot_type(*v, max_crossings=9),
        ) == ref
    assert jones_polynomial_reference(*braid_to_diagram(variants[0])) == ref[0]


@settings(max_examples=40, deadline=None)
@given(
    braids,
    st.lists(st.tuples(st.integers(0, 100), st.booleans(), st.sampled_from((1, -1))), max_size=3),
)
def test_kinks_change_only_writhe(braid: list[int], kinks: list) -> None:
    d = braid_knot(braid)
    k = d
    for pos, first_over, s in kinks:
        k = add_kink(k, pos % (len(k[0]) + 1), first_over, s)
    assert is_planar(*k)
    assert jones_polynomial_reference(*k) == jones_polynomial(*d)
    assert alexander_polynomial(*k) == alexander_polynomial(*d)
    # each kink multiplies the bracket by -A^(3 sign)
    factor = {3 * sum(s for _, _, s in kinks): (-1) ** len(kinks)}
    expect = Laurent.from_dict(inv._poly_mul(dict(kauffman_bracket(*d).terms), factor), "A")
    assert kauffman_bracket_reference(*k) == expect


def test_unknot_diagrams() -> None:
    kinked = ((0, 0, 1, 2, 2, 1), (True, False, False, True, False, True), (1, -1, 1))
    assert reduce_kinks(*kinked) == ((), (), ())
    for d in (
        kinked,
        ((), (), ()),
        braid_to_diagram([1, -2, 3]),
        braid_to_diagram([1, 1, -1, 2, -2, 2]),
    ):
        assert str(jones_polynomial(*d)) == "1"
        assert str(alexander_polynomial(*d)) == "1"
        kt = knot_type(*d)
        assert kt is not None and kt.name == "0_1" and kt.is_amphichiral


def test_canonical_key_rotation_reversal_mirror() -> None:
    d = knotinfo_diagram("7_6")
    key = canonical_key(*d)
    for k in range(len(d[0])):
        assert canonical_key(*rotate(d, k)) == key
    rev = inv._relabel(d[0][::-1], d[1][::-1], d[2])
    assert canonical_key(*rev) == key
    assert canonical_key(*mirror_diagram(*d)) != key


# --- KnotInfo round trips ---------------------------------------------------------------------


@pytest.mark.parametrize("name", prime_names(7))
def test_identify_every_knot_up_to_7_and_mirror(name: str) -> None:
    record = knotinfo_record(name)
    pd = pd_to_diagram(record.pd)
    braid = json.loads(record.braid)
    braid = braid_to_diagram(braid[0] if isinstance(braid[0], list) else braid)
    mirror_name = name if record.amphichiral else "m" + name
    for d in (pd, braid, rotate(pd, 3), add_kink(pd, 2, False, -1)):
        assert knot_type(*d).name == name
        assert knot_type(*mirror_diagram(*d)).name == mirror_name
        assert knot_type(*d).is_amphichiral == record.amphichiral
    assert is_planar(*pd)
    assert knot_type(*pd) == parse_knot_name(name)
    assert knot_type(*mirror_diagram(*pd)) == parse_knot_name("m" + name)


def test_polynomials_match_knotinfo_up_to_10() -> None:
    for name in prime_names(10):
        record = knotinfo_record(name)
        d = pd_to_diagram(record.pd)
        assert jones_polynomial(*d).terms == parse_terms(record.jones), name
        assert alexander_polynomial(*d).terms == symmetrize_alexander(
            parse_terms(record.alexander)
        ), name


def test_named_polynomials() -> None:
    fig8 = knotinfo_diagram("4_1")
    assert jones_str(fig8) == "t^(-2)-t^(-1)+1-t+t^2"
    assert alexander_polynomial(*fig8).terms == ((-1, 1), (0, -3), (1, 1))
    assert jones_str(knotinfo_diagram("5_1")) == "t^2+t^4-t^5+t^6-t^7"
    assert jones_str(knotinfo_diagram("m5_2")) == "-t^(-6)+t^(-5)-t^(-4)+2*t^(-3)-t^(-2)+t^(-1)"
    assert str(alexander_polynomial(*knotinfo_diagram("6_1"))) == "2*t^(-1)-5+2*t"
    assert [
        determinant(*knotinfo_diagram(k)) for k in ("3_1", "4_1", "5_1", "5_2", "6_1", "6_2", "6_3")
    ] == [3, 5, 5, 7, 9, 11, 13]
    d = knotinfo_diagram("7_4")
    assert determinant(*d) == abs(jones_polynomial(*d)(-1)) == 15


def test_granny_and_square() -> None:
    right, left = knotinfo_diagram("3_1"), knotinfo_diagram("m3_1")
    granny, square = concat(right, right), concat(right, left)
    assert is_planar(*granny) and is_planar(*square)
    g, s = knot_type(*granny), knot_type(*square)
    assert (g.name, g.is_amphichiral, g.mirror_name) == ("3_1#3_1", False, "m3_1#m3_1")
    assert (s.name, s.is_amphichiral) == ("3_1#m3_1", True)
    assert knot_type(*concat(left, right)).name == "3_1#m3_1"
    assert knot_type(*mirror_diagram(*granny)).name == "m3_1#m3_1"
    assert knot_type(*concat(left, knotinfo_diagram("4_1"))).name == "m3_1#4_1"
    assert jones_polynomial(*granny) != jones_polynomial(*square)
    assert alexander_polynomial(*granny) == alexander_polynomial(*square)


@settings(max_examples=15, deadline=None)
@given(braids, braids)
def test_jones_and_alexander_multiplicative(b1: list[int], b2: list[int]) -> None:
    d1, d2 = braid_knot(b1), braid_knot(b2)
    s = concat(d1, d2)
    assert jones_polynomial(*s) == jones_polynomial(*d1) * jones_polynomial(*d2)
    assert alexander_polynomial(*s) == alexander_polynomial(*d1) * alexander_polynomial(*d2)


def test_table_is_separated_by_jones_up_to_7() -> None:
    table = knot_table(7)
    assert all(len(v) == 1 for v in table.by_jones.values())
    names = {e[0].name for e in table.entries}
    assert {
        "0_1",
        "3_1",
        "m3_1",
        "4_1",
        "7_7",
        "m7_7",
        "3_1#3_1",
        "3_1#m3_1",
        "m3_1#m3_1",
        "3_1#4_1",
        "m3_1#4_1",
    } <= names
    assert "m4_1" not in names and "m6_3" not in names and len(names) == 32


def test_beyond_table_is_none() -> None:
    d = knotinfo_diagram("8_19")
    assert knot_type(*d) is None
    assert knot_type(*d, max_crossings=8).name == "8_19"
    assert knot_type(*concat(knotinfo_diagram("4_1"), knotinfo_diagram("4_1"))) is None


# --- names and parsing ------------------------------------------------------------------------


def test_parse_knot_name() -> None:
    assert parse_knot_name("3_1").name == "3_1"
    assert parse_knot_name("m3_1").mirror_name == "3_1"
    fig8 = parse_knot_name("m4_1")
    assert fig8.name == "4_1" and fig8.is_amphichiral and fig8.crossing_number == 4
    assert parse_knot_name("3_1#3_1").factors == ("3_1", "3_1")
    assert parse_knot_name(" m3_1 # 3_1 ").name == "3_1#m3_1"
    assert parse_knot_name("4_1#m3_1").name == "m3_1#4_1"
    assert parse_knot_name("3_1#0_1").name == "3_1"
    assert parse_knot_name("0_1").factors == ()
    assert parse_knot_name("11n_34").crossing_number == 11


@pytest.mark.parametrize("bad", ["", "3-1", "x", "mm3_1", "3_9", "3_1#", "3_1##4_1", "m"])
def test_bad_names_raise(bad: str) -> None:
    with pytest.raises(KnotNameError) as err:
        parse_knot_name(bad)
    assert "\n" not in str(err.value) and repr(bad) in str(err.value)


def test_laurent_parse_and_print_agree_with_sympy() -> None:
    t = sympy.Symbol("t")
    for name in prime_names(8):
        text = knotinfo_record(name).jones
        lau = Laurent.parse(text)
        assert (
            sympy.expand(lau.to_sympy() - sympy.sympify(text.replace("^", "**"), locals={"t": t}))
            == 0
        )
        assert Laurent.parse(str(lau)) == lau


def test_invalid_diagram_rejected() -> None:
    with pytest.raises(ValueError):
        jones_polynomial([0, 0], [True, True], [1])
    with pytest.raises(ValueError):
        jones_polynomial([0, 1], [True, False], [1])


def brute_key(diagram: tuple) -> tuple:
    """Reference canonical key: minimum over every over-passage start and both directions."""
    word, over, sign = diagram
    m = len(word)
    cands = []
    for w, o in ((word, over), (word[::-1], over[::-1])):
        for k in range(m):
            if o[k]:
                rw, ro, rs = inv._relabel([*w[k:], *w[:k]], [*o[k:], *o[:k]], sign)
                cands.append((*(2 * c + b for c, b in zip(rw, ro, strict=True)), *rs))
    return min(cands)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 7), st.integers(0, 13), st.booleans())
def test_canonical_key_matches_brute_force(seed: int, n: int, k: int, rev: bool) -> None:
    d = random_planar_diagram(random.Random(seed), n)
    moved = rotate(d, k % (2 * n))
    if rev:
        moved = inv._relabel(moved[0][::-1], moved[1][::-1], moved[2])
    assert canonical_key(*moved) == canonical_key(*d) == brute_key(d)
