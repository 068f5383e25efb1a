"""The simulated workcell: one pybullet client with a table, the RV-6SL with gripper, a rope.

Every pybullet call passes ``physicsClientId`` explicitly; there is no module-level client.
World frame: z up, the table top is the plane z = 0, the robot base stands on it at the
origin, the rope lies in front of the robot around x = 0.55 m.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from knotplan.sim import rv6sl
from knotplan.sim.rope import Rope, RopeParams, create_rope, rope_link_velocity

__all__ = ["Arm", "Sim", "SimConfig", "connect", "create_world", "down_pose"]

TABLE_HALF = (0.6, 0.7, 0.02)
TABLE_CENTRE = (0.45, 0.0, -0.02)
#: A comfortable start configuration (TCP about 0.3 m above the table at x = 0.55 m).
Q_HOME = np.radians([0.0, 30.0, 110.0, 0.0, 40.0, -180.0])


@dataclass(frozen=True)
class SimConfig:
    """Physics settings. ``table_friction`` multiplies with the rope's own friction."""

    dt: float = 1.0 / 240.0
    solver_iterations: int = 60
    table_friction: float = 0.8
    finger_force: float = 20.0
    gripper_weld: bool = True
    rope: RopeParams = field(default_factory=RopeParams)


@dataclass(frozen=True)
class Arm:
    """Handles of the loaded RV-6SL in one client."""

    client: int
    body: int
    joints: tuple[int, ...]
    fingers: tuple[int, int]
    tcp_link: int
    link_names: tuple[str, ...]


def connect(gui: bool = False) -> int:
    """A new physics client: ``p.GUI`` when ``gui`` else headless ``p.DIRECT``."""
    return p.connect(p.GUI if gui else p.DIRECT)


def down_pose(xyz: np.ndarray | tuple[float, float, float], yaw: float) -> np.ndarray:
    """TCP pose pointing straight down; fingers close along ``(sin yaw, -cos yaw, 0)``."""
    c, s = np.cos(yaw), np.sin(yaw)
    t = np.eye(4)
    t[:3, 0] = [c, s, 0.0]
    t[:3, 1] = [s, -c, 0.0]
    t[:3, 2] = [0.0, 0.0, -1.0]
    t[:3, 3] = xyz
    return t


def _load_arm(client: int) -> Arm:
    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="rv6sl_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(rv6sl.urdf_text())
        body = p.loadURDF(path, basePosition=[0, 0, 0], useFixedBase=True, physicsClientId=client)
    finally:
        os.remove(path)
    names: dict[str, int] = {}
    links: dict[str, int] = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        names[info[1].decode()] = j
        links[info[12].decode()] = j
    arm = Arm(
        client=client,
        body=body,
        joints=tuple(names[f"j{i}"] for i in range(1, 7)),
        fingers=(names["finger_left_joint"], names["finger_right_joint"]),
        tcp_link=links["tcp"],
        link_names=tuple(links),
    )
    for j, q in zip(arm.joints, Q_HOME, strict=True):
        p.resetJointState(body, j, q, physicsClientId=client)
    for f in arm.fingers:
        p.resetJointState(body, f, rv6sl.FINGER_OPEN, physicsClientId=client)
    return arm


class Sim:
    """Steps one world; keeps the commanded arm/finger targets and the simulated time.

    ``on_step`` callbacks receive the Sim after every step (used for logging at a rate).
    """

    def __init__(self, client: int, arm: Arm, rope: Rope, table: int, config: SimConfig):
        self.client = client
        self.arm = arm
        self.rope = rope
        self.table = table
        self.config = config
        self.time = 0.0
        self.steps = 0
        self.q_cmd = Q_HOME.copy()
        self.finger_cmd = rv6sl.FINGER_OPEN
        self.on_step: list[Callable[[Sim], None]] = []
        self._apply()

    def _apply(self) -> None:
        p.setJointMotorControlArray(
            self.arm.body,
            list(self.arm.joints),
            p.POSITION_CONTROL,
            targetPositions=self.q_cmd.tolist(),
            forces=[300, 300, 150, 40, 40, 20],
            positionGains=[0.3] * 6,
            physicsClientId=self.client,
        )
        for f in self.arm.fingers:
            p.setJointMotorControl2(
                self.arm.body,
                f,
                p.POSITION_CONTROL,
                targetPosition=self.finger_cmd,
                force=self.config.finger_force,
                positionGain=0.05,
                maxVelocity=0.05,
                physicsClientId=self.client,
            )

    def command(self, q: np.ndarray | None = None, finger: float | None = None) -> None:
        """Set new joint and/or finger position targets (applied from the next step)."""
        if q is not None:
            self.q_cmd = np.asarray(q, dtype=float)
        if finger is not None:
            self.finger_cmd = float(finger)
        self._apply()

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
            self.time += self.config.dt
            self.steps += 1
            for cb in self.on_step:
                cb(self)

    def joint_positions(self) -> np.ndarray:
        return np.array(
            [
                s[0]
                for s in p.getJointStates(
                    self.arm.body, self.arm.joints, physicsClientId=self.client
                )
            ]
        )

    def tcp_pose(self) -> np.ndarray:
        st = p.getLinkState(
            self.arm.body,
            self.arm.tcp_link,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        t = np.eye(4)
        t[:3, :3] = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        t[:3, 3] = st[4]
        return t

    def settle(
        self, max_time: float = 3.0, speed_tol: float = 0.005, min_time: float = 0.3
    ) -> float:
        """Step until every rope link is slower than ``speed_tol`` m/s; returns time waited."""
        t0 = self.time
        while self.time - t0 < max_time:
            self.step(12)
            if (
                self.time - t0 >= min_time
                and float(np.max(rope_link_velocity(self.rope))) < speed_tol
            ):
                break
        return self.time - t0


def create_world(
    client: int,
    rope_points: np.ndarray,
    config: SimConfig | None = None,
    rng: np.random.Generator | None = None,
) -> Sim:
    """Table, robot and a rope along ``rope_points`` in ``client``.

    With ``rng`` the rope and table friction are varied by +-10% and the rope is shifted by up
    to 5 mm in x/y and rotated by up to 1 degree about its centroid (seeded variation).
    """
    config = config or SimConfig()
    pts = np.asarray(rope_points, dtype=float).copy()
    table_mu = config.table_friction
    rope_params = config.rope
    if rng is not None:
        table_mu *= float(rng.uniform(0.9, 1.1))
        rope_params = RopeParams(
            **{
                **rope_params.__dict__,
                "lateral_friction": rope_params.lateral_friction * float(rng.uniform(0.9, 1.1)),
            }
        )
        ang = np.radians(float(rng.uniform(-1.0, 1.0)))
        c = pts[:, :2].mean(axis=0)
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        pts[:, :2] = (pts[:, :2] - c) @ rot.T + c + rng.uniform(-0.005, 0.005, size=2)
        config = SimConfig(**{**config.__dict__, "rope": rope_params, "table_friction": table_mu})
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setTimeStep(config.dt, physicsClientId=client)
    p.setPhysicsEngineParameter(
        numSolverIterations=config.solver_iterations, physicsClientId=client
    )
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=TABLE_HALF, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=TABLE_HALF, rgbaColor=(0.75, 0.65, 0.5, 1), physicsClientId=client
    )
    table = p.createMultiBody(0, col, vis, basePosition=TABLE_CENTRE, physicsClientId=client)
    p.changeDynamics(table, -1, lateralFriction=table_mu, physicsClientId=client)
    arm = _load_arm(client)
    rope = create_rope(client, pts, rope_params)
    return Sim(client, arm, rope, table, config)
