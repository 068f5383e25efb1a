"""Depth recognition on rendered captures: states read back, hard cases refused (never wrong)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from click.testing import CliRunner
from depth_scenes import Scene, camera_for_noise, capture, placed_chain
from geom_states import OVERHAND, kink_chain, state

from knotplan.cli import main
from knotplan.core.canonical import canonical_code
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


# -- merged junctions, ends against strands, raised over strands ----------------------------------
def _poly(*parts, step=0.002) -> np.ndarray:
    """Waypoints and (N,2) pieces joined and resampled every ``step`` (table xy)."""
    xy = np.vstack([np.atleast_2d(np.asarray(q, float)) for q in parts])
    xy = xy[np.r_[True, np.hypot(*np.diff(xy, axis=0).T) > 1e-9]]
    arc = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    s = np.linspace(0, arc[-1], int(arc[-1] / step) + 1)
    return np.c_[np.interp(s, arc, xy[:, 0]), np.interp(s, arc, xy[:, 1])]


def _arc(c, rad, a0, a1, n=40) -> np.ndarray:
    a = np.linspace(a0, a1, n)
    return np.c_[c[0] + rad * np.cos(a), c[1] + rad * np.sin(a)]


def _raise(xy, at, half=0.02, lo=0, hi=None) -> np.ndarray:
    """Centre heights: on the table, raised one diameter (cosine, +-``half`` along the rope)
    around the point of ``xy[lo:hi]`` nearest each of ``at``."""
    arc = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    z = np.full(len(xy), 0.006)
    for c, a, b in at:
        i = a + int(np.argmin(np.hypot(*(xy[a:b] - c).T)))
        t = np.clip(np.abs(arc - arc[i]) / half, 0, 1)
        z = np.maximum(z, 0.006 + 0.012 * 0.5 * (1 + np.cos(np.pi * t)))
    return z


def _hook(tip_y: float) -> np.ndarray:
    """A strand along x, a loop, and the rope's end coming back down towards it (y = tip_y)."""
    return _poly(
        (0.40, 0.0),
        (0.70, 0.0),
        _arc((0.70, 0.07), 0.07, -math.pi / 2, math.pi / 2),
        (0.55, 0.14),
        (0.55, tip_y),
    )


@pytest.mark.parametrize("over", [(True, True), (True, False), (False, True)])
def test_two_crossings_closer_than_their_junctions(scene, over) -> None:
    # the rope comes back over/under a strand twice, 25 mm apart, around a tight U: the two
    # skeleton junctions are one cluster of six strands, resolved by straight continuation
    x1, x2 = 0.55, 0.575
    xy = _poly(
        (0.40, 0.0),
        (0.70, 0.0),
        _arc((0.70, 0.06), 0.06, -math.pi / 2, math.pi / 2),
        (x1, 0.12),
        (x1, -0.03),
        _arc(((x1 + x2) / 2, -0.03), (x2 - x1) / 2, math.pi, 2 * math.pi),
        (x2, 0.08),
    )
    first = int(np.argmin(np.hypot(*(xy - (0.64, 0.0)).T)))  # points before this: the strand
    at = [
        ((x, 0.0), first + 10, len(xy)) if o else ((x, 0.0), 0, first)
        for x, o in zip((x1, x2), over, strict=True)
    ]
    chain = np.c_[xy, _raise(xy, at)]
    frame = capture(scene, chain, CAM, np.random.default_rng(3))
    res = _read(frame, initial_end=tuple(chain[0, :2]))
    assert res.state == recognize(chain) and res.state.n == 2
    assert len(res.crossings_px) == 2


