"""Touch scripts: parsing, validation messages, and where a region's touch lands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac.behaviors.regions import Sphere, builtin_region_map, parse_region_map
from unitac.behaviors.script import (
    load_touch_script,
    parse_touch_script,
    region_touch_point,
    region_touch_points,
)
from unitac.errors import ConfigError, UnknownNameError
from unitac.robots.model import RobotModel

REPO = Path(__file__).resolve().parents[2]


def test_examples_parse() -> None:
    spot = load_touch_script(REPO / "examples" / "touches_spot.yaml")
    assert spot.robot == "spot_arm" and spot.start_s == 1.0
    names = set(builtin_region_map("spot_arm").names)
    regions = [s.region for s in spot.steps if s.region is not None]
    assert names <= set(regions)  # every built-in region is touched
    assert any(s.during_action for s in spot.steps)
    unmapped = [s for s in spot.steps if s.point is not None]
    assert unmapped and all(s.expect is None for s in unmapped)
    fr3 = load_touch_script(REPO / "examples" / "touches_fr3.yaml")
    assert {s.region for s in fr3.steps if s.region} == set(builtin_region_map("fr3").names)


def test_explicit_point_is_normalised() -> None:
    sc = parse_touch_script(
        "robot: r\ntouches:\n  - {link: l1, point: [0.1, 0, 0], normal: [0, 0, 2], force_n: 5, expect: tip}\n"  # noqa: E501
    )
    st = sc.steps[0]
    assert st.point is not None and np.allclose(st.point.normal_link, [0, 0, 1])
    assert st.expect == "tip" and st.force_n == 5.0 and st.target_name == "l1:tip"
    assert (st.duration_s, st.pause_s, st.during_action) == (0.8, 1.0, False)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("robot: [", r"s.yaml: not valid YAML"),
        ("- 1\n", r"expected a mapping with 'robot' and 'touches'"),
        (
            "robot: r\ntouches: [{region: a}]\nspeed: 1\n",
            r"unknown key 'speed'; valid keys: \[format, version",
        ),
        (
            "format: x\nrobot: r\ntouches: [{region: a}]\n",
            r"format: format is 'x', expected 'unitac.touches'",
        ),
        (
            "version: 2\nrobot: r\ntouches: [{region: a}]\n",
            r"version: version 2 is not supported \(valid: 1\)",
        ),
        ("touches: [{region: a}]\n", r"robot: 'robot' must name the robot"),
        ("robot: r\ntouches: []\n", r"touches: 'touches' must be a non-empty list"),
        (
            "robot: r\nstart_s: -1\ntouches: [{region: a}]\n",
            r"start_s: must be a number in \[0.0, inf\], got -1",
        ),
        ("robot: r\ntouches: [3]\n", r"touches\[0\]: must be a mapping"),
        ("robot: r\ntouches: [{region: a, colour: red}]\n", r"touches\[0\]: unknown key 'colour'"),
        (
            "robot: r\ntouches: [{force_n: 3}]\n",
            r"touches\[0\]: give either 'region' or 'link' \+ 'point' \+ 'normal'",
        ),
        (
            "robot: r\ntouches: [{region: a, link: l}]\n",
            r"touches\[0\]: give either 'region' or 'link'",
        ),
        (
            "robot: r\ntouches: [{region: 3}]\n",
            r"touches\[0\].region: 'region' must be a region name",
        ),
        ("robot: r\ntouches: [{link: l, point: [0, 0, 0]}]\n", r"touches\[0\]: missing 'normal'"),
        (
            "robot: r\ntouches: [{link: l, point: [0, 0], normal: [0, 0, 1]}]\n",
            r"touches\[0\].point: must be 3 finite numbers",
        ),
        (
            "robot: r\ntouches: [{link: l, point: [0, 0, 0], normal: [0, 0, 0]}]\n",
            r"touches\[0\].normal: normal must not be zero",
        ),
        (
            "robot: r\ntouches: [{region: a, force_n: 0}]\n",
            r"touches\[0\].force_n: must be a number in \(0.0, 200.0\], got 0",
        ),
        (
            "robot: r\ntouches: [{region: a, duration_s: x}]\n",
            r"touches\[0\].duration_s: must be a number",
        ),
        (
            "robot: r\ntouches: [{region: a, pause_s: -1}]\n",
            r"touches\[0\].pause_s: must be a number in \[0.0, 60.0\]",
        ),
        (
            "robot: r\ntouches: [{region: a, during_action: 1}]\n",
            r"touches\[0\].during_action: 'during_action' must be true or false",
        ),
        (
            "robot: r\ntouches: [{region: a, expect: 3}]\n",
            r"touches\[0\].expect: 'expect' must be a region name or 'none'",
        ),
    ],
)
def test_script_errors_name_file_and_field(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_touch_script(text, source="s.yaml")


def test_missing_script_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"gone.yaml: touch script not found"):
        load_touch_script(tmp_path / "gone.yaml")


def test_region_touch_points_lie_in_their_regions(fr3: RobotModel) -> None:
    cls = builtin_region_map("fr3").bind(fr3)
    q = fr3.home
    pts = region_touch_points(cls, q, seed=0, samples=1500)
    assert set(pts) == {"green_button", "red_button", "yellow_button"}
    for name, sp in pts.items():
        p = fr3.point_base(sp.link, sp.p_link, q)
        assert cls.classify(p, q, label=sp.region).name == name  # type: ignore[union-attr]
        reg = cls.map.region(name)
        if reg.shape is None:  # a whole link (the green button): a sample on that link
            assert sp.link in reg.labels
            continue
        # a ball button's touch is the surface sample nearest the button's centre
        assert isinstance(reg.shape, Sphere) and reg.link is not None
        centre = fr3.point_base(reg.link, reg.shape.center, q)
        assert np.linalg.norm(p - centre) < 0.03
    # same seed, same points (cached or not)
    again = region_touch_points(cls, q, seed=0, samples=1500)
    assert all(np.allclose(again[k].p_link, pts[k].p_link) for k in pts)


def test_region_touch_point_errors(fr3: RobotModel) -> None:
    cls = builtin_region_map("fr3").bind(fr3)
    with pytest.raises(
        UnknownNameError,
        match=r"unknown region 'blue_button'.*\[green_button, red_button, yellow_button\]",
    ):
        region_touch_point(cls, "blue_button", fr3.home, samples=500)
    far = parse_region_map(
        "robot: fr3\nregions:\n  - {name: moon, box: {min: [5, 5, 5], max: [6, 6, 6]}, action: {name: pick_block}}\n",  # noqa: E501
        source="far.yaml",
    ).bind(fr3)
    with pytest.raises(
        ConfigError, match=r"far.yaml: region 'moon' contains no surface point of robot 'fr3'"
    ):
        region_touch_point(far, "moon", fr3.home, samples=500)
