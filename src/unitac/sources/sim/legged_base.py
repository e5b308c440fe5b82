"""`LeggedBase`: a robot standing on its feet on the floor (Spot), held by a standing joint PD
with the quasi-static foot-force feed-forward."""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import mujoco
import numpy as np

from ...robots.model import RobotModel
from ...types import FloatArray
from .base_kind import BaseKind
from .postures import BodyPose, Legs, PostureModel, body_pose_joints, feet_base, floating_posture

#: foot friction while settling, relative to the model's
SETTLE_FRICTION_REL = 0.05


class LeggedBase(BaseKind):
    """The legged kind: feet on the ground, body pose targets, standing feed-forward.

    robot: the nominal robot; legs: its feet (`detect_legs`); q_home: home joints (n,) [rad],
    whose stand sets the standing height.
    """

    controller_kind: ClassVar[str] = "standing joint PD + learned feed-forward"
    legs: Legs

    def __init__(self, robot: RobotModel, legs: Legs, q_home: FloatArray) -> None:
        self.robot = robot
        self.legs = legs
        self._scratch = mujoco.MjData(robot.model)
        self._dofs = robot.dof_adr
        self._base_id = robot.body_id(robot.base_link)
        self._feet = [robot.body_id(lk) for lk in legs.links]
        z = feet_base(robot, legs, q_home)[:, 2]
        #: height of the base above the floor in the nominal stand [m]
        self.stand_height = float(legs.radius - z.min())

    def ground_bodies(self, model: mujoco.MjModel) -> list[int] | None:
        """The base, the feet and the feet's parents (the lower legs)."""
        return [self._base_id, *self._feet, *(int(model.body_parentid[b]) for b in self._feet)]

    def home_pose(self) -> BodyPose | None:
        return BodyPose()

    def random_posture(
        self, q_home: FloatArray, rng: np.random.Generator, pm: PostureModel
    ) -> tuple[FloatArray, BodyPose | None]:
        q, pose = floating_posture(self.robot, self.legs, q_home, rng, pm)
        return q, pose

    def explicit_posture(
        self, q: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, BodyPose | None]:
        """Leg joints recomputed from `body_pose` (default: the nominal stand), the feet where
        q's stand puts them."""
        pose = body_pose or BodyPose()
        return body_pose_joints(self.robot, self.legs, q, pose), pose

    def body_pose_goal(self, goal: FloatArray, q_home: FloatArray, pose: BodyPose) -> FloatArray:
        # relative to the nominal stand (home legs), other joints as in the goal
        other = list(self.legs.other_joints)
        stand = q_home.copy()
        stand[other] = goal[other]
        return body_pose_joints(self.robot, self.legs, stand, pose)

    def initial_state(
        self, q_target: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, FloatArray]:
        qpos = self.robot.qpos(q_target, base_pose=self._base_pose(body_pose))
        r_wb = (body_pose or BodyPose()).rotation()
        return qpos, self.stand_feedforward(q_target, r_wb)

    def settle(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int) -> None:
        # Slippery feet first: the legs' squeeze (PD error from sag and contact penetration)
        # would otherwise stay locked in by friction and creep out during recordings.
        friction = m.geom_friction[:, 0].copy()
        m.geom_friction[:, 0] = friction * SETTLE_FRICTION_REL
        mujoco.mj_step(m, d, nstep=nstep)
        m.geom_friction[:, 0] = friction
        mujoco.mj_step(m, d, nstep=nstep)

    def live_feedforward(
        self, q_target: FloatArray, m: mujoco.MjModel, d: mujoco.MjData
    ) -> FloatArray:
        """Standing torques on the feet that touch the ground now, at the body's tilt now."""
        r_wb = d.xmat[self._base_id].reshape(3, 3).copy()
        return self.stand_feedforward(q_target, r_wb, self.support(m, d))

    def support(self, m: mujoco.MjModel, d: mujoco.MjData) -> list[bool]:
        """Which feet touch the ground now, one flag per foot of `legs`."""
        feet = self._feet
        on = [False] * len(feet)
        for i in range(d.ncon):
            c = d.contact[i]
            for b in (int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])):
                if b in feet:
                    on[feet.index(b)] = True
        return on

    def _base_pose(self, pose: BodyPose | None) -> FloatArray:
        """The free joint's qpos (7,) for a body pose target: position [m], quaternion wxyz."""
        if pose is None:
            return np.zeros(7)
        r = pose.rotation()
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, r.reshape(-1))
        pos = np.array([pose.dx, pose.dy, self.stand_height + pose.dz])
        return np.concatenate([pos, quat])

    def stand_feedforward(
        self, q: FloatArray, r_wb: FloatArray, support: Sequence[bool] | None = None
    ) -> FloatArray:
        """Quasi-static standing torques on the nominal model, (n,) [Nm]: gravity of the limbs
        (base held) minus J^T of the minimum-norm foot forces that carry the whole robot
        (total force = weight, moment about the centre of mass = 0) on the support feet.

        q: joint targets (n,); r_wb: body orientation in the world (3, 3); support: which feet
        carry (default: all).
        """
        robot, legs = self.robot, self.legs
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(r_wb).reshape(-1))
        m0, d0 = robot.model, self._scratch
        d0.qpos[:] = robot.qpos(q, base_pose=np.concatenate([np.zeros(3), quat]))
        d0.qvel[:] = 0.0
        mujoco.mj_kinematics(m0, d0)
        mujoco.mj_comPos(m0, d0)
        mujoco.mj_comVel(m0, d0)
        bias = np.zeros(m0.nv)
        mujoco.mj_rne(m0, d0, 0, bias)
        ff: FloatArray = bias[self._dofs].copy()
        root = int(m0.body_rootid[self._base_id])
        com_w = d0.subtree_com[root] - d0.xpos[self._base_id]
        com_b = r_wb.T @ com_w
        weight = robot.total_mass * float(-m0.opt.gravity[2])
        up_b = r_wb.T @ np.array([0.0, 0.0, 1.0])
        use = [i for i in range(len(legs.links)) if support is None or support[i]]
        if not use:
            return ff
        feet = feet_base(robot, legs, q)
        a = np.zeros((6, 3 * len(use)))
        for c, i in enumerate(use):
            a[:3, 3 * c : 3 * c + 3] = np.eye(3)
            r = feet[i] - com_b
            a[3:, 3 * c : 3 * c + 3] = np.array(
                [[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]
            )
        b = np.concatenate([weight * up_b, np.zeros(3)])
        forces = a.T @ np.linalg.lstsq(a @ a.T, b, rcond=None)[0]
        for c, i in enumerate(use):
            jac = robot.point_jacobian(legs.links[i], legs.points[i], q)
            ff -= jac.T @ forces[3 * c : 3 * c + 3]
        return ff
