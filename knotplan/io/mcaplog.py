"""MCAP logs of simulated executions, and a tolerant reader for replay.

Written with the ``mcap`` package: zstd-compressed chunks, message indexes, summary section
with statistics. The topics a Foxglove user views use Foxglove's own schemas from the
``foxglove-sdk`` package (protobuf message encoding, the schema's file descriptor set in the
file); knotplan's own records are JSON with a JSON Schema. Topics:

=================  ===========================  ==============================================
topic              schema                       content
=================  ===========================  ==============================================
``/tf``            ``foxglove.FrameTransform``  one message per arm link pose (parent
                                                ``world``), at the logging rate
``/rope``          ``foxglove.SceneUpdate``     entity ``rope``: a sphere per link centre and a
                                                line strip through them
``/camera``        ``foxglove.CompressedImage`` JPEG from the overhead camera, frame ``camera``
``/log``           ``foxglove.Log``             human-readable progress lines
``/depth``         ``foxglove.RawImage``        camera perception: depth frame (32FC1 metres)
                                                after each move, frame ``depth_camera``
``/depth_info``    ``knotplan.DepthInfo``       its K, camera-to-table pose, recovered chain
``/steps``         ``knotplan.Step``            one per executed move (see :data:`STEP_SCHEMA`)
``/rope_points``   ``knotplan.RopePoints``      raw link centres at every step boundary
=================  ===========================  ==============================================

A metadata record ``knotplan`` carries the plan (JSON list of moves), costs, seed and
versions, and a record ``knotplan.outcome`` written when the run ends carries ``success``
(``true``/``false``) and the ``final`` state code (all values are strings, as MCAP requires).
The reader decodes the protobuf topics it needs (``/camera``, ``/log``) with
``mcap-protobuf-support`` from the schema stored in the file.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import zstandard
from foxglove import messages as fm
from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory

from knotplan.errors import KnotplanError
from knotplan.inputs import load_json_bounded

__all__ = [
    "OUTCOME_RECORD",
    "LogReadResult",
    "LoggedStep",
    "McapLogger",
    "STEP_SCHEMA",
    "ROPE_POINTS_SCHEMA",
    "read_log",
    "summary_stats",
]

#: Name of the metadata record written when a run ends.
OUTCOME_RECORD = "knotplan.outcome"

_TIME = {
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
#: ``knotplan.Step``: one executed move. ``step`` counts from 0 over all attempts;
#: ``attempt`` counts retries of the same plan position; ``expected``/``recognized`` are state
#: codes (the recognizer's canonical code; empty string when recognition failed);
#: ``crossings`` is the number of crossings seen in the projected rope; ``points`` are the
#: link centres (m, world, ordered from the initial endpoint) right after the move settled.
STEP_SCHEMA: dict[str, Any] = {
    "title": "knotplan.Step",
    "description": "One executed primitive move and the recognised state after it",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "step": {"type": "integer", "minimum": 0},
        "attempt": {"type": "integer", "minimum": 0},
        "move": {"type": "string"},
        "expected": {"type": "string"},
        "recognized": {"type": "string"},
        "ok": {"type": "boolean"},
        "crossings": {"type": "integer", "minimum": 0},
        "sim_time": {"type": "number"},
        "wall_time": {"type": "number"},
        "error": {"type": "string"},
        "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    },
    "required": ["step", "move", "expected", "recognized", "ok"],
}
#: ``knotplan.RopePoints``: link centres at a step boundary (``step`` = -1 for the start).
ROPE_POINTS_SCHEMA: dict[str, Any] = {
    "title": "knotplan.RopePoints",
    "description": "Raw rope link centres (m, world frame) ordered from the initial endpoint",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "step": {"type": "integer"},
        "frame_id": {"type": "string"},
        "points": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    },
    "required": ["step", "points"],
}

#: The camera model of each depth frame on ``/depth`` and the chain recovered from it.
DEPTH_INFO_SCHEMA: dict[str, Any] = {
    "title": "knotplan.DepthInfo",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object"},
        "step": {"type": "integer"},
        "K": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "pose": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "chain": {
            "type": ["array", "null"],
            "items": {"type": "array", "items": {"type": "number"}},
        },
    },
    "required": ["step", "K", "pose"],
}

#: knotplan's JSON topics: topic -> (schema name, JSON Schema).
_JSON_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "/steps": ("knotplan.Step", STEP_SCHEMA),
    "/rope_points": ("knotplan.RopePoints", ROPE_POINTS_SCHEMA),
    "/depth_info": ("knotplan.DepthInfo", DEPTH_INFO_SCHEMA),
}
#: Foxglove's topics: topic -> message class of ``foxglove.messages`` (protobuf).
_FOXGLOVE_TOPICS = {
    "/tf": fm.FrameTransform,
    "/rope": fm.SceneUpdate,
    "/camera": fm.CompressedImage,
    "/log": fm.Log,
    "/depth": fm.RawImage,
}
_LEVELS = {2: fm.LogLevel.Info, 3: fm.LogLevel.Warning, 4: fm.LogLevel.Error}

LOG_INFO = 2
LOG_WARNING = 3
LOG_ERROR = 4


def _stamp(t: float) -> dict[str, int]:
    ns = _ns(t)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _timestamp(t: float) -> fm.Timestamp:
    ns = _ns(t)
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def _points_list(points: np.ndarray) -> list[list[float]]:
    return [[round(float(v), 6) for v in row] for row in np.asarray(points, dtype=float)]


_IDENTITY = fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_ROPE_BLUE = fm.Color(r=0.1, g=0.4, b=0.9, a=1.0)


class McapLogger:
    """Writes one execution log. Use as a context manager, or call :meth:`close`.

    Times are simulation seconds (``t``); MCAP log/publish times are those in nanoseconds.
    """

    def __init__(self, path: str | Path | IO[bytes], *, chunk_size: int = 256 * 1024):
        self._own = not hasattr(path, "write")
        self._stream: IO[bytes] = open(path, "wb") if self._own else path  # type: ignore[arg-type]
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="knotplan.io.mcaplog")
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for topic, (name, schema) in _JSON_TOPICS.items():
            data = json.dumps(schema).encode()
            self._register(topic, name, "jsonschema", data, "json")
        for topic, cls in _FOXGLOVE_TOPICS.items():
            s = cls.get_schema()
            self._register(topic, s.name, s.encoding, s.data, "protobuf")
        self._closed = False

    def _register(self, topic: str, name: str, encoding: str, data: bytes, msg_enc: str) -> None:
        sid = self._writer.register_schema(name=name, encoding=encoding, data=data)
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding=msg_enc, schema_id=sid
        )
        self._seq[topic] = 0

    def __enter__(self) -> McapLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _add(self, topic: str, t: float, data: bytes) -> None:
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=_ns(t),
            publish_time=_ns(t),
            sequence=self._seq[topic],
            data=data,
        )
        self._seq[topic] += 1

    def _write(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        self._add(topic, t, json.dumps(msg, separators=(",", ":")).encode())

    def metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add a metadata record; non-string values are JSON-encoded."""
        self._writer.add_metadata(
            name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}
        )

    def transforms(
        self, t: float, frames: Iterable[tuple[str, str, Sequence[float], Sequence[float]]]
    ) -> None:
        """``(parent, child, xyz, quaternion xyzw)`` tuples on ``/tf``."""
        for parent, child, xyz, q in frames:
            x, y, z = map(float, xyz)
            qx, qy, qz, qw = map(float, q)
            msg = fm.FrameTransform(
                timestamp=_timestamp(t),
                parent_frame_id=parent,
                child_frame_id=child,
                translation=fm.Vector3(x=x, y=y, z=z),
                rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw),
            )
            self._add("/tf", t, msg.encode())

    def rope(self, t: float, points: np.ndarray, radius: float) -> None:
        """Rope as a SceneUpdate entity ``rope`` (spheres + line strip) in frame ``world``."""
        xyz = [tuple(map(float, row)) for row in np.asarray(points)]
        size = fm.Vector3(x=2 * radius, y=2 * radius, z=2 * radius)
        spheres = [
            fm.SpherePrimitive(
                pose=fm.Pose(position=fm.Vector3(x=a, y=b, z=c), orientation=_IDENTITY),
                size=size,
                color=_ROPE_BLUE,
            )
            for a, b, c in xyz
        ]
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0), orientation=_IDENTITY),
            thickness=2 * radius,
            points=[fm.Point3(x=a, y=b, z=c) for a, b, c in xyz],
            color=_ROPE_BLUE,
        )
        entity = fm.SceneEntity(
            timestamp=_timestamp(t), frame_id="world", id="rope", spheres=spheres, lines=[line]
        )
        self._add("/rope", t, fm.SceneUpdate(entities=[entity]).encode())

    def image(self, t: float, jpeg: bytes, frame_id: str = "camera") -> None:
        msg = fm.CompressedImage(
            timestamp=_timestamp(t), frame_id=frame_id, data=jpeg, format="jpeg"
        )
        self._add("/camera", t, msg.encode())

    def log(self, t: float, message: str, level: int = LOG_INFO, name: str = "knotplan") -> None:
        msg = fm.Log(
            timestamp=_timestamp(t),
            level=_LEVELS.get(level, fm.LogLevel.Unknown),
            message=message,
            name=name,
        )
        self._add("/log", t, msg.encode())

    def depth(self, t: float, step: int, cap, chain: np.ndarray | None) -> None:
        """A depth frame (``foxglove.RawImage``, 32FC1 metres, frame ``depth_camera``) on
        ``/depth`` and its K, camera-to-table pose and recovered chain on ``/depth_info``."""
        depth = np.ascontiguousarray(cap.depth, dtype="<f4")
        h, w = depth.shape
        msg = fm.RawImage(
            timestamp=_timestamp(t), frame_id="depth_camera", width=w, height=h,
            encoding="32FC1", step=4 * w, data=depth.tobytes(),
        )  # fmt: skip
        self._add("/depth", t, msg.encode())
        info = {
            "timestamp": _stamp(t),
            "step": step,
            "K": np.asarray(cap.K, dtype=float).tolist(),
            "pose": np.asarray(cap.pose, dtype=float).tolist(),
            "chain": None if chain is None else _points_list(chain),
        }
        self._write("/depth_info", t, info)

    def rope_points(self, t: float, step: int, points: np.ndarray) -> None:
        self._write(
            "/rope_points",
            t,
            {
                "timestamp": _stamp(t),
                "step": step,
                "frame_id": "world",
                "points": _points_list(points),
            },
        )

    def step(
        self,
        t: float,
        *,
        step: int,
        move: str,
        expected: str,
        recognized: str,
        ok: bool,
        points: np.ndarray,
        attempt: int = 0,
        crossings: int = 0,
        wall_time: float = 0.0,
        error: str = "",
    ) -> None:
        self._write(
            "/steps",
            t,
            {
                "timestamp": _stamp(t),
                "step": step,
                "attempt": attempt,
                "move": move,
                "expected": expected,
                "recognized": recognized,
                "ok": ok,
                "crossings": crossings,
                "sim_time": t,
                "wall_time": wall_time,
                "error": error,
                "points": _points_list(points),
            },
        )

    def close(self) -> None:
        if self._closed:
            return
        self._writer.finish()
        if self._own:
            self._stream.close()
        self._closed = True


