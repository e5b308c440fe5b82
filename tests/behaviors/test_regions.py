"""Region maps: parsing, validation messages, and the geometry of classification."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac.behaviors.actions import FRANKA_ACTIONS, LOG_ACTIONS, SPOT_ACTIONS, ActionSpec
from unitac.behaviors.regions import (
    builtin_map_names,
    builtin_region_map,
    load_region_map,
    parse_region_map,
)
from unitac.errors import ConfigError, UnknownNameError
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel

MAP = """
robot: two_link
dispatch: {cooldown_s: 2.0}
regions:
  - name: tip
    link: l1
    sphere: {center: [0.5, 0, 0], radius: 0.06}
    action: {name: beep, volume: 3}
  - name: near
    link: l1
    box: {min: [0.0, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: wave
  - name: far
    link: l1
    halfspace: [{normal: [2, 0, 0], offset: 0.5}, {normal: [0, 0, 1], offset: -0.1}]
    action: shrug
  - name: labelled
    label: [base]
    action: nod
"""


def _pt(q: float, x_link: float, z: float = 0.04) -> np.ndarray:
    """A point at distance x_link along l1 when j1 = q, base frame."""
    return np.array([x_link * np.cos(q), x_link * np.sin(q), 0.1 + z])


def test_classify_follows_the_link_frame(two_link: RobotModel) -> None:
    rmap = parse_region_map(MAP, source="t.yaml")
    assert rmap.names == ("tip", "near", "far", "labelled")
    assert rmap.dispatch.cooldown_s == 2.0
    assert rmap.dispatch.settle_s == 0.8  # default kept
    cls = rmap.bind(two_link)
    for q in (0.0, 1.2, -2.5):
        qv = np.array([q])
        assert cls.classify(_pt(q, 0.1), qv).name == "near"  # type: ignore[union-attr]
        assert cls.classify(_pt(q, 0.49), qv).name == "tip"  # type: ignore[union-attr]
        # halfspace 2x >= 0.5 -> x >= 0.25 (normal normalised, offset scaled with it)
        assert cls.classify(_pt(q, 0.3), qv).name == "far"  # type: ignore[union-attr]
    # the same base-frame point is in "near" at q=0 and nowhere once the link turned away
    p = _pt(0.0, 0.2)
    assert cls.classify(p, np.array([0.0])) is not None
    assert cls.classify(p, np.array([1.5])) is None
    # a label-only region catches any point carrying its label; first match still wins
    assert (
        cls.classify(np.array([-5.0, 5.0, 5.0]), np.array([0.0]), label="base").name == "labelled"
    )  # type: ignore[union-attr]
    assert cls.classify(_pt(0.0, 0.1), np.array([0.0]), label="base").name == "near"  # type: ignore[union-attr]
    assert cls.classify(np.array([-5.0, 5.0, 5.0]), np.array([0.0]), label="l1") is None


def test_actions_carry_params_and_any_name_for_other_robots() -> None:
    rmap = parse_region_map(MAP)
    tip = rmap.region("tip")
    assert tip.action == ActionSpec("beep", {"volume": 3.0})
    assert str(tip.action) == "beep(volume=3.0)"
    with pytest.raises(
        UnknownNameError, match=r"unknown region 'nope'.*\[far, labelled, near, tip\]"
    ):
        rmap.region("nope")


def test_marker_regions_use_marker_positions(
    two_link: RobotModel, two_link_markers: MarkerSet
) -> None:
    text = """
robot: two_link
regions:
  - name: m1
    markers: {ids: [1], radius: 0.05}
    action: wave
"""
    cls = parse_region_map(text).bind(two_link, markers=two_link_markers)
    q = np.array([0.7])
    p1 = two_link.point_base("l1", np.array([0.45, 0.0, 0.04]), q)
    assert cls.classify(p1 + np.array([0.0, 0.0, 0.03]), q).name == "m1"  # type: ignore[union-attr]
    assert cls.classify(p1 + np.array([0.0, 0.0, 0.06]), q) is None
    assert cls.classify(two_link.point_base("l1", np.array([0.1, 0.0, 0.04]), q), q) is None


def test_marker_regions_need_a_marker_set(
    two_link: RobotModel, two_link_markers: MarkerSet
) -> None:
    text = "robot: two_link\nregions:\n  - {name: m, markers: {ids: [7]}, action: x}\n"
    rmap = parse_region_map(text, source="m.yaml")
    with pytest.raises(ConfigError, match=r"m.yaml: regions\[0\].markers: .*no marker set"):
        rmap.bind(two_link)
    with pytest.raises(
        ConfigError,
        match=r"regions\[0\].markers.ids: .*marker id 7 is not in the marker set \(ids 0..1\)",
    ):
        rmap.bind(two_link, markers=two_link_markers)


def test_unknown_link_names_the_touchable_links(two_link: RobotModel) -> None:
    text = "robot: two_link\nregions:\n  - {name: r, link: l9, box: {min: [0,0,0], max: [1,1,1]}, action: x}\n"  # noqa: E501
    with pytest.raises(ConfigError, match=r"r.yaml: regions\[0\].link: .*'l9'.*\[base, l1\]"):
        parse_region_map(text, source="r.yaml").bind(two_link)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("robot: [", r"bad.yaml: not valid YAML \(line"),
        ("- 1\n- 2\n", r"expected a mapping with 'robot' and 'regions'"),
        (
            "robot: x\nregions: [{name: a, action: b}]\ncolour: red\n",
            r"unknown key 'colour'; valid keys: \[format, version",
        ),
        (
            "format: other\nrobot: x\nregions: [{name: a, action: b}]\n",
            r"format: format is 'other', expected 'unitac.regions'",
        ),
        (
            "version: 9\nrobot: x\nregions: [{name: a, action: b}]\n",
            r"version: version 9 is not supported \(valid: 1\)",
        ),
        ("regions: [{name: a, action: b}]\n", r"robot: 'robot' must name the robot"),
        ("robot: x\nregions: []\n", r"regions: 'regions' must be a non-empty list"),
        ("robot: x\nregions: [5]\n", r"regions\[0\]: must be a mapping"),
        (
            "robot: x\nregions: [{action: b}]\n",
            r"regions\[0\].name: 'name' must be a non-empty string",
        ),
        ("robot: x\nregions: [{name: a}]\n", r"regions\[0\].action: region 'a' has no 'action'"),
        (
            "robot: x\nregions: [{name: a, action: b, size: 3}]\n",
            r"regions\[0\]: unknown key 'size'; valid keys: \[name, action, link",
        ),
        (
            "robot: x\nregions: [{name: a, action: b}, {name: a, action: c}]\n",
            r"regions\[1\].name: region name 'a' is used twice",
        ),
        (
            "robot: x\nregions: [{name: a, action: [1]}]\n",
            r"regions\[0\].action: must be an action name or a mapping",
        ),
        (
            "robot: x\nregions: [{name: a, action: {name: b, k: [1]}}]\n",
            r"regions\[0\].action.k: parameter 'k' must be a string or a number",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, link: 3}]\n",
            r"regions\[0\].link: 'link' must be a link name",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, box: {min: [0,0,0], max: [1,1,1]}, sphere: {center: [0,0,0], radius: 1}}]\n",  # noqa: E501
            r"regions\[0\]: region 'a' has several shapes \['box', 'sphere'\]; give at most one of \[box, halfspace, sphere, markers\]",  # noqa: E501
        ),
        (
            "robot: x\nregions: [{name: a, action: b, box: {min: [0,0,0]}}]\n",
            r"regions\[0\].box: must be \{min: \[x, y, z\], max",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, box: {min: [0,2,0], max: [1,1,1]}}]\n",
            r"regions\[0\].box: min \[0.0, 2.0, 0.0\] must be <= max",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, box: {min: [0,0], max: [1,1,1]}}]\n",
            r"regions\[0\].box.min: must be 3 finite numbers, got \[0, 0\]",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, box: {min: [a,b,c], max: [1,1,1]}}]\n",
            r"regions\[0\].box.min: must be 3 numbers",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, halfspace: []}]\n",
            r"regions\[0\].halfspace: must give at least one",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, halfspace: {normal: [0,0,0], offset: 0}}]\n",
            r"regions\[0\].halfspace.normal: normal must not be zero",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, halfspace: [{normal: [0,0,1]}]}]\n",
            r"regions\[0\].halfspace\[0\]: must be \{normal",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, halfspace: {normal: [0,0,1], offset: z}}]\n",
            r"halfspace.offset: offset must be a number \[m\], got 'z'",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, sphere: {center: [0,0,0], radius: 0}}]\n",
            r"regions\[0\].sphere.radius: must be a number > 0 \[m\], got 0",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, sphere: {center: [0,0,0]}}]\n",
            r"regions\[0\].sphere: must be \{center",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, markers: {ids: []}}]\n",
            r"regions\[0\].markers.ids: ids must be a non-empty list of integers",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, markers: [1, 2]}]\n",
            r"regions\[0\].markers: must be \{ids: \[marker ids\], radius",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, link: l1, markers: {ids: [1]}}]\n",
            r"regions\[0\].link: a markers region takes no 'link'",
        ),
        (
            "robot: x\nregions: [{name: a, action: b, label: [1]}]\n",
            r"regions\[0\].label: 'label' must be a region label or a list",
        ),
        (
            "robot: x\ndispatch: {cooldown_s: -1}\nregions: [{name: a, action: b}]\n",
            r"dispatch.cooldown_s: must be a number >= 0, got -1",
        ),
        (
            "robot: x\ndispatch: {wait: 1}\nregions: [{name: a, action: b}]\n",
            r"dispatch: unknown key 'wait'; valid keys: "
            r"\[debounce_s, cooldown_s, settle_s, confirm_s, min_confidence, sustain_s\]",
        ),
        (
            "robot: x\ndispatch: 3\nregions: [{name: a, action: b}]\n",
            r"dispatch: must be a mapping",
        ),
    ],
)
def test_validation_messages_name_file_field_and_choices(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        parse_region_map(text, source="bad.yaml")
    assert str(info.value).startswith("bad.yaml")


def test_actions_are_checked_against_the_robot_catalogue() -> None:
    with pytest.raises(
        ConfigError,
        match=r"s.yaml: regions\[0\].action: unknown action 'dance' for spot; valid actions: \[turn_on_forehand, .*play_bow\]",  # noqa: E501
    ):
        parse_region_map("robot: spot_arm\nregions: [{name: a, action: dance}]\n", source="s.yaml")
    with pytest.raises(
        ConfigError,
        match=r"regions\[0\].action.leg: leg='xx' is not valid for action 'lift_leg'; valid values: \[fl, fr, hl, hr\]",  # noqa: E501
    ):
        parse_region_map(
            "robot: spot_arm\nregions: [{name: a, action: {name: lift_leg, leg: xx}}]\n"
        )
    with pytest.raises(
        ConfigError,
        match=r"regions\[0\].action.speed: action 'sit' has no parameter 'speed'; valid parameters: \[none\]",  # noqa: E501
    ):
        parse_region_map("robot: spot_arm\nregions: [{name: a, action: {name: sit, speed: 2}}]\n")
    with pytest.raises(
        ConfigError,
        match=r"action.height: height=0.9 of action 'lift_leg' is outside \[0.0, 0.25\]",
    ):
        parse_region_map(
            "robot: spot_arm\nregions: [{name: a, action: {name: lift_leg, height: 0.9}}]\n"
        )
    with pytest.raises(
        ConfigError,
        match=r"action.height: height of action 'lift_leg' must be a number, got 'high'",
    ):
        parse_region_map(
            "robot: spot_arm\nregions: [{name: a, action: {name: lift_leg, height: high}}]\n"
        )
    with pytest.raises(
        ConfigError,
        match=r"colour='blue' is not valid for action 'pick_block'; valid values: \[green, red, yellow\]",  # noqa: E501
    ):
        parse_region_map(
            "robot: fr3\nregions: [{name: a, action: {name: pick_block, colour: blue}}]\n"
        )
    # defaults are filled in
    rmap = parse_region_map("robot: spot_arm\nregions: [{name: a, action: lift_leg}]\n")
    assert dict(rmap.regions[0].action.params) == {"leg": "fl", "height": 0.12}
    # an explicit catalogue overrides the robot's
    parse_region_map(
        "robot: spot_arm\nregions: [{name: a, action: anything}]\n", catalog=LOG_ACTIONS
    )


def test_load_region_map_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing.yaml: region map file not found"):
        load_region_map(tmp_path / "missing.yaml")
    p = tmp_path / "m.yaml"
    p.write_text(MAP)
    assert load_region_map(p).source == str(p)


def test_builtin_maps_parse_and_cover_every_action() -> None:
    assert builtin_map_names() == ("fr3", "spot_arm")
    spot = builtin_region_map("spot_arm")
    assert {r.action.name for r in spot.regions} == set(SPOT_ACTIONS.names)
    fr3 = builtin_region_map("fr3")
    assert {r.action.params["colour"] for r in fr3.regions} == {"green", "red", "yellow"}
    assert {r.action.name for r in fr3.regions} == set(FRANKA_ACTIONS.names)
    with pytest.raises(
        UnknownNameError, match=r"unknown built-in region map 'ur5'.*\[fr3, spot_arm\]"
    ):
        builtin_region_map("ur5")


def test_public_names_import() -> None:
    import unitac
    import unitac.behaviors as b

    for name in ("Dispatcher", "RegionMap", "load_region_map"):
        assert getattr(unitac, name) is getattr(b, name)
    for name in (
        "FRANKA_ACTIONS",
        "SPOT_ACTIONS",
        "ActionCatalog",
        "ActionSpec",
        "Decision",
        "Dispatcher",
        "Executor",
        "DispatchSettings",
        "Region",
        "RegionClassifier",
        "RegionMap",
        "builtin_region_map",
        "load_region_map",
        "parse_region_map",
    ):
        assert hasattr(b, name), name
