"""Embedding: recognize(embed(S)) == S, rope size, clearance/curvature numbers."""

from __future__ import annotations

import numpy as np
import pytest
from geom_states import OVERHAND, levels, sample, shadows, state

from knotplan.embed import BOX, EmbedError, chain_metrics, embed, layout_2d
from knotplan.recognize import recognize

LEVELS = levels(4)


def _round_trip(d) -> bool:
    """True if embedded and read back; False if EmbedError (never a wrong chain)."""
    try:
        chain = embed(d)
    except EmbedError:
        return False
    assert recognize(chain) == d
    return True


@pytest.mark.parametrize("n", [0, 1, 2])
def test_every_state_through_two_crossings(n):
    for d in LEVELS[n]:
        assert _round_trip(d), d


def test_three_crossings_sample():
    ds = shadows(LEVELS[3])
    done = [_round_trip(d) for d in sample(ds, 12, seed=3)]
    assert sum(done) >= 10  # known weakness: a few 3-crossing shadows find no layout


def test_four_crossings_sample():
    done = [_round_trip(d) for d in sample(shadows(LEVELS[4]), 6, seed=4)]
    assert sum(done) >= 4


def test_over_under_variants_share_the_layout():
    d = state(*OVERHAND)
    a = layout_2d(d)
    b = layout_2d(d.mirrored())
    assert a is b  # cached by shadow
    assert recognize(embed(d.mirrored())) == d.mirrored()


def test_rope_size_and_shape():
    d = state(*OVERHAND)
    chain = embed(d)
    m = chain_metrics(chain, layout_2d(d).passage_s)
    assert 0.6 <= m["length"] <= 1.0
    assert np.ptp(chain[:, :2], axis=0).max() <= BOX
    assert chain[:, 2].min() > 0.0  # the rope rests on the table
    assert m["clearance"] > 0.004 and m["bend_radius"] > 0.004  # weak: below rope diameter


def test_sphere_state():
    d = state(*OVERHAND).on_sphere()
    assert recognize(embed(d), surface="sphere") == d


@pytest.mark.slow
@pytest.mark.parametrize("n", [3, 4])
def test_full_sweep(n):
    failed = [d for d in LEVELS[n] if not _round_trip(d)]
    print(f"{n} crossings: {len(failed)} of {len(LEVELS[n])} states find no layout")
    assert len(failed) <= 0.15 * len(LEVELS[n])


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 6])
def test_random_larger(n):
    import random

    rng = random.Random(n)
    d = LEVELS[4][rng.randrange(len(LEVELS[4]))]
    from knotplan.moves import legal_steps

    done = []
    for _ in range(8):
        x = d
        while x.n < n:
            x = rng.choice(legal_steps(x, ["C_I+"])).state
        done.append(_round_trip(x))
    assert sum(done) >= 4
