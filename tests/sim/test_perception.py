"""Camera perception in the simulated workcell: settled rope read from depth as from its links."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from geom_states import OVERHAND, state

from knotplan.core.canonical import canonical_code
from knotplan.geometry.depth import DepthResult, orient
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


@pytest.mark.slow
def test_settled_overhand_reads_as_its_links() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = place_chain(embed(state(*OVERHAND)))
    client = connect()
    sim = create_world(client, chain, rng=np.random.default_rng(0))
    sim.settle(3.0)
    truth = rope_chain(sim.rope)
    ob = observe(sim, Perception(), np.random.default_rng(0), (truth[0], truth[-1]))
    assert ob.error == ""
    assert ob.code == recognize_code(truth)
    assert canonical_code(recognize(ob.chain)) == ob.code
    # the arm was parked out of view: nothing tall in the frame near the rope
    assert (ob.capture.depth > 0).mean() > 0.9
