# ruff: noqa: E501  (message patterns read best unbroken)
"""Robot profiles: built-in registrations, defaults for descriptions, the profile YAML and its
errors, sensor choices, and robots rebuilt from dataset and bundle records."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from unitac.errors import BundleError, ConfigError
from unitac.robots import load_robot
from unitac.robots.builtin import asset_xml
from unitac.robots.profile import RobotProfile, registered_profile
from unitac.robots.profile_file import load_profile_file
from unitac.robots.record import robot_from_entry, robot_from_profile_json
from unitac.sources.sim.sensors import SensorModel

CUBE_OBJ = (
    "\n".join(
        [f"v {x} {y} {z}" for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)]
        + ["f 1 3 4 2", "f 5 6 8 7", "f 1 2 6 5", "f 3 7 8 4", "f 1 5 7 3", "f 2 4 8 6"]
    )
    + "\n"
)
ARM_URDF = """<robot name="arm3">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="plate"><collision><geometry><box size="0.3 0.3 0.01"/></geometry></collision></link>
  <link name="l1"><inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://arm_pkg/meshes/cube.obj"/></geometry></collision></link>
  <link name="l2"><inertial><origin xyz="0 0 0.1"/><mass value="0.5"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="weld" type="fixed"><parent link="base"/><child link="plate"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="1"/></joint>
