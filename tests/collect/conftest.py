"""Fixtures of the collector tests: a few FR3 markers (the FR3 itself is tests/conftest.py's)."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.robots import MarkerSet, RobotModel


@pytest.fixture(scope="session")
def fr3_markers(fr3: RobotModel) -> MarkerSet:
    pts = fr3.sample_surface(
        3, rng=np.random.default_rng(5), links=["fr3_link3", "fr3_link5", "fr3_link7"]
    )
    return MarkerSet.from_points("fr3", "test", pts)
