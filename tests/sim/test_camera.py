"""The pybullet depth camera: geometry of the depth buffer conversion, range, noise, poses."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from knotplan.sim.camera import (
    REALSENSE_D415,
    SENZ3D,
    add_table,
    hand_camera_pose,
    look_down_pose,
    render_depth,
)


@pytest.fixture(scope="module")
def client():
    c = p.connect(p.DIRECT)
    add_table(c)
    yield c
    p.disconnect(c)


def _heights(frame) -> np.ndarray:
    v, u = np.nonzero(frame.depth > 0)
    z = frame.depth[v, u].astype(float)
    K = frame.K
    cam = np.c_[(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z]
    return cam @ frame.pose[:3, :3].T + frame.pose[:3, 3]


def test_table_reads_back_flat(client) -> None:
    cam = REALSENSE_D415.noiseless()
    frame = render_depth(client, cam, look_down_pose((0.5, 0.05), 0.8, yaw=0.3))
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    pts = _heights(frame)
    assert len(pts) > 0.95 * 640 * 480
    assert np.abs(pts[:, 2]).max() < 1e-3  # depth buffer -> metres, pinhole back-projection


def test_sphere_lands_where_it_is(client) -> None:
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=0.02, physicsClientId=client)
    body = p.createMultiBody(0, -1, vis, basePosition=(0.6, -0.1, 0.02), physicsClientId=client)
    try:
        frame = render_depth(client, REALSENSE_D415.noiseless(), look_down_pose((0.55, 0.0), 0.7))
        pts = _heights(frame)
        top = pts[np.argmax(pts[:, 2])]
        assert abs(top[2] - 0.04) < 1.5e-3
        assert np.hypot(top[0] - 0.6, top[1] + 0.1) < 4e-3
    finally:
        p.removeBody(body, physicsClientId=client)


def test_range_and_noise(client) -> None:
    pose = look_down_pose((0.55, 0.0), 1.2)
    far = render_depth(client, SENZ3D, pose, np.random.default_rng(0))
    assert (far.depth == 0).all()  # the Senz3D reads to 1.0 m only
    cam = REALSENSE_D415
    frame = render_depth(client, cam, pose, np.random.default_rng(1))
    z = _heights(frame)[:, 2]
    assert 0.9 * cam.noise_at_1m * 1.44 < z.std() < 1.1 * cam.noise_at_1m * 1.44 + 2e-4
    missing = (frame.depth[120:360, 160:480] == 0).mean()  # the table fills the centre
    assert 0.5 * cam.dropout < missing < 3 * cam.dropout


def test_poses_are_rigid() -> None:
    for pose in (look_down_pose((0.5, 0.0), 0.8, 1.0), hand_camera_pose(np.eye(4))):
        r = pose[:3, :3]
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    down = look_down_pose((0.5, 0.0), 0.8)
    assert np.allclose(down[:3, 2], [0, 0, -1])  # the optical axis points at the table
