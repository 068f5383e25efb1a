"""Depth captures on disk: ``.npz`` (depth, K, pose) or a 16-bit PNG with JSON intrinsics and pose.

Conventions (those of :func:`knotplan.geometry.depth.recognize_depth`): ``depth`` (H,W) metres
along the optical axis, 0 where there is no return; ``K`` 3x3 intrinsics; ``pose`` 4x4
camera-to-table transform, camera x right, y down, z forward, table top z = 0, z up.

- ``.npz``: arrays ``depth``, ``K``, ``pose`` (read with ``allow_pickle=False``).
- ``.png``: one 16-bit channel in depth units (``depth_scale`` metres per unit, 0.001 = mm, the
  RealSense and Azure Kinect default), 0 = no return; intrinsics JSON ``{"K": [[...]]}`` or
  ``{"fx", "fy", "cx", "cy"}`` (``ppx``/``ppy`` accepted for cx/cy, optional ``width``/``height``
  checked against the image, optional ``depth_scale``); pose JSON ``{"pose": [[...]]}`` or the bare
  4x4 list (row-major).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from knotplan.errors import KnotplanError

__all__ = ["Capture", "CaptureError", "load_capture", "save_capture"]


class CaptureError(KnotplanError):
    """A capture file that is missing, unreadable or not a depth image with K and pose."""


@dataclass(frozen=True)
class Capture:
    """One depth frame: ``depth`` (H,W) float32 m (0 = no return), ``K`` 3x3, ``pose`` 4x4."""

    depth: np.ndarray
    K: np.ndarray
    pose: np.ndarray


def _checked(depth, K, pose, where: str) -> Capture:
    try:
        depth = np.asarray(depth, dtype=np.float32)
        K = np.asarray(K, dtype=np.float64)
        pose = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CaptureError(f"{where}: not numeric arrays: {exc}") from None
    if depth.ndim != 2:
        raise CaptureError(f"{where}: depth must be an H x W image, got shape {depth.shape}")
    if K.shape != (3, 3) or pose.shape != (4, 4):
        raise CaptureError(f"{where}: K must be 3x3 and pose 4x4, got {K.shape}, {pose.shape}")
    if not (np.isfinite(K).all() and np.isfinite(pose).all()):
        raise CaptureError(f"{where}: K and pose must be finite")
    return Capture(depth, K, pose)


def _json(path: Path, what: str):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CaptureError(f"{path}: {exc.strerror or exc} ({what})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CaptureError(f"{path}: not JSON: {exc}") from None


def _intrinsics(obj, path: Path, shape) -> tuple[np.ndarray, float | None]:
    if not isinstance(obj, dict):
        raise CaptureError(f"{path}: intrinsics must be a JSON object")
    try:
        if "K" in obj:
            K = np.asarray(obj["K"], dtype=float)
        else:
            cx = obj["cx"] if "cx" in obj else obj["ppx"]
            cy = obj["cy"] if "cy" in obj else obj["ppy"]
            K = np.array([[obj["fx"], 0, cx], [0, obj["fy"], cy], [0, 0, 1]], dtype=float)
    except KeyError as exc:
        raise CaptureError(f"{path}: intrinsics need K or fx, fy, cx, cy (missing {exc})") from None
    except (TypeError, ValueError) as exc:
        raise CaptureError(f"{path}: bad intrinsics: {exc}") from None
    for key, n in (("width", shape[1]), ("height", shape[0])):
        if key in obj and int(obj[key]) != n:
            raise CaptureError(f"{path}: {key} {obj[key]} does not match the image ({n})")
    scale = obj.get("depth_scale")
    return K, (float(scale) if scale is not None else None)


def load_capture(
    path: str | Path,
    *,
    intrinsics: str | Path | None = None,
    pose: str | Path | None = None,
    depth_scale: float | None = None,
) -> Capture:
    """Read a capture (``.npz``, or ``.png`` with ``intrinsics`` and ``pose`` JSON files, by
    default ``<stem>.intrinsics.json`` and ``<stem>.pose.json`` beside the image)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in ("depth", "K", "pose") if k not in z]
                if missing:
                    raise CaptureError(f"{path}: missing array(s) {', '.join(missing)}")
                return _checked(z["depth"], z["K"], z["pose"], str(path))
        except OSError as exc:
            raise CaptureError(f"{path}: {exc.strerror or exc}") from None
        except ValueError as exc:
            raise CaptureError(f"{path}: cannot read: {exc}") from None
    if suffix != ".png":
        raise CaptureError(f"{path}: unknown capture type {suffix!r} (.npz, or .png with JSON)")
    intrinsics = intrinsics or path.with_name(path.stem + ".intrinsics.json")
    pose = pose or path.with_name(path.stem + ".pose.json")
    try:
        with Image.open(path) as im:
            raw = np.asarray(im)
    except OSError as exc:
        raise CaptureError(f"{path}: cannot read image: {exc}") from None
    if raw.ndim != 2 or raw.dtype not in (np.uint16, np.int32, np.uint8):
        raise CaptureError(
            f"{path}: expected one 16-bit depth channel, got {raw.dtype} {raw.shape}"
        )
    K, json_scale = _intrinsics(_json(Path(intrinsics), "intrinsics"), Path(intrinsics), raw.shape)
    scale = depth_scale if depth_scale is not None else (json_scale or 0.001)
    p = _json(Path(pose), "pose")
    p = p.get("pose") if isinstance(p, dict) else p
    return _checked(raw.astype(np.float32) * np.float32(scale), K, p, str(pose))


def save_capture(cap: Capture, path: str | Path) -> list[Path]:
    """Write ``.npz``, or ``.png`` (mm) with ``<stem>.intrinsics.json`` and ``<stem>.pose.json``."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        np.savez_compressed(path, depth=cap.depth, K=cap.K, pose=cap.pose)
        return [path]
    if path.suffix.lower() != ".png":
        raise CaptureError(f"{path}: unknown capture type (use .npz or .png)")
    mm = np.rint(np.asarray(cap.depth, dtype=np.float64) * 1000.0)
    Image.fromarray(np.clip(mm, 0, 65535).astype(np.uint16)).save(path)
    k_path = path.with_name(path.stem + ".intrinsics.json")
    p_path = path.with_name(path.stem + ".pose.json")
    h, w = cap.depth.shape
    k_path.write_text(
        json.dumps({"K": np.asarray(cap.K).tolist(), "width": w, "height": h, "depth_scale": 0.001})
    )
    p_path.write_text(json.dumps({"pose": np.asarray(cap.pose).tolist()}))
    return [path, k_path, p_path]
