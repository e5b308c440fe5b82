"""Small robots built inline for the behaviour tests, and the FR3 pick scene."""

from __future__ import annotations

import numpy as np
import pytest

from inline_robot import inline_robot
from unitac.behaviors.franka import PickScene, build_pick_scene
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel
from unitac.types import SurfacePoint

TWO_LINK = """
<mujoco model="two_link">
  <worldbody>
    <body name="base">
      <geom name="base_c" type="box" size="0.1 0.1 0.05"/>
      <body name="l1" pos="0 0 0.1">
        <joint name="j1" axis="0 0 1" range="-3 3"/>
        <inertial pos="0.25 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <geom name="l1_c" type="capsule" fromto="0 0 0 0.5 0 0" size="0.04"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def two_link_xml() -> str:
    """The MJCF text of the two-link robot (for tests that load it from a file)."""
    return TWO_LINK


@pytest.fixture
def two_link() -> RobotModel:
    """A base and one link along x, turned about z by joint j1."""
    return inline_robot(
        TWO_LINK, name="two_link", joints=("j1",), home=(0.0,), links=("base", "l1")
    )


@pytest.fixture
def two_link_markers() -> MarkerSet:
    pts = [
        SurfacePoint("l1", np.array([0.1, 0.0, 0.04]), np.array([0.0, 0.0, 1.0]), "l1"),
        SurfacePoint("l1", np.array([0.45, 0.0, 0.04]), np.array([0.0, 0.0, 1.0]), "l1"),
    ]
    return MarkerSet.from_points("two_link", "test", pts)


@pytest.fixture(scope="module")
def scene(fr3: RobotModel) -> PickScene:
    """The FR3 pick scene (table, blocks), one per test module: its simulation state moves."""
    return build_pick_scene(fr3)
