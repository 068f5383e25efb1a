"""Embedding: recognize(embed(S)) == S for every state through 4 crossings, rope size, metrics."""

from __future__ import annotations

import random
import time

import numpy as np
import pytest
from geom_states import OVERHAND, levels, sample, shadows, state

from knotplan.core.moves import legal_steps
from knotplan.geometry.embed import EmbedError, EmbedWarning, embed, embed_with_quality, layout_2d
from knotplan.geometry.layout import BOX, chain_metrics
from knotplan.geometry.recognize import recognize

LEVELS = levels(4)
SMOOTH_FLOOR = 0.004  # m: least bend radius and clearance of the default path (sweep: 4.4, 5.2)


def _check(d, rope: bool | None = False) -> dict[str, float]:
    """Embed (the plain layout unless ``rope``), read back independently, return the metrics."""
    chain, _ = embed_with_quality(d, check=False, rope=rope)
    assert recognize(chain, surface=d.surface) == d, d
    return chain_metrics(chain, layout_2d(d, rope=rope is not False).passage_s)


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
    """Fast version of the sweep (``test_plain_sweep_sample``): 12 shadows at 3 and 4
    crossings, 2 masks each."""
    for n, seed in ((3, 3), (4, 4)):
        picked = {(d.word, d.eps, d.outer) for d in sample(shadows(LEVELS[n]), 12, seed=seed)}
        states = [d for d in LEVELS[n] if (d.word, d.eps, d.outer) in picked]
        for d in _masks(states, 2, seed):
            _check(d)


def test_formerly_failing_shadows():
    """Chains of kinks: Tutte's drawing has features ~1e-11 of its size; must still embed.
    A quarter of the 96 shadows of these words, one mask each (all of them, every mask, in
    ``test_plain_sweep_sample``)."""
    words = ((0, 0, 1, 1, 2, 2), (0, 1, 1, 0, 2, 2), (0, 0, 1, 2, 2, 1))
    bad = [d for d in LEVELS[3] if d.word in words]
    assert len(bad) > 20
    picked = _masks(bad, 1, 0)[::4]
    assert {d.word for d in picked} == set(words)
    for d in picked:
        _check(d)


def test_over_under_variants_share_the_layout():
    d = state(*OVERHAND)
    a = layout_2d(d)
    b = layout_2d(d.mirrored())
    assert a is b  # cached by shadow
    assert recognize(embed(d.mirrored())) == d.mirrored()


def test_rope_size_and_shape():
    d = state(*OVERHAND)
    chain = embed(d, rope=False)
    m = chain_metrics(chain, layout_2d(d, rope=False).passage_s)
    assert 0.85 <= m["length"] <= 0.95
    assert np.ptp(chain[:, :2], axis=0).max() <= BOX
    assert chain[:, 2].min() > 0.0  # the rope rests on the table
    assert m["clearance"] > 0.004 and m["bend_radius"] > 0.006


@pytest.mark.xdist_group("shadow-12332441")  # one worker lays this shadow out (15 s) once
def test_default_reports_unmet_bounds():
    """Where the rope bounds are missed the default is still correct and says so; --rope fails."""
    d = next(
        x for x in sample(shadows(LEVELS[4]), 10, seed=11) if x.word == (0, 1, 2, 2, 1, 3, 3, 0)
    )
    with pytest.warns(EmbedWarning, match="NOT met"):
        chain = embed(d)
    assert recognize(chain) == d
    _, q = embed_with_quality(d)
    assert not q.rope_like and q.clearance > 0.005 and q.bend_radius > 0.005
    with pytest.raises(EmbedError, match="too tight"):
        embed(d, rope=True)


# Shadows whose plain layout is the relaxed polyline with built-in crossings (corners): the
# rope layout used to fall back to it (bend radius 0.07-0.12 mm).
CORNER_SHADOWS = (
    ((0, 0, 1, 2, 2, 1, 3, 3), (-1, 1, -1, 1), 8),
    ((0, 0, 1, 2, 2, 1, 3, 3), (1, 1, -1, 1), 8),
    ((0, 0, 1, 2, 2, 1, 3, 3), (-1, 1, 1, 1), 9),
)


@pytest.mark.slow  # over 10 s: the slow step
def test_default_is_smooth():
    """The default path is a rope layout with a real bend radius, also where the plain layout
    has polyline corners (``relaxed-x``), on those shadows and a sample at 3 and 4 crossings."""
    corner = [d for d in shadows(LEVELS[4]) if (d.word, d.eps, d.outer) in CORNER_SHADOWS]
    assert len(corner) == len(CORNER_SHADOWS)
    assert all(layout_2d(d, rope=False).kind == "relaxed-x" for d in corner)
    picked = sample(shadows(LEVELS[3]), 3, seed=5) + sample(shadows(LEVELS[4]), 3, seed=5)
    for d in corner + picked:
        chain, q = embed_with_quality(d, check=False)
        assert recognize(chain) == d
        assert layout_2d(d).kind == "rope"
        assert q.bend_radius >= SMOOTH_FLOOR and q.clearance >= SMOOTH_FLOOR, (d, q)


def test_sphere_state():
    d = state(*OVERHAND).on_sphere()
    assert recognize(embed(d), surface="sphere") == d


