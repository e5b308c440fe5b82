# ruff: noqa: E501  (inline XML reads best unbroken)
"""Descriptions that loaded but were wrong in silence are refused, one line each (QA pass).

Before: a ball joint was dropped from the joint list (the arm hung limp and collect failed
with "did not settle"); a loose free body became the robot's floating base; a planar joint was
dropped and its links became unsensed; two joints of one name gave two columns of one name;
``floating:=ture`` bolted the robot down; a folder given as --description was looked up as a
robot name.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from unitac.errors import DescriptionError
from unitac.robots.layouts import robot_args_hint
from unitac.robots.loader import load_description

ARM_MJCF = """<mujoco model="qa_mj">
  <worldbody>
    <body name="base">
      <geom type="cylinder" size="0.06 0.04"/>
      <body name="l1" pos="0 0 0.08">
        <joint name="q1" type="{q1}" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <body name="l2" pos="0.3 0 0">
          <joint name="q2" type="hinge" axis="0 1 0"/>
          <geom type="sphere" size="0.04" mass="0.5"/>
        </body>
      </body>
    </body>
    {extra}
  </worldbody>
</mujoco>
"""

INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
ARM_URDF = f"""<robot name="qa_urdf">
  <link name="base">{INERTIAL}<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <joint name="j1" type="{{j1}}"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="l1">{INERTIAL}<collision><geometry><sphere radius="0.05"/></geometry></collision></link>
  <joint name="{{j2}}" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <link name="l2">{INERTIAL}<collision><geometry><sphere radius="0.05"/></geometry></collision></link>
</robot>
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_plain_descriptions_load(tmp_path: Path) -> None:
    mj = load_description(_write(tmp_path, "a.xml", ARM_MJCF.format(q1="hinge", extra="")))
    assert mj.joint_names == ("q1", "q2") and not mj.floating_base
    ur = load_description(_write(tmp_path, "a.urdf", ARM_URDF.format(j1="revolute", j2="j2")))
    assert ur.joint_names == ("j1", "j2")


def test_ball_joint_is_refused(tmp_path: Path) -> None:
    p = _write(tmp_path, "ball.xml", ARM_MJCF.format(q1="ball", extra=""))
    with pytest.raises(
        DescriptionError, match=r"joint 'q1' is a ball joint: .* three hinge joints"
    ):
        load_description(p)


def test_a_loose_free_body_is_not_the_base(tmp_path: Path) -> None:
    loose = '<body name="cup" pos="1 0 0.1"><freejoint name="cup_free"/><geom size="0.02"/></body>'
    p = _write(tmp_path, "loose.xml", ARM_MJCF.format(q1="hinge", extra=loose))
    with pytest.raises(DescriptionError, match=r"free joint is on body 'cup', which carries none"):
        load_description(p)
    arm = ARM_MJCF.format(q1="hinge", extra="").replace(
        '<body name="base">', '<body name="base"><freejoint/>'
    )
    two = arm.replace("</worldbody>", loose + "</worldbody>")
    with pytest.raises(DescriptionError, match=r"2 free joints \(#0, cup_free\)"):
        load_description(_write(tmp_path, "two.xml", two))
    assert load_description(_write(tmp_path, "float.xml", arm)).floating_base


def test_planar_joint_and_duplicate_names_are_refused(tmp_path: Path) -> None:
    p = _write(tmp_path, "planar.urdf", ARM_URDF.format(j1="planar", j2="j2"))
    with pytest.raises(
        DescriptionError,
        match=r"joint 'j1' has type 'planar'; valid: revolute, continuous, prismatic, fixed, floating",
    ):
        load_description(p)
    p = _write(tmp_path, "dup.urdf", ARM_URDF.format(j1="revolute", j2="j1"))
    with pytest.raises(DescriptionError, match=r"two joints are named 'j1'"):
        load_description(p)


@pytest.mark.parametrize("value", ["ture", "maybe", ""])
def test_floating_typo_is_refused(tmp_path: Path, value: str) -> None:
    p = _write(tmp_path, "a.urdf", ARM_URDF.format(j1="revolute", j2="j2"))
    with pytest.raises(DescriptionError, match=rf"floating:='{value}' is not a yes/no value"):
        load_description(p, xacro_args={"floating": value})
    assert load_description(p, xacro_args={"floating": "True"}).floating_base


def test_a_folder_is_not_a_description(tmp_path: Path) -> None:
    with pytest.raises(DescriptionError, match="is a folder; give the description file in it"):
        load_description(tmp_path)


def test_the_hint_command_quotes_paths_with_spaces(tmp_path: Path) -> None:
    d = tmp_path / "my robot"
    d.mkdir()
    robot = load_description(_write(d, "a.xml", ARM_MJCF.format(q1="hinge", extra="")))
    assert robot_args_hint(robot) == f"--description '{d / 'a.xml'}'"


@pytest.mark.parametrize(
    ("home", "words"),
    [
        ("{j1: 99}", "home: joint 'j1': 99 is outside its limits [-1, 1]"),
        ("{j1: .nan}", "home: joint 'j1': must be a finite number, got nan"),
        ("{j2: abc}", "home: joint 'j2': must be a finite number, got 'abc'"),
        ("[0, true]", "home: joint 'j2': must be a finite number, got True"),
    ],
)
def test_profile_postures_are_finite_and_within_limits(
    tmp_path: Path, home: str, words: str
) -> None:
    """A home out of the joint's range, NaN or a word was taken (a word: a ValueError that the
    CLI showed as 'unexpected')."""
    from unitac.errors import ConfigError
    from unitac.robots.profile_file import load_profile_file

    _write(tmp_path, "a.urdf", ARM_URDF.format(j1="revolute", j2="j2"))
    head = "format: unitac.robot_profile\nversion: 1\ndescription: a.urdf\n"
    ok = _write(tmp_path, "ok.yaml", head + "home: {j1: 0.5}\npostures: {up: [1, -1]}\n")
    assert tuple(load_profile_file(ok).home) == (0.5, 0.0)
    bad = _write(tmp_path, "bad.yaml", head + f"home: {home}\n")
    with pytest.raises(ConfigError, match=re.escape(f"bad.yaml: {words}")):
        load_profile_file(bad)


@pytest.mark.parametrize("content", [b'<mujoco model="x"><worldbody>', b"\xff\xfe\x00"])
def test_a_bundles_broken_robot_model_is_one_line(tmp_path: Path, content: bytes) -> None:
    """A truncated or binary robot/model.xml in a bundle was an 'unexpected' ParseError."""
    from unitac.errors import BundleError
    from unitac.robots.record import load_embedded

    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "model.xml").write_bytes(content)
    with pytest.raises(
        BundleError, match=r"robot/model.xml: the bundle's robot model is not valid XML"
    ):
        load_embedded({"model_file": "robot/model.xml", "spec": {}}, tmp_path)
