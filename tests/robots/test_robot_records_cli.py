"""Commands that read datasets and bundles take the robot from them: the sensor choice is
printed and recorded, old datasets (no ``robot_profile``) still train, mismatches are one line,
and the advice for robots without a paper layout names a command that exists."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from unitac.cli import main

TWO_LINK = """<mujoco model="two_link">
  <worldbody>
    <body name="base">
      <geom type="box" size="0.1 0.1 0.05"/>
      <body name="l1" pos="0 0 0.05">
        <joint name="j1" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" mass="1"/>
        <body name="l2" pos="0.4 0 0">
          <joint name="j2" axis="0 1 0" range="-2 2"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _collect(tmp_path: Path, *robot: str, out: str = "data", extra: tuple[str, ...] = ()) -> int:
    return main(
        ["collect", *robot, "--protocol", "quick", "--configurations", "1", "--duration", "0.4",
         "--out", str(tmp_path / out), "--no-progress", "--quiet", *extra]
    )  # fmt: skip


@pytest.fixture
def arm(tmp_path: Path) -> tuple[str, ...]:
    f = tmp_path / "two_link.xml"
    f.write_text(TWO_LINK)
    assert (
        main(["markers", "--description", str(f), "--n", "3", "--out", str(tmp_path / "m.json")])
        == 0
    )
    return ("--description", str(f))


def test_sensor_choice_is_printed_and_recorded(
    tmp_path: Path, arm: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        _collect(tmp_path, *arm, extra=("--markers", str(tmp_path / "m.json"), "--sensor", "spot"))
        == 0
    )
    assert "sensor model: spot\n" in capsys.readouterr().err
    meta = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert meta["robot_profile"]["sensor"] == "spot"
    assert meta["robot_profile"]["sensor_default"] is False
    assert meta["source"]["sensor"]["name"] == "spot_load"


def test_collect_without_markers_says_which_command_makes_them(
    tmp_path: Path, arm: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _collect(tmp_path, *arm) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--n N" not in err
    assert (
        f"make random markers: unitac markers --description {Path(arm[1]).resolve()} "
        "--layout random --n 20 --out markers.json, then pass --markers markers.json" in err
    )
    assert main(["simulate", *arm, "--marker", "0"]) == 2
    err = capsys.readouterr().err
    assert "then pass --markers markers.json (or --marker none)" in err and "--n N" not in err


def test_train_eval_without_robot_and_old_datasets(
    tmp_path: Path, arm: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _collect(tmp_path, *arm, extra=("--markers", str(tmp_path / "m.json"))) == 0
    data = tmp_path / "data"
    assert (
        main(
            [
                "train",
                "--data",
                str(data),
                "--method",
                "knn-regressor",
                "--out",
                str(tmp_path / "b"),
                "--quiet",
            ]
        )
        == 0
    )
    assert main(["eval", "--bundle", str(tmp_path / "b"), "--data", str(data)]) == 0
    # a dataset written before profiles: robot name only; a description robot needs to be named
    meta_path = data / "dataset.json"
    meta = json.loads(meta_path.read_text())
    del meta["robot_profile"]
    meta_path.write_text(json.dumps(meta))
    capsys.readouterr()
    assert (
        main(
            [
                "train",
                "--data",
                str(data),
                "--method",
                "knn-regressor",
                "--out",
                str(tmp_path / "b2"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "records no robot_profile (written before profiles); give --description PATH" in err
    assert (
        main(
            [
                "train",
                "--data",
                str(data),
                *arm,
                "--method",
                "knn-regressor",
                "--out",
                str(tmp_path / "b2"),
                "--quiet",
            ]
        )
        == 0
    )


def test_bundle_and_data_of_different_robots_is_one_line(
    tmp_path: Path, arm: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _collect(tmp_path, *arm, extra=("--markers", str(tmp_path / "m.json"))) == 0
    assert (
        main(
            [
                "train",
                "--data",
                str(tmp_path / "data"),
                "--method",
                "knn-regressor",
                "--out",
                str(tmp_path / "b"),
                "--quiet",
            ]
        )
        == 0
    )
    assert _collect(tmp_path, "--robot", "fr3", out="fr3", extra=("--only-markers", "0")) == 0
    capsys.readouterr()
    for cmd in (
        ["eval", "--bundle", str(tmp_path / "b"), "--data", str(tmp_path / "fr3")],
        [
            "live",
            "--bundle",
            str(tmp_path / "b"),
            "--source",
            "replay",
            "--data",
            str(tmp_path / "fr3"),
        ],
    ):
        assert main(cmd) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert "bundle is for robot 'two_link'" in err
        assert "2 joints against 7; joint 0 is 'j1' against 'fr3_joint1'" in err
        assert "is from robot 'fr3'" in err and "use a bundle trained on 'fr3' data" in err


def test_scripted_touch_on_an_unsensed_link_is_refused(
    tmp_path: Path, arm: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "map.yaml").write_text("robot: two_link\nregions: [{name: any, action: wave}]\n")
    (tmp_path / "t.yaml").write_text(
        "robot: two_link\ntouches:\n"
        "  - {link: base, point: [0.1, 0, 0], normal: [1, 0, 0], force_n: 5, duration_s: 0.5}\n"
    )
    rc = main(
        ["react", *arm, "--map", str(tmp_path / "map.yaml"),
         "--script", str(tmp_path / "t.yaml"), "--oracle"]
    )  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "t.yaml: touches[0].link: link 'base': no joint can sense it (the fixed base" in err
    assert "touch one of: l1, l2" in err


def test_react_without_a_bundle_says_how_to_train_one(
    tmp_path: Path,
    arm: tuple[str, ...],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "map.yaml").write_text("robot: two_link\nregions: [{name: any, action: wave}]\n")
    (tmp_path / "t.yaml").write_text("robot: two_link\ntouches: [{region: any}]\n")
    assert main(["react", *arm, "--map", "map.yaml", "--script", "t.yaml"]) == 2
    err = capsys.readouterr().err
    assert "no trained bundle at runs/demo/two_link/bundle: train one with `unitac train" in err
    assert "unitac demo" not in err and "--oracle" in err
