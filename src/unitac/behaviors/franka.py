"""FR3 virtual buttons: a touch on a button picks up the block of that colour.

The pick scene (`build_pick_scene`) is the robot's own MJCF with, added by ``MjSpec``: a table
in front of the robot (top at z = 0 in the base frame, the robot standing on it), three 5 cm
blocks (green, red, yellow) on free joints, and one weld constraint per block between the hand
and the block, inactive. The built-in Franka Hand is fixed (fingers closed), so the grasp is the
weld, switched on at the grasp pose with the block's current pose relative to the hand (no jump)
and off again when the block is set down: a modelling shortcut, not a finger grasp.

`pick_trajectory` gives the joint targets (inverse kinematics of the TCP, hand pointing down):
home -> above the block -> at the block (``grasp``) -> lifted -> set back down (``release``) ->
above -> home, with minimum-jerk blends, about 8 s.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import mujoco
import numpy as np

from ..errors import UniTacError
from ..robots.model import RobotModel
from ..types import FloatArray
from .actions import FRANKA_ACTIONS, ActionSpec
from .trajectory import JointTrajectory, Keyframe, trajectory

log = logging.getLogger("unitac.behaviors.franka")

#: block colours (RGBA) and their (x, y) on the table, base frame [m]
BLOCKS: Mapping[str, tuple[tuple[float, float], tuple[float, float, float, float]]] = (
    MappingProxyType(
        {
            "green": ((0.45, 0.2), (0.1, 0.7, 0.2, 1.0)),
            "red": ((0.45, 0.0), (0.85, 0.1, 0.1, 1.0)),
            "yellow": ((0.45, -0.2), (0.95, 0.85, 0.1, 1.0)),
        }
    )
)
BLOCK_HALF = 0.025  # [m]
BLOCK_MASS = 0.1  # [kg]
#: table: centre and half extents, base frame [m] (top face at z = 0, clear of the robot's base)
TABLE_CENTER = (0.55, 0.0, -0.02)
TABLE_HALF = (0.25, 0.45, 0.02)
APPROACH_HEIGHT = 0.12  # above the block centre [m]
LIFT_HEIGHT = 0.20  # [m]


class FrankaActionError(UniTacError):
    """The FR3 cannot run an action (unreachable block, no adapter for the real robot)."""


@dataclass(frozen=True)
class PickScene:
    """The FR3 with a table and three blocks.

    model: compiled scene; robot: the FR3 `RobotModel` on the scene model (same joints and
    links); block_body / weld: MuJoCo ids per colour; block_qpos: qpos address of each block's
    (x, y, z, quaternion); tcp_site: id of the TCP site.
    """

    model: mujoco.MjModel
    robot: RobotModel
    block_body: Mapping[str, int]
    block_qpos: Mapping[str, int]
    weld: Mapping[str, int]
    tcp_site: int
    hand_body: int

    def block_home(self, colour: str) -> FloatArray:
        """Where the block of this colour starts: centre in the base/world frame, (3,) [m]."""
        (x, y), _ = BLOCKS[colour]
        return np.array([x, y, BLOCK_HALF])


def pick_scene_spec(robot: RobotModel, xml: str) -> mujoco.MjSpec:
    """The robot's MJCF text with the table, blocks and grasp welds added (not compiled)."""
    spec = mujoco.MjSpec.from_string(xml)
    spec.worldbody.add_geom(
        name="pick_table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_HALF),
        pos=list(TABLE_CENTER),
        rgba=[0.55, 0.4, 0.25, 1.0],
        contype=3,
        conaffinity=3,
    )
    hand = _hand_link(robot)
    inertia = BLOCK_MASS * (2 * BLOCK_HALF) ** 2 / 6.0
    for colour, ((x, y), rgba) in BLOCKS.items():
        body = spec.worldbody.add_body(
            name=f"block_{colour}",
            pos=[x, y, BLOCK_HALF],
            mass=BLOCK_MASS,
            ipos=[0.0, 0.0, 0.0],
            iquat=[1.0, 0.0, 0.0, 0.0],
            inertia=[inertia] * 3,
            explicitinertial=True,
        )
        # not "simple": the simulator's robot instances shift every body's centre of mass
        body.simple = 0
        # Three slides and a ball instead of a free joint: the robot stays a fixed-base robot
        # for the simulator (a free joint would make it a floating base). Not the robot's joint
        # defaults (armature, friction loss): a block is a free rigid body.
        for axis, name in (((1, 0, 0), "x"), ((0, 1, 0), "y"), ((0, 0, 1), "z")):
            jnt = body.add_joint(
                name=f"block_{colour}_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis)
            )
            jnt.armature, jnt.frictionloss, jnt.damping = 0.0, 0.0, [0.0, 0.0, 0.0]
        jnt = body.add_joint(name=f"block_{colour}_rot", type=mujoco.mjtJoint.mjJNT_BALL)
        jnt.armature, jnt.frictionloss, jnt.damping = 0.0, 0.0, [0.0, 0.0, 0.0]
        body.add_geom(
            name=f"block_{colour}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[BLOCK_HALF] * 3,
            rgba=list(rgba),
            friction=[1.0, 0.02, 0.001],
            # blocks touch the table and each other, never the robot (the grasp is a weld)
            contype=2,
            conaffinity=2,
        )
        spec.add_equality(
            name=f"grasp_{colour}",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=hand,
            name2=f"block_{colour}",
            active=False,
        )
    return spec


