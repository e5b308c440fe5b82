"""`BaseKind`: what a simulated robot's base changes in `SimSource`, chosen once per source.

A fixed-base arm (FR3) and a legged robot standing on the floor (Spot) differ in how a posture
is drawn, how the robot is settled into it, which feed-forward torques its controller adds and
which bodies touch the ground. Each kind is one class in its own module (`FixedBase`,
`LeggedBase`); the source asks its kind and never branches on the base itself.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import mujoco
import numpy as np

from ...types import FloatArray
from .postures import BodyPose, Legs, PostureModel


class BaseKind(ABC):
    """The base-specific part of a simulated robot (fixed base or legged).

    legs: the feet of a legged robot, None for a fixed base; controller_kind: what the dataset
    metadata calls the controller.
    """

    controller_kind: ClassVar[str]
    legs: Legs | None

    @abstractmethod
    def ground_bodies(self, model: mujoco.MjModel) -> list[int] | None:
        """Bodies allowed to touch the ground in `model` (None: no ground contact at all)."""

    @abstractmethod
    def home_pose(self) -> BodyPose | None:
        """The body pose target of the home configuration (None for a fixed base)."""

    @abstractmethod
    def random_posture(
        self, q_home: FloatArray, rng: np.random.Generator, pm: PostureModel
    ) -> tuple[FloatArray, BodyPose | None]:
        """A random posture around home: joint targets (n,) [rad] and the body pose target."""

    @abstractmethod
    def explicit_posture(
        self, q: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, BodyPose | None]:
        """The posture an explicit q (n,) [rad] and optional body pose stand for."""

    @abstractmethod
    def body_pose_goal(self, goal: FloatArray, q_home: FloatArray, pose: BodyPose) -> FloatArray:
        """Joint targets (n,) [rad] that move the body to `pose` (relative to the nominal stand)
        with the other joints as in `goal`; raises ConfigError for a robot that cannot."""

    @abstractmethod
    def initial_state(
        self, q_target: FloatArray, body_pose: BodyPose | None
    ) -> tuple[FloatArray, FloatArray]:
        """Where settling starts: MuJoCo qpos (nq,) and the feed-forward torques (n,) [Nm]."""

    @abstractmethod
    def settle(self, m: mujoco.MjModel, d: mujoco.MjData, nstep: int) -> None:
        """Run the physics that lets the robot settle (`nstep` steps per phase)."""

    @abstractmethod
    def live_feedforward(
        self, q_target: FloatArray, m: mujoco.MjModel, d: mujoco.MjData
    ) -> FloatArray:
        """The controller's feed-forward torques (n,) [Nm] at targets q_target, given the
        simulated state (m, d) as it is now."""
