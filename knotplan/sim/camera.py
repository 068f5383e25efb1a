"""Headless camera images with pybullet's software renderer: RGB for logging, depth for perception.

``ER_TINY_RENDERER`` with explicit view and projection matrices works without a display
(the OpenGL renderer returns blank images in ``p.DIRECT``).

The depth camera (:class:`DepthCamera`) is a pinhole model with the conventions of
``knotplan.geometry.depth``: intrinsics ``K`` (pixel centres at integer coordinates), a 4x4
camera-to-table ``pose`` whose camera frame has x right, y down, z forward, and depth in metres
along the optical axis with 0 where there is no return. pybullet's depth buffer is non-linear
(``d`` in [0, 1]); it is converted with ``z = far*near / (far - (far - near)*d)``. Sensor effects
are drawn from a generator passed in: Gaussian noise growing with the square of the distance (as
stereo and time-of-flight cameras do), readings outside the working range dropped, random missing
pixels, and extra dropout at depth edges (the "flying pixel" filter of real cameras). Presets:
:data:`REALSENSE_D415` and :data:`SENZ3D` (the paper's hand camera); see ``docs/perception.md``.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, replace

import numpy as np
import pybullet as p
from PIL import Image

from knotplan.geometry.capture import Capture

__all__ = [
    "Camera",
    "DepthCamera",
    "OVERHEAD",
    "REALSENSE_D415",
    "SENZ3D",
    "add_tube",
    "tube_mesh",
    "add_table",
    "hand_camera_pose",
    "look_down_pose",
    "render",
    "render_depth",
    "render_jpeg",
]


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


# -- depth camera ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class DepthCamera:
    """A depth sensor: resolution, horizontal field of view, working range and noise.

    ``noise_at_1m`` is the depth noise standard deviation (m) at 1 m, scaled by distance squared;
    ``dropout`` the fraction of pixels with no return; ``edge_dropout`` the chance that a pixel
    on a depth edge (a jump above ``edge_jump`` to a neighbour) has no return.
    """

    width: int = 640
    height: int = 480
    hfov_deg: float = 65.0
    min_range: float = 0.16
    max_range: float = 3.0
    noise_at_1m: float = 0.001
    dropout: float = 0.01
    edge_dropout: float = 0.3
    edge_jump: float = 0.008

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsics (square pixels, principal point at the image centre)."""
        f = (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        return np.array(
            [[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]]
        )

    def noiseless(self) -> DepthCamera:
        return replace(self, noise_at_1m=0.0, dropout=0.0, edge_dropout=0.0)


#: An Intel RealSense D415-like camera (1280x720 native; 640x480 mode, 65 deg, ~1 mm at 1 m).
REALSENSE_D415 = DepthCamera()
#: A Creative Senz3D-like time-of-flight camera (320x240, 74 deg, 0.15-1.0 m), the paper's.
SENZ3D = DepthCamera(
    width=320, height=240, hfov_deg=74.0, min_range=0.15, max_range=1.0, noise_at_1m=0.003
)


def look_down_pose(centre: tuple[float, float], height: float, yaw: float = 0.0) -> np.ndarray:
    """Camera-to-table pose of a camera ``height`` above ``centre`` looking straight down.

    With ``yaw`` 0 the image's right (camera x) is table -y and image down (camera y) is -x, so
    the robot base (at smaller x) is at the bottom of the image.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    pose = np.eye(4)
    pose[:3, 0] = [-s, -c, 0.0]
    pose[:3, 1] = [-c, s, 0.0]
    pose[:3, 2] = [0.0, 0.0, -1.0]
    pose[:3, 3] = [centre[0], centre[1], height]
    return pose


#: Camera offset on the hand (in the TCP frame: z along the fingers, pointing down at the table).
HAND_OFFSET = (0.0, 0.07, -0.10)


def hand_camera_pose(tcp: np.ndarray, offset: tuple[float, float, float] = HAND_OFFSET):
    """Camera-to-table pose of a camera fixed on the hand, looking along the TCP's z axis."""
    cam = np.eye(4)
    cam[:3, 3] = offset
    return np.asarray(tcp, dtype=float) @ cam


def _view_projection(cam: DepthCamera, pose: np.ndarray, near: float, far: float):
    gl = np.asarray(pose, dtype=float) @ np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL: y up, -z fwd
    view = np.linalg.inv(gl)
    K = cam.K
    w, h = cam.width, cam.height
    proj = np.zeros((4, 4))
    proj[0, 0] = 2 * K[0, 0] / w
    proj[1, 1] = 2 * K[1, 1] / h
    proj[0, 2] = 1 - 2 * (K[0, 2] + 0.5) / w
    proj[1, 2] = 2 * (K[1, 2] + 0.5) / h - 1
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2 * far * near / (far - near)
    proj[3, 2] = -1.0
    return view.T.ravel().tolist(), proj.T.ravel().tolist()


def render_depth(
    client: int,
    cam: DepthCamera,
    pose: np.ndarray,
    rng: np.random.Generator | None = None,
) -> Capture:
    """A depth image from ``pose`` (camera-to-table) with the sensor effects drawn from ``rng``.

    Without ``rng`` the image is noise-free (but still limited to the working range).
    """
    near, far = 0.5 * cam.min_range, cam.max_range * 1.5
    view, proj = _view_projection(cam, pose, near, far)
    _, _, _, zbuf, _ = p.getCameraImage(
        cam.width,
        cam.height,
        view,
        proj,
        renderer=p.ER_TINY_RENDERER,
        flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
    )
    d = np.asarray(zbuf, dtype=np.float64).reshape(cam.height, cam.width)
    z = far * near / (far - (far - near) * d)
    valid = (d < 1.0) & (z >= cam.min_range) & (z <= cam.max_range)
    if rng is not None:
        valid &= _returns(z, cam, rng)
        z = z + rng.standard_normal(z.shape) * cam.noise_at_1m * z**2
    return Capture(np.where(valid, z, 0.0).astype(np.float32), cam.K, np.asarray(pose, float))


def _returns(z: np.ndarray, cam: DepthCamera, rng: np.random.Generator) -> np.ndarray:
    """Pixels that return a reading: random dropout, more at depth edges."""
    jump = np.zeros(z.shape, dtype=bool)
    dv = np.abs(np.diff(z, axis=0)) > cam.edge_jump
    du = np.abs(np.diff(z, axis=1)) > cam.edge_jump
    jump[1:] |= dv
    jump[:-1] |= dv
    jump[:, 1:] |= du
    jump[:, :-1] |= du
    u = rng.random(z.shape)
    return (u >= cam.dropout) & ~(jump & (u < cam.dropout + cam.edge_dropout))


# -- scenes for rendering point chains ------------------------------------------------------------
def add_table(client: int, half=(0.6, 0.7, 0.02), centre=(0.45, 0.0, -0.02)) -> int:
    """A static visual box whose top face is the table plane z = 0."""
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    return p.createMultiBody(0, -1, vis, basePosition=centre, physicsClientId=client)


def tube_mesh(
    points: np.ndarray, radius: float = 0.006, spacing: float = 0.002, sides: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V,3) and triangles (T,3) of a tube of ``radius`` along a 3D chain, rings every
    ``spacing`` m with ``sides`` sides (sagitta ``radius * (1 - cos(pi / sides))``, 0.11 mm),
    closed by hemispherical caps. Both windings are listed, so no face is culled."""
    pts = np.asarray(points, dtype=float)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    n = max(2, int(math.ceil(arc[-1] / spacing)) + 1)
    s = np.linspace(0.0, arc[-1], n)
    c = np.stack([np.interp(s, arc, pts[:, k]) for k in range(3)], axis=1)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.where(np.abs(t[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    nrm = np.cross(t, ref)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    bin_ = np.cross(t, nrm)
    cap = np.radians([30.0, 60.0])
    rings_c = [c[0] - radius * np.sin(a) * t[0] for a in cap[::-1]] + list(c)
    rings_c += [c[-1] + radius * np.sin(a) * t[-1] for a in cap]
    rad = [radius * np.cos(a) for a in cap[::-1]] + [radius] * n + [radius * np.cos(a) for a in cap]
    idx = [0, 0] + list(range(n)) + [n - 1, n - 1]
    phi = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    ring = (
        np.cos(phi)[None, :, None] * nrm[idx][:, None]
        + np.sin(phi)[None, :, None] * bin_[idx][:, None]
    )
    verts = np.asarray(rings_c)[:, None] + np.asarray(rad)[:, None, None] * ring
    verts = verts.reshape(-1, 3)
    m = len(rings_c)
    tips = np.array([c[0] - radius * t[0], c[-1] + radius * t[-1]])
    verts = np.vstack([verts, tips])
    a = np.arange(m - 1)[:, None] * sides + np.arange(sides)[None]
    b = np.arange(m - 1)[:, None] * sides + (np.arange(sides)[None] + 1) % sides
    quads = np.concatenate(
        [
            np.stack([a, a + sides, b], -1).reshape(-1, 3),
            np.stack([b, a + sides, b + sides], -1).reshape(-1, 3),
        ]
    )
    j = np.arange(sides)
    caps = np.concatenate(
        [
            np.stack([np.full(sides, m * sides), (j + 1) % sides, j], -1),
            np.stack(
                [
                    np.full(sides, m * sides + 1),
                    (m - 1) * sides + j,
                    (m - 1) * sides + (j + 1) % sides,
                ],
                -1,
            ),
        ]
    )
    tris = np.concatenate([quads, caps])
    return verts, np.concatenate([tris, tris[:, ::-1]])


def add_tube(client: int, points: np.ndarray, radius: float = 0.006, spacing: float = 0.002) -> int:
    """A static visual body: the tube of :func:`tube_mesh` along ``points`` (remove it with
    ``p.removeBody``)."""
    verts, tris = tube_mesh(points, radius, spacing)
    vis = p.createVisualShape(
        p.GEOM_MESH,
        vertices=verts.tolist(),
        indices=tris.ravel().astype(int).tolist(),
        physicsClientId=client,
    )
    return p.createMultiBody(0, -1, vis, physicsClientId=client)
