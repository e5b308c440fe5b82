"""Small inline arm and planted-contact frames for the model tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from inline_robot import make_arm
from unitac.models.frames import LabeledFrames
from unitac.models.synthetic import synthetic_frames
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel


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
