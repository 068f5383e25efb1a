"""Cartesian hand motions executed on the simulated arm.

A hand path is a list of :class:`HandPose` (TCP position, yaw; the gripper always points
down). It is interpolated every ``step`` metres (and every 3 degrees of yaw), solved by
:func:`knotplan.sim.rv6sl.ik` warm-started from the previous solution (so the arm stays on
one branch), checked for joint jumps, time-parameterised within ``speed_scale`` x the rated
joint speeds, and streamed to the joint position controllers one physics step at a time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from knotplan.sim import rv6sl
from knotplan.sim.world import Q_HOME, Sim, down_pose

__all__ = [
    "HandPose",
    "MotionError",
    "current_hand",
    "hand_path",
    "move_hand",
    "park",
    "plan_hand_path",
    "run_joint_path",
    "unwrap_yaws",
]


class MotionError(RuntimeError):
    """A hand path has no continuous IK solution (jump between neighbouring samples)."""


@dataclass(frozen=True)
class HandPose:
    """TCP position (m, world) and yaw (rad) of the finger-closing direction's normal."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def xyz(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])


def _densify(poses: Sequence[HandPose], step: float) -> list[HandPose]:
    out = [poses[0]]
    for a, b in zip(poses, poses[1:], strict=False):
        dist = float(np.linalg.norm(b.xyz - a.xyz))
        n = max(1, math.ceil(dist / step), math.ceil(abs(b.yaw - a.yaw) / math.radians(3)))
        for k in range(1, n + 1):
            u = k / n
            xyz = a.xyz + u * (b.xyz - a.xyz)
            out.append(HandPose(*xyz.tolist(), a.yaw + u * (b.yaw - a.yaw)))
    return out


def plan_hand_path(
    q_start: np.ndarray, poses: Sequence[HandPose], *, step: float = 0.005
) -> np.ndarray:
    """Joint path (M, 6) through the densified hand poses, starting at ``q_start``.

    Raises:
        rv6sl.IKError: a pose is unreachable within the joint limits.
        MotionError: consecutive solutions differ by more than 0.5 rad in some joint.
    """
    q = np.asarray(q_start, dtype=float)
    path = [q]
    for hp in _densify(list(poses), step):
        q_new = rv6sl.ik(down_pose(hp.xyz, hp.yaw), q, restarts=0 if len(path) > 1 else 8)
        if np.max(np.abs(q_new - q)) > 0.5 and len(path) > 1:
            raise MotionError(f"joint jump {np.max(np.abs(q_new - q)):.2f} rad at {hp}")
        path.append(q_new)
        q = q_new
    return np.array(path)


def run_joint_path(
    sim: Sim, path: np.ndarray, *, speed_scale: float = 0.15, settle_tol: float = 2e-3
) -> float:
    """Stream a joint path to the arm within the scaled rated speeds; returns its duration."""
    times = rv6sl.time_parameterize(path, speed_scale=speed_scale)
    t0 = sim.time
    dur = float(times[-1])
    while sim.time - t0 < dur:
        t = sim.time - t0 + sim.config.dt
        q = np.array([np.interp(t, times, path[:, j]) for j in range(6)])
        sim.command(q=q)
        sim.step()
    sim.command(q=path[-1])
    for _ in range(240):
        if np.max(np.abs(sim.joint_positions() - path[-1])) < settle_tol:
            break
        sim.step()
    return dur


def current_hand(sim: Sim) -> HandPose:
    """The commanded TCP pose as a HandPose (yaw of the tool x axis)."""
    return _hand_at(sim.q_cmd)


def _hand_at(q: np.ndarray) -> HandPose:
    t = rv6sl.tcp_pose(q)
    return HandPose(*t[:3, 3].tolist(), math.atan2(t[1, 0], t[0, 0]))


def unwrap_yaws(start_yaw: float, poses: Sequence[HandPose]) -> list[HandPose]:
    """Shift each yaw by multiples of pi (the gripper is symmetric) to follow the previous."""
    out = []
    prev = start_yaw
    for hp in poses:
        yaw = hp.yaw + math.pi * round((prev - hp.yaw) / math.pi)
        out.append(HandPose(hp.x, hp.y, hp.z, yaw))
        prev = yaw
    return out


def hand_path(q_start: np.ndarray, poses: Sequence[HandPose], *, turn: int = 0) -> np.ndarray:
    """Joint path from ``q_start`` through ``poses``, yaws unwrapped to follow the start's and
    then turned by ``turn`` half turns (the same grasp: the gripper is symmetric).

    Raises:
        rv6sl.IKError, MotionError: as :func:`plan_hand_path`.
    """
    start = _hand_at(q_start)
    targets = [
        HandPose(hp.x, hp.y, hp.z, hp.yaw + turn * math.pi) for hp in unwrap_yaws(start.yaw, poses)
    ]
    return plan_hand_path(q_start, [start, *targets])


def move_hand(sim: Sim, poses: Sequence[HandPose], *, speed_scale: float = 0.15) -> float:
    """Move the TCP from its commanded pose through ``poses`` (straight lines between them)."""
    return run_joint_path(sim, hand_path(sim.q_cmd, poses), speed_scale=speed_scale)


def park(sim: Sim, pose: HandPose, *, clear_z: float = 0.12, speed_scale: float = 0.15) -> float:
    """Lift the hand to ``clear_z``, then go to ``pose`` by joint interpolation.

    The arm's branch is the one reached from :data:`~knotplan.sim.world.Q_HOME`; the parked
    yaw is free up to multiples of pi (the gripper is symmetric), so J6 is the one within
    +-pi nearest its current value: J6, which drifts over many moves, is unwound and keeps
    half a turn of travel each way, instead of running into its limit (a joint jump of 2 pi).
    """
    now = current_hand(sim)
    dur = 0.0
    if now.z < clear_z:
        dur += move_hand(sim, [HandPose(now.x, now.y, clear_z, now.yaw)], speed_scale=speed_scale)
    q0 = np.asarray(sim.q_cmd, dtype=float)
    q = rv6sl.ik(down_pose(pose.xyz, pose.yaw), Q_HOME).copy()
    turns = [q[5] + k * math.pi for k in range(-4, 5)]
    q[5] = min(
        (j6 for j6 in turns if abs(j6) <= math.pi + 1e-9),  # half a turn of slack each way
        key=lambda j6: abs(j6 - q0[5]),
    )
    steps = max(2, math.ceil(np.max(np.abs(q - q0)) / math.radians(2)))
    return dur + run_joint_path(sim, np.linspace(q0, q, steps + 1), speed_scale=speed_scale)