def test_rope_end_pressed_against_a_strand(scene) -> None:
    # the end 3 mm into the strand's side (the two merge in the mask: a junction of three)
    chain = np.c_[_hook(0.009), np.full(len(_hook(0.009)), 0.006)]
    frame = capture(scene, chain, CAM, np.random.default_rng(4))
    res = _read(frame, initial_end=tuple(chain[0, :2]))
    assert res.state == recognize(chain) and res.state.n == 0
    # the end climbing onto the strand and stopping on it: the tip may or may not pass the
    # strand's centre line (a crossing or none): refused
    xy = _hook(-0.003)
    z = np.full(len(xy), 0.006)
    tip = (np.arange(len(xy)) > len(xy) // 2) & (xy[:, 1] < 0.03)
    z[tip] = 0.006 + 0.012 * np.clip((0.03 - xy[tip, 1]) / 0.018, 0, 1)
    frame = capture(scene, np.c_[xy, z], CAM, np.random.default_rng(4))
    with pytest.raises(RecognitionError, match=r"pixel \(\d+, \d+\)"):
        _read(frame)


def test_raised_over_strand_and_stacked_end(scene) -> None:
    # an over strand held up 90 mm either side of its crossing (more than a diameter for 45
    # mm) hangs from it: read
    xy = _poly(
        (0.40, 0.0), (0.62, 0.0), _arc((0.62, 0.06), 0.06, -math.pi / 2, math.pi), (0.56, -0.06)
    )
    chain = np.c_[xy, _raise(xy, [((0.56, 0.0), 150, len(xy))], half=0.09)]
    frame = capture(scene, chain, CAM, np.random.default_rng(5))
    assert _read(frame, initial_end=tuple(chain[0, :2])).state == recognize(chain)
    # an end folded back to lie on its own strand for 60 mm: hidden, refused
    a = _poly((0.40, 0.0), (0.70, 0.0))
    b = _poly((0.70, 0.0), (0.64, 0.0))[1:]
    folded = np.vstack([np.c_[a, np.full(len(a), 0.006)], np.c_[b, np.full(len(b), 0.018)]])
    frame = capture(scene, folded, CAM, np.random.default_rng(5))
    with pytest.raises(RecognitionError, match="stacked"):
        _read(frame)


# -- the ridge followed where the mask loses it (knotplan.geometry.depth.ridge) ------------------
def _dip(xy, at, depth, half=0.01) -> np.ndarray:
    """Centre heights on the table, lowered by ``depth`` (cosine, +-``half`` along the rope)
    at the point of ``xy`` nearest ``at``: the rope's top dips below the mask level there."""
    arc = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    i = int(np.argmin(np.hypot(*(xy - at).T)))
    t = np.clip(np.abs(arc - arc[i]) / half, 0, 1)
    return 0.006 - depth * 0.5 * (1 + np.cos(np.pi * t))


def test_strand_cut_in_the_mask_is_followed(scene) -> None:
    # a bent strand whose top dips to 8 mm for 6 mm (below the 9.6 mm mask level, as a settled
    # rope's link joint does): the skeleton has four ends; the ridge between the two facing
    # ends is above half a diameter, so they are one strand
    xy = _poly((0.40, 0.0), (0.55, 0.0), _arc((0.55, 0.05), 0.05, -math.pi / 2, 0), (0.6, 0.15))
    chain = np.c_[xy, _dip(xy, (0.48, 0.0), 0.005)]
    frame = capture(scene, chain, CAM, np.random.default_rng(8))
    res = _read(frame)
    assert res.state.n == 0
    length = np.hypot(*np.diff(res.chain[:, :2], axis=0).T).sum()
    assert abs(length - np.hypot(*np.diff(xy, axis=0).T).sum()) < 0.02


def test_under_strand_pressed_down_beside_the_over_strand(scene) -> None:
    # a kink whose under strand dips below the mask level just beside the over strand (cut off
    # from the crossing in the mask): the ridge from the cut end runs under the raised strand
    xy = kink_chain(400)[:, :2] * 1.2 + [0.55, 0.0]
    pas = find_passages(xy)
    arc = pas.arc
    hump = np.clip(np.cos((arc - pas.s[0]) / 0.025 * np.pi / 2), 0, None)
    hump[np.abs(arc - pas.s[0]) > 0.025] = 0.0
    z = 0.006 + 0.012 * hump
    under = pas.s[1]
    i = int(np.argmin(np.abs(arc - under - 0.014)))  # 14 mm past the crossing
    z -= 0.006 - _dip(xy, xy[i], 0.005, half=0.008)
    chain = np.c_[xy, z]
    frame = capture(scene, chain, CAM, np.random.default_rng(9))
    assert _read(frame, initial_end=tuple(chain[0, :2])).state == recognize(chain)


def _loop_frame(name: str):
    """Recognise the loop camera frame ``tests/geometry/data/NAME.npz`` (depth in m or mm)."""
    data = np.load(Path(__file__).parent / "data" / f"{name}.npz")
    depth = data["depth_mm"] / 1000.0 if "depth_mm" in data else data["depth"]
    return recognize_depth(depth, data["K"], data["pose"])


def test_tail_folded_back_on_itself() -> None:
    # a frame of the closed loop's camera (seed 270, after C_T+(2,r,U,ccw); millimetres, as
    # real cameras save them, cropped round the rope with the principal point moved): the T
    # tail is folded into a hairpin whose arms touch near the bend, so its skeleton forks into
    # the arm to the tip and a spur to the bend. One rope has two ends: the spur is cut
    res = _loop_frame("folded_tail")
    codes = {canonical_code(res.state), canonical_code(res.state.reversed())}
    assert "po:1U2L1L2U:--:1" in codes  # the link centres' reading (no hint: either way round)


def test_tip_against_a_strand_is_refused() -> None:
    # a frame of the closed loop's camera (held-out seed 287, after a failed R_I+ and the I tip
    # laid out; millimetres, cropped): the I tip lies in a hairpin beside its other arm, raised
    # on that arm's flank, 14 mm from where the two merge. From above that is a crossing whose
    # one strand ends a diameter past it; the link centres read no crossing there. Whether
    # the end crosses cannot be seen, so the frame is refused, naming the place
    with pytest.raises(RecognitionError, match=r"rope end 14 mm from the crossing at pixel \("):
        _loop_frame("tip_by_strand")


def test_overhand_whose_tail_bends_under_the_strand() -> None:
    # the loop's camera after the overhand's last move (tuning seed 6, cropped, metres): the T
    # tail passes under the strand laid across it and bends by about 100 degrees there. The
    # over strand passes straight, so the tail's stubs lie on its two sides: a crossing
    res = _loop_frame("overhand_bent_under")
    assert canonical_code(res.state.reversed()) == "po:1U2L3U1L2U3L:---:1"  # the link centres'
