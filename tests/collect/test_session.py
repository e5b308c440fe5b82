"""The collection session on the fake simulator: record, resume, redo, dry run, prompts."""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fake_sim import FakeSim

from unitac.collect import (
    CollectionConfig,
    CollectionObserver,
    CollectionSession,
    OperatorAction,
    ProtocolSpec,
    QueueOperator,
    SimRecorder,
    StreamRecorder,
    TerminalObserver,
    TerminalOperator,
    redo_keys,
)
from unitac.data import KIND_CODES, Dataset, load_dataset
from unitac.errors import ConfigError, SourceError, UniTacError
from unitac.robots import MarkerSet, RobotModel
from unitac.sources.base import Source
from unitac.types import JointFrame

SPEC = ProtocolSpec("test", configurations=2, rate_hz=30.0, duration_s=0.5, points=1)


def _session(
    fr3: RobotModel, markers: MarkerSet, out: Path, *, seed: int = 0, **kw: Any
) -> CollectionSession:
    rec = SimRecorder(FakeSim(fr3, rate_hz=SPEC.rate_hz, seed=seed))
    cfg = CollectionConfig(out=out, spec=SPEC, markers=markers, seed=seed, source="sim")
    return CollectionSession(fr3, rec, cfg, **kw)


def assert_same_dataset(a: Dataset, b: Dataset) -> None:
    """Episode for episode: same files, same metadata (but the wall-clock time), same arrays."""
    assert [e.key for e in a.episodes] == [e.key for e in b.episodes]
    for i, (ea, eb) in enumerate(zip(a.episodes, b.episodes, strict=True)):
        assert dataclasses.replace(ea, recorded_at="") == dataclasses.replace(eb, recorded_at="")
        xa, xb = a.episode_arrays(i), b.episode_arrays(i)
        for f in ("t", "q", "tau", "contact", "p_base", "f_base"):
            np.testing.assert_array_equal(getattr(xa, f), getattr(xb, f), err_msg=f"{ea.key} {f}")


