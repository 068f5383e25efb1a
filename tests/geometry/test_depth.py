"""Depth recognition on rendered captures: states read back, hard cases refused (never wrong)."""

from __future__ import annotations

import json
import math

import numpy as np
import pybullet as p
import pytest
from click.testing import CliRunner
from depth_scenes import Scene, camera_for_noise, capture, placed_chain
from geom_states import OVERHAND, kink_chain, state

from knotplan.cli import main
from knotplan.geometry.capture import CaptureError, load_capture, save_capture
from knotplan.geometry.depth import recognize_depth
from knotplan.geometry.recognize import RecognitionError, find_passages, recognize

CAM = camera_for_noise(1.0)


@pytest.fixture(scope="module")
def scene():
    s = Scene.open()
    yield s
    s.close()


def _line(a, b, n=200, z=0.006):
    t = np.linspace(0, 1, n)[:, None]
    pts = np.asarray(a, float) + t * (np.asarray(b, float) - np.asarray(a, float))
    return np.c_[pts, np.full(n, z)]


def _read(frame, **kw):
    return recognize_depth(frame.depth, frame.K, frame.pose, **kw)


def test_overhand_with_and_without_hint(scene) -> None:
    d = state(*OVERHAND)
    chain = placed_chain(d, np.random.default_rng(5))
    frame = capture(scene, chain, CAM, np.random.default_rng(5))
    res = _read(frame)
    assert res.state in (d, d.reversed())
    near_origin = min((chain[0], chain[-1]), key=lambda q: math.hypot(q[0], q[1]))
    assert np.hypot(*(res.chain[0, :2] - near_origin[:2])) < 0.01  # the documented rule
    hinted = _read(frame, initial_end=tuple(chain[0, :2]))
    assert hinted.state == d
    assert np.hypot(*(hinted.chain[0, :2] - chain[0, :2])) < 0.01
    assert len(hinted.crossings_px) == 3
    # the recovered chain is the rope's centre line within a few millimetres
    dist = np.hypot(*(hinted.chain[:, None, :2] - chain[None, :, :2]).transpose(2, 0, 1))
    assert np.median(dist.min(axis=1)) < 2e-3
    assert recognize(hinted.chain) == d


def test_straight_rope_and_missing_pixels(scene) -> None:
    frame = capture(scene, _line((0.4, -0.1), (0.7, 0.1)), CAM, np.random.default_rng(1))
    depth = frame.depth.copy()
    depth[::7, :] = 0  # every seventh row without returns
    res = recognize_depth(depth, frame.K, frame.pose)
    assert res.state.n == 0
    assert (
        abs(np.hypot(*(res.chain[-1, :2] - res.chain[0, :2])) - (math.hypot(0.3, 0.2) + 0.012))
        < 6e-3
    )  # tip to tip


def test_rope_leaving_the_image_is_refused(scene) -> None:
    frame = capture(scene, _line((0.55, -0.8), (0.55, 0.2)), CAM, np.random.default_rng(4))
    with pytest.raises(RecognitionError, match="leaves the image"):
        _read(frame)


def test_strands_squeezed_together_are_refused(scene) -> None:
    # a hairpin whose two arms overlap (centres 7 mm apart): one wide strand in the image
    arm = _line((0.45, 0.0), (0.65, 0.0), 100)
    turn = [
        (0.65 + 0.0035 * math.sin(a), 0.0035 * math.cos(a), 0.006)
        for a in np.linspace(0, math.pi, 9)
    ]
    chain = np.vstack([arm + [0, 0.0035, 0], turn, arm[::-1] - [0, 0.0035, 0]])
    frame = capture(scene, chain, CAM, np.random.default_rng(2))
    with pytest.raises(RecognitionError, match=r"pixel \(\d+, \d+\)"):
        _read(frame)


