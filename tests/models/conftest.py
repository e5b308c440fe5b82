"""Small inline arm and planted-contact frames for the model tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from inline_robot import inline_robot
from unitac.models.frames import LabeledFrames
from unitac.models.synthetic import synthetic_frames
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

ARM = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base">
      <geom type="cylinder" size=".08 .05" mass="3" contype="0" conaffinity="0"/>
      <body name="l1" pos="0 0 .05">
        <joint name="j1" axis="0 0 1" range="-2.5 2.5"/>
        <geom type="capsule" fromto="0 0 0 0 0 .3" size=".05" mass="2"/>
        <body name="l2" pos="0 0 .3">
          <joint name="j2" axis="0 1 0" range="-1.5 1.5"/>
          <geom type="capsule" fromto="0 0 0 .35 0 0" size=".045" mass="1.5"/>
          <body name="l3" pos=".35 0 0">
            <joint name="j3" axis="0 1 0" range="-2 2"/>
            <geom type="capsule" fromto="0 0 0 .3 0 0" size=".04" mass="1"/>
            <body name="l4" pos=".3 0 0">
              <joint name="j4" axis="1 0 0" range="-2.5 2.5"/>
              <geom type="box" pos=".06 0 0" size=".06 .04 .04" mass=".5"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def make_arm() -> RobotModel:
    return inline_robot(
        ARM,
        name="toy_arm",
        joints=("a1", "a2", "a3", "a4"),
        mj_joints=("j1", "j2", "j3", "j4"),
        home=(0.0, -0.5, 0.9, 0.0),
        links=("l1", "l2", "l3", "l4"),
    )


@pytest.fixture(scope="session")
def arm() -> RobotModel:
    return make_arm()


@pytest.fixture(scope="session")
def arm_markers(arm: RobotModel) -> MarkerSet:
    pts = arm.sample_surface(8, rng=np.random.default_rng(3), links=("l2", "l3", "l4"))
    return MarkerSet.from_points(arm.name, "test", pts)


@pytest.fixture(scope="session")
def arm_frames(arm: RobotModel, arm_markers: MarkerSet) -> LabeledFrames:
    torch.set_num_threads(1)
    return synthetic_frames(
        arm, [m.point for m in arm_markers], n_configurations=12, frames_per_episode=25, seed=5
    )
