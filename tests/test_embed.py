"""Embedding: recognize(embed(S)) == S for every state through 4 crossings, rope size, metrics."""

from __future__ import annotations

import random
import time

import numpy as np
import pytest
from geom_states import OVERHAND, levels, sample, shadows, state

from knotplan.embed import (
    BOX,
    MIN_BEND_RADIUS,
    MIN_CLEARANCE,
    ROPE_BEND_RADIUS,
    ROPE_BOX,
    ROPE_CLEARANCE,
    ROPE_MAX_LENGTH,
    _crossing_x,
    _mesh,
    _relax,
    _string_graph,
    chain_metrics,
    embed,
    layout_2d,
)
from knotplan.moves import legal_steps
from knotplan.recognize import find_passages, recognize
from knotplan.targets import load_target

LEVELS = levels(4)


def _check(d) -> dict[str, float]:
    """Embed, read back independently, and return the chain's metrics."""
    chain = embed(d, check=False)
    assert recognize(chain, surface=d.surface) == d, d
    m = chain_metrics(chain, layout_2d(d).passage_s)
    assert m["clearance"] >= MIN_CLEARANCE and m["bend_radius"] >= MIN_BEND_RADIUS, (d, m)
    return m


def _masks(shadow_states, k: int, seed: int):
    """Up to ``k`` over/under variants of each shadow (heights only change)."""
    by: dict[tuple, list] = {}
    for d in shadow_states:
        by.setdefault((d.word, d.eps, d.outer), []).append(d)
    rng = random.Random(seed)
    return [x for group in by.values() for x in rng.sample(group, min(k, len(group)))]


@pytest.mark.parametrize("n", [0, 1, 2])
def test_every_state_through_two_crossings(n):
    for d in LEVELS[n]:
        _check(d)


def test_three_and_four_crossings_sample():
    """Fast version of the sweep: 40 shadows at 3 and 4 crossings, 2 masks each."""
    for n, seed in ((3, 3), (4, 4)):
        picked = {(d.word, d.eps, d.outer) for d in sample(shadows(LEVELS[n]), 40, seed=seed)}
        states = [d for d in LEVELS[n] if (d.word, d.eps, d.outer) in picked]
        for d in _masks(states, 2, seed):
            _check(d)


def test_formerly_failing_shadows():
    """Chains of kinks: Tutte's drawing has features ~1e-11 of its size; must still embed."""
    bad = [
        d
        for d in LEVELS[3]
        if d.word in ((0, 0, 1, 1, 2, 2), (0, 1, 1, 0, 2, 2), (0, 0, 1, 2, 2, 1))
    ]
    assert len(bad) > 20
    for d in _masks(bad, 1, 0):
        _check(d)


def test_crossing_surgery_is_exact():
    """The right-angled X built into a relaxed drawing has exactly the state's crossings."""
    for d in sample(shadows(LEVELS[4]), 10, seed=7):
        g = _string_graph(_mesh(d, 5), d.n)
        xy = _crossing_x(g, _relax(g, g.pos, 100)) * 0.3
        assert len(find_passages(xy).s) == 2 * d.n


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
    assert 0.85 <= m["length"] <= 0.95
    assert np.ptp(chain[:, :2], axis=0).max() <= BOX
    assert chain[:, 2].min() > 0.0  # the rope rests on the table
    assert m["clearance"] > 0.004 and m["bend_radius"] > 0.006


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


def test_sphere_state():
    d = state(*OVERHAND).on_sphere()
    assert recognize(embed(d), surface="sphere") == d


@pytest.mark.slow
def test_full_sweep_through_four_crossings():
    """Every shadow through 4 crossings, every over/under mask: recognize(embed(S)) == S."""
    t0 = time.perf_counter()
    worst = {"clearance": np.inf, "bend_radius": np.inf}
    for n in range(5):
        for d in LEVELS[n]:
            m = _check(d)
            worst = {k: min(v, m[k]) for k, v in worst.items()}
    c, b = worst["clearance"] * 1e3, worst["bend_radius"] * 1e3
    took = time.perf_counter() - t0
    print(f"sweep: {sum(map(len, LEVELS))} states, {took:.0f} s, worst {c:.1f} mm, bend {b:.1f} mm")


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 6])
def test_random_larger(n):
    rng = random.Random(n)
    for _ in range(20):
        x = LEVELS[4][rng.randrange(len(LEVELS[4]))]
        while x.n < n:
            x = rng.choice(legal_steps(x, ["C_I+"])).state
        _check(x)


@pytest.mark.slow
def test_rope_layouts_through_three_crossings():
    """Every shadow through 3 crossings: the rope layout reads back; prints the distribution."""
    cs, bs = [], []
    for n in range(1, 4):
        for d in shadows(LEVELS[n]):
            lay = layout_2d(d, rope=True)
            chain = embed(d, rope=True, check=False)
            assert recognize(chain) == d, d
            m = chain_metrics(chain, lay.passage_s)
            cs.append(m["clearance"] * 1e3)
            bs.append(m["bend_radius"] * 1e3)
    ok = np.mean((np.array(cs) >= ROPE_CLEARANCE * 1e3) & (np.array(bs) >= ROPE_BEND_RADIUS * 1e3))
    print(
        f"rope through 3: clearance min {min(cs):.1f} median {np.median(cs):.1f} mm, "
        f"bend min {min(bs):.1f} median {np.median(bs):.1f} mm, {ok:.0%} meet both"
    )
