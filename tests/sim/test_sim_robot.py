"""RV-6SL model: FK against hand-computed DH cases, URDF agreement, IK, trajectories."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from sim_ropes import arm_world

from knotplan.sim import rv6sl
from knotplan.sim.execute import PARK
from knotplan.sim.motion import (
    HandPose,
    MotionError,
    current_hand,
    move_hand,
    park,
)
from knotplan.sim.world import connect, down_pose


def test_fk_zero_pose_is_arm_straight_up() -> None:
    # J2/J3 offsets of -90 deg stand the arm up: x = a1 - a3, z = d1 + a2 + d4 + d6.
    t = rv6sl.fk(np.zeros(6))
    assert np.allclose(t[:3, 3], [0.085 - 0.100, 0.0, 0.350 + 0.380 + 0.425 + 0.085])
    assert np.allclose(t[:3, :3], np.eye(3), atol=1e-12)


def test_fk_base_rotation() -> None:
    t = rv6sl.fk([math.pi / 2, 0, 0, 0, 0, 0])
    assert np.allclose(t[:3, 3], [0.0, -0.015, 1.24])
    assert np.allclose(t[:3, 0], [0, 1, 0], atol=1e-12)


def test_fk_shoulder_forward() -> None:
    # J2 = +90 deg turns everything above the shoulder (0.085, 0, 0.35) about +y by 90 deg:
    # the relative vector (-0.1, 0, 0.89) becomes (0.89, 0, 0.1); the flange z points along +x.
    t = rv6sl.fk([0, math.pi / 2, 0, 0, 0, 0])
    assert np.allclose(t[:3, 3], [0.085 + 0.89, 0.0, 0.35 + 0.1])
    assert np.allclose(t[:3, 2], [1, 0, 0], atol=1e-12)


def test_reach_matches_catalogue() -> None:
    reach = 0.085 + 0.380 + math.hypot(0.100, 0.425)
    assert abs(reach - 0.902) < 1e-3
    # shoulder (frame 1) to wrist centre (frame 4) is at most a2 + |(a3, d4)|, reached when
    # the forearm is in line with the upper arm
    q3s = np.linspace(rv6sl.JOINT_LOWER[2], rv6sl.JOINT_UPPER[2], 2001)
    dists = [
        np.linalg.norm(f[4][:3, 3] - f[1][:3, 3])
        for f in (rv6sl.fk_frames([0, 0.3, q3, 0, 0, 0]) for q3 in q3s)
    ]
    assert abs(max(dists) - (0.380 + math.hypot(0.100, 0.425))) < 1e-5


def test_urdf_matches_dh_fk() -> None:
    import os
    import tempfile

    cid = connect()
    try:
        fd, path = tempfile.mkstemp(suffix=".urdf")
        with os.fdopen(fd, "w") as f:
            f.write(rv6sl.urdf_text())
        body = p.loadURDF(path, useFixedBase=True, physicsClientId=cid)
        os.remove(path)
        joints = {}
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, j, physicsClientId=cid)
            joints[info[12].decode()] = (j, info)
        for i in range(1, 7):
            info = joints[f"link_{i}"][1]
            assert math.isclose(info[8], rv6sl.DH[i - 1].lower, abs_tol=1e-6)
            assert math.isclose(info[9], rv6sl.DH[i - 1].upper, abs_tol=1e-6)
            assert math.isclose(info[11], rv6sl.DH[i - 1].vmax, abs_tol=1e-6)
        rng = np.random.default_rng(1)
        for _ in range(10):
            q = rng.uniform(rv6sl.JOINT_LOWER, rv6sl.JOINT_UPPER)
            for i in range(6):
                p.resetJointState(body, joints[f"link_{i + 1}"][0], q[i], physicsClientId=cid)
            st = p.getLinkState(
                body, joints["tcp"][0], computeForwardKinematics=True, physicsClientId=cid
            )
            t = rv6sl.tcp_pose(q)
            assert np.allclose(st[4], t[:3, 3], atol=1e-6)
            rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            assert np.allclose(rot, t[:3, :3], atol=1e-6)
    finally:
        p.disconnect(cid)


def test_ik_round_trip_random_reachable() -> None:
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform(rv6sl.JOINT_LOWER * 0.7, rv6sl.JOINT_UPPER * 0.7)
        target = rv6sl.tcp_pose(q)
        sol = rv6sl.ik(target)
        dp, dr = rv6sl.pose_error(target, rv6sl.tcp_pose(sol))
        assert dp < 1e-4 and dr < 1e-3
        assert np.all(sol >= rv6sl.JOINT_LOWER) and np.all(sol <= rv6sl.JOINT_UPPER)


def test_ik_table_poses_pointing_down() -> None:
    q = None
    for x, y in [(0.55, 0.0), (0.55, -0.45), (0.4, 0.45), (0.7, 0.2)]:
        target = down_pose((x, y, 0.01), 0.3)
        q = rv6sl.ik(target, q)
        assert rv6sl.pose_error(target, rv6sl.tcp_pose(q))[0] < 1e-4


def test_ik_unreachable_raises() -> None:
    with pytest.raises(rv6sl.IKError):
        rv6sl.ik(down_pose((1.5, 0.0, 0.2), 0.0), restarts=2)


def test_pose_error_detects_rotation() -> None:
    a = down_pose((0.5, 0, 0.1), 0.0)
    b = down_pose((0.5, 0, 0.1), 0.1)
    dp, dr = rv6sl.pose_error(a, b)
    assert dp == 0.0 and abs(dr - 0.1) < 1e-9


def test_time_parameterization_respects_rated_speeds() -> None:
    path = np.linspace(np.zeros(6), np.radians([90, 45, 30, 120, 90, 300]), 200)
    times = rv6sl.time_parameterize(path, speed_scale=0.5)
    vel = np.abs(np.diff(path, axis=0)) / np.diff(times)[:, None]
    assert np.all(vel <= rv6sl.JOINT_VMAX * 0.5 + 1e-9)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)


def test_park_unwinds_the_wrist() -> None:
    cid = connect()
    try:
        sim = arm_world(cid)
        for yaw in (1.0, 2.0, 3.0):  # each turn follows the last: J6 winds up
            move_hand(sim, [HandPose(0.5, 0.0, 0.2, yaw)])
        assert sim.q_cmd[5] < -math.radians(340)
        with pytest.raises(MotionError):
            move_hand(sim, [HandPose(0.5, 0.0, 0.2, 4.0)])
        park(sim, PARK)
        assert abs(sim.q_cmd[5]) <= math.pi + 1e-9
        assert np.allclose(current_hand(sim).xyz, PARK.xyz, atol=1e-3)
        move_hand(sim, [HandPose(0.5, 0.0, 0.2, 4.0)])  # the wrist turns freely again
    finally:
        p.disconnect(cid)
