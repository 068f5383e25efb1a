"""Rope layouts: the rope bounds, the constraint repair, the spline fallback, longer ropes."""

from __future__ import annotations

import numpy as np
import pytest
from geom_states import OVERHAND, levels, sample, shadows, state

from knotplan.geometry import rope
from knotplan.geometry.embed import (
    EmbedError,
    clear_layout_cache,
    embed,
    embed_with_quality,
    layout_2d,
)
from knotplan.geometry.layout import chain_metrics
from knotplan.geometry.recognize import recognize
from knotplan.geometry.rope import ROPE_BEND_RADIUS, ROPE_BOX, ROPE_CLEARANCE, ROPE_MAX_LENGTH
from knotplan.planning.targets import load_target

LEVELS = levels(4)
SMOOTH_FLOOR = 0.004  # m: least bend radius and clearance of the default path (sweep: 4.4, 5.2)


@pytest.mark.slow  # over 10 s: the slow step
def test_rope_bounds_through_two_crossings():
    """Every shadow through 2 crossings meets the rope bounds (``rope=True`` is strict)."""
    for n in (1, 2):
        for d in shadows(LEVELS[n]):
            _, q = embed_with_quality(d, rope=True)  # raises EmbedError below the bounds
            assert q.rope_like and q.length <= ROPE_MAX_LENGTH + 0.01, (d, q)


@pytest.mark.slow  # lays one shadow out twice: about 8 s
def test_constraint_repair_meets_bounds(monkeypatch):
    """A 3-crossing shadow that the fairing alone leaves at 11.4 mm clearance (even at 1.0 m)
    meets both bounds at 0.9 m after the constraint repair, and still reads back."""
    key = ((0, 1, 2, 2, 1, 0), (1, 1, -1), 6)
    d = next(x for x in shadows(LEVELS[3]) if (x.word, x.eps, x.outer) == key)
    clear_layout_cache()
    try:
        monkeypatch.setattr(rope, "repair", lambda g, pos, length, iters=0: pos)
        _, q = embed_with_quality(d, check=False)
        assert not q.rope_like, q
        monkeypatch.undo()
        clear_layout_cache()
        chain, q = embed_with_quality(d, check=False)
        assert recognize(chain) == d
        assert q.rope_like and q.length <= 0.91, q
    finally:
        clear_layout_cache()


def test_with_no_rope_candidate_read_back_every_polyline_is_refined(monkeypatch):
    """When none of the rope candidates reads back, B-splines with closer control points are
    tried for every faired polyline, and the best kept. On this 4-crossing shadow only the
    first candidate reads back; were it lost (the layouts change with the BLAS kernel's
    rounding), the last polyline's splines alone would not read back either and the plain
    layout, bending at 0.04 mm, would be returned."""
    key = ((0, 0, 1, 2, 2, 1, 3, 3), (-1, 1, 1, -1), 9)
    d = next(x for x in shadows(LEVELS[4]) if (x.word, x.eps, x.outer) == key)
    real = rope.rope_candidates

    def none_read_back(*args, **kwargs):
        for poly, curve, _, _ in real(*args, **kwargs):
            yield poly, curve, None, -np.inf

    clear_layout_cache()
    try:
        monkeypatch.setattr(rope, "rope_candidates", none_read_back)
        chain, q = embed_with_quality(d)  # checks that it reads back
        assert q.bend_radius >= SMOOTH_FLOOR and q.clearance >= SMOOTH_FLOOR, q
    finally:
        clear_layout_cache()


@pytest.mark.slow  # lays a 4-crossing shadow out at three lengths: 12-15 s
@pytest.mark.xdist_group("shadow-12332441")
def test_max_length_grows_until_the_bounds_hold():
    """With a longer rope allowed, a 4-crossing shadow that misses the bounds at 1.0 m is laid
    out at the length it needs (measured 1.097 m), meets both and reads back; a state that meets
    them at 0.9 m keeps that layout; a bad ``max_length`` is an error."""
    d = next(
        x for x in sample(shadows(LEVELS[4]), 10, seed=11) if x.word == (0, 1, 2, 2, 1, 3, 3, 0)
    )
    chain, q = embed_with_quality(d, max_length=1.5)  # checks the read-back
    assert recognize(chain) == d
    assert q.rope_like and ROPE_MAX_LENGTH < q.length <= 1.5, q
    assert np.ptp(chain[:, :2], axis=0).max() <= ROPE_BOX * q.length / ROPE_MAX_LENGTH
    assert embed(d, rope=True, max_length=1.5).shape == chain.shape  # strict: met
    o = state(*OVERHAND)
    assert embed_with_quality(o, max_length=1.5)[1] == embed_with_quality(o)[1]
    for bad in (float("nan"), float("inf"), 0.5):
        with pytest.raises(EmbedError, match="max length"):
            embed(o, max_length=bad)


@pytest.mark.parametrize("name", ["overhand", "figure-eight"])
def test_rope_quality_targets(name):
    """``rope=True``: faired at rope scale, >= 12 mm clearance and >= 15 mm bend radius."""
    d = state(*OVERHAND) if name == "overhand" else load_target(name)
    chain = embed(d, rope=True)  # raises EmbedError below ROPE_CLEARANCE / ROPE_BEND_RADIUS
    assert recognize(chain) == d
    lay = layout_2d(d, rope=True)
    assert lay.kind == "rope"
    m = chain_metrics(chain, lay.passage_s)
    assert m["clearance"] >= ROPE_CLEARANCE and m["bend_radius"] >= ROPE_BEND_RADIUS, m
    assert m["length"] <= ROPE_MAX_LENGTH + 0.01
    assert np.ptp(chain[:, :2], axis=0).max() <= ROPE_BOX
