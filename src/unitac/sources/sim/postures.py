"""Postures: the configurations a collection visits, and the kinematics to reach them.

Fixed base (FR3): the home posture's joints perturbed, with the end-effector pulled back into a
ball around its home position (the paper keeps "the end-effector roughly in the same area").
Floating legged base (Spot): body height, roll, pitch and yaw varied with the feet kept where
they stand (leg inverse kinematics), arm joints perturbed around their home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...errors import ConfigError, SourceError
from ...robots.model import RobotModel
from ...types import FloatArray


@dataclass(frozen=True)
class BodyPose:
    """Body pose target relative to the nominal stand, in the nominal body frame:
    dz height offset [m] (negative = lower), roll / pitch / yaw [rad], dx / dy shift [m]."""

    dz: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    dx: float = 0.0
    dy: float = 0.0

    def rotation(self) -> FloatArray:
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        out: FloatArray = rz @ ry @ rx
        return out

    def to_json(self) -> dict[str, float]:
        return {
            "dz": self.dz,
            "roll": self.roll,
            "pitch": self.pitch,
            "yaw": self.yaw,
            "dx": self.dx,
            "dy": self.dy,
        }


@dataclass(frozen=True)
class Legs:
    """The feet of a legged robot: link and contact-centre point (link frame [m]) of each foot,
    the indices (into the declared joints) of each leg's joints, and the foot radius [m]."""

    links: tuple[str, ...]
    points: tuple[FloatArray, ...]
    joints: tuple[tuple[int, ...], ...]
    radius: float
    other_joints: tuple[int, ...] = field(default=())

    @property
    def leg_joint_indices(self) -> FloatArray:
        return np.array(sorted(i for leg in self.joints for i in leg), dtype=np.int64)


def _ancestor_joints(robot: RobotModel, link: str) -> tuple[int, ...]:
    m = robot.model
    bid = robot.body_id(link)
    base = robot.body_id(robot.base_link)
    chain: set[int] = set()
    while bid > 0 and bid != base:
        chain.add(bid)
        bid = int(m.body_parentid[bid])
    jnt_body = m.jnt_bodyid[robot._jnt_ids]
    return tuple(k for k in range(robot.n) if int(jnt_body[k]) in chain)


def detect_legs(robot: RobotModel) -> Legs:
    """Feet from ``spec.extra["foot_sites"]`` (built-in Spot), else the collision spheres that are
    lowest at home (within 1 cm of the lowest point)."""
    m = robot.model
    sites = robot.spec.extra.get("foot_sites")
    links: list[str] = []
    points: list[FloatArray] = []
    radius = float(robot.spec.extra.get("foot_radius", 0.0))  # type: ignore[arg-type]
    if isinstance(sites, tuple | list) and sites:
        for s in sites:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, str(s))
            if sid < 0:
                raise SourceError(f"robot {robot.name!r}: foot site {s!r} not in the model")
            bid = int(m.site_bodyid[sid])
            links.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, bid))
            points.append(m.site_pos[sid].astype(np.float64).copy())
    else:
        d = mujoco.MjData(m)
        d.qpos[:] = robot.qpos(robot.home)
        mujoco.mj_kinematics(m, d)
        spheres = [
            g
            for g in range(m.ngeom)
            if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE)
            and m.geom_bodyid[g] != 0
            and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        if spheres:
            low = np.array([d.geom_xpos[g][2] - m.geom_size[g][0] for g in spheres])
            feet = [g for g, z in zip(spheres, low, strict=True) if z < low.min() + 0.01]
            for g in feet:
                links.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])))
                points.append(m.geom_pos[g].astype(np.float64).copy())
            radius = float(np.mean([m.geom_size[g][0] for g in feet]))
        else:
            links, points, radius = _lowest_feet(robot, d)
    joints = tuple(_ancestor_joints(robot, link) for link in links)
    if len(links) < 3 or any(len(j) == 0 for j in joints):
        raise SourceError(
            f"robot {robot.name!r}: found {len(links)} feet {links}; a standing robot needs >= 3 "
            "feet, each below at least one declared joint"
        )
    on_legs = {i for leg in joints for i in leg}
    other = tuple(k for k in range(robot.n) if k not in on_legs)
    return Legs(tuple(links), tuple(points), joints, radius, other)


