"""MCAP log writer/reader round trip, summary statistics, damaged files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from knotplan.io.mcaplog import McapLogger, read_log, summary_stats


def _write(path: Path, n: int = 40) -> None:
    rng = np.random.default_rng(0)
    with McapLogger(path, chunk_size=8192) as lg:
        lg.metadata("knotplan", {"plan": ["R_I+(1,l,-,ccw)"], "seed": 3, "versions": "x"})
        lg.rope_points(0.0, -1, np.zeros((60, 3)))
        for i in range(n):
            t = 0.1 * i
            lg.transforms(t, [("world", "link_1", (0.0, 0.0, 0.1 * i), (0.0, 0.0, 0.0, 1.0))])
            lg.rope(t, rng.random((60, 3)), 0.006)
            lg.image(t, bytes([255, 216]) + rng.bytes(2000))
            lg.log(t, f"tick {i}")
            if i % 10 == 9:
                pts = np.full((60, 3), float(i))
                lg.step(
                    t,
                    step=i // 10,
                    move=f"m{i}",
                    expected="e",
                    recognized="e",
                    ok=True,
                    points=pts,
                    crossings=1,
                )
                lg.rope_points(t, i // 10, pts)


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path)
    res = read_log(path)
    assert res.complete and res.error == ""
    assert [s.step for s in res.steps] == [0, 1, 2, 3]
    assert res.steps[1].move == "m19" and res.steps[1].ok
    assert np.allclose(res.steps[2].points, 29.0)
    assert [k for k, _ in res.rope_points] == [-1, 0, 1, 2, 3]
    assert len(res.images) == 40 and res.images[0][1][:2] == bytes([255, 216])
    assert res.logs[0] == "tick 0"
    assert res.metadata["knotplan"]["seed"] == "3"
    assert res.stopped_at == path.stat().st_size


def test_summary_statistics_and_mcap_reader(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path)
    stats = summary_stats(path)
    assert stats["compression"] == ["zstd"] and stats["chunk_count"] > 1
    assert stats["per_topic"]["/steps"] == 4 and stats["per_topic"]["/camera"] == 40
    assert stats["metadata_count"] == 1
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        schemas = {ch.topic: sc.name for sc, ch, _ in reader.iter_messages()}
    assert schemas["/tf"] == "foxglove.FrameTransform"
    assert schemas["/rope"] == "foxglove.SceneUpdate"
    assert schemas["/camera"] == "foxglove.CompressedImage"
    assert schemas["/log"] == "foxglove.Log"
    assert schemas["/steps"] == "knotplan.Step"


def test_truncated_file_reads_as_far_as_it_goes(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    res = read_log(cut)
    assert not res.complete and res.error
    assert 0 < res.message_count < 200
    assert 0 < res.stopped_at <= len(data) // 2
    assert all(s.ok for s in res.steps)
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:5])
    res = read_log(tiny)
    assert not res.complete and res.message_count == 0 and res.stopped_at == 0


def test_corrupted_chunk_stops_with_crc_error(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    res = read_log(bad)
    assert not res.complete
    assert res.stopped_at < len(data) // 3 + 8192


def test_foxglove_topics_use_foxglove_schemas_and_decode(tmp_path: Path) -> None:
    """The viewer topics carry Foxglove's own protobuf schemas, and mcap's reader decodes
    every message of the file with them (what Foxglove does on open)."""
    from mcap_protobuf.decoder import DecoderFactory

    path = tmp_path / "run.mcap"
    _write(path, n=12)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        names = {c.topic: reader.get_summary().schemas[c.schema_id].name
                 for c in reader.get_summary().channels.values()}  # fmt: skip
        decoded = {}
        for _schema, channel, _message, msg in reader.iter_decoded_messages(
            topics=["/tf", "/rope", "/camera", "/log"]
        ):
            decoded.setdefault(channel.topic, msg)
    assert names["/tf"] == "foxglove.FrameTransform" and names["/rope"] == "foxglove.SceneUpdate"
    assert names["/camera"] == "foxglove.CompressedImage" and names["/log"] == "foxglove.Log"
    assert decoded["/tf"].child_frame_id == "link_1"
    assert len(decoded["/rope"].entities[0].spheres) == 60
    assert decoded["/camera"].format == "jpeg" and decoded["/camera"].data[:2] == b"\xff\xd8"
    assert decoded["/log"].message == "tick 0"
