"""Rope on the table, self-collision, grasp/lift/release with the simulated gripper."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from knotplan.core.canonical import canonical_code
from knotplan.geometry.recognize import recognize
from knotplan.sim.geometry import find_crossings
from knotplan.sim.gripper import close_on_link, open_fingers, release
from knotplan.sim.motion import HandPose, move_hand
from knotplan.sim.rope import (
    RopeError,
    RopeParams,
    create_rope,
    resample_chain,
    rope_chain,
    rope_points,
)
from knotplan.sim.world import connect, create_world


def straight(n: int = 60, pitch: float = 0.016, x: float = 0.55) -> np.ndarray:
    length = pitch * (n - 1)
    return np.stack(
        [np.full(n, x), np.linspace(-length / 2, length / 2, n), np.full(n, 0.006)], axis=1
    )


@pytest.fixture()
def client():
    cid = connect()
    yield cid
    p.disconnect(cid)


def test_resample_chain_equal_spacing() -> None:
    pts = resample_chain(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.0]]), 21)
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(d, 0.1)


def test_rope_rejects_wrong_length(client: int) -> None:
    with pytest.raises(RopeError):
        create_rope(client, straight()[:20])


def test_rope_lies_on_table_and_keeps_order(client: int) -> None:
    sim = create_world(client, straight())
    sim.settle(1.0)
    pts = rope_points(sim.rope)
    params = RopeParams()
    assert pts.shape == (60, 3)
    assert params.n_links >= 40 and 0.6 <= params.length <= 1.0
    assert np.all(np.abs(pts[:, 2] - params.radius) < 1e-3)
    assert np.all(np.diff(pts[:, 1]) > 0)  # ordered from the initial endpoint


def test_the_recognised_chain_is_the_centres_from_tip_to_tip(client: int) -> None:
    sim = create_world(client, straight())
    sim.settle(0.5)
    centres, chain = rope_points(sim.rope), rope_chain(sim.rope)
    half = 0.5 * RopeParams().pitch
    assert chain.shape == (len(centres) + 2, 3)
    assert np.allclose(chain[1:-1], centres)
    assert np.allclose(chain[0], centres[0] - [0, half, 0], atol=1e-3)
    assert np.allclose(chain[-1], centres[-1] + [0, half, 0], atol=1e-3)


@pytest.mark.parametrize("gap", [0.002, 0.006])
def test_an_end_resting_on_a_strand_crosses_it_by_its_tip(client: int, gap: float) -> None:
    """The last link lies on the first leg with its centre ``gap`` short of the leg's axis:
    the chain of centres stops before the leg, the rope's tip is past it (figure-eight
    seed 10 at e7ab568 ended unrecognised with a crossing 0.2 mm from the last centre)."""
    corners = np.array(
        [[0.55, -0.2, 0], [0.55, 0.2, 0], [0.67, 0.2, 0], [0.67, 0.0, 0], [0.55 + gap, 0.0, 0]]
    )
    chain = resample_chain(corners, 400)
    chain[:, 2] = 0.006
    chain[(np.abs(chain[:, 1]) < 1e-9) & (chain[:, 0] < 0.575), 2] = 0.018  # on top of leg 1
    sim = create_world(client, chain)
    sim.settle(2.0)
    assert canonical_code(recognize(rope_points(sim.rope))) == "po:::1"
    assert canonical_code(recognize(rope_chain(sim.rope))) == "po:1L1U:-:1"


def test_rope_does_not_pass_through_itself(client: int) -> None:
    # the last leg is laid across the first one, 13 mm up: it must come to rest on top of it
    corners = np.array(
        [[0.55, -0.2, 0], [0.55, 0.2, 0], [0.67, 0.2, 0], [0.67, 0.0, 0], [0.43, 0.0, 0.0]]
    )
    chain = resample_chain(corners, 400)
    chain[:, 2] = 0.006
    over = (np.abs(chain[:, 0] - 0.55) < 0.03) & (np.arange(len(chain)) > 300)
    chain[over, 2] = 0.019
    sim = create_world(client, chain)
    sim.settle(2.0)
    pts = rope_points(sim.rope)
    crossings = find_crossings(pts)
    assert len(crossings) == 1
    c = crossings[0]
    assert not c.first_over  # the later strand lies on top
    assert c.gap > 0.009
    assert pts[:, 2].min() > 0.0055


def test_grasp_lift_holds_and_release_drops(client: int) -> None:
    sim = create_world(client, straight())
    sim.settle(0.5)
    k = 30
    g = rope_points(sim.rope)[k]
    yaw = math.pi / 2  # tool x along the rope (+y): fingers close across it
    move_hand(sim, [HandPose(g[0], g[1], 0.08, yaw), HandPose(g[0], g[1], 0.008, yaw)])
    grasp = close_on_link(sim, k)
    assert min(grasp.contacts) > 0
    move_hand(sim, [HandPose(g[0], g[1], 0.07, yaw)])
    lifted = rope_points(sim.rope)
    assert lifted[grasp.link_index, 2] > 0.05
    move_hand(sim, [HandPose(g[0] - 0.08, g[1], 0.07, yaw)])
    carried = rope_points(sim.rope)[grasp.link_index]
    assert carried[2] > 0.05 and carried[0] < g[0] - 0.06
    release(sim, grasp)
    move_hand(sim, [HandPose(g[0] - 0.08, g[1], 0.12, yaw)])
    sim.settle(2.0)
    dropped = rope_points(sim.rope)
    assert dropped[grasp.link_index, 2] < 0.01
    assert dropped[:, 2].min() > 0.005  # nothing sank into the table


def test_bending_springs_are_optional_and_keep_a_straight_rope(client: int) -> None:
    params = RopeParams(bend_max_force=0.02)
    rope = create_rope(client, straight(), params)
    assert len(rope.constraints) == 2 * (params.n_links - 1)
    assert (
        len(create_rope(client, straight(x=0.3), RopeParams(bend_max_force=0.0)).constraints)
        == params.n_links - 1
    )
    for _ in range(240):
        p.stepSimulation(physicsClientId=client)
    pts = rope_points(rope)
    assert np.all(np.abs(pts[:, 0] - 0.55) < 2e-3)  # no sideways bowing from the springs


def test_letting_go_leaves_a_strand_beside_the_held_one_where_it_lies(client: int) -> None:
    # two strands 40 mm apart (centre to centre): the fingers open wide enough to let go of
    # one without sweeping the other aside or lifting it with the rising hand
    corners = np.array(
        [[0.55, -0.35], [0.55, 0.10], [0.52, 0.20], [0.61, 0.22], [0.59, 0.10], [0.59, -0.3]]
    )
    chain = resample_chain(np.column_stack([corners, np.full(len(corners), 0.006)]), 60)
    sim = create_world(client, chain)
    sim.settle(1.0)
    before = rope_points(sim.rope)
    k = int(np.argmin(np.linalg.norm(before[:30, :2] - [0.55, -0.12], axis=1)))
    other = np.flatnonzero((before[:, 0] > 0.575) & (np.abs(before[:, 1] + 0.12) < 0.06))
    assert len(other) >= 4
    g = before[k]
    yaw = math.pi / 2  # fingers close across the strand, towards the other one
    open_fingers(sim, 0.015)  # as a hand plan comes down
    move_hand(sim, [HandPose(g[0], g[1], 0.08, yaw), HandPose(g[0], g[1], 0.008, yaw)])
    grasp = close_on_link(sim, k)
    move_hand(sim, [HandPose(g[0], g[1], 0.03, yaw), HandPose(g[0], g[1], 0.015, yaw)])
    release(sim, grasp)
    move_hand(sim, [HandPose(g[0], g[1], 0.12, yaw)])
    sim.settle(1.0)
    after = rope_points(sim.rope)
    assert np.linalg.norm(after[other, :2] - before[other, :2], axis=1).max() < 0.001
    assert after[:, 2].max() < 0.012