def block_joint_ids(scene: PickScene, model: mujoco.MjModel | None = None) -> list[int]:
    """MuJoCo joint ids of the blocks' slides and balls."""
    m = model if model is not None else scene.model
    return [int(m.joint(f"block_{c}_{a}").id) for c in BLOCKS for a in ("x", "y", "z", "rot")]


def free_the_blocks(scene: PickScene, model: mujoco.MjModel) -> None:
    """Undo the simulator's hold on undeclared joints for the blocks (no spring, no damper).

    `unitac.sources.sim.controllers.configure_model` holds every undeclared hinge/slide joint
    stiffly at its reference position (finger joints of a description); the blocks must move."""
    for j in block_joint_ids(scene, model):
        model.jnt_stiffness[j] = 0.0
        dof = int(model.jnt_dofadr[j])
        ndof = 3 if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_BALL) else 1
        model.dof_damping[dof : dof + ndof] = 0.0


def _hand_link(robot: RobotModel) -> str:
    return "fr3_hand" if "fr3_hand" in robot.links else robot.links[-1]


def build_pick_scene(robot: RobotModel, *, xml: str | None = None) -> PickScene:
    """The pick scene for an FR3 `robot` (default MJCF: the robot's own)."""
    if xml is None:
        if robot.mjcf is None:
            raise FrankaActionError(
                f"robot {robot.name!r} carries no MJCF text to build the pick scene from"
            )
        xml = robot.mjcf
    m = pick_scene_spec(robot, xml).compile()
    scene_robot = RobotModel(m, robot.spec)
    tcp_name = str(robot.spec.extra.get("tcp_site", "fr3_hand_tcp"))
    tcp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, tcp_name)
    if tcp < 0:
        raise FrankaActionError(f"robot {robot.name!r} has no TCP site {tcp_name!r}")
    bodies = {c: int(m.body(f"block_{c}").id) for c in BLOCKS}
    qadr = {c: int(m.jnt_qposadr[m.joint(f"block_{c}_x").id]) for c in BLOCKS}
    welds = {c: int(m.equality(f"grasp_{c}").id) for c in BLOCKS}
    hand = int(m.body(_hand_link(robot)).id)
    return PickScene(
        m,
        scene_robot,
        MappingProxyType(bodies),
        MappingProxyType(qadr),
        MappingProxyType(welds),
        tcp,
        hand,
    )