#: radius of the ball that stands in for a foot that is not a sphere (a mesh or box) [m]
MESH_FOOT_RADIUS = 0.015


def _lowest_feet(robot: RobotModel, d: mujoco.MjData) -> tuple[list[str], list[FloatArray], float]:
    """Feet of a robot without sphere feet: the lowest point at home of every leaf link's
    collision geometry (meshes: their vertices), within 1 cm of the lowest of all. Each foot is
    a ball of `MESH_FOOT_RADIUS` resting on that point (centre one radius above it)."""
    m = robot.model
    parents = {int(m.body_parentid[b]) for b in range(1, m.nbody)}
    lows: dict[int, FloatArray] = {}
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0 or b in parents or not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        pts = _geom_points_world(m, d, g)
        p = pts[int(np.argmin(pts[:, 2]))]
        if b not in lows or p[2] < lows[b][2]:
            lows[b] = p
    if not lows:
        raise SourceError(
            f"robot {robot.name!r}: floating base but no feet found (no link without children "
            "has collision geometry); give the feet sphere collision geometry in the description"
        )
    z_min = min(float(p[2]) for p in lows.values())
    links: list[str] = []
    points: list[FloatArray] = []
    for b, p in sorted(lows.items()):
        if p[2] > z_min + 0.01:
            continue
        centre = p + np.array([0.0, 0.0, MESH_FOOT_RADIUS])
        r = d.xmat[b].reshape(3, 3)
        links.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b))
        points.append(r.T @ (centre - d.xpos[b]))
    return links, points, MESH_FOOT_RADIUS


def _geom_points_world(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> FloatArray:
    """Points of a geom's surface in the world (mesh vertices; else its bounding-box corners)."""
    r = d.geom_xmat[g].reshape(3, 3)
    if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_MESH):
        mid = int(m.geom_dataid[g])
        a, n = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
        v = m.mesh_vert[a : a + n].astype(np.float64)
    else:
        half = m.geom_aabb[g][3:].astype(np.float64)
        c = m.geom_aabb[g][:3].astype(np.float64)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        v = c + signs * half
    out: FloatArray = v @ r.T + d.geom_xpos[g]
    return out


def feet_base(robot: RobotModel, legs: Legs, q: FloatArray) -> FloatArray:
    """Foot centres in the base frame at q, (k, 3) [m]."""
    return np.stack(
        [robot.point_base(lk, p, q) for lk, p in zip(legs.links, legs.points, strict=True)]
    )


def _clip_limits(robot: RobotModel, q: FloatArray, margin: float = 0.02) -> FloatArray:
    lim = robot.joint_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0] + margin, -np.inf)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1] - margin, np.inf)
    out: FloatArray = np.clip(q, lo, hi)
    return out


def leg_ik(
    robot: RobotModel, legs: Legs, q0: FloatArray, targets_base: FloatArray, *, iters: int = 30
) -> FloatArray:
    """Leg joints that put each foot centre at `targets_base` (k, 3) [m, base frame]; other joints
    stay as in q0. Damped Newton per leg; raises when a target is out of reach by > 5 mm."""
    q = np.asarray(q0, dtype=np.float64).copy()
    for _ in range(iters):
        worst = 0.0
        for lk, p, idx, tgt in zip(legs.links, legs.points, legs.joints, targets_base, strict=True):
            err = tgt - robot.point_base(lk, p, q)
            worst = max(worst, float(np.linalg.norm(err)))
            jac = robot.point_jacobian(lk, p, q)[:, list(idx)]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), err)
            q[list(idx)] += dq
        q = _clip_limits(robot, q, 0.0)
        if worst < 1e-7:
            break
    final = feet_base(robot, legs, q) - targets_base
    if float(np.abs(final).max()) > 5e-3:
        raise SourceError(
            f"robot {robot.name!r}: body pose out of the legs' reach (feet miss their targets by "
            f"{float(np.linalg.norm(final, axis=1).max()) * 1000:.1f} mm)"
        )
    return q


