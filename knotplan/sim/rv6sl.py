"""Mitsubishi RV-6SL model: DH kinematics, inverse kinematics, URDF and trajectories.

All kinematics here are pure numpy and follow the *standard* Denavit-Hartenberg table in
``docs/arm.md`` (with its public sources): frame ``i`` is reached from frame ``i-1`` by
``Rz(q_i + theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``. Frame 6 is the flange.

The URDF built by :func:`urdf_text` uses exactly these frames: link ``link_i`` carries the frame
``frame_{i-1} * Rz(offset_i) * Rz(q_i)``, so the fixed joint ``flange`` reproduces frame 6 and the
pybullet model and :func:`fk` agree to numerical precision (checked by the tests).

A parallel two-finger gripper sits on the flange: a palm box, two prismatic fingers that close
along the flange ``y`` axis, and a tool centre point (TCP) between the fingertips,
:data:`TCP_OFFSET` metres along the flange ``z`` axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DH",
    "DHRow",
    "FINGER_OPEN",
    "IKError",
    "TCP_OFFSET",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "JOINT_VMAX",
    "dh_transform",
    "fk",
    "fk_frames",
    "tcp_pose",
    "jacobian",
    "ik",
    "pose_error",
    "urdf_text",
    "time_parameterize",
    "quintic",
]


class IKError(RuntimeError):
    """No joint solution within the joint limits reaches the target pose within tolerance."""


@dataclass(frozen=True)
class DHRow:
    """One row of the standard DH table (metres, radians, rad/s)."""

    d: float
    a: float
    alpha: float
    theta_offset: float
    lower: float
    upper: float
    vmax: float


def _row(d: float, a: float, alpha: float, off: float, lo: float, hi: float, v: float) -> DHRow:
    r = math.radians
    return DHRow(d, a, r(alpha), r(off), r(lo), r(hi), r(v))


#: The RV-6SL table of docs/arm.md (d, a, alpha, theta offset, limits, rated speed).
DH: tuple[DHRow, ...] = (
    _row(0.350, 0.085, -90, 0, -170, 170, 250),
    _row(0.0, 0.380, 0, -90, -92, 135, 267),
    _row(0.0, 0.100, -90, -90, -129, 166, 267),
    _row(0.425, 0.0, 90, 0, -160, 160, 352),
    _row(0.0, 0.0, 90, 180, -120, 120, 450),
    _row(0.085, 0.0, 0, 0, -360, 360, 660),
)

JOINT_LOWER = np.array([r.lower for r in DH])
JOINT_UPPER = np.array([r.upper for r in DH])
JOINT_VMAX = np.array([r.vmax for r in DH])

#: Flange-to-TCP distance along flange z: palm 0.04 m + fingers 0.06 m - 6 mm (TCP 6 mm above tips).
PALM_LEN = 0.04
FINGER_LEN = 0.06
TCP_OFFSET = PALM_LEN + FINGER_LEN - 0.006
#: Finger joint travel: each finger moves 0..FINGER_OPEN metres away from the centre.
FINGER_OPEN = 0.03


def dh_transform(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 array."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def fk_frames(q: Sequence[float], base: np.ndarray | None = None) -> list[np.ndarray]:
    """Frames 0..6 (base, then after each joint) for joint angles ``q`` (radians)."""
    t = np.eye(4) if base is None else np.asarray(base, dtype=float)
    frames = [t]
    for row, qi in zip(DH, q, strict=True):
        t = t @ dh_transform(row.d, row.a, row.alpha, qi + row.theta_offset)
        frames.append(t)
    return frames


def fk(q: Sequence[float], base: np.ndarray | None = None) -> np.ndarray:
    """Flange pose (frame 6) as a 4x4 homogeneous transform."""
    return fk_frames(q, base)[-1]


def _tool() -> np.ndarray:
    t = np.eye(4)
    t[2, 3] = TCP_OFFSET
    return t


def tcp_pose(q: Sequence[float], base: np.ndarray | None = None) -> np.ndarray:
    """Tool-centre-point pose (between the fingertips) as a 4x4 transform."""
    return fk(q, base) @ _tool()


def jacobian(q: Sequence[float], base: np.ndarray | None = None) -> np.ndarray:
    """Geometric 6x6 Jacobian of the TCP (rows: linear velocity, angular velocity)."""
    frames = fk_frames(q, base)
    p_end = (frames[-1] @ _tool())[:3, 3]
    jac = np.zeros((6, 6))
    for i in range(6):
        z = frames[i][:3, 2]
        o = frames[i][:3, 3]
        jac[:3, i] = np.cross(z, p_end - o)
        jac[3:, i] = z
    return jac


def _rot_error(r_target: np.ndarray, r_now: np.ndarray) -> np.ndarray:
    """Rotation vector (axis*angle, world frame) taking ``r_now`` to ``r_target``."""
    r_err = r_target @ r_now.T
    cos_a = np.clip((np.trace(r_err) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos_a)
    vec = np.array(
        [r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]]
    )
    if angle < 1e-9:
        return 0.5 * vec
    s = math.sin(angle)
    if abs(s) < 1e-6:  # angle near pi: axis from the symmetric part
        m = (r_err + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(m), 0.0, None))
        k = int(np.argmax(axis))
        axis = m[:, k] / math.sqrt(max(m[k, k], 1e-12))
        return axis * angle
    return vec * (angle / (2.0 * s))


def pose_error(target: np.ndarray, actual: np.ndarray) -> tuple[float, float]:
    """(position error in metres, orientation error in radians) between two 4x4 poses."""
    dp = float(np.linalg.norm(target[:3, 3] - actual[:3, 3]))
    dr = float(np.linalg.norm(_rot_error(target[:3, :3], actual[:3, :3])))
    return dp, dr


def _dls(target: np.ndarray, q0: np.ndarray, base: np.ndarray | None, iters: int) -> np.ndarray:
    q = np.clip(q0.copy(), JOINT_LOWER, JOINT_UPPER)
    lam = 0.01
    for _ in range(iters):
        now = tcp_pose(q, base)
        err = np.concatenate([target[:3, 3] - now[:3, 3], _rot_error(target[:3, :3], now[:3, :3])])
        if np.linalg.norm(err[:3]) < 1e-6 and np.linalg.norm(err[3:]) < 1e-6:
            break
        jac = jacobian(q, base)
        dq = jac.T @ np.linalg.solve(jac @ jac.T + (lam**2) * np.eye(6), err)
        step = float(np.max(np.abs(dq)))
        if step > 0.3:
            dq *= 0.3 / step
        q = np.clip(q + dq, JOINT_LOWER, JOINT_UPPER)
    return q


def ik(
    target: np.ndarray,
    q_seed: Sequence[float] | None = None,
    *,
    base: np.ndarray | None = None,
    pos_tol: float = 1e-4,
    rot_tol: float = 1e-3,
    iters: int = 200,
    restarts: int = 8,
) -> np.ndarray:
    """Joint angles putting the TCP at ``target`` (4x4), within the joint limits.

    Damped least squares on the numpy Jacobian, clamped to the limits at every iteration,
    started from ``q_seed`` and then from ``restarts`` deterministic spread-out seeds. The
    result's pose error is checked against ``pos_tol`` (m) and ``rot_tol`` (rad).

    Raises:
        IKError: if no start converges within tolerance.
    """
    target = np.asarray(target, dtype=float)
    seeds: list[np.ndarray] = []
    if q_seed is not None:
        seeds.append(np.asarray(q_seed, dtype=float))
    rng = np.random.default_rng(12345)  # fixed: IK is deterministic
    seeds.append(np.array([0.0, 0.3, 1.2, 0.0, 0.6, 0.0]))
    for _ in range(restarts):
        seeds.append(rng.uniform(JOINT_LOWER * 0.8, JOINT_UPPER * 0.8))
    best: tuple[float, np.ndarray] | None = None
    for s in seeds:
        q = _dls(target, s, base, iters)
        dp, dr = pose_error(target, tcp_pose(q, base))
        if (
            dp <= pos_tol
            and dr <= rot_tol
            and np.all(q >= JOINT_LOWER - 1e-9)
            and np.all(q <= JOINT_UPPER + 1e-9)
        ):
            return q
        score = dp + 0.1 * dr
        if best is None or score < best[0]:
            best = (score, q)
    dp, dr = pose_error(target, tcp_pose(best[1], base)) if best else (math.inf, math.inf)
    raise IKError(f"IK failed: best position error {dp:.2e} m, orientation error {dr:.2e} rad")


# ---------------------------------------------------------------------------------------------
# trajectories


def quintic(s: np.ndarray | float) -> np.ndarray | float:
    """Quintic time scaling 10s^3 - 15s^4 + 6s^5 on [0, 1] (zero velocity/acceleration ends)."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def time_parameterize(
    path: np.ndarray, *, speed_scale: float = 0.25, min_segment: float = 1e-3
) -> np.ndarray:
    """Time stamps for a dense joint path so no joint exceeds ``speed_scale`` x rated speed.

    ``path`` is (M, 6). Each piece gets the duration its slowest joint needs at the scaled rated
    speed (linear interpolation between dense points); the first and last 10% of the path are
    slowed further by a quintic-shaped ramp so the motion starts and stops smoothly. Returns an
    (M,) array of times starting at 0.
    """
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return np.zeros(len(path))
    vmax = JOINT_VMAX * speed_scale
    dq = np.abs(np.diff(path, axis=0))
    dt = np.maximum(np.max(dq / vmax, axis=1), min_segment)
    m = len(dt)
    u = (np.arange(m) + 0.5) / m
    ramp = np.minimum(1.0, np.minimum(u, 1.0 - u) / 0.1)
    ramp = np.maximum(0.2, np.asarray(quintic(ramp)))
    dt = dt / ramp
    return np.concatenate([[0.0], np.cumsum(dt)])


