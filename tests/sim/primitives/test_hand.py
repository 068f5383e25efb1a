"""The hand motion of a plan: joint paths planned before the hand moves, the retreat."""

from __future__ import annotations

import math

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
