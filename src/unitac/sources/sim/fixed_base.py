"""`FixedBase`: a robot bolted to the world (FR3), held by joint impedance with nominal gravity
compensation."""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from ...errors import ConfigError
from ...robots.model import RobotModel
from ...types import FloatArray
from .base_kind import BaseKind
from .controllers import gravity_torques
from .postures import BodyPose, PostureModel, fixed_base_posture


class FixedBase(BaseKind):
    """The fixed-base kind: no legs, no ground, gravity feed-forward on the nominal model.

    robot: the nominal robot (its masses are what the firmware believes).
    """

    controller_kind: ClassVar[str] = "joint impedance + nominal gravity compensation"

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.legs = None
        self._scratch = mujoco.MjData(robot.model)

    def ground_bodies(self, model: mujoco.MjModel) -> list[int] | None:
        return None

    def home_pose(self) -> BodyPose | None:
        return None

    def random_posture(
        self, q_home: FloatArray, rng: np.random.Generator, pm: PostureModel
    ) -> tuple[FloatArray, BodyPose | None]:
        return fixed_base_posture(self.robot, q_home, rng, pm), None

    def explicit_posture(
        self, q: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, BodyPose | None]:
        return q, None  # a fixed base has no body pose: it is ignored

    def body_pose_goal(self, goal: FloatArray, q_home: FloatArray, pose: BodyPose) -> FloatArray:
        raise ConfigError(
            f"robot {self.robot.name!r} has a fixed base: body_pose_target needs a legged robot"
        )

    def initial_state(
        self, q_target: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, FloatArray]:
        return self.robot.qpos(q_target), self._gravity(q_target)

    def settle(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int) -> None:
        mujoco.mj_step(m, d, nstep=nstep)

    def live_feedforward(
        self, q_target: FloatArray, m: mujoco.MjModel, d: mujoco.MjData
    ) -> FloatArray:
        return self._gravity(q_target)

    def _gravity(self, q: FloatArray) -> FloatArray:
        """Nominal gravity torques at q, (n,) [Nm]."""
        return gravity_torques(self.robot.model, self._scratch, self.robot, q)
