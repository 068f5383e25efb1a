"""Depth captures of embedded states (shared by tests/geometry/test_depth.py and bench_depth.py).

A state is laid out by :func:`knotplan.geometry.embed.embed` (the default rope layout), turned by a
seeded angle about the table normal, moved to the work area and rendered as a 6 mm tube with the
pybullet depth camera of :mod:`knotplan.sim.camera` looking down from ``height``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
import pybullet as p

from knotplan.core.diagram import Diagram
from knotplan.geometry.capture import Capture
from knotplan.geometry.embed import EmbedWarning, embed
from knotplan.sim.camera import (
    REALSENSE_D415,
    DepthCamera,
    add_table,
    add_tube,
    look_down_pose,
    render_depth,
)

WORK_AREA = (0.55, 0.0)
HEIGHT = 0.75  # m: camera above the table


@dataclass
class Scene:
    """One headless client with a table and a reusable tube."""

    client: int
    body: int | None = None

    @classmethod
    def open(cls) -> Scene:
        client = p.connect(p.DIRECT)
        add_table(client)
        return cls(client)

    def close(self) -> None:
        p.disconnect(self.client)


def camera_for_noise(noise_mm: float, height: float = HEIGHT, cam=REALSENSE_D415) -> DepthCamera:
    """The D415-like camera with ``noise_mm`` standard deviation at the table (``height`` away)."""
    return replace(cam, noise_at_1m=noise_mm * 1e-3 / height**2)


def placed_chain(
    d: Diagram, rng: np.random.Generator, scale: float = 1.0, max_length: float | None = None
) -> np.ndarray:
    """The embedded chain of ``d`` (``max_length``: see ``embed``), its layout scaled by
    ``scale`` in the table plane (heights kept), turned by a random angle and centred on the
    work area."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EmbedWarning)
        chain = embed(d, max_length=max_length)
    a = rng.uniform(0, 2 * math.pi)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    xy = scale * (chain[:, :2] - chain[:, :2].mean(axis=0)) @ rot.T + np.asarray(WORK_AREA)
    xy += rng.uniform(-0.01, 0.01, 2)
    return np.c_[xy, chain[:, 2]]


def capture(
    scene: Scene, chain: np.ndarray, cam: DepthCamera, rng: np.random.Generator | None
) -> Capture:
    """Render ``chain`` as a rope and take one depth frame from above the work area."""
    if scene.body is not None:
        p.removeBody(scene.body, physicsClientId=scene.client)
    scene.body = add_tube(scene.client, chain)
    return render_depth(scene.client, cam, look_down_pose(WORK_AREA, HEIGHT), rng)