# ---------------------------------------------------------------------------------------------
# reading


@dataclass(frozen=True)
class LoggedStep:
    """A decoded ``/steps`` message."""

    step: int
    attempt: int
    move: str
    expected: str
    recognized: str
    ok: bool
    time: float
    points: np.ndarray = field(repr=False)
    error: str = ""  # why the move failed, as execute reported it ("MoveRefused: ...")


@dataclass(frozen=True)
class LogReadResult:
    """What a (possibly damaged) log held up to where reading stopped.

    ``complete`` is True when the file was read to its footer without error; otherwise
    ``error`` names the exception and ``stopped_at`` is the byte offset just past the last
    record that decoded completely (everything returned came from before it).
    """

    steps: tuple[LoggedStep, ...]
    rope_points: tuple[tuple[int, np.ndarray], ...]
    images: tuple[tuple[float, bytes], ...]
    logs: tuple[str, ...]
    metadata: Mapping[str, Mapping[str, str]]
    message_count: int
    complete: bool
    stopped_at: int
    error: str
    #: ``(step, depth (H,W) float32 m, K, pose, recovered chain or None)`` per logged frame
    depth_frames: tuple[tuple[int, np.ndarray, np.ndarray, np.ndarray, Any], ...] = ()


class _Counting:
    """Non-seekable, unbuffered reader counting the bytes handed to mcap's stream reader."""

    def __init__(self, inner: IO[bytes]):
        self._inner = inner
        self.offset = 0

    def seekable(self) -> bool:
        return False

    def read(self, n: int = -1) -> bytes:
        data = self._inner.read(n)
        self.offset += len(data)
        return data


