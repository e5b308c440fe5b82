"""``unitac collect --dry-run`` refuses what the real run would refuse, and writes nothing."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from unitac.cli import collect as collect_cli
from unitac.data.manifest import Manifest
from unitac.data.outputs import claim_output_dir
from unitac.errors import ConfigError, OutputFolderError
from unitac.robots import MarkerSet, load_robot


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    collect_cli.register(p.add_subparsers())
    return p.parse_args(argv)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


@pytest.fixture
def fr3_dataset(tmp_path: Path) -> Path:
    """A dataset folder an fr3 collection started (its output marker and manifest)."""
    out = tmp_path / "fr3 data é"
    claim_output_dir(out, kind="dataset")
    Manifest.open(out, {"robot": "fr3", "seed": 0})
    return out


@pytest.fixture
def spot_markers(tmp_path: Path) -> Path:
    robot = load_robot("spot_arm")
    pts = robot.sample_surface(2, rng=np.random.default_rng(3), links=["body"])
    path = tmp_path / "spot.json"
    MarkerSet.from_points("spot_arm", "test", pts).save(path)
    return path


def _dry(out: Path, markers: Path) -> argparse.Namespace:
    return _parse(
        [
            "collect",
            "--robot",
            "spot_arm",
            "--markers",
            str(markers),
            "--configurations",
            "1",
            "--dry-run",
            "--quiet",
            "--no-progress",
            "--out",
            str(out),
        ]
    )


def test_dry_run_into_another_robots_dataset_is_refused(
    fr3_dataset: Path, spot_markers: Path
) -> None:
    before = _snapshot(fr3_dataset)
    args = _dry(fr3_dataset, spot_markers)
    with pytest.raises(ConfigError, match="holds a dataset of robot 'fr3', not 'spot_arm'") as e:
        args.func(args)
    assert "manifest.json" in str(e.value) and "\n" not in str(e.value)
    assert _snapshot(fr3_dataset) == before


def test_dry_run_refuses_other_parameters_and_foreign_episodes(
    tmp_path: Path, spot_markers: Path
) -> None:
    out = tmp_path / "spot"
    claim_output_dir(out, kind="dataset")
    fp = {"robot": "spot_arm", "markers": {"m": list(range(200))}, "seed": 9}
    Manifest.open(out, fp)
    args = _dry(out, spot_markers)
    with pytest.raises(ConfigError, match="other parameters") as e:
        args.func(args)
    assert len(str(e.value)) < 1200  # long values (a marker set) are cut, not dumped
    foreign = tmp_path / "foreign"
    (foreign / "episodes").mkdir(parents=True)
    (foreign / "episodes" / "c0000_none.parquet").write_bytes(b"not ours")
    args = _dry(foreign, spot_markers)
    with pytest.raises(OutputFolderError, match="not unitac output"):
        args.func(args)
    (foreign / "episodes" / "c0000_none.parquet").unlink()
    (foreign / "episodes").rmdir()
    claim_output_dir(foreign, kind="dataset")  # a dataset folder, but no collection wrote it
    (foreign / "episodes").mkdir()
    (foreign / "episodes" / "c0000_none.parquet").write_bytes(b"not ours")
    args = _dry(foreign, spot_markers)
    with pytest.raises(OutputFolderError, match=r"holds episodes but no manifest\.json"):
        args.func(args)
    assert (foreign / "episodes" / "c0000_none.parquet").read_bytes() == b"not ours"
    assert not (foreign / "manifest.json").exists()


def test_dry_run_into_an_absent_or_empty_folder_is_fine(tmp_path: Path, spot_markers: Path) -> None:
    args = _dry(tmp_path / "new", spot_markers)
    assert args.func(args) == 0
    assert not (tmp_path / "new").exists()
