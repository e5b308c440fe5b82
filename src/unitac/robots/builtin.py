"""Built-in robots: ``fr3`` (Franka Research 3 + fixed Franka Hand) and ``spot_arm`` (Spot + arm).

Both are MJCF files written in this project (``robots/assets/*.xml``) with the published
kinematics and inertias of the official descriptions and primitive collision shapes.

``fr3``
    Fixed base. Robot frame = body ``base`` (= ``fr3_link0``). Joints ``fr3_joint1..7``
    (libfranka order). Touch links ``fr3_link1..fr3_link7`` and ``fr3_hand`` (the closed fingers'
    boxes are part of the hand's surface); regions = link names.
    ``spec.extra``:

    - ``postures``: ``{"home": q, "ready": q}`` joint configurations, (7,) [rad]
    - ``tcp_site``: MuJoCo site at the Franka Hand TCP (0.1034 m beyond the hand frame)
    - ``official_joint_names``: joint names in the official URDF, same order
    - ``effort_limits``: (7,) [Nm]; ``velocity_limits``: (7,) [rad/s]

``spot_arm``
    Floating base (free joint ``body_free``) on body ``body``: robot frame = Spot body frame
    (x forward, y left, z up). 19 joints with Spot SDK names, in SDK order::

        fl.hx fl.hy fl.kn fr.hx fr.hy fr.kn hl.hx hl.hy hl.kn hr.hx hr.hy hr.kn
        arm0.sh0 arm0.sh1 arm0.el0 arm0.el1 arm0.wr0 arm0.wr1 arm0.f1x

    The SDK also reports ``arm0.hr0``, which carries no data; a Spot source must drop it
    (``extra["sdk_ignored_joints"]``). Home = standing, arm stowed (figures as a real Spot
    reports them). Regions: the body box split by its faces into ``front rear left right top
    bottom`` (by the dominant axis of the outward normal, body frame), ``arm`` (sh0 .. wr0),
    ``gripper`` (wr1 + finger) and one region per leg ``fl_leg fr_leg hl_leg hr_leg`` (upper
    and lower leg; the hips have no collision geometry, as in the official description).
    ``spec.extra``:

    - ``postures``: ``{"stand_stow": home, "arm_out": q}``, each (19,) [rad]
    - ``body_box``: ``{"center": (3,), "half_extents": (3,)}``: the axis-aligned box around the
      body's collision geometry (several boxes: a rounded, tapered trunk), body frame [m]
    - ``standing_height``: height of the body origin above flat ground at home [m]
    - ``foot_sites``: sites at the foot centres (fl, fr, hl, hr); ``foot_radius`` [m]
    - ``leg_joints``, ``arm_joints``, ``gripper_joint``: SDK names by group
    - ``sdk_joint_order``: the joint names in Spot SDK order (= ``joint_names``)
    - ``sdk_ignored_joints``: ``("arm0.hr0",)``
    - ``official_joint_names``: the official URDF name of each joint, same order
    - ``leg_regions``: ``{leg_region: (upper_link, lower_link)}``
    - ``free_joint``: name of the free joint
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from importlib import resources

import mujoco
import numpy as np

from ..errors import UnknownNameError
from ..types import FloatArray
from .model import RobotModel, RobotSpec
from .profile import DescriptionRef, PaperSetup, RobotProfile, register_profile
from .registry import register_builtin

_ASSETS = resources.files("unitac.robots") / "assets"
ASSET_NAMES = ("fr3", "spot_arm")


class UnknownAssetError(UnknownNameError, FileNotFoundError):
    """No built-in MJCF of that name (also a FileNotFoundError, for callers that fall back)."""


def asset_xml(name: str) -> str:
    """MJCF text of a built-in robot (``fr3``, ``spot_arm``), e.g. for the simulator to edit."""
    if name not in ASSET_NAMES:
        raise UnknownAssetError("built-in robot asset", name, ASSET_NAMES)
    return (_ASSETS / f"{name}.xml").read_text()


@cache
def _compiled(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(asset_xml(name))


# -- FR3 ----------------------------------------------------------------------------------------
FR3_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))
FR3_LINKS = (*(f"fr3_link{i}" for i in range(1, 8)), "fr3_hand")
FR3_HOME = (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)
FR3_READY = (0.0, 0.0, 0.0, -np.pi / 2, 0.0, np.pi / 2, np.pi / 4)


def fr3() -> RobotModel:
    """Franka Research 3 with the Franka Hand as a fixed end-effector (7 DoF)."""
    spec = RobotSpec(
        name="fr3",
        joint_names=FR3_JOINTS,
        mj_joint_names=FR3_JOINTS,
        base_link="base",
        touch_links=FR3_LINKS,
        regions=FR3_LINKS,
        home=FR3_HOME,
        region_of=None,
        description="Franka Research 3 + fixed Franka Hand (built-in MJCF, primitive shapes)",
        extra={
            "postures": {"home": FR3_HOME, "ready": FR3_READY},
            "tcp_site": "fr3_hand_tcp",
            "official_joint_names": FR3_JOINTS,
            "effort_limits": (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
            "velocity_limits": (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
        },
    )
    return RobotModel(_compiled("fr3"), replace(spec, profile=FR3_PROFILE), mjcf=asset_xml("fr3"))


# -- Spot with arm ------------------------------------------------------------------------------
#: the sensing targets of our method on the built-ins (issue 11): split -> mean L2 [cm]
SENSING_TARGETS: dict[str, dict[str, float]] = {
    "spot_arm": {"configuration": 7.0, "instance": 7.0, "points": 10.0},
    "fr3": {"configuration": 5.0, "instance": 5.0, "points": 6.0},
}

SPOT_LEGS = ("fl", "fr", "hl", "hr")
SPOT_LEG_LINK_PREFIX = {
    "fl": "front_left",
    "fr": "front_right",
    "hl": "rear_left",
    "hr": "rear_right",
}
SPOT_LEG_JOINTS = tuple(f"{leg}.{j}" for leg in SPOT_LEGS for j in ("hx", "hy", "kn"))
SPOT_ARM_JOINTS = ("arm0.sh0", "arm0.sh1", "arm0.el0", "arm0.el1", "arm0.wr0", "arm0.wr1")
SPOT_GRIPPER_JOINT = "arm0.f1x"
SPOT_JOINTS = (*SPOT_LEG_JOINTS, *SPOT_ARM_JOINTS, SPOT_GRIPPER_JOINT)
SPOT_OFFICIAL_JOINTS = (
    *(f"{SPOT_LEG_LINK_PREFIX[leg]}_{j}" for leg in SPOT_LEGS for j in ("hip_x", "hip_y", "knee")),
    "arm_sh0",
    "arm_sh1",
    "arm_el0",
    "arm_el1",
    "arm_wr0",
    "arm_wr1",
    "arm_f1x",
)
SPOT_ARM_LINKS = ("arm_link_sh0", "arm_link_hr0", "arm_link_el0", "arm_link_el1", "arm_link_wr0")
SPOT_GRIPPER_LINKS = ("arm_link_wr1", "arm_link_fngr")
SPOT_LEG_REGIONS = {
    f"{leg}_leg": (f"{pre}_upper_leg", f"{pre}_lower_leg")
    for leg, pre in SPOT_LEG_LINK_PREFIX.items()
}
SPOT_BODY_REGIONS = ("front", "rear", "left", "right", "top", "bottom")
SPOT_REGIONS = (*SPOT_BODY_REGIONS, "arm", "gripper", *SPOT_LEG_REGIONS)
SPOT_TOUCH_LINKS = (
    "body",
    *(link for pair in SPOT_LEG_REGIONS.values() for link in pair),
    *SPOT_ARM_LINKS,
    *SPOT_GRIPPER_LINKS,
)
_STAND = (0.0, 0.8, -1.6)
#: standing, arm stowed: the joint angles a stowed Spot reports (rounded)
SPOT_STAND_STOW = (*(_STAND * 4), 0.0, -3.12, 3.13, 1.57, 0.0, -1.57, 0.0)
#: standing, arm held out in front at chest height, gripper level
SPOT_ARM_OUT = (*(_STAND * 4), 0.0, -0.5, 1.0, 0.0, -0.5, 0.0, 0.0)
SPOT_FOOT_RADIUS = 0.036

_LINK_REGION: dict[str, str] = {
    **dict.fromkeys(SPOT_ARM_LINKS, "arm"),
    **dict.fromkeys(SPOT_GRIPPER_LINKS, "gripper"),
    **{link: reg for reg, pair in SPOT_LEG_REGIONS.items() for link in pair},
}
_AXIS_REGIONS = (("rear", "front"), ("right", "left"), ("bottom", "top"))
#: centre and half extents of the box around Spot's body geoms (body frame) [m]; a test checks
#: them against the MJCF
SPOT_BODY_CENTER = (0.0159, 0.0, -0.0030)
SPOT_BODY_HALF = (0.4459, 0.1158, 0.0975)


def spot_region(link: str, p_link: FloatArray, normal_link: FloatArray) -> str:
    """Region label of a Spot surface point (link frame; p_link [m], normal_link unit (3,)).

    On ``body`` the face is the dominant axis of the outward normal in the body frame:
    +x front, -x rear, +y left, -y right, +z top, -z bottom. A normal that points back towards
    the body's centre (a small inner face where two of the body's boxes meet) is labelled by
    position instead: the axis along which the point lies farthest out (relative to the body
    box half extents).
    """
    if link == "body":
        nrm = np.asarray(normal_link, dtype=np.float64)
        axis = int(np.argmax(np.abs(nrm)))
        rel = (np.asarray(p_link, dtype=np.float64) - SPOT_BODY_CENTER) / SPOT_BODY_HALF
        if nrm[axis] * rel[axis] < 0:
            axis = int(np.argmax(np.abs(rel)))
            return _AXIS_REGIONS[axis][1 if rel[axis] >= 0 else 0]
        return _AXIS_REGIONS[axis][1 if nrm[axis] >= 0 else 0]
    return _LINK_REGION.get(link, link)


def _standing_height(m: mujoco.MjModel) -> float:
    """Body-origin height at which the home posture's lowest foot touches z = 0 [m]."""
    d = mujoco.MjData(m)
    spec_joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in SPOT_JOINTS]
    d.qpos[:] = m.qpos0
    d.qpos[2] = 0.0
    for jid, val in zip(spec_joints, SPOT_STAND_STOW, strict=True):
        d.qpos[m.jnt_qposadr[jid]] = val
    mujoco.mj_kinematics(m, d)
    feet = [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{pre}_foot_center")
        for pre in SPOT_LEG_LINK_PREFIX.values()
    ]
    lowest = min(float(d.site_xpos[s][2]) for s in feet)
    return SPOT_FOOT_RADIUS - lowest