def _sweep_shadows(groups: list[list]) -> list[tuple[object, float, list[str], str, bool]]:
    """For each shadow's states: (rope quality, layout seconds, states not read back, the
    first state, whether the layout is a rope layout rather than the plain fallback)."""
    out = []
    for states in groups:
        t1 = time.perf_counter()
        bad, quality = [], None
        for d in states:
            chain, q = embed_with_quality(d, check=False)
            quality = quality or q
            if recognize(chain, surface=d.surface) != d:
                bad.append(str(d))
        rope = layout_2d(states[0]).kind in ("rope", "straight")
        out.append((quality, time.perf_counter() - t1, bad, str(states[0]), rope))
    return out


@pytest.mark.slow
def test_rope_sweep_sample():
    """Every shadow through 2 crossings and the first half of the fixed sample of
    ``bench/bench_embed.py`` (30 of its 60 shadows at 3, 15 of its 30 at 4 crossings), every
    over/under mask, the default (rope) layout:
    recognize(embed(S)) == S; prints how many shadows meet the rope bounds and the worst
    clearance and bend radius. The sweep over every shadow through 4 crossings is
    ``python bench/bench_embed.py --all-four`` (docs/performance.md). It runs in the test's own
    process: a forked pool deadlocked here after earlier tests in the same worker had started
    library threads (pyarrow, DuckDB), so parallelism is left to pytest-xdist.

    The smoothness floor holds for rope layouts. A shadow where neither the rope candidates
    nor their spline fallbacks read back gets the plain layout, which is printed and left
    out of the minima."""
    t0 = time.perf_counter()
    # regression guard on the shadows meeting both bounds (this half: 28/30 and 6/15;
    # bench_embed.py's whole sample: 56/60 and 13/30)
    floor = {1: 4, 2: 30, 3: 26, 4: 5}
    keep = {3: {s.word + s.eps + (s.outer,) for s in sample(shadows(LEVELS[3]), 60, seed=11)[:30]}}
    keep[4] = {s.word + s.eps + (s.outer,) for s in sample(shadows(LEVELS[4]), 30, seed=11)[:15]}
    short: list[str] = []  # levels below a floor
    for n in range(5):
        by: dict[tuple, list] = {}
        for d in LEVELS[n]:
            if n < 3 or d.word + d.eps + (d.outer,) in keep[n]:
                by.setdefault((d.word, d.eps, d.outer), []).append(d)
        groups = list(by.values())
        results = _sweep_shadows(groups)
        bad = [s for _, _, b, _, _ in results for s in b]
        assert not bad, bad[:5]
        met = sum(r[0].rope_like for r in results)
        took = [r[1] for r in results]
        plain = [r for r in results if not r[4]]  # no rope candidate read back
        roped = [r for r in results if r[4]]
        clear = [r[0].clearance * 1e3 for r in roped] or [np.inf]
        bend = [r[0].bend_radius * 1e3 for r in roped] or [np.inf]
        print(
            f"{n} crossings: {met}/{len(groups)} shadows meet both bounds "
            f"(clearance >= 12 mm: {sum(c >= 12 for c in clear)}, bend >= 15 mm: "
            f"{sum(b >= 15 for b in bend)}); clearance min/median {min(clear):.1f}/"
            f"{np.median(clear):.1f} mm, bend radius min/median {min(bend):.1f}/"
            f"{np.median(bend):.1f} mm; s/shadow median {np.median(took):.2f}, "
            f"max {max(took):.2f}, total {sum(took):.0f}; the plain layout (no rope layout "
            f"read back, not in the minima) for {len(plain)}: "
            f"{[(r[3], str(r[0])) for r in plain]}"
        )
        # Checked after the whole sweep, so that every level is measured.
        if n and met < floor[n]:
            short.append(f"{n} crossings: {met} meet the bounds, floor {floor[n]}")
        if n and min(bend + clear) < SMOOTH_FLOOR * 1e3:
            worst = min(roped, key=lambda r: min(r[0].bend_radius, r[0].clearance))
            short.append(
                f"{n} crossings: bend {min(bend):.1f}, clearance {min(clear):.1f} mm"
                f" (worst: {worst[3]}, {worst[0]})"
            )
    print(f"sweep: {sum(map(len, LEVELS))} states, {time.perf_counter() - t0:.0f} s")
    assert not short, short


@pytest.mark.slow
def test_plain_sweep_sample():
    """The plain layout (``rope=False``) of every state through 3 crossings and of every mask
    of 100 sampled shadows at 4 reads back (``python bench/bench_plain_sweep.py 4``
    does every state through 4)."""
    keep = {s.word + s.eps + (s.outer,) for s in sample(shadows(LEVELS[4]), 100, seed=5)}
    for n in range(5):
        for d in LEVELS[n]:
            if n < 4 or d.word + d.eps + (d.outer,) in keep:
                _check(d)


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 6])
def test_random_larger(n):
    rng = random.Random(n)
    for _ in range(10):
        x = LEVELS[4][rng.randrange(len(LEVELS[4]))]
        while x.n < n:
            x = rng.choice(legal_steps(x, ["C_I+"])).state
        _check(x)
        _check(x, rope=None)
