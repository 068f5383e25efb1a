"""The hand motion of a plan: joint paths planned before the hand moves, the retreat."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as p
import pytest
from sim_ropes import arm_world

from knotplan.sim import rv6sl
from knotplan.sim.motion import HandPose, MotionError, hand_path, move_hand
from knotplan.sim.world import connect


def test_retreat_slides_off_the_tip_only_when_asked() -> None:
    from knotplan.sim.motion import HandPose
    from knotplan.sim.primitives import HandPlan
    from knotplan.sim.primitives.hand import retreat

    pts = np.stack([np.linspace(0.0, 0.5, 30), np.zeros(30), np.full(30, 0.006)], axis=1)
    lay = (HandPose(0.5, 0.0, 0.012, 0.0),)
    path = retreat(pts, HandPlan(28, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(0.54) and path[0].z < 0.02 and path[-1].z > 0.05
    path = retreat(pts, HandPlan(29, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(0.54)  # held by the end link: on along the last link
    path = retreat(pts, HandPlan(0, 0.0, lay, "approach", slide_off=0.04))
    assert path[0].x == pytest.approx(-0.04)  # the I end, held by its end link
    path = retreat(pts, HandPlan(28, 0.0, lay, "over"))
    assert len(path) == 1 and path[0].x == 0.5  # straight up


def test_a_wound_up_wrist_grasps_with_the_yaw_half_a_turn_back() -> None:
    from knotplan.sim.primitives.hand import wrist_paths

    cid = connect()
    try:
        sim = arm_world(cid)
        for yaw in (1.0, 2.0, 3.0):  # J6 winds up towards its -360 deg limit
            move_hand(sim, [HandPose(0.5, 0.0, 0.2, yaw)])
        approach = [HandPose(0.55, 0.05, 0.10, 4.0), HandPose(0.55, 0.05, 0.008, 4.0)]
        lift = [HandPose(0.55, 0.05, 0.03, 4.0)]
        carry = [HandPose(0.60, 0.05, 0.03, 4.2), HandPose(0.60, 0.05, 0.015, 4.2)]
        with pytest.raises(MotionError):  # the plain yaw needs a 2 pi wrist jump
            hand_path(sim.q_cmd, approach)
        paths = wrist_paths(sim.q_cmd, [approach, lift, carry])
        joints = np.vstack(paths)
        assert np.max(np.abs(np.diff(joints, axis=0))) <= 0.5
        assert np.all(joints[:, 5] >= rv6sl.JOINT_LOWER[5] - 1e-9)
        end = rv6sl.tcp_pose(paths[-1][-1])
        assert np.allclose(end[:3, 3], carry[-1].xyz, atol=1e-3)
        # the same grasp: the fingers close along the same line (yaw modulo pi)
        yaw = math.atan2(end[1, 0], end[0, 0])
        assert math.isclose(math.cos(2 * (yaw - 4.2)), 1.0, abs_tol=1e-4)
    finally:
        p.disconnect(cid)


def _round_the_string(name: str, turns: Sequence[int]) -> tuple[list, np.ndarray]:
    """The approach of the overhand's second move (the T end carried tip first round the
    string to beside segment 2) on the recorded rope ``name``, the arm at home: for each of
    ``turns`` the joint paths with the grasp that many half turns round (or the MotionError
    they fail with), and the joints :func:`hand_paths` chooses."""
    from sim_ropes import recorded

    from knotplan.sim.primitives.crossings import OVER_APPROACH, plan_endpoint_over
    from knotplan.sim.primitives.hand import hand_paths
    from knotplan.sim.rope import rope_points
    from knotplan.sim.world import create_world

    pts = recorded(name)
    plan = plan_endpoint_over(pts, "T", 2, "r", "ccw", stop=OVER_APPROACH)
    cid = connect()
    try:
        sim = create_world(cid, pts, rng=np.random.default_rng(0))
        g = rope_points(sim.rope)[plan.grasp_index]
        approach = [HandPose(g[0], g[1], 0.10, plan.yaw), HandPose(g[0], g[1], 0.008, plan.yaw)]
        tried: list = []
        for turn in turns:
            try:
                path = hand_path(sim.q_cmd, approach, turn=turn)
                tried.append(np.vstack([path, hand_path(path[-1], list(plan.carry))]))
            except MotionError as exc:
                tried.append(exc)
        return tried, np.vstack(hand_paths(sim, plan))
    finally:
        p.disconnect(cid)


@pytest.mark.slow  # about 14 s of IK on a loaded box
def test_a_hand_turning_an_end_round_the_string_grasps_a_whole_wrist_turn_back() -> None:
    """On the rope of tuning seed 19 after its kink J6 sweeps through more than 300 degrees,
    which from the home pose fits its 720 only with the grasp a whole turn of J6 back: the
    plain yaw and half a turn either way need a 2 pi jump."""
    tried, joints = _round_the_string("overhand-seed19-after-step1.json", (0, 1, -1))
    assert all(isinstance(t, MotionError) for t in tried)
    assert np.max(np.abs(np.diff(joints, axis=0))) <= 0.5
    assert np.ptp(joints[:, 5]) > math.radians(300)
    assert np.all(joints[:, 5] >= rv6sl.JOINT_LOWER[5] - 1e-9)
    assert np.all(joints[:, 5] <= rv6sl.JOINT_UPPER[5] + 1e-9)


def test_the_wrist_keeps_j6_off_its_limits_where_a_grasp_allows() -> None:
    """On the rope of tuning seed 10 the plain yaw's joint paths plan but end with J6 within
    a few degrees of its limit (the retreat after it would need a 2 pi jump); another grasp
    keeps it :data:`WRIST_MARGIN` off all along."""
    from knotplan.sim.primitives.hand import WRIST_MARGIN

    (plain,), joints = _round_the_string("overhand-seed10-after-step1.json", (0,))
    lo, hi = rv6sl.JOINT_LOWER[5], rv6sl.JOINT_UPPER[5]
    assert min(plain[-1, 5] - lo, hi - plain[-1, 5]) < math.radians(10)
    assert np.min(joints[:, 5] - lo) >= WRIST_MARGIN and np.min(hi - joints[:, 5]) >= WRIST_MARGIN


def test_a_quick_plan_lifts_and_carries_at_the_carry_speed_and_others_at_the_callers(
    monkeypatch,
) -> None:
    from knotplan.sim.execute import straight_rope
    from knotplan.sim.primitives import HandPlan, hand
    from knotplan.sim.rope import rope_points
    from knotplan.sim.world import create_world

    speeds: list[float] = []
    run = hand.run_joint_path

    def recording(sim, path, *, speed_scale):
        speeds.append(speed_scale)
        return run(sim, path, speed_scale=speed_scale)

    monkeypatch.setattr(hand, "run_joint_path", recording)
    client = connect()
    try:
        sim = create_world(client, straight_rope())
        sim.settle(0.5)
        g = rope_points(sim.rope)[30]
        carry = (HandPose(g[0] + 0.05, g[1], 0.03, math.pi / 2),)
        carry += (HandPose(g[0] + 0.05, g[1], 0.015, math.pi / 2),)
        plan = HandPlan(30, math.pi / 2, carry, "test", quick=True)
        hand.run_hand_plan(sim, plan, hand.hand_paths(sim, plan), speed_scale=0.1)
        moved = rope_points(sim.rope)[30]
        plan = HandPlan(30, math.pi / 2, (carry[0],), "test")
        hand.run_hand_plan(sim, plan, hand.hand_paths(sim, plan), speed_scale=0.1)
    finally:
        p.disconnect(client)
    assert speeds == [0.1, hand.CARRY_SPEED, hand.CARRY_SPEED, 0.1, 0.1, 0.1]
    assert moved[0] - g[0] > 0.04  # the strand was carried to the lay point


def test_only_the_lift_of_another_strand_is_quick() -> None:
    from sim_ropes import recorded

    from knotplan.sim.primitives import plan_move

    pts = recorded("overhand-seed9-after-step2.json")  # before the overhand's last move
    assert plan_move(pts, "C_T+(3,l,L)").quick  # segment 3 lifted across the T tail
    assert not plan_move(pts, "C_T-").quick  # the T end carried back over segment 2
    assert not plan_move(pts, "C_I+(3,r,U)").quick  # the I end carried over segment 3


def test_the_hand_lets_go_low_and_opens_fully_only_once_clear_of_the_rope(monkeypatch) -> None:
    from knotplan.sim import gripper
    from knotplan.sim.execute import straight_rope
    from knotplan.sim.motion import current_hand
    from knotplan.sim.primitives import HandPlan, hand
    from knotplan.sim.rope import rope_points
    from knotplan.sim.world import create_world

    opened: list[tuple[float, float]] = []  # (width per finger, TCP height)

    def recording(real):
        def open_fingers(sim, width=rv6sl.FINGER_OPEN, **kw):
            opened.append((width, current_hand(sim).z))
            return real(sim, width, **kw)

        return open_fingers

    monkeypatch.setattr(hand, "open_fingers", recording(hand.open_fingers))
    monkeypatch.setattr(gripper, "open_fingers", recording(gripper.open_fingers))
    client = connect()
    try:
        sim = create_world(client, straight_rope())
        sim.settle(0.5)
        g = rope_points(sim.rope)[-1]
        yaw = math.pi / 2  # the rope lies along y: the fingers close across it
        carry = (HandPose(g[0] + 0.05, g[1], 0.03, yaw), HandPose(g[0] + 0.05, g[1], 0.012, yaw))
        plan = HandPlan(len(rope_points(sim.rope)) - 1, yaw, carry, "test")
        hand.run_hand_plan(sim, plan, hand.hand_paths(sim, plan))
        after = rope_points(sim.rope)
    finally:
        p.disconnect(client)
    (_, approach), (narrow, low), (wide, free) = opened  # before the grasp, then letting go
    assert approach > 0.05 and narrow == gripper.RELEASE_OPEN and wide == rv6sl.FINGER_OPEN
    assert low == pytest.approx(0.012, abs=0.003)  # let go at the lay height
    assert free == pytest.approx(hand.FREE_Z, abs=0.003)  # opened fully 4 cm up
    assert after[-1, 0] - g[0] > 0.04 and after[:, 2].max() < 0.012  # laid, and left lying
