"""Small robots written inline as MJCF text, for the tests of every package."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from unitac.robots.model import RobotModel, RobotSpec


def inline_robot(
    xml: str,
    *,
    name: str,
    joints: Sequence[str],
    home: Sequence[float],
    links: Sequence[str],
    base: str = "base",
    mj_joints: Sequence[str] | None = None,
) -> RobotModel:
    """A RobotModel from MJCF text. joints: the declared (SDK) joint names, in order;
    mj_joints: the MJCF's names of the same joints (default: `joints`); home: (n,) [rad];
    links: the touchable links, each its own region; base: the base link."""
    spec = RobotSpec(
        name=name,
        joint_names=tuple(joints),
        mj_joint_names=tuple(joints if mj_joints is None else mj_joints),
        base_link=base,
        touch_links=tuple(links),
        regions=tuple(links),
        home=tuple(home),
    )
    return RobotModel(mujoco.MjModel.from_xml_string(xml), spec)


#: a 4-joint toy arm (a vertical axis, two pitch joints, a roll at the hand), tests of every
#: package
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
    """The toy arm (`ARM`) at home (0, -0.5, 0.9, 0) rad, each link its own region."""
    return inline_robot(
        ARM,
        name="toy_arm",
        joints=("a1", "a2", "a3", "a4"),
        mj_joints=("j1", "j2", "j3", "j4"),
        home=(0.0, -0.5, 0.9, 0.0),
        links=("l1", "l2", "l3", "l4"),
    )
