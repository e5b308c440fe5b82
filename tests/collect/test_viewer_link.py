"""The collection shown on (and driven from) the real web viewer, without a browser."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fake_sim import FakeSim

from unitac.collect import CollectionConfig, CollectionSession, ProtocolSpec, SimRecorder
from unitac.collect.viewer_link import ViewerObserver, ViewerOperator
from unitac.data import load_dataset
from unitac.robots import MarkerSet, RobotModel
from unitac.viewer import Viewer

SPEC = ProtocolSpec("test", configurations=1, rate_hz=30.0, duration_s=0.3)


@pytest.fixture
def viewer(fr3: RobotModel, fr3_markers: MarkerSet) -> Any:
    pytest.importorskip("viser", reason="needs the viewer extra")
    v = Viewer(fr3, markers=fr3_markers, mode="collect", port=0, start=False)
    yield v
    v.close()


def test_viewer_buttons_drive_a_real_robot_collection(
    fr3: RobotModel, fr3_markers: MarkerSet, viewer: Any, tmp_path: Path
) -> None:
    # configuration ready; no-contact: record, keep; marker 0: next (skip); marker 1: record,
    # redo, keep; marker 2: record, keep
    for cmd in ["record", "record", "next", "next", "record", "redo", "next", "record", "next"]:
        viewer.press(cmd)
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="sim")
    rec = SimRecorder(FakeSim(fr3, rate_hz=SPEC.rate_hz))
    rec.real = True  # behave as a real robot: wait for the operator
    obs = ViewerObserver(viewer)
    op = ViewerOperator(viewer, real=True, review=True, timeout_s=0.0)
    summary = CollectionSession(fr3, rec, cfg, observer=obs, operator=op).run()
    assert summary.recorded == 4 and summary.skipped == 1 and not summary.quit
    assert {e.key for e in load_dataset(tmp_path / "d").episodes} == {
        "c0000_none",
        "c0000_m001",
        "c0000_m002",
    }
    state = viewer._target.peek()
    assert state.done == frozenset({1, 2})  # recorded markers turn green
    assert "recordings: 4 recorded now" in state.prompt
    assert viewer.next_command(timeout=0) is None  # every press was used
    assert len(viewer.torque._buf) > 0  # the recorded torques reached the traces


def test_target_and_timeout(
    fr3: RobotModel, fr3_markers: MarkerSet, viewer: Any, tmp_path: Path
) -> None:
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="sim")
    s = CollectionSession(fr3, None, cfg, observer=ViewerObserver(viewer))
    s.run(dry_run=True)
    obs = ViewerObserver(viewer)
    obs.on_start(s.recordings, pending=4, dry_run=False)
    obs.on_target(s.recordings[0])
    obs.on_target(s.recordings[2])
    state = viewer._target.peek()
    assert state.label == "#1" and (state.index, state.total) == (1, 4)
    assert state.point.link == fr3_markers.by_id(1).link
    assert "touch marker 1" in state.prompt
    # nobody presses anything: the real-robot operator stops instead of hanging
    op = ViewerOperator(viewer, real=True, timeout_s=0.01)
    assert op.ready_to_record(s.recordings[0]).value == "quit"
    assert ViewerOperator(viewer, real=False).ready_to_record(s.recordings[0]).value == "record"
