"""Running a hand plan on the simulated arm: joint paths, grasp, carry, release, retreat."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from knotplan.sim.gripper import close_on_link, open_fingers, release
from knotplan.sim.motion import HandPose, MotionError, hand_path, move_hand, run_joint_path
from knotplan.sim.primitives.common import CLEAR_Z, GRASP_Z, HandPlan
from knotplan.sim.rope import relax_bending, rope_points
from knotplan.sim.rv6sl import JOINT_LOWER, JOINT_UPPER, IKError
from knotplan.sim.world import Sim

__all__ = [
    "CARRY_SPEED",
    "execute_hand_plan",
    "hand_paths",
    "retreat",
    "run_hand_plan",
    "wrist_paths",
]

#: J6 this far (rad) off its limits all along a hand motion leaves room for the retreat after
#: it (30 degrees): :func:`wrist_paths` takes the first grasp that keeps it. A larger margin
#: changes the grasp of moves that plan and work with the plain yaw (a kink made with J6 51
#: degrees off, then missed half a turn round).
WRIST_MARGIN = np.pi / 6
#: Speed scale (of the rated joint speeds) of the lift and the carry of a ``quick`` plan, a
#: strand lifted across an end: pulled slowly, it drags the rope it is tied into along the
#: table, the end included; pulled quickly, it is across before the rest follows. An end
#: carried that fast whips its tail about, so other plans hold the caller's ``speed_scale``,
#: as do every approach and retreat.
CARRY_SPEED = 0.5
#: TCP height (m) the open hand rises to before it opens the fingers fully: the fingertips
#: 34 mm up, clear of a rope lying across another (24 mm). Two links pressed diagonally
#: across the fingers opened just clear of the rope (:data:`~knotplan.sim.gripper.RELEASE_OPEN`)
#: wedge between them and rise with the hand; opened fully up here, the fingers drop them
#: about where they were laid, and sweep nothing on the table.
FREE_Z = 0.04


def execute_hand_plan(sim: Sim, plan: HandPlan, *, speed_scale: float = 0.15) -> None:
    """Approach, grasp, carry, lay, release, retreat; then let the rope settle.

    Raises:
        knotplan.sim.gripper.GraspError, knotplan.sim.rv6sl.IKError,
        knotplan.sim.motion.MotionError: the physical execution failed.
    """
    run_hand_plan(sim, plan, hand_paths(sim, plan), speed_scale=speed_scale)


def hand_paths(sim: Sim, plan: HandPlan) -> list[np.ndarray]:
    """The joint paths of ``plan`` (to the grasp, then each held leg), all planned from the
    arm's commanded pose before the hand moves (:func:`wrist_paths`)."""
    g = rope_points(sim.rope)[plan.grasp_index]
    approach = [
        HandPose(g[0], g[1], CLEAR_Z, plan.yaw),
        HandPose(g[0], g[1], GRASP_Z + 0.03, plan.yaw),
        HandPose(g[0], g[1], GRASP_Z, plan.yaw),
    ]
    lift = [HandPose(g[0], g[1], plan.carry[0].z, plan.yaw)]
    return wrist_paths(sim.q_cmd, [approach, lift, list(plan.carry)])


def run_hand_plan(
    sim: Sim, plan: HandPlan, paths: list[np.ndarray], *, speed_scale: float = 0.15
) -> None:
    """Execute ``plan`` along its joint ``paths`` (:func:`hand_paths`): grasp, carry, lay,
    release, retreat (up to :data:`FREE_Z`, the fingers opened fully, then up to
    :data:`~knotplan.sim.primitives.common.CLEAR_Z`), settle."""
    open_fingers(sim, 0.015)
    to_grasp, *held = paths
    run_joint_path(sim, to_grasp, speed_scale=speed_scale)
    grasp = close_on_link(sim, plan.grasp_index)
    try:
        for path in held:
            run_joint_path(sim, path, speed_scale=CARRY_SPEED if plan.quick else speed_scale)
    finally:
        if sim.rope.params.bend_max_force > 0:
            relax_bending(sim.rope)  # the laid shape is kept, not sprung back
        release(sim, grasp)  # never leave the weld behind, also when a motion fails
    *low, high = retreat(rope_points(sim.rope), plan)
    free = HandPose(high.x, high.y, max(FREE_Z, plan.carry[-1].z + 0.004), high.yaw)
    move_hand(sim, [*low, free], speed_scale=speed_scale)
    open_fingers(sim)
    move_hand(sim, [high], speed_scale=speed_scale)
    sim.settle(3.0)


def wrist_paths(q: np.ndarray, legs: Sequence[Sequence[HandPose]]) -> list[np.ndarray]:
    """Joint paths of the hand motion's ``legs`` (approach, then the held legs), all planned
    before the hand moves.

    The grasp yaw is free up to half turns (the gripper is symmetric), and J6 has two whole
    turns of travel: the same grasp can be made with J6 at five places (the plain yaw, half a
    turn towards J6 = 0 and the other way, a whole turn either way). They are tried in that
    order, and the first whose J6 stays :data:`WRIST_MARGIN` off its limits all along is
    taken, else the one that keeps farthest off them. J6 winds up over many moves (every yaw
    follows the previous one), and a path that needs it past a limit fails with a 2 pi jump;
    one that ends next to a limit plans, but the retreat after it then fails with the rope
    laid. The whole turns are for a hand that turns the held end round the string: that
    sweeps J6 through about 340 degrees.

    Raises:
        knotplan.sim.rv6sl.IKError, knotplan.sim.motion.MotionError: no turn works.
    """
    unwind = -1 if q[5] > 0 else 1
    err: Exception | None = None
    best: tuple[float, list[np.ndarray]] | None = None
    for turn in (0, unwind, -unwind, 2 * unwind, -2 * unwind):
        try:
            paths = [hand_path(q, legs[0], turn=turn)]
            for leg in legs[1:]:
                paths.append(hand_path(paths[-1][-1], leg))
        except (IKError, MotionError) as exc:
            err = exc
            continue
        margin = _wrist_margin(paths)
        if margin >= WRIST_MARGIN:
            return paths
        if best is None or margin > best[0]:
            best = (margin, paths)
    if best is not None:
        return best[1]
    assert err is not None
    raise err


def _wrist_margin(paths: Sequence[np.ndarray]) -> float:
    """Least distance (rad) of J6 from its limits along ``paths``."""
    j6 = np.concatenate([path[:, 5] for path in paths])
    return float(min(np.min(j6 - JOINT_LOWER[5]), np.min(JOINT_UPPER[5] - j6)))


def retreat(points: np.ndarray, plan: HandPlan) -> list[HandPose]:
    """Hand path after the fingers open: up to :data:`CLEAR_Z`, sliding off the tip first
    when ``plan.slide_off`` is set (an end laid in open space: self-cross, approach).

    A rope end trailing at an angle through the open fingers can wedge between them and be
    lifted with the hand; sliding past the tip frees it and leaves the end's tail straight.
    Not after an over-crossing: there the slide pushes the end on across the narrow face
    beyond.
    """
    last = plan.carry[-1]
    path = []
    if plan.slide_off > 0:
        i_end = plan.grasp_index <= 1  # held by the I end's first or second link
        tip = points[0 if i_end else -1, :2]
        u = tip - points[1 if i_end else -2, :2]
        x, y = (float(v) for v in tip + plan.slide_off * u / (np.linalg.norm(u) + 1e-9))
        path.append(HandPose(x, y, last.z + 0.004, last.yaw))
        last = path[-1]
    path.append(HandPose(last.x, last.y, CLEAR_Z, last.yaw))
    return path