# ---------------------------------------------------------------------------------------------
# URDF


def _origin(t: np.ndarray) -> str:
    r = t[:3, :3]
    sy = math.hypot(r[0, 0], r[1, 0])
    if sy > 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        pitch = math.atan2(-r[2, 0], sy)
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:
        roll = math.atan2(-r[1, 2], r[1, 1])
        pitch = math.atan2(-r[2, 0], sy)
        yaw = 0.0
    x, y, z = t[:3, 3]
    return f'<origin xyz="{x:.6f} {y:.6f} {z:.6f}" rpy="{roll:.9f} {pitch:.9f} {yaw:.9f}"/>'


def _inertial(mass: float, size: float) -> str:
    i = mass * size * size / 6.0
    return (
        f'<inertial><origin xyz="0 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{i:.6f}" ixy="0" ixz="0" iyy="{i:.6f}" iyz="0" izz="{i:.6f}"/></inertial>'
    )


def _capsule(length: float, radius: float, t: np.ndarray, rgba: str) -> str:
    geo = f'<geometry><capsule radius="{radius}" length="{length:.4f}"/></geometry>'
    return (
        f'<visual>{_origin(t)}{geo}<material name="m"><color rgba="{rgba}"/></material>'
        f"</visual><collision>{_origin(t)}{geo}</collision>"
    )