def _body_box(m: mujoco.MjModel) -> dict[str, tuple[float, ...]]:
    """Axis-aligned bounds of the (box) collision geoms of Spot's body, in the body frame [m]."""
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
    corners = []
    signs = np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float
    )
    for g in range(m.ngeom):
        if m.geom_bodyid[g] != bid or int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            continue
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, m.geom_quat[g])
        corners.append((signs * m.geom_size[g]) @ r.reshape(3, 3).T + m.geom_pos[g])
    pts = np.concatenate(corners)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return {
        "center": tuple(float(v) for v in (lo + hi) / 2),
        "half_extents": tuple(float(v) for v in (hi - lo) / 2),
    }


def spot_arm() -> RobotModel:
    """Boston Dynamics Spot with arm and gripper (12 leg + 6 arm + 1 gripper = 19 DoF)."""
    m = _compiled("spot_arm")
    spec = RobotSpec(
        name="spot_arm",
        joint_names=SPOT_JOINTS,
        mj_joint_names=SPOT_JOINTS,
        base_link="body",
        touch_links=SPOT_TOUCH_LINKS,
        regions=SPOT_REGIONS,
        home=SPOT_STAND_STOW,
        region_of=spot_region,
        description="Boston Dynamics Spot + Spot Arm (built-in MJCF, primitive collision shapes)",
        extra={
            "postures": {"stand_stow": SPOT_STAND_STOW, "arm_out": SPOT_ARM_OUT},
            "body_box": _body_box(m),
            "standing_height": _standing_height(m),
            "foot_sites": tuple(f"{SPOT_LEG_LINK_PREFIX[leg]}_foot_center" for leg in SPOT_LEGS),
            "foot_radius": SPOT_FOOT_RADIUS,
            "leg_joints": SPOT_LEG_JOINTS,
            "arm_joints": SPOT_ARM_JOINTS,
            "gripper_joint": SPOT_GRIPPER_JOINT,
            "sdk_joint_order": SPOT_JOINTS,
            "sdk_ignored_joints": ("arm0.hr0",),
            "official_joint_names": SPOT_OFFICIAL_JOINTS,
            "leg_regions": SPOT_LEG_REGIONS,
            "free_joint": "body_free",
        },
    )
    return RobotModel(m, replace(spec, profile=SPOT_PROFILE), mjcf=asset_xml("spot_arm"))


