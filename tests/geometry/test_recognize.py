"""Recognition: known chains, degenerate input, loaders, invariance properties."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from geom_states import OVERHAND, kink_chain, state
from hypothesis import given, settings
from hypothesis import strategies as st

from knotplan.core.diagram import Diagram
from knotplan.geometry.embed import embed
from knotplan.geometry.recognize import (
    PointChainError,
    RecognitionError,
    load_points,
    recognize,
)


@pytest.fixture(scope="module")
def overhand_chain():
    return embed(state(*OVERHAND))


def test_straight():
    t = np.linspace(0, 1, 30)
    assert recognize(np.c_[t, t * 0, t * 0]) == Diagram.straight()
    assert recognize(np.c_[t, t * 0, t * 0], surface="sphere") == Diagram.straight("sphere")


def test_kink_right_side_is_small_loop():
    d = recognize(kink_chain())
    assert d == state("R_I+(1,r,+,cw)")
    assert recognize(kink_chain(over_first=False)) == state("R_I+(1,r,-,cw)")


def test_overhand_round_trip(overhand_chain):
    d = recognize(overhand_chain)
    assert d == state(*OVERHAND)
    assert d.gauss_word() == "1 2 3 1 2 3"


def test_reversed_chain_is_reversed_state(overhand_chain):
    assert recognize(overhand_chain[::-1]) == state(*OVERHAND).reversed()


def test_mirror_in_table_plane_swaps_over_under(overhand_chain):
    flipped = overhand_chain * np.array([1, 1, -1])
    assert recognize(flipped) == state(*OVERHAND).mirrored()


@pytest.mark.parametrize(
    "pts, msg",
    [
        (np.zeros((1, 3)), "at least 2"),
        (np.zeros((5, 2)), "shape"),
        (np.array([[0, 0, 0], [1, np.nan, 0]]), "not finite"),
        ([[0, 0, 0], [1, 1]], "numeric"),
        (np.zeros((4, 3)), "zero length"),
    ],
)
def test_bad_input(pts, msg):
    with pytest.raises(PointChainError, match=msg):
        recognize(pts)


def test_heights_too_close():
    c = kink_chain()
    c[:, 2] = 0.0005 * (np.arange(len(c)) % 2)
    with pytest.raises(RecognitionError, match="heights differ"):
        recognize(c)


def test_collinear_overlap_is_touching():
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0.5, 1, 0], [0.5, 0, 0], [0.2, 0, 0]])
    with pytest.raises(RecognitionError, match="touch|angle|apart"):
        recognize(pts.astype(float))


def test_touch_at_vertex_without_crossing():
    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 0.0, 0], [0.5, 1, 0]])
    with pytest.raises(RecognitionError):
        recognize(pts.astype(float))


def test_fold_back():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1e-9, 0]])
    with pytest.raises(RecognitionError, match="folds back"):
        recognize(pts)


def test_crossing_through_a_vertex_counts_once():
    # The second strand passes exactly through vertex (1, 0) of the first.
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0.05], [1, -1, 0.05]])
    d = recognize(pts.astype(float))
    assert d.n == 1


def test_shallow_crossing_rejected():
    a = math.radians(0.3)
    pts = np.array([[0, 0, 0], [4, 0, 0], [4, 2, 0], [0, 2 - 4 * math.tan(a), 0.1]])
    pts = np.vstack([pts, [4, 2 + 1e-3 - 8 * math.tan(a), 0.1]])
    with pytest.raises(RecognitionError):
        recognize(pts)


def test_close_crossings_rejected():
    # A hairpin whose two legs cross the first strand 0.4 mm apart.
    pts = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 0.5, 0], [0.5, 0.5, 0.1], [0.5, -0.5, 0.1], [0.5004, -0.5, 0.1]]
    )
    pts = np.vstack([pts, [0.5004, 0.4, 0.1]])
    with pytest.raises(RecognitionError, match="apart"):
        recognize(pts)


def test_duplicate_points_are_merged():
    c = kink_chain()
    c2 = np.repeat(c, 2, axis=0)
    assert recognize(c2) == recognize(c)


def test_bad_surface():
    with pytest.raises(PointChainError, match="surface"):
        recognize(kink_chain(), surface="torus")


# -- loaders --------------------------------------------------------------------------------------
def test_loaders(tmp_path):
    c = kink_chain(60)
    np.save(tmp_path / "c.npy", c)
    (tmp_path / "c.json").write_text(json.dumps(c.tolist()))
    (tmp_path / "d.json").write_text(json.dumps({"points": c.tolist()}))
    (tmp_path / "c.csv").write_text(
        "x,y,z\n" + "\n".join(",".join(f"{v:.17g}" for v in r) for r in c)
    )
    for name in ("c.npy", "c.json", "d.json", "c.csv"):
        assert np.allclose(load_points(tmp_path / name), c)


def test_loader_errors(tmp_path):
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(PointChainError):
        load_points(tmp_path / "o.npy")
    (tmp_path / "x.json").write_text('{"pts": []}')
    with pytest.raises(PointChainError, match="points"):
        load_points(tmp_path / "x.json")
    (tmp_path / "bad.csv").write_text("1,2,3\n1,2,x\n")
    with pytest.raises(PointChainError, match="line 2"):
        load_points(tmp_path / "bad.csv")
    with pytest.raises(PointChainError, match="unknown"):
        load_points(tmp_path / "c.xyz")
    with pytest.raises(PointChainError):
        load_points(tmp_path / "missing.csv")


# -- properties -----------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    theta=st.floats(0, 2 * math.pi),
    dx=st.floats(-100, 100),
    dy=st.floats(-100, 100),
)
def test_rigid_motion_invariance(overhand_chain, theta, dx, dy):
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = overhand_chain @ rot.T + np.array([dx, dy, 0.0])
    assert recognize(moved) == state(*OVERHAND)


@settings(max_examples=25, deadline=None)
@given(factor=st.integers(2, 6), jitter=st.floats(0.1, 0.9))
def test_denser_resampling(overhand_chain, factor, jitter):
    c = overhand_chain
    u = np.r_[np.arange(len(c) - 1)[:, None] + (np.arange(factor) / factor * jitter)[None]]
    u = np.r_[np.sort(u.ravel()), len(c) - 1]
    dense = np.stack([np.interp(u, np.arange(len(c)), c[:, k]) for k in range(3)], axis=1)
    assert recognize(dense) == state(*OVERHAND)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), amp=st.floats(0, 0.004))
def test_height_noise_below_tol(overhand_chain, seed, amp):
    # Bumps are 12 mm; noise up to 4 mm (|dz| stays above the 2 mm tolerance).
    rng = np.random.default_rng(seed)
    noise = rng.uniform(-amp, amp, len(overhand_chain))
    noisy = overhand_chain + np.c_[np.zeros((len(noise), 2)), noise]
    assert recognize(noisy) == state(*OVERHAND)
