"""Depth frames in the MCAP log: written as foxglove.RawImage + knotplan.DepthInfo, read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from knotplan.geometry.capture import Capture
from knotplan.io.mcaplog import McapLogger, read_log


def test_depth_frames_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    caps = [
        Capture(rng.random((48, 64)).astype(np.float32), np.eye(3) * (i + 1), np.eye(4))
        for i in range(3)
    ]
    chains = [rng.random((10, 3)), None, rng.random((5, 3))]
    path = tmp_path / "d.mcap"
    with McapLogger(path) as lg:
        for i, (cap, chain) in enumerate(zip(caps, chains, strict=True)):
            lg.depth(0.5 * i, i, cap, chain)
    back = read_log(path)
    assert back.complete and len(back.depth_frames) == 3
    for k, ((step, depth, K, pose, chain), cap, want) in enumerate(
        zip(back.depth_frames, caps, chains, strict=True)
    ):
        assert step == k and np.array_equal(depth, cap.depth) and np.allclose(K, cap.K)
        assert np.allclose(pose, cap.pose)
        assert (chain is None) == (want is None)
        if want is not None:
            assert np.allclose(chain, want, atol=1e-6)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    names = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert {"foxglove.RawImage", "knotplan.DepthInfo"} <= names