# -- profiles -----------------------------------------------------------------------------------
#: The paper's sizes (Section "Data collection"): Spot 104 markers x 50 configurations at 60 Hz in
#: 2.5 h, FR3 10 markers x 25 configurations at 30 Hz in 12 min. Recording duration = total time
#: / (configurations x (markers + 1 no-contact)): Spot 9000 s / (50 x 105) = 1.71 s -> 1.7 s;
#: FR3 720 s / (25 x 11) = 2.62 s -> 2.6 s. That share also held the operator's walk between
#: markers, so these durations are upper bounds of the paper's actual recording time.
#: Results: the paper's Table 1 (80/20 random frame split): (acc % at 12 cm, L2 cm).
FR3_PROFILE = RobotProfile(
    name="fr3",
    description=DescriptionRef(builtin="fr3"),
    sensor="franka",
    sensor_default=False,
    rate_hz=30.0,
    paper=PaperSetup(
        configurations=25,
        rate_hz=30.0,
        duration_s=2.6,
        markers=10,
        results={
            "knn-classifier": (55.8, 20.3),
            "knn-regressor": (43.3, 17.2),
            "paper-classification": (53.7, 14.8),
            "paper-regression": (83.5, 8.0),
        },
    ),
    region_map="fr3",
    actions="franka",
    executor="franka_pick",
    family="fr3",
    demo_sizes={"configurations": 12, "duration_s": 2.6, "rate_hz": 30.0, "points": 6},
)
SPOT_PROFILE = RobotProfile(
    name="spot_arm",
    description=DescriptionRef(builtin="spot_arm"),
    sensor="spot",
    sensor_default=False,
    rate_hz=60.0,
    paper=PaperSetup(
        configurations=50,
        rate_hz=60.0,
        duration_s=1.7,
        markers=104,
        results={
            "knn-classifier": (34.3, 24.1),
            "knn-regressor": (45.9, 19.4),
            "paper-classification": (54.9, 13.7),
            "paper-regression": (86.5, 7.2),
        },
    ),
    region_map="spot_arm",
    actions="spot",
    executor="spot",
    family="spot_arm",
    # Spot at 30 Hz (paper: 60 Hz): half the frames, nearly the same information (consecutive
    # frames of a held touch are close to identical), so the demo fits its time budget
    demo_sizes={"configurations": 6, "duration_s": 1.7, "rate_hz": 30.0, "points": 12},
)
#: family of a description the loader recognises (official FR3 / Spot joints)
RECOGNISED_FAMILY = {"fr3": "fr3", "spot": "spot_arm"}

register_profile(FR3_PROFILE)
register_profile(SPOT_PROFILE)
register_builtin("fr3", fr3)
register_builtin("spot_arm", spot_arm)
#: the built-in robot tools show by default (the one with the most regions and markers)
SHOWCASE_ROBOT = SPOT_PROFILE.name
