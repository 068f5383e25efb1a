"""Headless camera images with pybullet's software renderer, JPEG-encoded for logging.

``ER_TINY_RENDERER`` with explicit view and projection matrices works without a display
(the OpenGL renderer returns blank images in ``p.DIRECT``).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
import pybullet as p
from PIL import Image

__all__ = ["Camera", "OVERHEAD", "render", "render_jpeg"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking from ``eye`` at ``target``."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_deg: float = 60.0
    width: int = 320
    height: int = 240
    near: float = 0.05
    far: float = 3.0


#: Overhead view of the rope work area (image up = world +x, away from the robot).
OVERHEAD = Camera(eye=(0.55, 0.0, 1.15), target=(0.55, 0.0, 0.0), up=(1.0, 0.0, 0.0))


def render(client: int, cam: Camera = OVERHEAD) -> np.ndarray:
    """RGB image (H, W, 3) uint8."""
    view = p.computeViewMatrix(cam.eye, cam.target, cam.up, physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(
        cam.fov_deg, cam.width / cam.height, cam.near, cam.far, physicsClientId=client
    )
    _, _, rgba, _, _ = p.getCameraImage(
        cam.width, cam.height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=client
    )
    arr = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
    return arr[:, :, :3].copy()


def render_jpeg(client: int, cam: Camera = OVERHEAD, quality: int = 80) -> bytes:
    """The camera image as JPEG bytes."""
    buf = io.BytesIO()
    Image.fromarray(render(client, cam)).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()