def read_log(path: str | Path, *, validate_crcs: bool = True) -> LogReadResult:
    """Iterate the log front to back as far as it is readable.

    Uses mcap's streaming reader (no seeking, so the summary section is not needed) with CRC
    validation; any mcap/CRC/decoding error or truncation ends the iteration and is reported
    in the result instead of raised.
    """
    steps: list[LoggedStep] = []
    points: list[tuple[int, np.ndarray]] = []
    images: list[tuple[float, bytes]] = []
    logs: list[str] = []
    metadata: dict[str, dict[str, str]] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    count = 0
    complete = False
    error = ""
    decode = _Decoder()
    frames: list[tuple[str, dict[str, Any]]] = []
    with open(path, "rb") as raw:
        stream = _Counting(raw)
        reader = StreamReader(stream, validate_crcs=validate_crcs)  # type: ignore[arg-type]
        good = 0
        try:
            for record in reader.records:
                good = stream.offset
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    msg = decode(channel, schemas.get(channel.schema_id), record.data)
                    count += 1
                    _collect(channel.topic, msg, record.log_time, steps, points, images, logs)
                    if channel.topic in ("/depth", "/depth_info"):
                        frames.append((channel.topic, msg))
            complete = True
        except (
            McapError,
            LogShapeError,
            ValueError,
            KeyError,
            EOFError,
            OSError,
            struct.error,
            zstandard.ZstdError,
            DecodeError,
        ) as exc:
            error = f"{type(exc).__name__}: {exc}"
        stopped = stream.offset if complete else good
    return LogReadResult(
        tuple(steps),
        tuple(points),
        tuple(images),
        tuple(logs),
        metadata,
        count,
        complete,
        stopped,
        error,
        _depth_frames(frames),
    )