def test_full_run_writes_a_valid_dataset(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    s = _session(fr3, fr3_markers, tmp_path / "d")
    summary = s.run()
    n_rec = SPEC.configurations * (1 + len(fr3_markers) + SPEC.points)
    assert summary.recorded == n_rec and summary.pending == 0 and summary.size_bytes > 0
    assert (tmp_path / "d" / "cache" / "frames.arrow").is_file()  # validated, cache built
    ds = load_dataset(tmp_path / "d")
    assert len(ds.episodes) == n_rec and ds.robot == "fr3" and ds.joint_names == fr3.joint_names
    assert ds.markers is not None and ds.markers.ids == fr3_markers.ids
    assert ds.meta["source"]["kind"] == "fake_sim" and ds.meta["seeds"]["collection"] == 0
    fa = ds.arrays()
    assert summary.frames == len(fa)
    assert set(np.unique(fa.kind)) == set(KIND_CODES)
    # the labels are the marker: p_base is the marker point in the base frame
    for i, info in enumerate(ds.episodes):
        if info.kind != "marker":
            continue
        mk = fr3_markers.by_id(info.marker_id)  # type: ignore[arg-type]
        ep = ds.episode_arrays(i)
        q0 = ep.q[0]
        np.testing.assert_allclose(
            ep.p_base[ep.contact][0], fr3.point_base(mk.link, mk.point.p_link, q0), atol=1e-3
        )
        # and the torques carry the touch: tau_touch - tau_free = -J^T f (static law)
        jac = fr3.point_jacobian(mk.link, mk.point.p_link, q0)
        f = ep.f_base[ep.contact][0]
        dtau = ep.tau[ep.contact].mean(axis=0) - ep.tau[~ep.contact].mean(axis=0)
        np.testing.assert_allclose(dtau, -jac.T @ f, atol=0.01)


def test_resume_equals_uninterrupted(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    _session(fr3, fr3_markers, tmp_path / "full").run()
    op = QueueOperator()
    for a in ["record"] * 4 + ["quit"]:
        op.push(a)
    first = _session(fr3, fr3_markers, tmp_path / "part", operator=op).run()
    assert first.recorded == 4 and first.quit
    assert len(load_dataset(tmp_path / "part").episodes) == 4
    second = _session(fr3, fr3_markers, tmp_path / "part").run()
    assert second.already_done == 4 and second.pending == 0
    assert_same_dataset(load_dataset(tmp_path / "full"), load_dataset(tmp_path / "part"))
    third = _session(fr3, fr3_markers, tmp_path / "part").run()
    assert third.recorded == 0


def test_redo_marker(fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path) -> None:
    out = tmp_path / "d"
    s = _session(fr3, fr3_markers, out)
    s.run()
    before = load_dataset(out)
    keys = redo_keys(s.recordings, 1)
    assert keys == ["c0000_m001", "c0001_m001"]
    assert redo_keys(s.recordings, "1", configuration=1) == ["c0001_m001"]
    assert redo_keys(s.recordings, "none") == ["c0000_none", "c0001_none"]
    sim = FakeSim(fr3, rate_hz=SPEC.rate_hz)
    cfg = CollectionConfig(out=out, spec=SPEC, markers=fr3_markers, seed=0, source="sim")
    summary = CollectionSession(fr3, SimRecorder(sim), cfg).run(redo=keys)
    assert summary.recorded == 2 and summary.already_done == len(s.recordings) - 2
    assert sim.configurations == [0, 1]
    assert_same_dataset(before, load_dataset(out))
    with pytest.raises(
        ConfigError, match=r"--redo 9: no such marker in this collection \(markers: \[0, 1, 2\]\)"
    ):
        redo_keys(s.recordings, 9)
    with pytest.raises(ConfigError, match="marker id or 'none'"):
        redo_keys(s.recordings, "lots")
    with pytest.raises(ConfigError, match=r"--configuration 5 is not in 0\.\.1"):
        redo_keys(s.recordings, 1, configuration=5)


def test_other_parameters_refuse_to_resume(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    op = QueueOperator()
    op.push("quit")
    _session(fr3, fr3_markers, tmp_path / "d", operator=op).run()
    with pytest.raises(ConfigError, match="seed: was 0, now 3"):
        _session(fr3, fr3_markers, tmp_path / "d", seed=3).run()


class Log(CollectionObserver):
    def __init__(self) -> None:
        self.calls: list[str] = []

    def on_start(self, recordings: Any, *, pending: int, dry_run: bool) -> None:
        self.calls.append(f"start {pending} {dry_run}")

    def on_configuration(self, index: int, total: int, *, real: bool) -> None:
        self.calls.append(f"conf {index}")

    def on_target(self, recording: Any) -> None:
        self.calls.append(f"target {recording.key}")

    def on_recording(self, progress: Any) -> None:
        self.calls.append(f"progress {progress.fraction:.0f}")

    def on_recorded(self, recording: Any, info: Any) -> None:
        self.calls.append(f"recorded {info.key}")

    def on_done(self, summary: Any) -> None:
        self.calls.append("done")


def test_dry_run_records_nothing(fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path) -> None:
    log = Log()
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="sim")
    summary = CollectionSession(fr3, None, cfg, observer=log).run(dry_run=True)
    assert summary.dry_run and summary.recorded == 0 and summary.pending == len(log.calls) - 4
    assert not (tmp_path / "d").exists()
    assert log.calls[:3] == ["start 10 True", "conf 0", "target c0000_none"]
    assert log.calls[-1] == "done"


def test_observer_order_and_queue_operator(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    log = Log()
    op = QueueOperator(auto_review=False)
    # no-contact: record + keep; marker 0: skip; marker 1: record, redo, keep; then quit
    for a in ["record", "next", "next", "record", "redo", "next", "quit"]:
        op.push(a)
    summary = _session(fr3, fr3_markers, tmp_path / "d", observer=log, operator=op).run()
    assert summary.recorded == 3 and summary.skipped == 1 and summary.quit
    assert log.calls[:6] == [
        "start 10 False",
        "conf 0",
        "target c0000_none",
        "progress 0",
        "progress 1",
        "recorded c0000_none",
    ]
    assert log.calls.count("recorded c0000_m001") == 2
    assert "recorded c0000_m000" not in log.calls
    done = {e.key for e in load_dataset(tmp_path / "d").episodes}
    assert done == {"c0000_none", "c0000_m001"}
    with pytest.raises(
        UniTacError, match="unknown operator action 'jump'; valid: record, next, redo, quit"
    ):
        op.push("jump")


def test_terminal_operator_and_observer(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    answers = iter(["", "s", "", "maybe", "q"])
    op = TerminalOperator(read=lambda prompt: next(answers))
    buf = io.StringIO()
    obs = TerminalObserver(stream=buf, progress=False)
    rec = SimRecorder(FakeSim(fr3, rate_hz=SPEC.rate_hz))
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="sim")
    summary = CollectionSession(fr3, rec, cfg, observer=obs, operator=op).run()
    # Enter: record no-contact; s: skip marker 0; Enter: record marker 1; "maybe" re-asks; q: quit
    assert summary.recorded == 2 and summary.skipped == 1 and summary.quit
    text = buf.getvalue()
    assert "configuration 0: touch marker 0 on" in text and "recordings: 2 recorded now" in text

    def eof(prompt: str) -> str:
        raise EOFError

    assert TerminalOperator(read=eof).configuration_ready(0, 1, real=True) is OperatorAction.QUIT


class StillRobot(Source):
    """A live stream: constant posture, torques with a ramp, and an extra signal."""

    def __init__(self, robot: RobotModel, rate_hz: float = 50.0) -> None:
        self.robot = robot
        self.joint_names = robot.joint_names
        self.rate_hz = rate_hz
        self.last_extra: dict[str, np.ndarray] = {}

    def frames(self) -> Iterator[JointFrame]:
        k = 0
        while True:
            t = k / self.rate_hz
            self.last_extra = {"tau_ext_hat_filtered": np.full(self.robot.n, t)}
            yield JointFrame(t=100.0 + t, q=self.robot.home.copy(), tau=np.full(self.robot.n, t))
            if k % 3 == 0:  # a repeated poll: same time again, must be dropped
                yield JointFrame(t=100.0 + t, q=self.robot.home.copy(), tau=np.zeros(self.robot.n))
            k += 1


def test_stream_recorder_labels_from_the_protocol(fr3: RobotModel, fr3_markers: MarkerSet) -> None:
    rec = StreamRecorder(StillRobot(fr3), fr3)
    mk = fr3_markers.by_id(2)
    fracs: list[float] = []
    ep = rec.record(0.4, target=mk.point, episode_seed=0, on_progress=fracs.append)
    assert len(ep) == 21 and ep.t[0] == 0.0 and np.all(np.diff(ep.t) > 0)
    assert ep.contact.all() and ep.link == mk.link
    np.testing.assert_allclose(ep.p_base[0], fr3.point_base(mk.link, mk.point.p_link, fr3.home))
    assert np.isnan(ep.f_base).all()
    np.testing.assert_allclose(ep.tau[:, 0], ep.t)  # the duplicate polls were dropped
    np.testing.assert_allclose(ep.extra["tau_ext_hat_filtered"][:, 0], ep.t)
    assert fracs and fracs[-1] == pytest.approx(1.0)
    free = rec.record(0.2, target=None, episode_seed=0)
    assert not free.contact.any() and np.isnan(free.p_base).all() and free.link is None


def test_stream_recorder_refuses_other_joints(fr3: RobotModel) -> None:
    src = StillRobot(fr3)
    src.joint_names = ("a",) * fr3.n
    with pytest.raises(SourceError, match=r"the source's joints differ from robot 'fr3'"):
        StreamRecorder(src, fr3)


class InterruptingRecorder(SimRecorder):
    """Ctrl-C arrives during the third recording."""

    def __init__(self, sim: FakeSim) -> None:
        super().__init__(sim)
        self.calls = 0

    def record(self, duration_s: float, **kw: Any) -> Any:
        self.calls += 1
        if self.calls == 3:
            raise KeyboardInterrupt
        return super().record(duration_s, **kw)


def test_ctrl_c_keeps_finished_recordings(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    buf = io.StringIO()
    rec = InterruptingRecorder(FakeSim(fr3, rate_hz=SPEC.rate_hz))
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="sim")
    s = CollectionSession(fr3, rec, cfg, observer=TerminalObserver(stream=buf, progress=False))
    with pytest.raises(KeyboardInterrupt):
        s.run()
    assert "interrupted: the recording in progress was not kept" in buf.getvalue()
    assert "recordings: 2 recorded now" in buf.getvalue()
    ds = load_dataset(tmp_path / "d")
    assert [e.key for e in ds.episodes] == ["c0000_m000", "c0000_none"]
    assert not list((tmp_path / "d" / "episodes").glob(".tmp-*"))
    summary = _session(fr3, fr3_markers, tmp_path / "d").run()
    assert summary.already_done == 2 and summary.pending == 0


def test_on_frames_hands_the_arrays(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    seen: list[tuple[str, int]] = []

    class Frames(CollectionObserver):
        def on_frames(self, recording: Any, arrays: Any) -> None:
            seen.append((recording.key, len(arrays)))

    op = QueueOperator()
    for a in ["record", "record", "quit"]:
        op.push(a)
    _session(fr3, fr3_markers, tmp_path / "d", observer=Frames(), operator=op).run()
    assert seen == [("c0000_none", 15), ("c0000_m000", 15)]


def test_dry_run_of_a_real_robot_prompts_nobody(
    fr3: RobotModel, fr3_markers: MarkerSet, tmp_path: Path
) -> None:
    def no_input(prompt: str) -> str:
        raise AssertionError(f"a dry run asked the operator: {prompt}")

    buf = io.StringIO()
    cfg = CollectionConfig(out=tmp_path / "d", spec=SPEC, markers=fr3_markers, source="spot")
    s = CollectionSession(
        fr3,
        None,
        cfg,
        observer=TerminalObserver(stream=buf, progress=False),
        operator=TerminalOperator(read=no_input),
    )
    summary = s.run(dry_run=True)
    assert summary.pending == 10 and not summary.quit
    assert "configuration 2/2: move the robot to a new posture" in buf.getvalue()