def test_barely_clearing_crossing_is_refused(scene) -> None:
    # one kink; the upper strand 12 mm up reads, 1 mm up (interpenetrating) is refused
    xy = kink_chain(400)[:, :2] * 1.2 + [0.55, 0.0]
    pas = find_passages(xy)
    arc = pas.arc
    hump = np.clip(np.cos((arc - pas.s[0]) / 0.025 * np.pi / 2), 0, None)  # +-25 mm, first pass
    hump[np.abs(arc - pas.s[0]) > 0.025] = 0.0
    for bump, ok in ((0.012, True), (0.001, False)):
        chain = np.c_[xy, 0.006 + bump * hump]
        frame = capture(scene, chain, CAM, np.random.default_rng(3))
        if ok:
            assert _read(frame, initial_end=tuple(chain[0, :2])).state == recognize(chain)
        else:
            with pytest.raises(RecognitionError, match=r"over/under unknown"):
                _read(frame)


def test_arm_in_view(scene) -> None:
    d = state(*OVERHAND)
    chain = placed_chain(d, np.random.default_rng(6))
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=(0.03, 0.03, 0.1), physicsClientId=scene.client
    )
    body = p.createMultiBody(0, -1, vis, basePosition=(0.0, 0.0, 0.1), physicsClientId=scene.client)
    try:
        for xy, ok in (((0.3, 0.3), True), (tuple(chain[len(chain) // 2, :2]), False)):
            p.resetBasePositionAndOrientation(
                body, (*xy, 0.1), (0, 0, 0, 1), physicsClientId=scene.client
            )
            frame = capture(scene, chain, CAM, np.random.default_rng(6))
            if ok:
                assert _read(frame).state in (d, d.reversed())
            else:
                with pytest.raises(RecognitionError, match="arm or gripper"):
                    _read(frame)
    finally:
        p.removeBody(body, physicsClientId=scene.client)


def test_bad_input() -> None:
    with pytest.raises(RecognitionError, match="H x W"):
        recognize_depth(np.zeros(5), np.eye(3), np.eye(4))
    with pytest.raises(RecognitionError, match="no returns"):
        recognize_depth(np.zeros((20, 20)), np.diag([500.0, 500.0, 1.0]), np.eye(4))
    with pytest.raises(RecognitionError, match="rotation"):
        recognize_depth(np.ones((20, 20)), np.eye(3), np.diag([1.0, 1.0, 2.0, 1.0]))


def test_capture_files_and_cli(scene, tmp_path) -> None:
    d = state(*OVERHAND)
    chain = placed_chain(d, np.random.default_rng(7))
    frame = capture(scene, chain, CAM, np.random.default_rng(7))
    save_capture(frame, tmp_path / "c.npz")
    save_capture(frame, tmp_path / "c.png")
    png = load_capture(tmp_path / "c.png")
    assert np.abs(png.depth - frame.depth).max() <= 5e-4 + 1e-6  # millimetre quantisation
    runner = CliRunner()
    hint = f"{chain[0, 0]:.4f},{chain[0, 1]:.4f}"
    codes = []
    for name in ("c.npz", "c.png"):
        out = runner.invoke(
            main,
            [
                "recognize",
                str(tmp_path / name),
                "--json",
                "--initial-end",
                hint,
                "--chain",
                str(tmp_path / "rope.csv"),
            ],
        )
        assert out.exit_code == 0, out.output
        codes.append(json.loads(out.output)["code"])
    chain_out = runner.invoke(main, ["recognize", str(tmp_path / "rope.csv"), "--json"])
    assert codes[0] == codes[1] == json.loads(chain_out.output)["code"]
    (tmp_path / "bad.npz").write_bytes(b"nonsense")
    bad = runner.invoke(main, ["recognize", str(tmp_path / "bad.npz")])
    assert bad.exit_code == 1 and "Traceback" not in bad.output and bad.output.count("\n") == 1
    with pytest.raises(CaptureError, match="missing"):
        np.savez(tmp_path / "k.npz", depth=frame.depth)
        load_capture(tmp_path / "k.npz")
    assert "Example:" in runner.invoke(main, ["recognize", "--help"]).output
