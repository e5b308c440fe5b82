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
