"""A small inline arm for the viewer tests: every primitive kind, a visual-only geom, a hidden
collision geom, an offset and rotated base (so base frame != world frame)."""

from __future__ import annotations

import numpy as np
import pytest

from inline_robot import inline_robot
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

ARM = """
<mujoco>
  <compiler angle="radian"/>
  <asset>
    <mesh name="tet" vertex="0 0 0  .05 0 0  0 .05 0  0 0 .05"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 .1"/>
    <body name="base" pos="0.1 -0.2 0.3" euler="0 0 0.5">
      <geom type="box" size=".1 .1 .05" mass="3" rgba="0.9 0.2 0.2 1"/>
      <body name="l1" pos="0 0 .1">
        <joint name="j1" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0 0 .3" size=".04" mass="1"/>
        <geom type="sphere" pos="0 0 .15" size=".03" group="3" mass=".1"/>
        <body name="l2" pos="0 0 .3">
          <joint name="j2" axis="0 1 0"/>
          <geom type="cylinder" fromto="0 0 0 .3 0 0" size=".03" mass="1"/>
          <geom type="ellipsoid" pos=".15 0 0" size=".05 .04 .035"
                contype="0" conaffinity="0" mass="0"/>
          <body name="l3" pos=".3 0 0">
            <joint name="j3" axis="0 1 0"/>
            <geom type="box" pos=".1 0 0" size=".1 .02 .02" mass=".5"/>
            <geom type="sphere" pos=".2 0 0" size=".03" mass=".2"/>
            <geom type="mesh" mesh="tet" pos=".25 0 0" mass=".05"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="session")
def arm() -> RobotModel:
    return inline_robot(
        ARM,
        name="arm",
        joints=("a1", "a2", "a3"),
        mj_joints=("j1", "j2", "j3"),
        home=(0.3, 0.4, -0.3),
        links=("l1", "l2", "l3"),
    )


@pytest.fixture(scope="session")
def arm_markers(arm: RobotModel) -> MarkerSet:
    pts = arm.sample_surface(12, rng=np.random.default_rng(5))
    return MarkerSet.from_points("arm", "test", pts)
