"""The public API and the CLI shell: the exported names are the documented ones, each with a
docstring; every command has help; errors are one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

import unitac
from public_api import check_public_api
from unitac.cli import COMMAND_MODULES, build_parser, main

#: the top-level API (docs/architecture.md): a name added or lost here is an API change
PUBLIC = {
    "Bundle", "BundleError", "ConfigError", "ContactEstimate", "Dataset", "DatasetError",
    "DescriptionError", "Dispatcher", "EpisodeArrays", "FrameArrays", "GroundTruth", "JointFrame",
    "LabeledFrames",
    "Marker", "MarkerSet", "RegionMap", "RobotModel", "SimSource", "SourceError", "SurfacePoint",
    "TouchEvent", "TouchLoop", "TouchSensor", "TouchSpec", "TrainOptions", "UniTacError",
    "UnknownNameError", "Viewer", "load_dataset", "load_datasets", "load_region_map",
    "load_robot", "train",
}  # fmt: skip


def test_public_api_is_the_documented_list() -> None:
    check_public_api(unitac, PUBLIC)
    assert isinstance(unitac.__version__, str) and unitac.__version__.count(".") == 2


@pytest.mark.parametrize("command", COMMAND_MODULES)
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    assert "usage: unitac" in capsys.readouterr().out


def test_top_level_help_lists_commands() -> None:
    text = build_parser().format_help()
    for command in COMMAND_MODULES:
        assert command in text


def test_error_is_one_line_without_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "unitac.cli", "markers", "--robot", "no_such_robot"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "unknown robot 'no_such_robot'" in lines[0]
    assert "fr3" in lines[0] and "spot_arm" in lines[0]
    assert "Traceback" not in proc.stderr
