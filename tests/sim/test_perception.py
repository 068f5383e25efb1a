"""Camera perception in the simulated workcell: settled rope read from depth as from its links."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from geom_states import OVERHAND, state

from knotplan.core.canonical import canonical_code
from knotplan.geometry.depth import DepthResult, orient, orient_like
from knotplan.geometry.embed import embed
from knotplan.geometry.recognize import recognize, recognize_code
from knotplan.sim.execute import place_chain
from knotplan.sim.perception import Perception, observe
from knotplan.sim.rope import rope_chain
from knotplan.sim.world import connect, create_world


def test_orient_follows_the_end_that_stayed() -> None:
    d = state(*OVERHAND)
    chain = embed(d, rope=False)
    res = DepthResult(chain[::-1].copy(), d.reversed(), (0.0, 0.0), "", ())
    # the T end stayed where it was, the I end was carried elsewhere
    moved_i = chain[0] + [0.3, 0.3, 0.0]
    got_chain, got = orient(res, (moved_i, chain[-1]))
    assert got == d and np.allclose(got_chain[0], chain[0])
    assert orient(res, None)[1] == d.reversed()


def _u_chain(n: int = 60) -> np.ndarray:
    """A U of 0.9 m whose two ends lie 5 cm apart: down x = 0, round, back up x = 0.05."""
    t = np.linspace(0.0, 1.0, n)
    down, up = t[t < 0.45] / 0.45, (t[t > 0.55] - 0.55) / 0.45
    mid = (t[(t >= 0.45) & (t <= 0.55)] - 0.45) / 0.1
    legs = [
        np.c_[np.zeros_like(down), 0.4 - 0.4 * down],
        np.c_[0.025 - 0.025 * np.cos(np.pi * mid), -0.02 * np.sin(np.pi * mid)],
        np.c_[np.full_like(up, 0.05), 0.4 * up],
    ]
    xy = np.concatenate(legs)
    return np.c_[xy, np.full(len(xy), 0.006)]


def test_orient_like_follows_the_rope_where_the_ends_mislead() -> None:
    """The ends 5 cm apart; the T end carried next to where I lay and the I end dragged 6 cm
    off: the ends alone give the wrong labelling, the rest of the rope the right one."""
    d = state(*OVERHAND)
    before = _u_chain()
    after = before.copy()
    after[-4:, :2] = before[:4, :2][::-1] + [0.012, 0.0]  # T tail laid beside I's old place
    after[:5, :2] += [-0.03, 0.05]  # I tail dragged
    res = DepthResult(after[::-1].copy(), d.reversed(), (0.0, 0.0), "", ())
    assert orient(res, (before[0], before[-1]))[1] == d.reversed()  # the ends mislead
    chain, got = orient_like(res, before)
    assert got == d and np.allclose(chain[0], after[0])
    assert orient_like(res, None)[1] == d.reversed()


@pytest.mark.slow
def test_settled_overhand_reads_as_its_links() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = place_chain(embed(state(*OVERHAND)))
    client = connect()
    sim = create_world(client, chain, rng=np.random.default_rng(0))
    sim.settle(3.0)
    truth = rope_chain(sim.rope)
    ob = observe(sim, Perception(), np.random.default_rng(0), truth)
    assert ob.error == ""
    assert ob.code == recognize_code(truth)
    assert canonical_code(recognize(ob.chain)) == ob.code
    # the arm was parked out of view: nothing tall in the frame near the rope
    assert (ob.capture.depth > 0).mean() > 0.9
