"""``unitac collect`` on the real simulator: kill -9 mid-collection, resume, same dataset."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from unitac.cli import COMMAND_MODULES
from unitac.cli import collect as collect_cli
from unitac.data import Dataset, load_dataset
from unitac.errors import ConfigError
from unitac.robots import MarkerSet, load_robot

REPO = Path(__file__).resolve().parents[2]


def _cli_prefix() -> list[str]:
    """`unitac` itself; while sibling commands are still missing, a parser with collect only."""
    if all(importlib.util.find_spec(f"unitac.cli.{m}") for m in COMMAND_MODULES):
        return [sys.executable, "-c", "import sys; from unitac.cli import main; sys.exit(main())"]
    code = (
        "import argparse, sys; from unitac.cli import collect; p = argparse.ArgumentParser(); "
        "collect.register(p.add_subparsers()); a = p.parse_args(); sys.exit(a.func(a))"
    )
    return [sys.executable, "-c", code]


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    collect_cli.register(p.add_subparsers())
    return p.parse_args(argv)


@pytest.fixture(scope="module")
def spot_markers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = load_robot("spot_arm")
    pts = robot.sample_surface(
        3, rng=np.random.default_rng(3), links=["body", "arm_link_el1", "arm_link_wr1"]
    )
    path = tmp_path_factory.mktemp("markers") / "spot.json"
    MarkerSet.from_points("spot_arm", "test", pts).save(path)
    return path


def _args(out: Path, markers: Path) -> list[str]:
    return [
        "collect",
        "--robot",
        "spot_arm",
        "--source",
        "sim",
        "--markers",
        str(markers),
        "--configurations",
        "2",
        "--duration",
        "3",
        "--seed",
        "11",
        "--out",
        str(out),
        # one process: with workers the files run ahead of the manifest, and this small a
        # collection is finished on disk before the kill lands (tests/collect/test_parallel.py
        # kills a parallel collection)
        "--workers",
        "1",
        "--no-progress",
        "--quiet",
    ]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MUJOCO_GL", "disable")
    return env


def _same(a: Dataset, b: Dataset) -> None:
    assert [e.key for e in a.episodes] == [e.key for e in b.episodes]
    for i, (ea, eb) in enumerate(zip(a.episodes, b.episodes, strict=True)):
        assert dataclasses.replace(ea, recorded_at="") == dataclasses.replace(eb, recorded_at="")
        xa, xb = a.episode_arrays(i), b.episode_arrays(i)
        for f in ("t", "q", "tau", "contact", "p_base", "f_base"):
            np.testing.assert_array_equal(getattr(xa, f), getattr(xb, f), err_msg=f"{ea.key}: {f}")


def _done(out: Path) -> int:
    try:
        return len(json.loads((out / "manifest.json").read_text())["done"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0


@pytest.mark.slow
def test_sigkill_then_resume_equals_uninterrupted(tmp_path: Path, spot_markers: Path) -> None:
    total = 2 * (1 + 3)
    full, part = tmp_path / "full", tmp_path / "part"
    r = subprocess.run(
        _cli_prefix() + _args(full, spot_markers),
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert f"{total} recorded now" in r.stdout

    proc = subprocess.Popen(
        _cli_prefix() + _args(part, spot_markers),
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while _done(part) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    killed_at = _done(part)
    assert proc.returncode == -signal.SIGKILL
    assert 2 <= killed_at < total, f"kill landed after {killed_at} of {total} recordings"
    # what survived the kill loads, and holds only finished recordings
    survived = load_dataset(part, cache=False)
    assert len(survived.episodes) >= killed_at
    assert len(survived.episodes) < total

    r = subprocess.run(
        _cli_prefix() + _args(part, spot_markers),
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert f"{killed_at} done before" in r.stdout
    assert not list((part / "episodes").glob(".tmp*"))
    _same(load_dataset(full), load_dataset(part))

    # --redo re-records one marker in one configuration; the data stays the same (same seed)
    r = subprocess.run(
        _cli_prefix() + _args(part, spot_markers) + ["--redo", "1", "--configuration", "0"],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "1 recorded now" in r.stdout
    _same(load_dataset(full), load_dataset(part))


def test_dry_run_walks_the_protocol(
    tmp_path: Path, spot_markers: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _parse(
        [
            "collect",
            "--robot",
            "spot_arm",
            "--markers",
            str(spot_markers),
            "--dry-run",
            "--configurations",
            "2",
            "--points",
            "1",
        ]
    )
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "protocol: 10 recordings over 2 configurations; 10 to do (dry run)" in out
    assert (
        "configuration 1: touch marker 2 on arm_link_" in out
        or "configuration 1: touch marker 2 on body" in out
    )
    assert "configuration 0: touch point 0 on" in out
    assert "dry run: 10 recordings to do of 10 planned; nothing recorded" in out
    assert not any(tmp_path.iterdir())


def test_protocol_options(spot_markers: Path) -> None:
    robot = load_robot("fr3")
    spec = collect_cli.protocol_from_args(
        _parse(["collect", "--robot", "fr3", "--protocol", "paper"]), robot
    )
    assert (spec.configurations, spec.rate_hz, spec.duration_s) == (25, 30.0, 2.6)
    spec = collect_cli.protocol_from_args(
        _parse(
            [
                "collect",
                "--robot",
                "fr3",
                "--configurations",
                "3",
                "--duration",
                "0.5",
                "--points",
                "2",
            ]
        ),
        robot,
    )
    assert (spec.configurations, spec.duration_s, spec.points) == (3, 0.5, 2)
    spot = collect_cli.protocol_from_args(
        _parse(["collect", "--robot", "spot_arm"]), load_robot("spot_arm")
    )
    assert (spot.configurations, spot.rate_hz, spot.duration_s) == (50, 60.0, 1.7)


def test_cli_errors(tmp_path: Path, spot_markers: Path) -> None:
    base = ["collect", "--robot", "spot_arm", "--markers", str(spot_markers)]
    with pytest.raises(ConfigError, match="give --out DIR"):
        collect_cli.run(_parse(base))
    with pytest.raises(ConfigError, match="--configuration K only applies with --redo"):
        collect_cli.run(_parse([*base, "--out", str(tmp_path / "x"), "--configuration", "1"]))
    with pytest.raises(ConfigError, match="--source spot needs --hostname"):
        collect_cli.run(_parse([*base, "--out", str(tmp_path / "x"), "--source", "spot"]))
    with pytest.raises(ConfigError, match="--only-markers 'a,b' must be comma-separated ids"):
        collect_cli.run(_parse([*base, "--dry-run", "--only-markers", "a,b"]))
    fr3_markers = tmp_path / "fr3.json"
    fr3 = load_robot("fr3")
    MarkerSet.from_points("fr3", "t", fr3.sample_surface(1, rng=np.random.default_rng(0))).save(
        fr3_markers
    )
    with pytest.raises(ConfigError, match="the markers are for robot 'fr3', not 'spot_arm'") as e:
        collect_cli.run(
            _parse(["collect", "--robot", "spot_arm", "--markers", str(fr3_markers), "--dry-run"])
        )
    assert "fr3.json" in str(e.value)


def test_real_robot_sources_fail_clearly(
    tmp_path: Path, spot_markers: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from unitac.errors import DependencyError, SourceError

    monkeypatch.delenv("BOSDYN_CLIENT_USERNAME", raising=False)
    monkeypatch.delenv("BOSDYN_CLIENT_PASSWORD", raising=False)
    spot = [
        "collect",
        "--robot",
        "spot_arm",
        "--markers",
        str(spot_markers),
        "--out",
        str(tmp_path / "s"),
    ]
    with pytest.raises(SourceError, match="set BOSDYN_CLIENT_USERNAME and BOSDYN_CLIENT_PASSWORD"):
        collect_cli.run(_parse([*spot, "--source", "spot", "--hostname", "192.0.2.1"]))
    if (
        importlib.util.find_spec("pylibfranka") is None
        and importlib.util.find_spec("franky") is None
    ):
        fr3_markers = tmp_path / "fr3.json"
        fr3 = load_robot("fr3")
        MarkerSet.from_points("fr3", "t", fr3.sample_surface(2, rng=np.random.default_rng(0))).save(
            fr3_markers
        )
        franka = [
            "collect",
            "--robot",
            "fr3",
            "--markers",
            str(fr3_markers),
            "--out",
            str(tmp_path / "f"),
        ]
        with pytest.raises(DependencyError, match=r"pip install 'unitac\[franka\]'"):
            collect_cli.run(_parse([*franka, "--source", "franka", "--hostname", "192.0.2.1"]))
    assert not (tmp_path / "s").exists() and not (tmp_path / "f").exists()
