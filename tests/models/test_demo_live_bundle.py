"""The demo's live Spot bundle: trained on instance 0 with the `unitac` layout's extra markers
(collected into their own resumable dataset), while the paper's tables use the paper layout."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from unitac.data import load_dataset
from unitac.demo import DemoOptions, _collect_extra, _sizes, demo_markers, run_demo
from unitac.robots import load_robot
from unitac.robots.layouts import SPOT_UNITAC_EXTRA


@pytest.fixture(scope="module")
def spot_demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[DemoOptions, dict[str, Any]]:
    import torch

    torch.set_num_threads(1)
    opts = DemoOptions(
        out=tmp_path_factory.mktemp("demo"),
        robots=("spot_arm",),
        configurations=2,
        duration_s=1.2,  # long enough for touches to be detected (the calibration)
        points=1,
        epochs=1,
        methods=("knn-regressor",),
        splits=("random",),
        progress=False,
    )
    logs: list[str] = []
    summary = run_demo(opts, log=logs.append)
    summary["log"] = logs
    return opts, summary


def _rest_q(path: Path) -> dict[int, np.ndarray]:
    """Mean q of each configuration's no-contact recording, {configuration: (n,) [rad]}."""
    f = load_dataset(path).arrays()
    rest = f.kind == "no_contact"
    return {
        int(c): f.q[rest & (f.configuration == c)].mean(axis=0) for c in np.unique(f.configuration)
    }


@pytest.mark.slow
def test_extra_markers_are_collected_on_instance_0_in_the_same_postures(
    spot_demo: tuple[DemoOptions, dict[str, Any]],
) -> None:
    opts, _ = spot_demo
    root = opts.out / "spot_arm"
    extra = load_dataset(root / "data_instance0_extra").arrays()
    ids = sorted({int(m) for m in np.unique(extra.marker[extra.kind == "marker"])})
    assert ids == list(range(104, 104 + sum(SPOT_UNITAC_EXTRA.values())))
    assert set(np.unique(extra.kind)) == {"marker", "no_contact"}  # no point touches
    assert set(np.unique(extra.instance)) == {0}
    paper, ext = _rest_q(root / "data_instance0"), _rest_q(root / "data_instance0_extra")
    assert sorted(paper) == sorted(ext) == [0, 1]
    for c in paper:  # same configurations: same seed, same postures
        np.testing.assert_allclose(ext[c], paper[c], atol=1e-9)
    # the paper's datasets keep the paper layout only
    inst0 = load_dataset(root / "data_instance0").arrays()
    assert int(np.max(inst0.marker[inst0.kind == "marker"])) == 103


@pytest.mark.slow
def test_live_bundle_lists_both_datasets_and_the_unitac_markers(
    spot_demo: tuple[DemoOptions, dict[str, Any]],
) -> None:
    opts, summary = spot_demo
    root = opts.out / "spot_arm"
    cfg = json.loads((root / "bundle" / "config.json").read_text())
    assert cfg["training"]["data"] == [
        str(root / "data_instance0"),
        str(root / "data_instance0_extra"),
    ]
    assert "ids 104-119" in cfg["training"]["frames_used"]
    assert cfg["markers"]["layout"] == "unitac" and len(cfg["markers"]["markers"]) == 120
    meta = summary["robots"]["spot_arm"]["meta"]
    assert meta["markers"] == 104 and meta["marker_layout"] == "paper"  # the tables' layout
    assert meta["live_bundle"]["markers"] == 120
    assert meta["live_bundle"]["extra_marker_ids"] == list(range(104, 120))
    assert meta["live_bundle"]["extra_regions"] == SPOT_UNITAC_EXTRA
    assert any("live bundle: 120 markers" in ln and "gripper 8" in ln for ln in summary["log"])
    md = (opts.out / "results.md").read_text()
    assert "`data_instance0` + `data_instance0_extra`, 120 markers" in md
    assert "the paper's 104 + 8 arm, 8 gripper, ids 104-119" in md


@pytest.mark.slow
def test_rerun_reuses_the_extra_recordings(spot_demo: tuple[DemoOptions, dict[str, Any]]) -> None:
    opts, _ = spot_demo
    folder = opts.out / "spot_arm" / "data_instance0_extra"
    before = {p: p.stat().st_mtime_ns for p in (folder / "episodes").glob("*.parquet")}
    assert len(before) == 2 * (1 + 16)  # per configuration: no-contact + 16 markers
    robot = load_robot("spot_arm")
    live = _collect_extra(
        robot,
        demo_markers(robot, seed=opts.seed),
        opts.out / "spot_arm",
        _sizes("spot_arm", opts),
        opts,
        log=lambda s: None,
    )
    assert live.data == folder and len(live.markers) == 120
    after = {p: p.stat().st_mtime_ns for p in (folder / "episodes").glob("*.parquet")}
    assert after == before  # nothing recorded again


def test_fr3_live_bundle_keeps_the_paper_layout() -> None:
    from unitac.demo import extra_marker_ids, live_markers

    robot = load_robot("fr3")
    paper = demo_markers(robot, seed=0)
    live = live_markers(robot, paper, seed=0)
    assert live is paper and extra_marker_ids(paper, live) == ()


@pytest.mark.slow
def test_live_bundle_is_calibrated_on_whole_surface_touches_too(
    spot_demo: tuple[DemoOptions, dict[str, Any]],
) -> None:
    """The calibration-only touches reach the legs and the gripper (which no paper marker or
    point touch does), and their held-out pairs are in the bundle's calibration."""
    from unitac.demo import CALIBRATION_TOUCHES
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import Calibration

    opts, summary = spot_demo
    root = opts.out / "spot_arm"
    calib = load_dataset(root / "data_instance0_calib")
    arr = calib.arrays()
    assert set(np.unique(arr.instance)) == {0}
    assert len(np.unique(arr.marker[arr.kind == "marker"])) == CALIBRATION_TOUCHES
    assert calib.markers is not None
    labels = {m.region for m in calib.markers}
    assert labels & {"fl_leg", "fr_leg", "hl_leg", "hr_leg"}, labels  # the legs are reached
    paper, cal_q = _rest_q(root / "data_instance0"), _rest_q(root / "data_instance0_calib")
    for c in paper:  # instance 0's postures
        np.testing.assert_allclose(cal_q[c], paper[c], atol=1e-9)
    cal = Calibration.from_bundle(Bundle.load(root / "bundle"))
    assert cal is not None and "data_instance0_calib" in cal.source
    said = f"calibration touches: {CALIBRATION_TOUCHES} random surface points"
    assert any(said in ln for ln in summary["log"])


def test_merged_calibrations_keep_their_recordings_apart() -> None:
    """Pairs of one recording count as one neighbour source: merging two calibrations must not
    make recording 0 of the one and recording 0 of the other the same recording."""
    from unitac.runtime.confidence import Calibration

    rng = np.random.default_rng(0)
    a = Calibration(rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), np.array([0, 0, 1, 1]))
    b = Calibration(rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), np.array([0, 1, 1]))
    m = a.merged(b)
    assert m.episode.tolist() == [0, 0, 1, 1, 2, 3, 3]
    assert len(np.unique(m.episode)) == len(np.unique(a.episode)) + len(np.unique(b.episode))