def _box(size: tuple[float, float, float], t: np.ndarray, rgba: str) -> str:
    geo = f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry>'
    return (
        f'<visual>{_origin(t)}{geo}<material name="m"><color rgba="{rgba}"/></material>'
        f"</visual><collision>{_origin(t)}{geo}</collision>"
    )


def _rot_to(axis: str) -> np.ndarray:
    t = np.eye(4)
    if axis == "x":  # capsule z axis -> x
        t[:3, :3] = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], dtype=float)
    return t


def _link_geometry(row: DHRow, radius: float) -> str:
    """Capsules along the link's DH offsets: d along z, then a along x."""
    parts = []
    if row.d > 1e-6:
        t = np.eye(4)
        t[2, 3] = row.d / 2
        parts.append(_capsule(row.d, radius, t, "0.9 0.9 0.92 1"))
    if row.a > 1e-6:
        t = _rot_to("x")
        t[0, 3] = row.a / 2
        t[2, 3] = row.d
        parts.append(_capsule(row.a, radius, t, "0.9 0.9 0.92 1"))
    if not parts:  # wrist links: a small sphere-ish capsule at the joint
        parts.append(_capsule(0.02, radius, np.eye(4), "0.3 0.3 0.35 1"))
    return "".join(parts)


LINK_MASSES = (8.0, 6.0, 4.0, 2.0, 1.0, 0.3)
LINK_RADII = (0.07, 0.06, 0.055, 0.045, 0.04, 0.035)