</robot>
"""


@pytest.fixture
def arm_dir(tmp_path: Path) -> Path:
    """A package folder ``arm_pkg`` (no package.xml) with a URDF and an OBJ mesh."""
    pkg = tmp_path / "ws" / "arm_pkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    (pkg / "arm3.urdf").write_text(ARM_URDF)
    return pkg


def _arm(arm_dir: Path):  # type: ignore[no-untyped-def]
    return load_robot(str(arm_dir / "arm3.urdf"), package_paths=[arm_dir.parent])


def test_builtins_register_their_profiles() -> None:
    fr3, spot = load_robot("fr3"), load_robot("spot_arm")
    assert fr3.profile is registered_profile("fr3")
    assert (fr3.profile.sensor, fr3.profile.rate_hz, fr3.profile.actions) == (
        "franka",
        30.0,
        "franka",
    )
    assert (spot.profile.sensor, spot.profile.rate_hz, spot.profile.executor) == (
        "spot",
        60.0,
        "spot",
    )
    assert fr3.profile.paper is not None and fr3.profile.paper.markers == 10
    assert spot.profile.paper is not None and spot.profile.paper.markers == 104
    assert not fr3.profile.sensor_default
    # FR3's link0 is bolted to the world: not a touch link, and listed with why
    assert "fr3_link0" in fr3.unsensed_links and "fr3_link0" not in fr3.links
    assert spot.unsensed_links == {}  # a floating base feels its body through its legs


def test_description_gets_a_default_profile_and_loses_unsensed_links(arm_dir: Path) -> None:
    r = _arm(arm_dir)
    prof = r.profile
    assert prof.name == "arm3" and prof.sensor == "franka" and prof.sensor_default
    assert prof.description.path == str((arm_dir / "arm3.urdf").resolve())
    assert prof.description.package_paths == (str(arm_dir.parent.resolve()),)
    assert prof.description.content_hash.startswith("sha256:")
    assert r.links == ("l1", "l2")
    assert set(r.unsensed_links) == {"base", "plate"}
    assert "welded to the fixed base 'base'" in r.unsensed_links["plate"]
    assert "bolted to the world" in r.unsensed_links["base"]


def test_official_description_copy_gets_its_family_profile(tmp_path: Path) -> None:
    f = tmp_path / "spot_copy.xml"
    f.write_text(asset_xml("spot_arm"))
    r = load_robot(str(f))
    assert r.profile.family == "spot_arm"
    assert (r.profile.sensor, r.profile.rate_hz, r.profile.actions) == ("spot", 60.0, "spot")
    assert r.profile.description.path == str(f.resolve())


def test_profile_json_round_trip(arm_dir: Path) -> None:
    prof = _arm(arm_dir).profile.with_sensor("spot")
    again = RobotProfile.from_json(json.loads(json.dumps(prof.to_json())))
    assert again == prof
    assert again.sensor == "spot" and not again.sensor_default


def _write_profile(arm_dir: Path, body: str) -> Path:
    p = arm_dir.parent / "arm3.profile.yaml"
    p.write_text("description: arm_pkg/arm3.urdf\npackage_paths: [.]\n" + body)
    return p


def test_profile_yaml_applies_every_field(arm_dir: Path) -> None:
    (arm_dir.parent / "s.yaml").write_text(
        "\n".join(f"{f}: {v}" for f, v in SensorModel.franka().to_json().items() if f != "name")
        + "\nname: my_sensor\ntau_noise: 0.01\n"
    )
    p = _write_profile(
        arm_dir,
        "name: my_arm\nsensor: s.yaml\nrate_hz: 50\nhome: {j2: 0.4}\n"
        "postures: {up: [0, 0]}\nregions: {upper: [l1], tip: [l2]}\nactions: log\n",
    )
    r = load_profile_file(p)
    assert r.name == "my_arm" and r.profile.rate_hz == 50.0
    assert r.profile.sensor == str((arm_dir.parent / "s.yaml").resolve())
    assert not r.profile.sensor_default
    np.testing.assert_allclose(r.home, [0.0, 0.4])
    assert r.regions == ("upper", "tip")
    assert r.region_of("l2", np.zeros(3), np.array([1.0, 0, 0])) == "tip"
    assert r.spec.extra["postures"] == {"up": (0.0, 0.0)}
    sm = SensorModel.for_profile(r.profile)
    assert sm.name == "my_sensor" and sm.tau_noise == 0.01


@pytest.mark.parametrize(
    ("body", "pattern"),
    [
        (
            "colour: red\n",
            r"arm3\.profile\.yaml: unknown key 'colour'; valid keys: format, version, name, description",
        ),
        (
            "sensor: strain\n",
            r"arm3\.profile\.yaml: sensor: 'strain' is neither a preset \(franka, spot, ideal\) nor a file",
        ),
        ("home: {j9: 1}\n", r"arm3\.profile\.yaml: home: unknown joint 'j9'; valid: j1, j2"),
        (
            "home: [1, 2, 3]\n",
            r"arm3\.profile\.yaml: home: must be 2 joint values \[rad\] \(j1, j2\)",
        ),
        (
            "regions: {bottom: [plate]}\n",
            r"regions\.bottom: link 'plate' cannot be sensed \(welded to the fixed base",
        ),
        ("regions: {x: [l7]}\n", r"regions\.x: unknown touch link 'l7'; valid: l1, l2"),
        ("rate_hz: -3\n", r"rate_hz: must be a number > 0 \[Hz\], got -3"),
        ("executor: dance\n", r"executor: 'dance' is not one of: log, franka_pick, spot"),
        ("version: 7\n", r"version: version 7 is not supported \(valid: 1\)"),
    ],
)
def test_profile_yaml_errors_name_file_field_and_valid_values(
    arm_dir: Path, body: str, pattern: str
) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_profile_file(_write_profile(arm_dir, body))


def test_profile_yaml_without_description(tmp_path: Path) -> None:
    p = tmp_path / "p.yaml"
    p.write_text("name: x\n")
    with pytest.raises(ConfigError, match=r"p\.yaml: description: give 'description: FILE'"):
        load_profile_file(p)


def test_sensor_choices_and_file_errors(tmp_path: Path) -> None:
    assert SensorModel.from_choice("spot") == SensorModel.spot()
    ideal = SensorModel.from_choice("ideal")
    assert ideal.name == "ideal" and ideal.tau_noise == 0.0 and ideal.tau_offset_session == 0.0
    f = tmp_path / "s.json"
    f.write_text(json.dumps({"tau_noise": 0.1}))
    with pytest.raises(ConfigError, match=r"s\.json: tau_noise_rel: missing field 'tau_noise_rel'"):
        SensorModel.from_choice(str(f))
    f.write_text(json.dumps({**SensorModel.spot().to_json(), "gain": 2}))
    with pytest.raises(
        ConfigError, match=r"s\.json: unknown field 'gain'; valid fields: name, tau_noise"
    ):
        SensorModel.from_choice(str(f))
    with pytest.raises(
        ConfigError, match=r"--sensor 'nope\.yaml': not a preset \(franka, spot, ideal\)"
    ):
        SensorModel.from_choice("nope.yaml")


def test_dataset_record_rebuilds_the_robot_and_says_when_it_is_gone(
    arm_dir: Path, tmp_path: Path
) -> None:
    r = _arm(arm_dir)
    doc = r.profile.with_sensor("ideal").to_json()
    again = robot_from_profile_json(doc, source="d/dataset.json")
    assert again.joint_names == r.joint_names and again.links == r.links
    assert again.profile.sensor == "ideal"
    (arm_dir / "arm3.urdf").write_text(ARM_URDF.replace('mass value="0.5"', 'mass value="0.6"'))
    with pytest.warns(UserWarning, match=r"description .*arm3\.urdf changed since it was recorded"):
        robot_from_profile_json(doc, source="d/dataset.json")
    shutil.rmtree(arm_dir)
    with pytest.raises(
        ConfigError,
        match=r"d/dataset\.json: robot_profile: recorded with the description .*arm3\.urdf', which is no longer there; give --description PATH",
    ):
        robot_from_profile_json(doc, source="d/dataset.json")


def _bundle(robot, folder: Path) -> Path:  # type: ignore[no-untyped-def]
    from unitac.models.synthetic import synthetic_frames
    from unitac.models.train import TrainOptions, train

    pts = robot.sample_surface(3, rng=np.random.default_rng(0))
    frames = synthetic_frames(robot, pts, n_configurations=2, frames_per_episode=5, seed=0)
    b = train(
        "knn-regressor", frames, robot=robot, markers=None, options=TrainOptions(progress=False)
    )
    return b.save(folder)


def test_bundle_carries_a_description_robot_after_the_folder_moves(
    arm_dir: Path, tmp_path: Path
) -> None:
    from unitac.models.bundle import Bundle

    r = _arm(arm_dir)
    path = _bundle(r, tmp_path / "b")
    cfg = json.loads((path / "config.json").read_text())
    assert cfg["robot"]["name"] == "arm3" and cfg["robot"]["model_file"] == "robot/model.xml"
    assert len(list((path / "robot" / "assets").iterdir())) == 1  # the OBJ mesh
    arm_dir.parent.rename(tmp_path / "moved")
    moved_bundle = path.rename(tmp_path / "b_moved")  # the bundle folder moves too
    rb = Bundle.load(moved_bundle).robot_model()
    assert rb.name == "arm3" and rb.links == r.links and rb.joint_names == r.joint_names
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(rb.gravity_torques(q), r.gravity_torques(q), atol=1e-9)
    np.testing.assert_allclose(
        rb.point_jacobian("l2", np.array([0.0, 0.0, 0.2]), q),
        r.point_jacobian("l2", np.array([0.0, 0.0, 0.2]), q),
        atol=1e-12,
    )
    assert rb.unsensed_links.keys() == r.unsensed_links.keys()
    (moved_bundle / "robot" / "model.xml").unlink()
    with pytest.raises(
        BundleError, match=r"robot/model\.xml: missing; the bundle's robot model file"
    ):
        Bundle.load(moved_bundle).robot_model()


def test_old_bundle_with_a_plain_robot_name_loads(tmp_path: Path) -> None:
    from unitac.models.bundle import Bundle

    fr3 = load_robot("fr3")
    path = _bundle(fr3, tmp_path / "b")
    cfg = json.loads((path / "config.json").read_text())
    assert cfg["robot"]["name"] == "fr3" and cfg["robot"]["model_file"] is None  # built in
    cfg["robot"] = "fr3"  # as bundles were written before profiles
    (path / "config.json").write_text(json.dumps(cfg))
    b = Bundle.load(path)
    assert b.robot_name == "fr3" and b.robot_model().profile is registered_profile("fr3")
    assert robot_from_entry("spot_arm", path).name == "spot_arm"


def test_bundle_of_a_robot_built_in_code_still_saves(tmp_path: Path) -> None:
    import mujoco

    from unitac.robots.model import RobotModel, RobotSpec

    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><joint name="j" axis="0 1 0"/>'
        '<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/></body></worldbody></mujoco>'
    )
    r = RobotModel(m, RobotSpec("toy", ("j",), ("j",), "b", ("b",), ("b",), (0.0,)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = _bundle(r, tmp_path / "b")
    assert json.loads((path / "config.json").read_text())["robot"]["model_file"] is None


def test_mjcf_with_a_meshdir_is_carried_by_the_bundle(tmp_path: Path) -> None:
    from unitac.models.bundle import Bundle

    d = tmp_path / "desc"
    (d / "assets" / "m").mkdir(parents=True)
    (d / "assets" / "m" / "cube.obj").write_text(CUBE_OBJ)
    (d / "arm.xml").write_text(
        '<mujoco model="mesh_arm"><compiler meshdir="assets/m"/>'
        '<asset><mesh name="cube" file="cube.obj"/></asset><worldbody>'
        '<body name="base"><geom type="box" size="0.1 0.1 0.05"/>'
        '<body name="l1" pos="0 0 0.1"><joint name="j1" axis="0 1 0"/>'
        '<geom type="mesh" mesh="cube" pos="0.2 0 0" mass="1"/></body></body>'
        "</worldbody></mujoco>"
    )
    r = load_robot(str(d / "arm.xml"))
    assert r.mjcf is not None and str((d / "assets" / "m" / "cube.obj").resolve()) in r.mjcf
    path = _bundle(r, tmp_path / "b")
    d.rename(tmp_path / "gone")
    rb = Bundle.load(path).robot_model()
    assert rb.links == ("l1",) and rb.unsensed_links.keys() == {"base"}
    q = np.array([0.4])
    np.testing.assert_allclose(rb.gravity_torques(q), r.gravity_torques(q), atol=1e-9)
    assert rb.model.nmeshvert == r.model.nmeshvert


def test_sensor_file_fields_travel_with_the_profile(arm_dir: Path, tmp_path: Path) -> None:
    from unitac.cli._common import with_sensor

    f = tmp_path / "s.json"
    f.write_text(json.dumps({**SensorModel.spot().to_json(), "name": "filed", "tau_noise": 0.3}))
    r = with_sensor(_arm(arm_dir), str(f))
    assert r.profile.sensor == str(f.resolve()) and r.profile.sensor_params is not None
    doc = json.loads(json.dumps(r.profile.to_json()))
    f.unlink()  # the dataset / bundle is read on another machine
    sm = SensorModel.for_profile(RobotProfile.from_json(doc))
    assert sm.name == "filed" and sm.tau_noise == 0.3 and sm.torque_site == "motor"


def test_bundle_keeps_an_inertia_on_the_triangle_boundary(tmp_path: Path) -> None:
    """A + B = C exactly (a thin rod): MuJoCo's 6-digit MJCF writer alone would break it."""
    from unitac.models.bundle import Bundle

    f = tmp_path / "rod.urdf"
    f.write_text(
        '<robot name="rod"><link name="base"/><link name="rod">'
        '<inertial><mass value="0.1"/><inertia ixx="4.108974e-05" iyy="1.068532e-05" '
        'izz="5.177506e-05" ixy="0" ixz="0" iyz="0"/></inertial>'
        '<collision><geometry><box size="0.02 0.05 0.1"/></geometry></collision></link>'
        '<joint name="j" type="continuous"><parent link="base"/><child link="rod"/>'
        '<axis xyz="0 0 1"/></joint></robot>'
    )
    r = load_robot(str(f))
    path = _bundle(r, tmp_path / "b")
    rb = Bundle.load(path).robot_model()
    np.testing.assert_allclose(rb.model.body_inertia, r.model.body_inertia, rtol=1e-12)


def test_unitac_robots_lists_unsensed_links_with_reason_and_hint(
    arm_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from unitac.cli import main

    desc = ["--description", str(arm_dir / "arm3.urdf"), "--package-path", str(arm_dir.parent)]
    assert main(["robots", *desc]) == 0
    out = capsys.readouterr().out
    assert "links no joint can sense (2; no markers, points or touches):" in out
    assert "    plate: welded to the fixed base 'base': no joint between it and the world" in out
    assert "load it with --xacro-arg floating:=true" in out
    assert "touch links (2): l1 l2" in out
    assert "sensor model: franka (default: robot 'arm3' has no sensor preset" in out
