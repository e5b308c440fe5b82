# ruff: noqa: E501  (inline XML and message patterns read best unbroken)
"""Loading MJCF / URDF / xacro descriptions built inline: resolution, options and every error path."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from unitac.errors import DescriptionError
from unitac.robots import load_robot
from unitac.robots.loader import expand_xacro, find_packages, load_description

# A unit cube as OBJ (vertices at ±0.05 m), so meshes need no binary files.
CUBE_OBJ = (
    "\n".join(
        [f"v {x} {y} {z}" for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)]
        + [
            "f 1 3 4 2",
            "f 5 6 8 7",
            "f 1 2 6 5",
            "f 3 7 8 4",
            "f 1 5 7 3",
            "f 2 4 8 6",
        ]
    )
    + "\n"
)

URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="root">
    <inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <link name="arm">
    <inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://toy_pkg/meshes/arm.dae"/></geometry></visual>
    <collision><geometry><mesh filename="package://toy_pkg/meshes/cube.obj"/></geometry></collision>
  </link>
  <link name="tool"/>
  <link name="finger">
    <inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <joint name="j_b" type="revolute">
    <parent link="arm"/><child link="finger"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="j_a" type="continuous">
    <parent link="root"/><child link="arm"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="j_fixed" type="fixed"><parent link="arm"/><child link="tool"/></joint>
</robot>
"""


@pytest.fixture
def pkg_root(tmp_path: Path) -> Path:
    """A folder holding one ROS-style package ``toy_pkg`` with a mesh and a xacro."""
    pkg = tmp_path / "ws" / "src" / "toy_pkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    (pkg / "meshes" / "arm.dae").write_text("<COLLADA/>")
    (pkg / "package.xml").write_text("<package><name>toy_pkg</name></package>")
    (pkg / "toy.urdf").write_text(URDF)
    return tmp_path / "ws"


def _load(path: Path, **kw: object) -> object:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_description(path, **kw)  # type: ignore[arg-type]


def test_find_packages_in_workspace_and_package_folder(pkg_root: Path) -> None:
    assert find_packages([pkg_root]) == {"toy_pkg": (pkg_root / "src" / "toy_pkg").resolve()}
    assert set(find_packages([pkg_root / "src" / "toy_pkg"])) == {"toy_pkg"}