def urdf_text(*, finger_friction: float = 1.5) -> str:
    """URDF of the RV-6SL with a parallel gripper, authored from the DH table.

    Joints ``j1``..``j6`` (revolute, limits and velocity limits from the table, efforts
    sized for a 6 kg payload), fixed ``flange``, fixed ``palm``, prismatic ``finger_left`` /
    ``finger_right`` (0..FINGER_OPEN m, closing towards the flange y=0 plane), and a fixed
    zero-mass ``tcp`` link at the TCP for convenience.
    """
    out = ['<?xml version="1.0"?>', '<robot name="rv6sl">']
    out += _arm_urdf()
    out += _gripper_urdf(finger_friction)
    out.append("</robot>")
    return "\n".join(out)


def _arm_urdf() -> list[str]:
    """URDF elements of the base, the six links and joints of the DH table, and the flange."""
    efforts = (300, 300, 150, 40, 40, 20)
    base = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.06], [0, 0, 0, 1.0]])
    out = [
        '<link name="base_link">'
        + _inertial(15.0, 0.2)
        + _capsule(0.06, 0.1, base, "0.25 0.25 0.28 1")
        + "</link>"
    ]
    parent_fixed = np.eye(4)
    for i, row in enumerate(DH, start=1):
        jt = parent_fixed @ dh_transform(0.0, 0.0, 0.0, row.theta_offset)
        out.append(
            f'<link name="link_{i}">{_inertial(LINK_MASSES[i - 1], 0.15)}'
            f"{_link_geometry(row, LINK_RADII[i - 1])}</link>"
        )
        parent = "base_link" if i == 1 else f"link_{i - 1}"
        out.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link_{i}"/>{_origin(jt)}<axis xyz="0 0 1"/>'
            f'<limit lower="{row.lower:.6f}" upper="{row.upper:.6f}" '
            f'effort="{efforts[i - 1]}" velocity="{row.vmax:.6f}"/>'
            f'<dynamics damping="0.5" friction="0.0"/></joint>'
        )
        parent_fixed = dh_transform(row.d, row.a, row.alpha, 0.0)
    out.append(f'<link name="flange">{_inertial(0.05, 0.03)}</link>')
    out.append(
        '<joint name="flange_joint" type="fixed"><parent link="link_6"/><child link="flange"/>'
        f"{_origin(parent_fixed)}</joint>"
    )
    return out


def _gripper_urdf(finger_friction: float) -> list[str]:
    """URDF elements of the palm on the flange, the two prismatic fingers and the TCP."""
    palm_t = np.eye(4)
    palm_t[2, 3] = PALM_LEN / 2
    out = [
        f'<link name="palm">{_inertial(0.4, 0.06)}'
        f"{_box((0.03, 0.09, PALM_LEN), palm_t, '0.2 0.2 0.2 1')}</link>",
        '<joint name="palm_joint" type="fixed"><parent link="flange"/><child link="palm"/>'
        '<origin xyz="0 0 0" rpy="0 0 0"/></joint>',
    ]
    contact = (
        f'<contact><lateral_friction value="{finger_friction}"/>'
        '<rolling_friction value="0.001"/><spinning_friction value="0.001"/></contact>'
    )
    for name, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        ft = np.eye(4)
        ft[1, 3] = sign * 0.006
        ft[2, 3] = FINGER_LEN / 2
        out.append(
            f'<link name="{name}">{contact}{_inertial(0.05, 0.03)}'
            f"{_box((0.02, 0.012, FINGER_LEN), ft, '0.8 0.4 0.1 1')}</link>"
        )
        # the finger's inner face sits at y = sign * q; q=0 is closed
        out.append(
            f'<joint name="{name}_joint" type="prismatic"><parent link="palm"/>'
            f'<child link="{name}"/><origin xyz="0 0 {PALM_LEN}" rpy="0 0 0"/>'
            f'<axis xyz="0 {sign:.0f} 0"/>'
            f'<limit lower="0" upper="{FINGER_OPEN}" effort="40" velocity="0.2"/>'
            '<dynamics damping="1.0"/></joint>'
        )
    out.append(f'<link name="tcp">{_inertial(0.001, 0.01)}</link>')
    out.append(
        '<joint name="tcp_joint" type="fixed"><parent link="flange"/><child link="tcp"/>'
        f'<origin xyz="0 0 {TCP_OFFSET}" rpy="0 0 0"/></joint>'
    )
    return out
