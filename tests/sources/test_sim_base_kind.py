"""The simulator's base kinds: chosen once per source (fixed base or legged), and what each one
answers (postures, ground contact, feed-forward, errors)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.robots import RobotModel
from unitac.sources.sim import BodyPose, SimSource
from unitac.sources.sim.controllers import gravity_torques
from unitac.sources.sim.fixed_base import FixedBase
from unitac.sources.sim.legged_base import LeggedBase
from unitac.sources.sim.postures import detect_legs


def test_the_base_kind_follows_the_robot(fr3: RobotModel, spot: RobotModel) -> None:
    arm, dog = SimSource(fr3, noise=False), SimSource(spot, noise=False)
    assert isinstance(arm.base_kind, FixedBase) and arm.legs is None
    assert isinstance(dog.base_kind, LeggedBase) and dog.legs is dog.base_kind.legs
    assert len(dog.base_kind.legs.links) == 4
    assert arm.metadata()["controller"]["kind"] == FixedBase.controller_kind
    assert dog.metadata()["controller"]["kind"] == LeggedBase.controller_kind
    assert FixedBase.controller_kind != LeggedBase.controller_kind


def test_a_fixed_base_has_no_body_pose(fr3: RobotModel) -> None:
    sim = SimSource(fr3, noise=False)
    assert sim.posture(-1)[1] is None and sim.posture(2)[1] is None
    sim.set_posture(fr3.home, body_pose=BodyPose(dz=-0.05))  # ignored: nothing to move
    assert sim.config.body_pose is None and np.array_equal(sim.config.q_target, fr3.home)
    with pytest.raises(ConfigError, match=r"robot 'fr3' has a fixed base: body_pose_target"):
        sim.set_targets(body_pose_target=BodyPose(dz=-0.05))


def test_a_legged_base_stands_on_all_feet_and_none_in_the_air(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False)
    kind = sim.base_kind
    assert isinstance(kind, LeggedBase)
    mujoco.mj_forward(sim.model, sim.data)
    assert kind.support(sim.model, sim.data) == [True] * 4
    sim.data.qpos[2] += 0.3  # lift the whole robot off the floor
    mujoco.mj_forward(sim.model, sim.data)
    assert kind.support(sim.model, sim.data) == [False] * 4


def test_standing_feed_forward_without_support_is_the_limbs_gravity(spot: RobotModel) -> None:
    kind = LeggedBase(spot, detect_legs(spot), spot.home)
    scratch = mujoco.MjData(spot.model)
    g = gravity_torques(spot.model, scratch, spot, spot.home)
    ff = kind.stand_feedforward(spot.home, np.eye(3), [False] * 4)
    assert np.allclose(ff, g, atol=1e-9)
    # carried by the feet, the legs push: their torques change, the arm's do not
    carried = kind.stand_feedforward(spot.home, np.eye(3))
    legs = sorted(j for leg in kind.legs.joints for j in leg)
    arm = [j for j in range(spot.n) if j not in legs]
    assert np.abs(carried[legs] - g[legs]).max() > 1.0  # [Nm]
    assert np.allclose(carried[arm], g[arm], atol=1e-9)