def test_urdf_loads_with_file_order_joints_and_root_base(pkg_root: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    with pytest.warns(
        UserWarning, match=r"1 visual meshes dropped .*arm: arm\.dae \(format \.dae not readable"
    ):
        r = load_description(urdf, package_paths=[pkg_root])
    assert r.joint_names == ("j_b", "j_a")  # movable joints in file order, not tree order
    assert r.base_link == "root"
    assert not r.floating_base
    # links with collision geometry that a joint can feel: the fixed root is bolted to the world
    assert set(r.links) == {"arm", "finger"}
    assert set(r.unsensed_links) == {"root"}
    assert "fixed base" in r.unsensed_links["root"]
    assert r.regions == r.links
    # links without <inertial> are massless (URDF semantics), so the total is the listed masses
    assert r.total_mass == pytest.approx(3.1)
    # kinematics: finger 0.1 + 0.3 above the root, turned by j_a about z (no effect on position)
    _, p = r.link_pose("finger", np.array([0.3, 1.2]))
    assert p == pytest.approx([0.0, 0.0, 0.4])
    # the OBJ cube (0.1 m edge) is the arm's surface: 6 faces x 0.01 m^2
    pts = r.sample_surface(50, rng=np.random.default_rng(0), links=["arm"], exclude_inside=False)
    assert all(np.max(np.abs(sp.p_link)) == pytest.approx(0.05, abs=1e-9) for sp in pts)


def test_urdf_floating_option_adds_free_joint(pkg_root: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    r = _load(urdf, package_paths=[pkg_root], floating=True)
    assert r.floating_base  # type: ignore[attr-defined]
    assert r.n == 2  # type: ignore[attr-defined]
    r2 = _load(urdf, package_paths=[pkg_root], xacro_args={"floating": "true"})
    assert r2.floating_base  # type: ignore[attr-defined]
    assert not _load(urdf, package_paths=[pkg_root]).floating_base  # type: ignore[attr-defined]


def test_xacro_find_args_and_floating(pkg_root: Path, tmp_path: Path) -> None:
    x = tmp_path / "robot.urdf.xacro"
    x.write_text(
        """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="xtoy">
  <xacro:arg name="r" default="0.01"/>
  <xacro:property name="yaml_free" value="$(find toy_pkg)"/>
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="${yaml_free}/meshes/cube.obj"/></geometry></collision>
  </link>
  <link name="ball">
    <inertial><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="$(arg r)"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="ball"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>
</robot>
"""
    )
    text = expand_xacro(x, package_paths=[pkg_root], xacro_args={"r": "0.07"})
    assert str((pkg_root / "src" / "toy_pkg").resolve()) in text
    r = load_description(x, package_paths=[pkg_root], xacro_args={"r": "0.07", "floating": "true"})
    assert r.floating_base
    assert r.joint_names == ("slide",)
    g = r.surface_geoms("ball")[0]
    assert r.model.geom_size[g][0] == pytest.approx(0.07)


def test_urdf_mujoco_extension_meshdir_is_honoured(pkg_root: Path) -> None:
    pkg = pkg_root / "src" / "toy_pkg"
    text = URDF.replace("package://toy_pkg/meshes/cube.obj", "cube.obj").replace(
        '<robot name="toy">',
        '<robot name="toy"><mujoco><compiler meshdir="meshes" strippath="true"/></mujoco>',
    )
    (pkg / "ext.urdf").write_text(text)
    r = _load(pkg / "ext.urdf", package_paths=[pkg_root])
    assert "arm" in r.links  # type: ignore[attr-defined]


def test_mjcf_loads_and_ignores_world_floor(tmp_path: Path) -> None:
    f = tmp_path / "m.xml"
    f.write_text(
        """<mujoco model="mj">
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="torso" pos="0 0 1"><freejoint/>
      <geom type="sphere" size="0.1" mass="1"/>
      <body name="leg"><joint name="hip" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/></body>
    </body>
  </worldbody>
</mujoco>"""
    )
    r = load_robot(str(f))
    assert r.name == "mj"
    assert r.floating_base and r.base_link == "torso"
    assert r.joint_names == ("hip",)
    assert r.links == ("torso", "leg")


def test_builtin_mjcf_copy_loads_as_description(tmp_path: Path) -> None:
    from unitac.robots.builtin import asset_xml

    f = tmp_path / "my_spot.xml"
    f.write_text(asset_xml("spot_arm"))
    r = load_description(f)
    b = load_robot("spot_arm")
    assert r.joint_names == b.joint_names and r.regions == b.regions
    assert r.home == pytest.approx(b.home)
    assert r.region_of("body", np.array([0.0, 0.0, 0.09]), np.array([0.0, 0.0, 1.0])) == "top"


# -- errors ---------------------------------------------------------------------------------------
def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DescriptionError, match=r"nope\.urdf: description file not found"):
        load_description(tmp_path / "nope.urdf")


def test_unknown_format(tmp_path: Path) -> None:
    f = tmp_path / "robot.sdf"
    f.write_text("<sdf/>")
    with pytest.raises(
        DescriptionError, match=r"robot\.sdf: unknown description format '\.sdf'.*\.urdf, \.xacro"
    ):
        load_description(f)


def test_missing_package_names_package_and_paths(pkg_root: Path, tmp_path: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(
        DescriptionError,
        match=r"package 'toy_pkg' not found; tried: a package\.xml naming 'toy_pkg' under \[.*empty.*"
        r"then a folder named 'toy_pkg' .*give --package-path DIR",
    ):
        _load(urdf, package_paths=[empty])


def test_missing_package_without_paths_says_give_package_path(pkg_root: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    with pytest.raises(
        DescriptionError,
        match=r"package 'toy_pkg' not found: no package path given; give --package-path",
    ):
        _load(urdf)


@pytest.mark.parametrize("where", ["folder", "parent", "grandparent"])
def test_package_resolves_by_folder_name_without_package_xml(pkg_root: Path, where: str) -> None:
    """``package://toy_pkg/...`` finds a folder named toy_pkg when no package.xml names it
    (here the package.xml names another package, as example-robot-data's does)."""
    pkg = pkg_root / "src" / "toy_pkg"
    (pkg / "package.xml").write_text("<package><name>another_name</name></package>")
    path = {"folder": pkg, "parent": pkg.parent, "grandparent": pkg_root}[where]
    robot = _load(pkg / "toy.urdf", package_paths=[path])
    assert "arm" in robot.links  # type: ignore[attr-defined]
    (pkg / "package.xml").unlink()
    robot = _load(pkg / "toy.urdf", package_paths=[path])
    assert "arm" in robot.links  # type: ignore[attr-defined]


def test_package_xml_name_wins_over_folder_name(tmp_path: Path, pkg_root: Path) -> None:
    """A folder named toy_pkg without the mesh loses to the package.xml that names toy_pkg."""
    decoy = tmp_path / "decoy" / "toy_pkg"
    decoy.mkdir(parents=True)
    robot = _load(
        pkg_root / "src" / "toy_pkg" / "toy.urdf", package_paths=[tmp_path / "decoy", pkg_root]
    )
    assert "arm" in robot.links  # type: ignore[attr-defined]


def test_missing_package_in_xacro_find(tmp_path: Path) -> None:
    x = tmp_path / "a.xacro"
    x.write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="a">'
        '<xacro:include filename="$(find ghost_pkg)/x.xacro"/></robot>'
    )
    with pytest.raises(DescriptionError, match=r"package 'ghost_pkg' not found"):
        load_description(x)


def test_missing_collision_mesh_names_file_and_place(pkg_root: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    (pkg_root / "src" / "toy_pkg" / "meshes" / "cube.obj").unlink()
    with pytest.raises(
        DescriptionError,
        match=r"collision mesh 'package://toy_pkg/meshes/cube\.obj' not found \(looked at .*toy_pkg/meshes/cube\.obj\)",
    ):
        _load(urdf, package_paths=[pkg_root])


def test_unreadable_collision_mesh_format(pkg_root: Path) -> None:
    urdf = pkg_root / "src" / "toy_pkg" / "toy.urdf"
    urdf.write_text(URDF.replace("meshes/cube.obj", "meshes/arm.dae"))
    with pytest.raises(
        DescriptionError, match=r"collision mesh .*arm\.dae' has format '\.dae'.*\.stl, \.obj"
    ):
        _load(urdf, package_paths=[pkg_root])


def test_malformed_urdf_names_file_and_line(tmp_path: Path) -> None:
    f = tmp_path / "bad.urdf"
    f.write_text('<robot name="b">\n  <link name="a">\n  </linc>\n</robot>\n')
    with pytest.raises(DescriptionError, match=r"bad\.urdf:3: malformed XML") as e:
        load_description(f)
    assert e.value.line == 3


def test_malformed_included_xacro_names_that_file_and_line(tmp_path: Path) -> None:
    inc = tmp_path / "part.xacro"
    inc.write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro">\n\n  <link name="x">\n</robot>\n'
    )
    top = tmp_path / "top.urdf.xacro"
    top.write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="t">\n'
        f'  <xacro:include filename="{inc}"/>\n</robot>\n'
    )
    with pytest.raises(DescriptionError, match=r"part\.xacro:4: xacro failed: malformed XML") as e:
        load_description(top)
    assert e.value.line == 4


def test_xacro_error_without_line_names_file(tmp_path: Path) -> None:
    f = tmp_path / "u.xacro"
    f.write_text(
        '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="u"><link name="${undefined_thing}"/></robot>'
    )
    with pytest.raises(DescriptionError, match=r"u\.xacro: xacro failed: .*undefined_thing"):
        load_description(f)


def test_urdf_without_robot_root(tmp_path: Path) -> None:
    f = tmp_path / "x.urdf"
    f.write_text("<sdf/>")
    with pytest.raises(
        DescriptionError, match=r"x\.urdf: expected a URDF <robot> root element, found <sdf>"
    ):
        load_description(f)


def test_urdf_with_two_roots(tmp_path: Path) -> None:
    f = tmp_path / "two.urdf"
    f.write_text('<robot name="t"><link name="a"/><link name="b"/></robot>')
    with pytest.raises(
        DescriptionError, match=r"two\.urdf: expected one root link, found \['a', 'b'\]"
    ):
        load_description(f)


def test_urdf_without_collision_geometry(tmp_path: Path) -> None:
    f = tmp_path / "nc.urdf"
    f.write_text(
        '<robot name="t"><link name="a"><inertial><mass value="1"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>'
    )
    with pytest.raises(DescriptionError, match=r"nc\.urdf: no link has collision geometry"):
        load_description(f)


def test_mjcf_compile_error_names_file_and_line(tmp_path: Path) -> None:
    f = tmp_path / "broken.xml"
    f.write_text(
        '<mujoco>\n  <worldbody>\n    <geom type="sphere" size="-1" bogus="3"/>\n  </worldbody>\n</mujoco>\n'
    )
    with pytest.raises(DescriptionError, match=r"broken\.xml:3: MuJoCo cannot load it"):
        load_description(f)


def test_package_path_must_be_folder(tmp_path: Path) -> None:
    with pytest.raises(DescriptionError, match=r"package path '.*nothing' is not a folder"):
        find_packages([tmp_path / "nothing"])


def test_package_url_with_three_slashes_resolves(pkg_root: Path) -> None:
    """``package:///NAME/...`` (seen in Talos' public URDF) is ``package://NAME/...``."""
    pkg = pkg_root / "src" / "toy_pkg"
    (pkg / "toy3.urdf").write_text(URDF.replace("package://toy_pkg", "package:///toy_pkg"))
    robot = _load(pkg / "toy3.urdf", package_paths=[pkg_root])
    assert "arm" in robot.links  # type: ignore[attr-defined]


def test_empty_urdf_says_it_has_no_links(tmp_path: Path) -> None:
    f = tmp_path / "empty.urdf"
    f.write_text("<robot/>")
    with pytest.raises(DescriptionError, match=r"empty\.urdf: the URDF has no <link> elements"):
        load_description(f)


def test_bad_inertia_error_says_what_to_fix(tmp_path: Path) -> None:
    f = tmp_path / "bad.urdf"
    f.write_text(
        '<robot name="b"><link name="r"/><link name="a">'
        '<inertial><mass value="1"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0.5" '
        'ixz="0" iyz="0"/></inertial><collision><geometry><box size="0.1 0.1 0.1"/></geometry>'
        '</collision></link><joint name="j" type="continuous"><parent link="r"/>'
        '<child link="a"/><axis xyz="0 0 1"/></joint></robot>'
    )
    with pytest.raises(DescriptionError, match=r"MuJoCo cannot compile it: .*eigenvalues.*fix ixx"):
        _load(f)
