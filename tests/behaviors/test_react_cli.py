"""``unitac react`` on the command line (its own parser: the test does not depend on the other
commands' modules)."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from unitac.cli import react
from unitac.errors import ConfigError

FR3_SCRIPT = """
robot: fr3
start_s: 0.6
touches:
  - {region: red_button, force_n: 10, duration_s: 0.6, pause_s: 0.3}
  - link: fr3_link5
    point: [0.0, 0.055, -0.12]
    normal: [0.0, 1.0, 0.0]
    expect: none
    pause_s: 0.3
"""


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="unitac")
    sub = p.add_subparsers(dest="command")
    react.register(sub)
    return p.parse_args(["react", *argv])


def test_react_oracle_fr3_writes_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    script = tmp_path / "t.yaml"
    script.write_text(FR3_SCRIPT)
    out = tmp_path / "res.json"
    args = _args("--robot", "fr3", "--script", str(script), "--oracle", "--json", str(out))
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "sensor: oracle (simulator ground truth)" in text
    assert "red_button" in text and "-> pick_block(colour=red)" in text
    assert "-> nothing (unmapped)" in text
    assert "unitac react: 2 touches: 2 right, 0 missed, 0 wrong (0 of them unprompted)" in text
    assert "measured: red block lifted [m] = 0.2" in text
    doc = json.loads(out.read_text())
    assert [t["action"] for t in doc["touches"]] == ["pick_block(colour=red)", None]
    assert doc["touches"][1]["reason"] == "unmapped" and all(t["ok"] for t in doc["touches"])
    assert [t["outcome"] for t in doc["touches"]] == ["right", "right"]
    assert doc["counts"] == {"right": 2, "missed": 0, "wrong": 0, "touches": 2, "unprompted": 0}
    assert doc["measured"]["red block lifted [m]"] > 0.15


def test_react_dry_run_moves_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = tmp_path / "t.yaml"
    script.write_text(FR3_SCRIPT)
    args = _args("--robot", "fr3", "--script", str(script), "--oracle", "--dry-run")
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "[dry-run] would run pick_block(colour=red)" in text
    assert "measured:" not in text  # no block was lifted


def test_react_errors_say_what_to_do(tmp_path: Path) -> None:
    script = tmp_path / "t.yaml"
    script.write_text(FR3_SCRIPT)
    missing = tmp_path / "nope"
    with pytest.raises(
        ConfigError, match=r"no trained bundle at .*nope: make one with `unitac demo`.*--oracle"
    ):
        a = _args("--robot", "fr3", "--script", str(script), "--bundle", str(missing))
        a.func(a)
    with pytest.raises(ConfigError, match=r"--source sim needs --script YAML or --generate N"):
        a = _args("--robot", "fr3", "--oracle")
        a.func(a)
    with pytest.raises(ConfigError, match=r"--script YAML or --generate N, not both"):
        a = _args("--robot", "fr3", "--oracle", "--script", str(script), "--generate", "3")
        a.func(a)
    with pytest.raises(ConfigError, match=r"--min-confidence must be in \(0, 1\]"):
        a = _args("--robot", "fr3", "--oracle", "--script", str(script), "--min-confidence", "2")
        a.func(a)
    with pytest.raises(ConfigError, match=r"touch script is for robot 'fr3', not 'spot_arm'"):
        a = _args("--robot", "spot_arm", "--script", str(script), "--oracle")
        a.func(a)
    with pytest.raises(ConfigError, match=r"--oracle needs the simulator"):
        a = _args("--robot", "fr3", "--source", "franka", "--host", "x", "--oracle")
        a.func(a)
    with pytest.raises(ConfigError, match=r"--source spot needs --host ADDRESS"):
        a = _args("--robot", "spot_arm", "--source", "spot")
        a.func(a)
    rmap = tmp_path / "m.yaml"
    rmap.write_text("robot: spot_arm\nregions: [{name: a, label: top, action: sit}]\n")
    with pytest.raises(
        ConfigError, match=r"m.yaml: robot: region map is for robot 'spot_arm', not 'fr3'"
    ):
        a = _args("--robot", "fr3", "--script", str(script), "--oracle", "--map", str(rmap))
        a.func(a)


def test_react_on_a_user_robot_logs_its_actions(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], two_link_xml: str
) -> None:
    (tmp_path / "arm.xml").write_text(two_link_xml)
    (tmp_path / "map.yaml").write_text(
        "robot: two_link\nregions:\n"
        "  - {name: tip, link: l1, sphere: {center: [0.5, 0, 0], radius: 0.1}, action: wave}\n"
    )
    (tmp_path / "t.yaml").write_text(
        "robot: two_link\nstart_s: 0.6\ntouches:\n"
        "  - {region: tip, force_n: 5, duration_s: 0.6, pause_s: 0.3}\n"
    )
    base = [
        "--description",
        str(tmp_path / "arm.xml"),
        "--script",
        str(tmp_path / "t.yaml"),
        "--oracle",
    ]
    args = _args(*base, "--map", str(tmp_path / "map.yaml"))
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "[dry-run] would run wave" in text  # no simulated actions for a user robot: logged
    assert "-> wave" in text and "1 touches: 1 right, 0 missed, 0 wrong" in text
    with pytest.raises(ConfigError, match=r"robot 'two_link' has no region map; give --map YAML"):
        a = _args(*base)
        a.func(a)


def test_react_generates_and_writes_a_seeded_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "gen.yaml"
    argv = ("--robot", "fr3", "--oracle", "--dry-run", "--generate", "4", "--scenario-seed", "7")
    args = _args(*argv, "--write-script", str(out))
    args.func(args)
    text = capsys.readouterr().out
    assert "touches: 4 generated (scenario seed 7)" in text
    assert re.search(r"unitac react: 4 touches: \d right, \d missed, \d wrong", text)
    first = out.read_text()
    assert first.startswith("# Generated by `unitac react --robot fr3 --generate 4")
    # the written scenario plays the same touches again
    args = _args("--robot", "fr3", "--oracle", "--dry-run", "--script", str(out))
    args.func(args)
    again = capsys.readouterr().out
    lines = [ln.split(" est ")[0] for ln in text.splitlines() if " touch " in ln]
    assert lines == [ln.split(" est ")[0] for ln in again.splitlines() if " touch " in ln]
