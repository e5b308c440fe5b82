"""Real public descriptions (the ``example-robot-data`` package, test extra) through every
command: collect -> train -> eval -> live -> react (with a small map) -> view.

UR5 (a fixed-base arm; ``package://example-robot-data/...`` meshes, whose package.xml names
another package, so it resolves by folder name) and Solo-12 (a floating-base quadruped with
mesh feet). No command after ``collect`` is told the robot: datasets and bundles carry it.
Sizes are tiny (2 configurations of 0.5 s): these check the wiring, not accuracy.
"""

from __future__ import annotations

import json
import shutil
import warnings
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import pytest

from unitac.cli import main

pytestmark = pytest.mark.slow


def _share() -> Path:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install 'unitac[test-robots]')")
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        pytest.skip(f"example-robot-data installed without its robots folder under {share}")
    return share


@pytest.fixture(autouse=True)
def _quiet_visual_warnings() -> Iterator[None]:
    # the descriptions' .dae visual meshes are dropped with a warning (MuJoCo cannot read them)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


def _run(*argv: str) -> int:
    return main(list(argv))


ROBOTS = {
    # name: (description under robots/, extra options, a link to map, fixed-base links unsensed)
    "ur5": ("ur_description/urdf/ur5_robot.urdf", (), "forearm_link", {"base_link"}),
    "solo": (
        "solo_description/robots/solo12.urdf",
        ("--xacro-arg", "floating:=true"),
        "base_link",
        set(),
    ),
}


def _flow(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], robot: str, desc: Path, share: Path
) -> None:
    _, extra, link, unsensed = ROBOTS[robot]
    rargs = ("--description", str(desc), "--package-path", str(share), *extra)
    d = tmp_path
    assert _run("robots", *rargs) == 0
    out = capsys.readouterr().out
    for lk in unsensed:  # listed with the reason, and never a touch link
        assert f"{lk}: welded to the fixed base" in out
    assert ("links no joint can sense" in out) == bool(unsensed)

    assert (
        _run("markers", *rargs, "--layout", "random", "--n", "6", "--out", str(d / "m.json")) == 0
    )
    marker_links = {m["link"] for m in json.loads((d / "m.json").read_text())["markers"]}
    assert not marker_links & unsensed
    rc = _run(
        "collect", *rargs, "--markers", str(d / "m.json"), "--protocol", "quick",
        "--configurations", "2", "--duration", "0.5", "--points", "1",
        "--out", str(d / "data"), "--no-progress", "--quiet",
    )  # fmt: skip
    assert rc == 0
    err = capsys.readouterr().err
    assert "sensor model: franka (default" in err and "--sensor franka|spot|ideal|FILE" in err
    meta = json.loads((d / "data" / "dataset.json").read_text())
    prof = meta["robot_profile"]
    assert prof["name"] == robot == meta["robot"]
    assert prof["description"]["path"] == str(desc.resolve())
    assert prof["description"]["package_paths"] == [str(share.resolve())]
    assert prof["description"]["content_hash"].startswith("sha256:")
    assert prof["sensor"] == "franka" and prof["sensor_default"] is True

    # from here on no command is told the robot
    assert _run(
        "train", "--data", str(d / "data"), "--method", "paper-regression", "--epochs", "2",
        "--out", str(d / "b"), "--quiet",
    ) == 0  # fmt: skip
    cfg = json.loads((d / "b" / "config.json").read_text())
    assert cfg["robot"]["name"] == robot
    assert (d / "b" / cfg["robot"]["model_file"]).is_file()
    assert (
        _run("eval", "--bundle", str(d / "b"), "--data", str(d / "data"), "--out", str(d / "ev"))
        == 0
    )
    assert json.loads((d / "ev" / "report.json").read_text())["robot"] == robot
    assert _run("live", "--bundle", str(d / "b"), "--rate", "100", "--quiet") == 0
    assert _run(
        "live", "--bundle", str(d / "b"), "--source", "replay", "--data", str(d / "data"), "--quiet"
    ) == 0  # fmt: skip
    (d / "map.yaml").write_text(
        f"robot: {robot}\nregions:\n  - {{name: spot, label: {link}, action: wave}}\n"
    )
    (d / "t.yaml").write_text(
        f"robot: {robot}\nstart_s: 0.5\ntouches:\n"
        "  - {region: spot, force_n: 15, duration_s: 0.6}\n"
    )
    react = ("react", "--bundle", str(d / "b"), "--map", str(d / "map.yaml"))
    react += ("--script", str(d / "t.yaml"), "--dry-run")
    # the ground-truth sensor checks the map and dispatch; the tiny bundle only has to run
    assert _run(*react, "--oracle") == 0
    assert "1 touches: 1 right, 0 missed, 0 wrong" in capsys.readouterr().out
    # react acts only with a calibrated bundle (for the wiring: its own recordings)
    assert _run("calibrate", str(d / "b"), "--data", str(d / "data"), "--select", "all") == 0
    assert _run(*react, "--json", str(d / "react.json")) in (0, 1)
    assert json.loads((d / "react.json").read_text())["robot"] == robot
    assert _run("view", "--bundle", str(d / "b"), "--seconds", "0.2", "--port", "0") == 0
    assert f"unitac view: {robot} (" in capsys.readouterr().out


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_public_description_through_every_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], robot: str
) -> None:
    share = _share()
    desc = share / "example-robot-data" / "robots" / ROBOTS[robot][0]
    _flow(tmp_path, capsys, robot, desc, share)


def test_bundle_loads_after_the_description_folder_is_moved(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Train on a copy of the UR5 description, move the copy away: the bundle still rebuilds
    its robot (eval, live), the dataset says which description it misses and what to give."""
    share = _share()
    src = share / "example-robot-data" / "robots" / "ur_description"
    pkgs = tmp_path / "pkgs"
    dst = pkgs / "example-robot-data" / "robots" / "ur_description"
    shutil.copytree(src / "meshes" / "ur5", dst / "meshes" / "ur5")
    (dst / "urdf").mkdir(parents=True)
    shutil.copy(src / "urdf" / "ur5_robot.urdf", dst / "urdf")
    rargs = ("--description", str(dst / "urdf" / "ur5_robot.urdf"), "--package-path", str(pkgs))
    assert _run("markers", *rargs, "--n", "4", "--out", str(tmp_path / "m.json")) == 0
    assert _run(
        "collect", *rargs, "--markers", str(tmp_path / "m.json"), "--protocol", "quick",
        "--configurations", "1", "--duration", "0.5", "--out", str(tmp_path / "data"),
        "--no-progress", "--quiet",
    ) == 0  # fmt: skip
    b = tmp_path / "b"
    assert _run("train", "--data", str(tmp_path / "data"), "--method", "paper-regression",
                "--epochs", "1", "--out", str(b), "--quiet") == 0  # fmt: skip
    pkgs.rename(tmp_path / "moved_away")
    capsys.readouterr()
    assert _run("eval", "--bundle", str(b), "--data", str(tmp_path / "data")) == 0
    assert _run("live", "--bundle", str(b), "--rate", "100", "--quiet") == 0
    assert "unitac live: ur5" in capsys.readouterr().out
    # the dataset alone cannot rebuild it now: one line saying what to give
    assert _run("train", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "b2")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "which is no longer there; give --description PATH" in err
