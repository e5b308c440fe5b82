"""Region maps and touch scripts that cannot work are refused before anything runs, in one
line naming the file, the field and the valid values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac.behaviors.regions import builtin_region_map, load_region_map, parse_region_map
from unitac.behaviors.script import check_touch_script, load_touch_script, parse_touch_script
from unitac.errors import ConfigError
from unitac.robots import RobotModel
from unitac.types import SurfacePoint

_MAP = "robot: spot_arm\nregions:\n  - {{name: a, {extra}action: sit}}\n"


def _bind(extra: str, spot: RobotModel) -> None:
    parse_region_map(_MAP.format(extra=extra), source="my map.yaml").bind(spot)


def test_a_map_link_named_base_is_refused_with_the_base_frame(spot: RobotModel) -> None:
    with pytest.raises(ConfigError) as e:
        _bind("link: base, box: {min: [0, 0, 0], max: [1, 1, 1]}, ", spot)
    msg = str(e.value)
    assert msg.startswith("my map.yaml: regions[0].link: region 'a': link 'base'")
    assert "its base frame is 'body'" in msg and "touchable links: [" in msg and "body" in msg


def test_a_map_label_the_sensor_never_gives_is_refused(spot: RobotModel) -> None:
    _bind("label: top, ", spot)  # a real label binds
    with pytest.raises(ConfigError) as e:
        _bind("label: [top, frontt], ", spot)
    msg = str(e.value)
    assert msg.startswith("my map.yaml: regions[0].label: region 'a': label 'frontt'")
    assert "valid labels: [arm, bottom," in msg


def test_an_unknown_map_link_is_refused(spot: RobotModel) -> None:
    with pytest.raises(ConfigError, match=r"regions\[0\]\.link: .*'no_such_link'.*\[arm_link"):
        _bind("link: no_such_link, sphere: {center: [0, 0, 0], radius: 0.1}, ", spot)


@pytest.mark.parametrize("loader", [load_region_map, load_touch_script])
def test_files_that_are_not_text_or_are_folders(loader: object, tmp_path: Path) -> None:
    binary = tmp_path / "bin ü.yaml"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=r"bin ü\.yaml: not a text file"):
        loader(binary)  # type: ignore[operator]
    with pytest.raises(ConfigError, match="is a folder, not a file"):
        loader(tmp_path)  # type: ignore[operator]


_SCRIPT = "robot: spot_arm\ntouches:\n  - {step}\n"


def _script(step: str) -> object:
    return parse_touch_script(_SCRIPT.format(step=step), source="touches.yaml")


def test_script_regions_and_links_are_checked_before_the_run(spot: RobotModel) -> None:
    classifier = builtin_region_map("spot_arm").bind(spot)
    check_touch_script(_script("{region: arm}"), classifier)  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as e:
        check_touch_script(_script("{region: armm}"), classifier)  # type: ignore[arg-type]
    msg = str(e.value)
    assert msg.startswith("touches.yaml: touches[0].region: 'armm' is not a region of the map")
    assert "gripper" in msg
    with pytest.raises(ConfigError, match=r"touches\[0\]\.expect: 'nope'.*, none\]"):
        check_touch_script(_script("{region: arm, expect: nope}"), classifier)  # type: ignore[arg-type]
    step = "{link: base, point: [0, 0, 0], normal: [0, 0, 1]}"
    with pytest.raises(ConfigError, match=r"touches\[0\]\.link: link 'base' is not a touch link"):
        check_touch_script(_script(step), classifier)  # type: ignore[arg-type]
    p = SurfacePoint("body", np.zeros(3), np.array([0.0, 0.0, 1.0]), "top")
    with pytest.raises(ConfigError, match=r"touches\[0\]\.region: region 'arm' holds no surface"):
        check_touch_script(_script("{region: arm}"), classifier, {"gripper": p})  # type: ignore[arg-type]


def test_script_field_errors_name_file_index_and_field() -> None:
    with pytest.raises(ConfigError, match=r"touches\.yaml: touches\[0\]\.link: 'link' must be"):
        _script("{link: 3, point: [0, 0, 0], normal: [0, 0, 1]}")
    with pytest.raises(ConfigError, match=r"touches\.yaml: touches\[0\]\.force_n: must be"):
        _script("{region: arm, force_n: .nan}")
    with pytest.raises(ConfigError, match=r"touches\.yaml: not valid YAML \(line 4\)"):
        parse_touch_script("robot: spot_arm\ntouches:\n  - [1, 2\n", source="touches.yaml")


def test_a_binary_block_calibration_is_one_line(tmp_path: Path) -> None:
    from unitac.behaviors.franka_robot import load_block_calibration

    p = tmp_path / "blocks.yaml"
    p.write_bytes(b"\xff\xfe" + bytes(range(200)))
    with pytest.raises(ConfigError, match=r"blocks\.yaml: not a text file \(byte 0 is not UTF-8\)"):
        load_block_calibration(p)
