"""A misspelled ``--xacro-arg`` is an error naming the description's arguments, not silently
ignored (issue 13, item 6); and a marker file of another robot is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from unitac.cli._common import load_markers
from unitac.errors import ConfigError, DescriptionError
from unitac.robots import MarkerSet, load_robot
from unitac.robots.loader import expand_xacro

XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="xtoy">
  <xacro:arg name="radius" default="0.01"/>
  <xacro:arg name="hand" default="false"/>
  <link name="base"><collision><geometry><sphere radius="$(arg radius)"/></geometry></collision>
  </link>
</robot>
"""


def test_misspelled_xacro_argument(tmp_path: Path) -> None:
    x = tmp_path / "r.urdf.xacro"
    x.write_text(XACRO)
    assert 'radius="0.07"' in expand_xacro(x, xacro_args={"radius": "0.07", "hand": "true"})
    with pytest.raises(DescriptionError) as e:
        expand_xacro(x, xacro_args={"radius": "0.07", "hnad": "true"})
    assert str(e.value) == (
        f"{x}: xacro argument 'hnad' is not an argument of this description (its arguments: "
        "hand, radius)"
    )


def test_markers_of_another_robot_are_refused(tmp_path: Path) -> None:
    spot = load_robot("spot_arm")
    fr3 = load_robot("fr3")
    pts = spot.sample_surface(2, rng=np.random.default_rng(0), links=["body"])
    path = tmp_path / "m.json"
    MarkerSet.from_points("spot_arm", "test", pts).save(path)
    assert len(load_markers(str(path), spot)) == 2
    with pytest.raises(ConfigError) as e:
        load_markers(str(path), fr3)
    assert str(e.value).startswith(
        f"{path}: robot: the markers are for robot 'spot_arm', not 'fr3'"
    )
    # a file that names no robot is checked by its links
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "robot": ""}))
    with pytest.raises(ConfigError, match="not a touchable link of 'fr3'"):
        load_markers(str(path), fr3)