# -- kinematics ------------------------------------------------------------------------------
def tcp_pose(
    scene: PickScene, q: FloatArray, data: mujoco.MjData | None = None
) -> tuple[FloatArray, FloatArray]:
    """TCP rotation (3, 3) and position (3,) [m] in the world (= base) frame at q."""
    d = data if data is not None else mujoco.MjData(scene.model)
    d.qpos[scene.robot.qpos_adr] = q
    mujoco.mj_kinematics(scene.model, d)
    return d.site_xmat[scene.tcp_site].reshape(3, 3).copy(), d.site_xpos[scene.tcp_site].copy()


def solve_tcp_ik(
    scene: PickScene,
    p_target: FloatArray,
    r_target: FloatArray,
    q_start: FloatArray,
    *,
    iters: int = 200,
    tol_m: float = 1e-4,
) -> FloatArray:
    """Joint positions (n,) [rad] that put the TCP at p_target (3,) [m] with rotation r_target.

    Damped least squares on the 6-D site Jacobian, starting at q_start, within joint limits,
    with a light pull towards q_start in the null space (keeps the elbow where it was).
    """
    m, rb = scene.model, scene.robot
    d = mujoco.MjData(m)
    lim = rb.joint_limits
    q = np.asarray(q_start, dtype=np.float64).copy()
    jp = np.zeros((3, m.nv))
    jr = np.zeros((3, m.nv))
    err = np.zeros(6)
    for _ in range(iters):
        d.qpos[rb.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        r = d.site_xmat[scene.tcp_site].reshape(3, 3)
        err[:3] = p_target - d.site_xpos[scene.tcp_site]
        err[3:] = 0.5 * (
            np.cross(r[:, 0], r_target[:, 0])
            + np.cross(r[:, 1], r_target[:, 1])
            + np.cross(r[:, 2], r_target[:, 2])
        )
        if float(np.linalg.norm(err[:3])) < tol_m and float(np.linalg.norm(err[3:])) < 1e-3:
            return q
        mujoco.mj_jacSite(m, d, jp, jr, scene.tcp_site)
        jac = np.vstack([jp[:, rb.dof_adr], jr[:, rb.dof_adr]])
        jinv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-4 * np.eye(6))
        null = np.eye(rb.n) - jinv @ jac
        q = np.clip(q + jinv @ err + 0.05 * null @ (q_start - q), lim[:, 0], lim[:, 1])
    raise FrankaActionError(
        f"no joint solution puts the TCP at {np.round(p_target, 3).tolist()} m "
        f"(still {float(np.linalg.norm(err[:3])) * 1000:.1f} mm off)"
    )


