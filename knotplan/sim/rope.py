"""Capsule-chain rope lying on the table.

The rope is ``n`` separate rigid capsule bodies (so pybullet collides them with each other by
default: the rope cannot pass through itself) joined by point-to-point constraints at the
midpoints between neighbouring link centres. Only *neighbouring* links have their mutual
collision switched off (their caps overlap at the joint by construction); every other pair,
and every link against the table and the gripper, collides.

Physical parameters (:class:`RopeParams`, defaults):

* 60 links, radius 6 mm, pitch 16 mm: rope length 0.96 m, diameter 12 mm.
* 4 g per link (0.24 kg total, heavier than a cotton cord of that size: it keeps the
  solver stable against the 50 g fingers).
* lateral friction 0.8 (rope-table and rope-rope use the product rule of Bullet:
  effective mu = mu_a * mu_b, so rope-rope 0.64 and rope-table 0.8 * table friction),
  rolling friction 1e-3 m and spinning friction 1e-3 m, which stop capsules rolling forever.
* linear damping 0.2 and angular damping 0.6 (Bullet's per-body velocity damping, 1/s): they
  damp the swing of a lifted strand so it settles within about a second after release.
* constraint max force 200 N: far above the rope's weight, so the chain does not stretch
  visibly under gripper motion.

Bending stiffness: every neighbour pair also has a weak fixed constraint holding their
relative orientation at its rest value (straight for a straight rope), error reduction
``bend_erp`` 0.05, impulse capped at ``bend_max_force`` (0.02) per step: a constant-force
straightener. :func:`relax_bending` makes the current shape the rest shape (called at every
release: the rope keeps the shape it is laid in, like a cotton cord, instead of springing
back). A limp rope folds a dragged end into a narrow hairpin; with 0.02 a kink's loop comes
out round (docs/simulation.md). ``bend_max_force = 0`` gives the limp rope (the tightest
bend is then a radius of about one link pitch, where caps ``i`` and ``i+2`` touch).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

__all__ = [
    "Rope",
    "RopeParams",
    "RopeError",
    "create_rope",
    "relax_bending",
    "rope_chain",
    "rope_points",
    "resample_chain",
]


class RopeError(ValueError):
    """The requested rope cannot be built from the given point chain."""


@dataclass(frozen=True)
class RopeParams:
    """Rope geometry and material (see the module docstring for the reasoning)."""

    n_links: int = 60
    radius: float = 0.006
    pitch: float = 0.016
    link_mass: float = 0.004
    lateral_friction: float = 0.8
    rolling_friction: float = 0.001
    spinning_friction: float = 0.001
    linear_damping: float = 0.2
    angular_damping: float = 0.6
    max_constraint_force: float = 200.0
    bend_max_force: float = 0.02
    bend_erp: float = 0.05

    @property
    def length(self) -> float:
        return self.n_links * self.pitch


@dataclass(frozen=True)
class Rope:
    """A rope in one physics client: body ids ordered from the initial endpoint."""

    client: int
    bodies: tuple[int, ...]
    constraints: tuple[int, ...]
    params: RopeParams


def _arclength(points: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample_chain(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced along the polyline ``points`` (including both ends)."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise RopeError(f"expected an (N,3) point chain with N >= 2, got {points.shape}")
    s = _arclength(points)
    if s[-1] <= 0:
        raise RopeError("point chain has zero length")
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, points[:, k]) for k in range(3)], axis=1)


def _link_centres(points: np.ndarray, params: RopeParams) -> np.ndarray:
    """Link centres equally spaced along the chain (whose length must be near the rope's)."""
    s = _arclength(np.asarray(points, dtype=float))
    length = params.pitch * (params.n_links - 1)
    if abs(s[-1] - length) > 0.25 * length:
        raise RopeError(
            f"point chain length {s[-1]:.3f} m differs from rope length {length:.3f} m by >25%"
        )
    targets = np.linspace(0.0, s[-1], params.n_links)
    pts = np.stack([np.interp(targets, s, points[:, k]) for k in range(3)], axis=1)
    pts[:, 2] = np.maximum(pts[:, 2], params.radius + 1e-4)
    return pts


def _quat_z_to(v: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion rotating +z onto direction ``v``."""
    v = v / (np.linalg.norm(v) + 1e-12)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, v)
    s = np.linalg.norm(axis)
    c = float(np.dot(z, v))
    if s < 1e-9:
        return (0.0, 0.0, 0.0, 1.0) if c > 0 else (1.0, 0.0, 0.0, 0.0)
    axis = axis / s
    ang = math.atan2(s, c)
    h = math.sin(ang / 2)
    return (axis[0] * h, axis[1] * h, axis[2] * h, math.cos(ang / 2))


def create_rope(
    client: int,
    points: Sequence[Sequence[float]] | np.ndarray,
    params: RopeParams | None = None,
    *,
    rgba: tuple[float, float, float, float] = (0.1, 0.4, 0.9, 1.0),
) -> Rope:
    """Build a rope whose link centres follow the point chain ``points`` (metres, z = height).

    The chain is resampled to ``params.n_links`` equally spaced centres (its length should be
    within 25% of ``(n_links - 1) * pitch``; adjacent centres closer than a pitch just press
    the caps together). Heights below one radius are raised to one radius (resting on the
    table). Links are capsules aligned with the local chain tangent.
    """
    params = params or RopeParams()
    pts = _link_centres(np.asarray(points, dtype=float), params)
    n = len(pts)
    cyl = max(params.pitch - 2 * params.radius, 1e-4)
    col = p.createCollisionShape(
        p.GEOM_CAPSULE, radius=params.radius, height=cyl, physicsClientId=client
    )
    vis = p.createVisualShape(
        p.GEOM_CAPSULE, radius=params.radius, length=cyl, rgbaColor=rgba, physicsClientId=client
    )
    tangents = np.gradient(pts, axis=0)
    bodies = []
    for i in range(n):
        b = p.createMultiBody(
            baseMass=params.link_mass,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=pts[i].tolist(),
            baseOrientation=_quat_z_to(tangents[i]),
            physicsClientId=client,
        )
        p.changeDynamics(
            b,
            -1,
            lateralFriction=params.lateral_friction,
            rollingFriction=params.rolling_friction,
            spinningFriction=params.spinning_friction,
            linearDamping=params.linear_damping,
            angularDamping=params.angular_damping,
            physicsClientId=client,
        )
        bodies.append(b)
    constraints = []
    for i in range(n - 1):
        a, b = bodies[i], bodies[i + 1]
        mid = (pts[i] + pts[i + 1]) / 2
        pa = _to_local(client, a, mid)
        pb = _to_local(client, b, mid)
        c = p.createConstraint(
            a, -1, b, -1, p.JOINT_POINT2POINT, [0, 0, 0], pa, pb, physicsClientId=client
        )
        p.changeConstraint(c, maxForce=params.max_constraint_force, physicsClientId=client)
        p.setCollisionFilterPair(a, b, -1, -1, 0, physicsClientId=client)
        constraints.append(c)
    if params.bend_max_force > 0:
        constraints.extend(_bending_constraints(client, bodies, params))
    return Rope(client, tuple(bodies), tuple(constraints), params)


def _bending_constraints(client: int, bodies: list[int], params: RopeParams) -> list[int]:
    """Weak fixed constraints between neighbouring links: a bending (and twist) spring.

    Each holds the relative orientation of links ``i`` and ``i+1`` at its value when built
    (straight for a straight rope) with a low error-reduction parameter (``bend_erp``) and an
    impulse capped at ``bend_max_force`` per step, so it bends under the gripper but a laid
    loop does not fold into a hairpin.
    """
    out = []
    for a, b in zip(bodies, bodies[1:], strict=False):
        pa, oa = p.getBasePositionAndOrientation(a, physicsClientId=client)
        pb, ob = p.getBasePositionAndOrientation(b, physicsClientId=client)
        mid = ((np.array(pa) + np.array(pb)) / 2).tolist()
        inv_a = p.invertTransform(pa, oa)
        inv_b = p.invertTransform(pb, ob)
        la, qa = p.multiplyTransforms(*inv_a, mid, [0, 0, 0, 1])
        lb, qb = p.multiplyTransforms(*inv_b, mid, [0, 0, 0, 1])
        c = p.createConstraint(
            a,
            -1,
            b,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            la,
            lb,
            parentFrameOrientation=qa,
            childFrameOrientation=qb,
            physicsClientId=client,
        )
        p.changeConstraint(
            c, maxForce=params.bend_max_force, erp=params.bend_erp, physicsClientId=client
        )
        out.append(c)
    return out


def relax_bending(rope: Rope) -> None:
    """Make the rope's current shape the rest shape of its bending springs (plastic memory).

    Called when the gripper releases the rope: the bend given to it while carried is kept
    instead of springing back (a cotton cord keeps the shape it is laid in). Nothing moves.
    """
    n = rope.params.n_links
    bend = rope.constraints[n - 1 :]
    c = rope.client
    for cid, a, b in zip(bend, rope.bodies, rope.bodies[1:], strict=False):
        info = p.getConstraintInfo(cid, physicsClientId=c)
        la, qa = info[6], info[8]
        pa, oa = p.getBasePositionAndOrientation(a, physicsClientId=c)
        pb, ob = p.getBasePositionAndOrientation(b, physicsClientId=c)
        world_p, world_q = p.multiplyTransforms(pa, oa, la, qa)
        inv_p, inv_q = p.invertTransform(pb, ob)
        lb, qb = p.multiplyTransforms(inv_p, inv_q, world_p, world_q)
        p.changeConstraint(
            cid,
            jointChildPivot=lb,
            jointChildFrameOrientation=qb,
            maxForce=rope.params.bend_max_force,
            physicsClientId=c,
        )


def _to_local(client: int, body: int, world_point: np.ndarray) -> list[float]:
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    inv_pos, inv_orn = p.invertTransform(pos, orn)
    local, _ = p.multiplyTransforms(inv_pos, inv_orn, world_point.tolist(), [0, 0, 0, 1])
    return list(local)


def rope_points(rope: Rope) -> np.ndarray:
    """Current link centres as an (n, 3) array ordered from the initial endpoint (z = height)."""
    return np.array(
        [p.getBasePositionAndOrientation(b, physicsClientId=rope.client)[0] for b in rope.bodies]
    )


def rope_chain(rope: Rope) -> np.ndarray:
    """The point chain recognition reads, (n + 2, 3): the link centres with both tips, each
    where its end link's capsule ends (half a pitch beyond the last centre, along that link).

    The centres alone stop half a pitch short of each tip, so an end lying on a strand with
    its last centre just short of it shows no crossing, or one too close to the endpoint for
    the recogniser to accept, and the loop would have no state to go on from. The tips
    follow the ball joints' pivots: each tip is its end link's centre mirrored through the
    pivot to its neighbour.
    """
    c = rope.client
    centres = rope_points(rope)

    def pivot(k: int) -> np.ndarray:
        """World position of joint k (between links k and k + 1) as link k places it."""
        info = p.getConstraintInfo(rope.constraints[k], physicsClientId=c)
        pos, orn = p.getBasePositionAndOrientation(rope.bodies[k], physicsClientId=c)
        return np.array(p.multiplyTransforms(pos, orn, info[6], (0, 0, 0, 1))[0])

    n = len(rope.bodies)
    tip_i = 2 * centres[0] - pivot(0)
    tip_t = 2 * centres[-1] - pivot(n - 2)
    return np.vstack([tip_i, centres, tip_t])


def rope_link_velocity(rope: Rope) -> np.ndarray:
    """Linear speeds of the links (n,), used to wait until the rope settles."""
    return np.array(
        [np.linalg.norm(p.getBaseVelocity(b, physicsClientId=rope.client)[0]) for b in rope.bodies]
    )
