"""Grasping and releasing a rope link with the parallel gripper.

Method: the fingers are position-controlled prismatic joints with a force limit
(``SimConfig.finger_force``, 20 N). :func:`close_on_link` commands them closed and steps the
simulation until *both* fingers report contact points with the target rope link (or a
neighbour), i.e. the link is squeezed by real collision boxes with friction (finger
lateral friction 1.5). Friction alone holds a 4 g link, but a squeezed capsule can roll out
of the flat fingers when the rope behind it is dragged, so — only *after* contact on both
fingers is verified — a fixed constraint is added between the TCP link and the rope link at
their current relative pose (``SimConfig.gripper_weld``; nothing is moved by it). Releasing
removes that constraint first and then opens the fingers just clear of the link
(:data:`RELEASE_OPEN`); the hand rises clear of the rope before opening them fully
(:func:`knotplan.sim.primitives.hand.run_hand_plan`). Rope links are never teleported, and
no collision is disabled.
"""

from __future__ import annotations

from dataclasses import dataclass

import pybullet as p

from knotplan.sim import rv6sl
from knotplan.sim.world import Sim

__all__ = [
    "RELEASE_OPEN",
    "Grasp",
    "GraspError",
    "close_on_link",
    "release",
    "finger_contacts",
    "open_fingers",
]


#: How far each finger opens to let go (m from the centre): 6 mm of play either side of the
#: 12 mm rope. The fingertips are down at the height of the rope lying on the table, so
#: fingers opened wide (:data:`~knotplan.sim.rv6sl.FINGER_OPEN`, 3 cm) sweep anything lying
#: within 4 cm of the held link aside, and a strand they wedge against is lifted with the
#: rising hand.
RELEASE_OPEN = 0.012


class GraspError(RuntimeError):
    """The fingers did not both touch the rope where the grasp was attempted."""


@dataclass(frozen=True)
class Grasp:
    """A verified grasp: rope link index (from the initial end), body, optional weld."""

    link_index: int
    body: int
    weld: int | None
    contacts: tuple[int, int]


def finger_contacts(sim: Sim, body: int) -> tuple[int, int]:
    """Number of contact points of the (left, right) finger with rope body ``body``."""
    counts = []
    for f in sim.arm.fingers:
        pts = p.getContactPoints(
            bodyA=sim.arm.body, bodyB=body, linkIndexA=f, physicsClientId=sim.client
        )
        counts.append(len(pts))
    return counts[0], counts[1]


def open_fingers(sim: Sim, width: float = rv6sl.FINGER_OPEN, max_time: float = 1.0) -> None:
    """Open the fingers to ``width`` per finger and wait until they are there."""
    sim.command(finger=width)
    t0 = sim.time
    while sim.time - t0 < max_time:
        sim.step(6)
        st = p.getJointStates(sim.arm.body, sim.arm.fingers, physicsClientId=sim.client)
        if min(s[0] for s in st) > width - 1e-3:
            break


def close_on_link(sim: Sim, link_index: int, max_time: float = 1.5) -> Grasp:
    """Close the fingers; verify contact on both with rope link ``link_index`` (or a neighbour).

    Raises:
        GraspError: if after ``max_time`` seconds not both fingers touch the link.
    """
    bodies = sim.rope.bodies
    candidates = [i for i in (link_index, link_index - 1, link_index + 1) if 0 <= i < len(bodies)]
    sim.command(finger=0.0)
    t0 = sim.time
    held: tuple[int, tuple[int, int]] | None = None
    while sim.time - t0 < max_time:
        sim.step(6)
        for i in candidates:
            c = finger_contacts(sim, bodies[i])
            if c[0] > 0 and c[1] > 0:
                held = (i, c)
                break
        if held is not None:
            sim.step(24)  # let the squeeze build up
            break
    if held is None:
        raise GraspError(f"no two-finger contact on rope link {link_index}")
    idx, contacts = held
    weld = None
    if sim.config.gripper_weld:
        weld = _weld(sim, bodies[idx])
    return Grasp(idx, bodies[idx], weld, contacts)


def _weld(sim: Sim, body: int) -> int:
    c = sim.client
    tcp = p.getLinkState(
        sim.arm.body, sim.arm.tcp_link, computeForwardKinematics=True, physicsClientId=c
    )
    tcp_pos, tcp_orn = tcp[4], tcp[5]
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
    inv_p, inv_o = p.invertTransform(tcp_pos, tcp_orn)
    rel_p, rel_o = p.multiplyTransforms(inv_p, inv_o, pos, orn)
    cid = p.createConstraint(
        sim.arm.body,
        sim.arm.tcp_link,
        body,
        -1,
        p.JOINT_FIXED,
        [0, 0, 0],
        parentFramePosition=rel_p,
        childFramePosition=[0, 0, 0],
        parentFrameOrientation=rel_o,
        childFrameOrientation=[0, 0, 0, 1],
        physicsClientId=c,
    )
    p.changeConstraint(cid, maxForce=50.0, physicsClientId=c)
    return cid


def release(sim: Sim, grasp: Grasp) -> None:
    """Remove the weld (if any) and open the fingers to :data:`RELEASE_OPEN`."""
    if grasp.weld is not None:
        p.removeConstraint(grasp.weld, physicsClientId=sim.client)
    open_fingers(sim, RELEASE_OPEN)
