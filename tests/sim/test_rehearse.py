"""Rehearsing an under-crossing's variants on a model rope before the arm makes one."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from sim_ropes import recorded

from knotplan.geometry.recognize import recognize_code
from knotplan.sim.primitives import Variant
from knotplan.sim.rehearse import VARIANTS, Rehearsal, rehearse
from knotplan.sim.rope import rope_points
from knotplan.sim.world import Q_HOME, connect, create_world

OVERHAND = "po:1U2L3U1L2U3L:---:1"


def test_the_summary_names_each_variant_and_the_choice() -> None:
    r = Rehearsal(Variant(1), ((Variant(0), "po:1U2L1L2U:--:1"), (Variant(1), OVERHAND)))
    assert r.summary() == (
        f"rehearsed 2: placement 1: po:1U2L1L2U:--:1; placement 2: {OVERHAND} -> making placement 2"
    )
    none = Rehearsal(None, ((Variant(0), ""),))
    assert none.summary().endswith("placement 1: unreadable -> none came out, making placement 1")


def test_variants_start_with_the_primitives_own_motion() -> None:
    assert VARIANTS[0] == Variant() and len(set(VARIANTS)) == len(VARIANTS)


def test_a_past_deadline_rehearses_nothing() -> None:
    pts = recorded("overhand-seed9-after-step2.json")
    got = rehearse(pts, Q_HOME, "C_T+(3,l,L)", (), OVERHAND, recognize_code, deadline=0.0)
    assert got == Rehearsal(None, ())


def test_a_rehearsal_without_models_is_refused() -> None:
    pts = recorded("overhand-seed9-after-step2.json")
    with pytest.raises(ValueError, match="at least one model"):
        rehearse(pts, Q_HOME, "C_T+(3,l,L)", (), OVERHAND, recognize_code, models=0)


@pytest.mark.slow
def test_rehearsal_runs_on_its_own_world_and_reports_what_each_variant_gave() -> None:
    """Two variants rehearsed on the rope before the overhand's last move (seed 9): each gives a
    state code, ``""`` for a model rope the recogniser cannot read, or the error that stopped
    it; the choice is one that gave the expected state, and the caller's world is not
    touched."""
    pts = recorded("overhand-seed9-after-step2.json")
    cid = connect()
    try:
        sim = create_world(cid, pts)
        sim.settle(1.0)
        before = rope_points(sim.rope).copy()
        variants = (Variant(0), Variant(2))
        got = rehearse(rope_points(sim.rope), sim.q_cmd, "C_T+(3,l,L)", (), OVERHAND,
                       recognize_code, variants)  # fmt: skip
        assert 1 <= len(got.tried) <= 2
        assert [v for v, _ in got.tried] == list(variants[: len(got.tried)])
        for _, out in got.tried:
            assert out == "" or out.startswith("po:") or "Error" in out
        if got.variant is not None:
            assert dict(got.tried)[got.variant] == OVERHAND
        else:
            assert all(out != OVERHAND for _, out in got.tried)
        assert np.array_equal(rope_points(sim.rope), before)
    finally:
        p.disconnect(cid)