def pick_trajectory(
    scene: PickScene,
    colour: str,
    q_home: FloatArray,
    *,
    p_block: FloatArray | None = None,
    yaw: float | None = None,
) -> JointTrajectory:
    """Joint targets to pick up the block `colour`, lift it, set it back and return to q_home.

    p_block: TCP position at the grasp, base frame, (3,) [m] (default: the scene's block centre;
    a real robot passes its calibrated pose, `unitac.behaviors.franka_robot`); yaw: rotation of
    the hand about the vertical at the grasp [rad] (default: the hand's yaw at home).
    Events: ``grasp:<colour>`` at the grasp pose, ``release:<colour>`` when it is set down.
    """
    spec = FRANKA_ACTIONS.validate(ActionSpec("pick_block", {"colour": colour}))
    c = spec.get_str("colour", colour)
    q0 = np.asarray(q_home, dtype=np.float64)
    r_home, _ = tcp_pose(scene, q0)
    # hand pointing straight down, keeping the home yaw of the hand (or the calibrated one)
    z = np.array([0.0, 0.0, -1.0])
    if yaw is None:
        x = r_home[:, 0] - z * float(r_home[:, 0] @ z)
        x /= np.linalg.norm(x)
    else:
        x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    r_down = np.column_stack([x, np.cross(z, x), z])
    block = scene.block_home(c) if p_block is None else np.asarray(p_block, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    q_above = solve_tcp_ik(scene, block + APPROACH_HEIGHT * up, r_down, q0)
    q_grasp = solve_tcp_ik(scene, block, r_down, q_above)
    q_lift = solve_tcp_ik(scene, block + LIFT_HEIGHT * up, r_down, q_grasp)
    return trajectory(
        q0,
        [
            Keyframe(q_above, 1.6),
            Keyframe(q_grasp, 1.0, event=f"grasp:{c}"),
            Keyframe(q_grasp, 0.3),
            Keyframe(q_lift, 1.2),
            Keyframe(q_lift, 0.8),
            Keyframe(q_grasp, 1.2, event=f"release:{c}"),
            Keyframe(q_grasp, 0.3),
            Keyframe(q_above, 0.6),
            Keyframe(q0, 1.4),
        ],
    )


def set_grasp(
    scene: PickScene, model: mujoco.MjModel, data: mujoco.MjData, colour: str, on: bool
) -> None:
    """Attach (weld, at the current relative pose) or release the block `colour`.

    model / data: the simulation running the scene (a copy of ``scene.model`` with the same ids).
    """
    m = model
    eq = scene.weld[colour]
    if on:
        h, b = scene.hand_body, scene.block_body[colour]
        r_h = data.xmat[h].reshape(3, 3)
        rel_p = r_h.T @ (data.xpos[b] - data.xpos[h])
        q_inv = np.zeros(4)
        rel_q = np.zeros(4)
        mujoco.mju_negQuat(q_inv, data.xquat[h])
        mujoco.mju_mulQuat(rel_q, q_inv, data.xquat[b])
        m.eq_data[eq, 0:3] = 0.0  # anchor at the block's origin
        m.eq_data[eq, 3:6] = rel_p  # block pose in the hand frame
        m.eq_data[eq, 6:10] = rel_q
        m.eq_data[eq, 10] = 1.0  # torque scale
    data.eq_active[eq] = 1 if on else 0


# -- executors -------------------------------------------------------------------------------
class FrankaPickExecutor:
    """Plays pick-block trajectories on the FR3 (simulated or real) or only logs them.

    send: called once per action with the joint trajectory to play (the simulator's target
    stream, or a real-robot adapter's joint-motion call); None with dry_run. on_event: called
    with ``grasp:<colour>`` / ``release:<colour>`` at those times (the simulator switches the
    weld). q_home: where every motion starts and ends, (7,) [rad].
    """

    def __init__(
        self,
        scene: PickScene,
        q_home: FloatArray,
        *,
        send: Callable[[JointTrajectory, float], None] | None = None,
        dry_run: bool = False,
        echo: Callable[[str], None] | None = None,
    ) -> None:
        if send is None and not dry_run:
            raise FrankaActionError(
                "no FR3 motion interface given: run in the simulator (--source sim) "
                "or use --dry-run"
            )
        self.scene = scene
        self.q_home = np.asarray(q_home, dtype=np.float64)
        self.send = send
        self.dry_run = dry_run
        self.echo = echo
        self._cache: dict[str, JointTrajectory] = {}
        self._t0 = -np.inf
        self._t1 = -np.inf
        self.current: JointTrajectory | None = None

    def plan(self, action: ActionSpec) -> JointTrajectory:
        spec = FRANKA_ACTIONS.validate(action)
        colour = spec.get_str("colour", "green")
        if colour not in self._cache:
            self._cache[colour] = pick_trajectory(self.scene, colour, self.q_home)
        return self._cache[colour]

    def start(self, action: ActionSpec, t: float) -> float:
        traj = self.plan(action)
        self._t0, self._t1 = t, t + traj.duration_s
        self.current = traj
        if self.dry_run or self.send is None:
            text = (
                f"[dry-run] FR3 {action}: {len(traj.times)} keyframes over "
                f"{traj.duration_s:.1f} s, "
                f"events {[e for _, e in traj.events]}"
            )
            log.info("%s", text)
            if self.echo is not None:
                self.echo(text)
        else:
            self.send(traj, t)
        return traj.duration_s

    def busy(self, t: float) -> bool:
        return self._t0 <= t < self._t1