def body_pose_joints(
    robot: RobotModel, legs: Legs, q_stand: FloatArray, pose: BodyPose
) -> FloatArray:
    """Joint targets that move the body to `pose` (relative to the stand at q_stand) with the
    feet where they stand at q_stand."""
    feet = feet_base(robot, legs, q_stand)
    r = pose.rotation()
    x = np.array([pose.dx, pose.dy, pose.dz])
    targets = (feet - x) @ r  # rows: R^T (p - x)
    return leg_ik(robot, legs, q_stand, targets)


def end_effector(robot: RobotModel) -> str:
    """The deepest touchable link (most ancestors), the arm's end-effector."""
    m = robot.model

    def depth(link: str) -> int:
        b, k = robot.body_id(link), 0
        while b > 0:
            b, k = int(m.body_parentid[b]), k + 1
        return k

    return max(robot.links, key=depth)


@dataclass(frozen=True)
class PostureModel:
    """Ranges of the posture randomisation (uniform draws).

    Fixed base: joint_spread [rad] per joint, then the end-effector is pulled back to within
    ee_radius [m] of its home position. Floating base: body dz / roll / pitch / yaw ranges
    [m, rad] and arm_spread [rad] for joints not on a leg.
    """

    joint_spread: float = 0.35
    ee_radius: float = 0.06
    dz: tuple[float, float] = (-0.12, 0.03)
    roll: float = 0.12
    pitch: float = 0.12
    yaw: float = 0.10
    arm_spread: float = 0.25

    def __post_init__(self) -> None:
        if self.joint_spread < 0 or self.ee_radius < 0 or self.arm_spread < 0:
            raise ConfigError("posture model: spreads and radius must be >= 0")


def fixed_base_posture(
    robot: RobotModel, q_home: FloatArray, rng: np.random.Generator, pm: PostureModel
) -> FloatArray:
    """Home joints perturbed by up to ±joint_spread, end-effector kept within ee_radius of home."""
    ee = end_effector(robot)
    p_home = robot.point_base(ee, np.zeros(3), q_home)
    u = rng.normal(size=3)
    target = p_home + pm.ee_radius * rng.uniform() ** (1 / 3) * u / np.linalg.norm(u)
    q_pref = _clip_limits(
        robot, q_home + rng.uniform(-pm.joint_spread, pm.joint_spread, size=robot.n)
    )
    q = q_pref.copy()
    for _ in range(40):
        err = target - robot.point_base(ee, np.zeros(3), q)
        jac = robot.point_jacobian(ee, np.zeros(3), q)
        jinv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-4 * np.eye(3))
        null = np.eye(robot.n) - jinv @ jac
        q = _clip_limits(robot, q + jinv @ err + 0.2 * null @ (q_pref - q))
    return q


def floating_posture(
    robot: RobotModel,
    legs: Legs,
    q_home: FloatArray,
    rng: np.random.Generator,
    pm: PostureModel,
) -> tuple[FloatArray, BodyPose]:
    """A random body pose with the feet kept in place, and the other joints perturbed.

    Legs with fewer than three joints cannot follow a roll or yaw of the body: after 20 failed
    tries the pose is drawn in the sagittal plane only (height and pitch), then height only.
    """
    for k in range(60):
        planar, height_only = k >= 20, k >= 40
        pose = BodyPose(
            dz=rng.uniform(*pm.dz),
            roll=0.0 if planar else rng.uniform(-pm.roll, pm.roll),
            pitch=0.0 if height_only else rng.uniform(-pm.pitch, pm.pitch),
            yaw=0.0 if planar else rng.uniform(-pm.yaw, pm.yaw),
        )
        q = q_home.copy()
        other = list(legs.other_joints)
        q[other] += rng.uniform(-pm.arm_spread, pm.arm_spread, size=len(other))
        q = _clip_limits(robot, q)
        try:
            return body_pose_joints(robot, legs, q, pose), pose
        except SourceError:
            continue
    raise SourceError(
        f"robot {robot.name!r}: no reachable random body pose in 60 tries (feet kept in place); "
        "its legs cannot lower or tilt the body from the home posture: give a home where the "
        "knees are bent (profile YAML 'home')"
    )