def _depth_frames(frames: list[tuple[str, dict[str, Any]]]) -> tuple:
    """Pair each ``/depth`` image with the ``/depth_info`` written right after it."""
    out = []
    for (ta, img), (tb, info) in zip(frames, frames[1:], strict=False):
        if ta != "/depth" or tb != "/depth_info" or img.get("encoding") != "32FC1":
            continue
        depth = np.frombuffer(bytes(img["data"]), dtype="<f4").reshape(img["height"], img["width"])
        chain = None if info.get("chain") is None else np.array(info["chain"], dtype=float)
        out.append((int(info["step"]), depth, np.array(info["K"]), np.array(info["pose"]), chain))
    return tuple(out)


class LogShapeError(KnotplanError):
    """A log message that is not of the shape knotplan writes on its topic."""


class _Decoder:
    """Message bytes -> dict of the fields the reader uses: JSON as is; the protobuf topics
    the reader needs (``/camera``, ``/log``) through ``mcap-protobuf-support`` with the
    schema in the file; any other message as an empty dict (counted, not decoded)."""

    NEEDED = {
        "/camera": ("data",),
        "/log": ("message",),
        "/depth": ("width", "height", "encoding", "data"),
    }

    def __init__(self) -> None:
        self._factory = DecoderFactory()
        self._decoders: dict[int, Any] = {}

    def __call__(self, channel: Channel, schema: Schema | None, data: bytes) -> dict[str, Any]:
        if channel.message_encoding == "json":
            return load_json_bounded(data, f"message on {channel.topic}", LogShapeError)
        fields = self.NEEDED.get(channel.topic)
        if fields is None or channel.message_encoding != "protobuf" or schema is None:
            return {}
        try:
            if channel.id not in self._decoders:
                self._decoders[channel.id] = self._factory.decoder_for("protobuf", schema)
            msg = self._decoders[channel.id](data)
            return {f: getattr(msg, f) for f in fields}
        except Exception as exc:  # protobuf's decoders raise their own types on bad bytes
            raise LogShapeError(
                f"unexpected {channel.topic} message ({type(exc).__name__}: {exc})"
            ) from None


def _collect(
    topic: str,
    msg: dict[str, Any],
    log_time: int,
    steps: list[LoggedStep],
    points: list[tuple[int, np.ndarray]],
    images: list[tuple[float, bytes]],
    logs: list[str],
) -> None:
    try:
        _collect_one(topic, msg, log_time / 1e9, steps, points, images, logs)
    except (KeyError, TypeError, AttributeError, ValueError, OverflowError, RecursionError) as exc:
        raise LogShapeError(f"unexpected {topic} message ({type(exc).__name__}: {exc})") from None


def _chain(raw: Any) -> np.ndarray:
    """Logged link centres as an (N,3) array (N may be 0)."""
    a = np.array(raw, dtype=float)
    if a.size == 0:
        return np.zeros((0, 3))
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"points of shape {a.shape}, not (N, 3)")
    return a


def _collect_one(topic, msg, t, steps, points, images, logs) -> None:
    if topic == "/steps":
        steps.append(
            LoggedStep(
                step=int(msg["step"]),
                attempt=int(msg.get("attempt", 0)),
                move=str(msg["move"]),
                expected=str(msg["expected"]),
                recognized=str(msg["recognized"]),
                ok=bool(msg["ok"]),
                time=t,
                points=_chain(msg.get("points", [])),
                error=str(msg.get("error", "")),
            )
        )
    elif topic == "/rope_points":
        points.append((int(msg["step"]), _chain(msg["points"])))
    elif topic == "/camera":
        images.append((t, bytes(msg["data"])))
    elif topic == "/log":
        logs.append(str(msg["message"]))


def summary_stats(path: str | Path) -> dict[str, Any]:
    """Summary of a complete log via mcap's seeking reader: counts per topic and chunks."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f, validate_crcs=True).get_summary()
    if summary is None or summary.statistics is None:
        raise McapError(f"{path}: no summary/statistics section")
    stats = summary.statistics
    per_topic = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    return {
        "message_count": stats.message_count,
        "chunk_count": stats.chunk_count,
        "metadata_count": stats.metadata_count,
        "schema_count": stats.schema_count,
        "channel_count": stats.channel_count,
        "per_topic": per_topic,
        "compression": sorted({ci.compression for ci in summary.chunk_indexes}),
    }
