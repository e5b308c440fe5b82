"""The Viewer without a browser: what it puts into the scene for the values it is handed, its
thread, its controls, and its errors. (The browser test is test_browser.py.)"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from unitac.collect.protocol import ProtocolSpec
from unitac.collect.session import CollectionConfig, CollectionSession, Recorder
from unitac.collect.viewer_link import ViewerObserver, ViewerOperator
from unitac.errors import ConfigError
from unitac.robots.markers import MarkerSet
from unitac.robots.model import RobotModel
from unitac.robots.surface import signed_distance
from unitac.sources.base import Source
from unitac.types import (
    ContactEstimate,
    EpisodeArrays,
    JointFrame,
    Marker,
    SurfacePoint,
    TouchEvent,
)
from unitac.viewer import EvalView, LinkPoses, ViewedSource, Viewer, live_callbacks
from unitac.viewer import _colors as C
from unitac.viewer._geometry import quat_to_mat


@pytest.fixture
def viewer(arm: RobotModel, arm_markers: MarkerSet) -> Iterator[Viewer]:
    v = Viewer(arm, markers=arm_markers, mode="live", port=0, start=False)
    yield v
    v.close()


def test_listens_on_loopback_and_reports_its_url(viewer: Viewer) -> None:
    assert viewer.host == "127.0.0.1"
    assert viewer.port > 0
    assert viewer.url == f"http://127.0.0.1:{viewer.port}/"


def test_link_frames_follow_q_in_the_base_frame(viewer: Viewer, arm: RobotModel) -> None:
    q = np.array([1.0, -0.5, 0.8])
    viewer.update_frame(JointFrame(0.0, q, np.zeros(3)))
    viewer.step()
    ref = LinkPoses(arm, ("l1", "l2", "l3"))
    wxyz, pos = ref.poses(q)
    for k, link in enumerate(ref.links):
        h = viewer._frames[link]
        assert np.allclose(h.position, pos[k]) and np.allclose(h.wxyz, wxyz[k])


def test_estimate_position_colour_and_region(viewer: Viewer, arm: RobotModel) -> None:
    assert not viewer._est_handle.visible
    end = time.monotonic() + 30.0
    while viewer._region_samples is None and time.monotonic() < end:  # sampled on a thread
        time.sleep(0.05)
    assert viewer._region_samples is not None and set(viewer._region_samples) == {"l1", "l2", "l3"}
    p = arm.point_base("l3", np.array([0.2, 0.0, 0.03]), arm.home)
    viewer.update_estimate(ContactEstimate(1.0, p, 1.0, "l3", "l3"))
    viewer.step()
    h = viewer._est_handle
    assert h.visible and np.allclose(h.position, p)
    assert tuple(h.color) == C.EST_HIGH_RGB
    shown = viewer._region_clouds["l3"]
    assert shown and all(c.visible for c in shown)
    # points of the highlight lie 3 mm outside l3's primitives (link frame; the mesh is skipped)
    pts = np.concatenate([np.asarray(c.points, dtype=np.float64) for c in shown])
    m = arm.model
    prims = [
        g for g in arm.surface_geoms("l3") if int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_MESH)
    ]
    near_mesh = pts[:, 0] > 0.245
    for p_link in pts[~near_mesh]:
        d = min(
            signed_distance(m, g, quat_to_mat(m.geom_quat[g]).T @ (p_link - m.geom_pos[g]))
            for g in prims
        )
        assert abs(d - 0.003) < 2e-3  # float16 transport of the points
    assert (~near_mesh).sum() > 50
    viewer.update_estimate(ContactEstimate(1.1, p, 0.2, "l3", "l3"))  # low probability
    viewer.step()
    assert tuple(h.color) == C.probability_rgb(0.2)
    assert not any(c.visible for c in shown)  # not in contact: no region highlight
    viewer.update_estimate(None)
    viewer.step()
    assert not h.visible


def test_force_arrow_ends_at_the_contact_along_the_force(viewer: Viewer, arm: RobotModel) -> None:
    p = arm.point_base("l3", np.array([0.2, 0.0, 0.03]), arm.home)
    f = np.array([0.0, -6.0, -8.0])  # 10 N pushing the link down and sideways
    viewer.update_estimate(ContactEstimate(2.0, p, 0.9, "l3", "l3", force=f))
    viewer.step()
    arrow = viewer.force_arrow
    assert arrow is not None and viewer._force_handle.visible
    np.testing.assert_allclose(arrow[1], p)  # the tip touches the robot at the contact
    np.testing.assert_allclose(arrow[1] - arrow[0], f * viewer.force_m_per_n)  # 10 cm along f
    assert "force 10.0 N" in viewer._gui["estimate"].content
    # no force estimated, or not in contact: no arrow
    viewer.update_estimate(ContactEstimate(2.1, p, 0.9, "l3", "l3"))
    viewer.step()
    assert viewer.force_arrow is None and not viewer._force_handle.visible
    viewer.update_estimate(ContactEstimate(2.2, p, 0.1, "l3", "l3", force=f))
    viewer.step()
    assert viewer.force_arrow is None


def test_force_arrow_maths() -> None:
    from unitac.viewer._geometry import force_arrow

    a = force_arrow(np.array([1.0, 2.0, 3.0]), np.array([20.0, 0.0, 0.0]), m_per_n=0.005)
    assert a is not None
    np.testing.assert_allclose(a, [[0.9, 2.0, 3.0], [1.0, 2.0, 3.0]])
    assert force_arrow(np.zeros(3), np.array([0.1, 0.0, 0.0]), m_per_n=0.01) is None
    assert force_arrow(np.zeros(3), np.array([np.nan, 0.0, 0.0]), m_per_n=0.01) is None


def test_events_and_torque_traces_reach_the_panel(viewer: Viewer, arm: RobotModel) -> None:
    for k in range(60):
        tau = np.array([0.0, 2.0 * (k >= 30), -1.0 * (k >= 30)])
        viewer.update_frame(JointFrame(k * 0.02, arm.home, tau))
    viewer.add_event(TouchEvent("start", 0.6, "l2", np.zeros(3)))
    viewer.add_event(TouchEvent("end", 1.1, "l2", None))
    viewer.step()
    md = viewer._gui["events"].content
    assert "start" in md and "end" in md and md.index("end") < md.index("start")  # newest first
    data = viewer._gui["torque"].data
    assert len(data) == 1 + arm.n
    assert (
        np.allclose(data[2][-1], 1.0)
        and np.allclose(data[3][-1], -1.0)
        and np.allclose(data[1], 0.0)
    )


def test_thread_draws_the_newest_values_while_the_producer_streams(arm: RobotModel) -> None:
    with Viewer(arm, mode="live", port=0, rate_hz=20.0) as v:
        assert v.period == pytest.approx(0.05)
        last = None
        for k in range(2000):
            q = arm.home + 1e-4 * k
            v.update_frame(JointFrame(k * 0.001, q, np.zeros(3)))
            last = ContactEstimate(k * 0.001, np.array([0.1, 0.0, 1e-4 * k]), 0.5)
            v.update_estimate(last)
        assert v.wait_until_drawn(frames=3, timeout=10.0)
        assert last is not None and np.allclose(v._est_handle.position, last.p_contact)
        _, pos = LinkPoses(arm, ("l3",)).poses(arm.home + 1e-4 * 1999)
        assert np.allclose(v._frames["l3"].position, pos[0])  # the newest q, not a stale one


def test_rate_above_30_hz_is_refused(arm: RobotModel) -> None:
    with pytest.raises(ConfigError, match=r"rate_hz must be in \(0, 30\] Hz"):
        Viewer(arm, rate_hz=31.0, port=0)


def test_collection_controls_and_target(arm: RobotModel, arm_markers: MarkerSet) -> None:
    with Viewer(arm, markers=arm_markers, mode="collect", port=0, start=False) as v:
        mk = arm_markers.by_id(4)
        v.set_target(mk, index=2, total=12, prompt="touch it")
        v.step()
        kinds = [type(h).__name__ for h in v._target_handles]
        assert kinds[0].startswith("Icosphere") and "Label" in kinds[-1]
        assert np.allclose(
            v._target_handles[0].position, mk.point.p_link + 0.002 * mk.point.normal_link
        )
        assert f"#{mk.id}" in v._target_handles[-1].text and mk.region in v._target_handles[-1].text
        assert "(3 of 12)" in v._gui["target"].content
        v.mark_recorded(mk.id)
        v.step()
        cloud, ids = v._marker_clouds[mk.link]
        assert tuple(np.asarray(cloud.batched_colors)[ids.index(mk.id)]) == C.DONE_RGB
        v.set_target(None, prompt="hands off")
        v.step()
        assert v._target_handles == [] and v._gui["prompt"].content == "hands off"
        heard: list[str] = []
        v.on_command(heard.append)
        v.press("record")
        v.press("redo")
        assert v.next_command(timeout=0) == "record" and v.next_command(timeout=0) == "redo"
        assert v.next_command(timeout=0) is None and heard == ["record", "redo"]
        with pytest.raises(
            ConfigError, match=r"unknown operator command 'go'; valid: record, next, redo, quit"
        ):
            v.press("go")
        with pytest.raises(ConfigError, match=r"link 'nope'.*touchable links: l1, l2, l3"):
            v.set_target(SurfacePoint("nope", np.zeros(3), np.array([0, 0, 1.0]), "x"))


def test_eval_heat_colours_markers_by_their_error(arm: RobotModel, arm_markers: MarkerSet) -> None:
    with Viewer(arm, markers=arm_markers, mode="eval", port=0, start=False) as v:
        ids = list(arm_markers.ids)
        own = {ids[0]: 0.0, ids[1]: 0.5}  # two markers with their own error
        regions = {r: 0.1 for r in arm.regions}
        v.show_eval(
            EvalView(
                np.array([0.0, 0.1, 0.2]), {"unitac": np.array([0.0, 0.5, 1.0])}, own, regions, "t"
            )
        )
        v.step()
        colour = {}
        for cloud, cids in v._marker_clouds.values():
            for k, mid in enumerate(cids):
                colour[mid] = tuple(int(x) for x in np.asarray(cloud.batched_colors)[k])
        assert colour[ids[0]] == (40, 60, 170)  # 0 error: blue end
        assert colour[ids[1]] == (220, 30, 30)  # largest error: red end
        assert len({colour[i] for i in ids[2:]}) == 1  # the rest: their region's error
        assert np.allclose(v._gui["eval_plot"].data[1], [0.0, 50.0, 100.0])
        assert "region" in v._gui["eval_regions"].content


class _StillRecorder(Recorder):
    """A recorder that holds the robot still at home (no simulator needed for the bridge)."""

    real = True

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.joint_names = robot.joint_names
        self.rate_hz = 50.0

    def set_configuration(self, index: int) -> None:
        pass

    def record(
        self, duration_s: float, *, target: Any, episode_seed: int, on_progress: Any = None
    ) -> EpisodeArrays:
        n = int(duration_s * self.rate_hz)
        t = np.arange(n) / self.rate_hz
        q = np.tile(self.robot.home, (n, 1))
        contact = np.full(n, target is not None)
        p = np.full((n, 3), np.nan)
        if target is not None:
            p[:] = self.robot.point_base(target.link, target.p_link, self.robot.home)
        if on_progress is not None:
            on_progress(1.0)
        return EpisodeArrays(t, q, np.zeros_like(q), contact, p, np.full((n, 3), np.nan))


def test_buttons_drive_a_real_collection_session(
    tmp_path: Path, arm: RobotModel, arm_markers: MarkerSet
) -> None:
    markers = MarkerSet(arm_markers.robot, arm_markers.layout, arm_markers.markers[:2])
    with Viewer(arm, markers=markers, mode="collect", port=0, rate_hz=30.0) as v:
        op = ViewerOperator(v, real=True, timeout_s=20.0)
        cfg = CollectionConfig(
            out=tmp_path / "ds", spec=ProtocolSpec("t", 1, 50.0, 0.1), markers=markers
        )
        session = CollectionSession(
            arm, _StillRecorder(arm), cfg, observer=ViewerObserver(v), operator=op
        )
        result: list[Any] = []
        th = threading.Thread(target=lambda: result.append(session.run()))
        th.start()
        # configuration ready, no-contact recording, marker 0, then skip marker 1
        for cmd in ("record", "record", "record", "next"):
            v.press(cmd)
        th.join(timeout=30)
        assert not th.is_alive()
        summary = result[0]
        assert summary.recorded == 2 and summary.skipped == 1 and not summary.quit
        assert v.wait_until_drawn(frames=2)
        cloud, ids = v._marker_clouds[markers.markers[0].link]
        assert (
            tuple(np.asarray(cloud.batched_colors)[ids.index(markers.markers[0].id)]) == C.DONE_RGB
        )
        assert v._target_handles == []  # done: no target left
        # the recorded frames reached the torque traces of the collect view
        assert len(v.torque) > 0


def test_constructor_errors_name_the_valid_values(arm: RobotModel) -> None:
    with pytest.raises(
        ConfigError,
        match=r"view mode 'tour' is not valid; choose one of browse, collect, live, eval",
    ):
        Viewer(arm, mode="tour", port=0)
    with pytest.raises(ConfigError, match=r"rate_hz must be in \(0, 30\] Hz, got 60"):
        Viewer(arm, rate_hz=60, port=0)
    with pytest.raises(ConfigError, match=r"port must be in 0..65535"):
        Viewer(arm, port=70000)
    bad = MarkerSet(
        "arm", "x", (Marker(0, SurfacePoint("hand", np.zeros(3), np.array([0, 0, 1.0]), "h")),)
    )
    with pytest.raises(
        ConfigError, match=r"marker 0 is on link 'hand'.*touchable links: l1, l2, l3"
    ):
        Viewer(arm, markers=bad, port=0)


def test_update_q_checks_the_shape(viewer: Viewer) -> None:
    with pytest.raises(ConfigError, match=r"q has shape \(2,\), expected \(3,\) for robot 'arm'"):
        viewer.update_q([0.0, 1.0])


def test_pixel_of_puts_the_look_at_point_in_the_middle(viewer: Viewer) -> None:
    u, v = viewer.pixel_of(viewer.camera_look_at, width=800, height=600)
    assert (u, v) == pytest.approx((400.0, 300.0))
    up = viewer.pixel_of(viewer.camera_look_at + np.array([0.0, 0.0, 0.1]), width=800, height=600)
    assert up[1] < 300.0  # higher in the world is higher on screen
    with pytest.raises(ConfigError, match="behind the camera"):
        viewer.pixel_of(2 * viewer.camera_position - viewer.camera_look_at, width=800, height=600)


class _ListSource(Source):
    """Frames from a list (a replay of known values)."""

    def __init__(self, frames: list[JointFrame]) -> None:
        self._frames = frames
        self.joint_names = ("a1", "a2", "a3")
        self.rate_hz = 100.0
        self.closed = False

    def frames(self) -> Iterator[JointFrame]:
        yield from self._frames

    def close(self) -> None:
        self.closed = True


def test_viewed_source_hands_frames_over_and_paces_to_their_times(
    viewer: Viewer, arm: RobotModel
) -> None:
    frames = [JointFrame(2.0 + 0.01 * k, arm.home + 0.01 * k, np.zeros(3)) for k in range(50)]
    now = [100.0]
    slept: list[float] = []

    def sleep(dt: float) -> None:
        slept.append(dt)
        now[0] += dt

    src = ViewedSource(
        _ListSource(frames), viewer, realtime=True, clock=lambda: now[0], sleep=sleep
    )
    assert [f.t for f in src.frames()] == [f.t for f in frames]
    # a source that is infinitely fast is slowed to its own clock: 49 periods of 10 ms
    assert sum(slept) == pytest.approx(0.49)
    assert np.allclose(viewer._q.peek(), frames[-1].q)  # the newest frame is what is drawn
    assert len(viewer.torque) == 49  # 100 Hz bins; the newest is still open
    src.close()
    assert src.source.closed  # type: ignore[attr-defined]


def test_live_callbacks_feed_the_viewer_then_the_caller(viewer: Viewer) -> None:
    seen: list[object] = []
    on_estimate, on_event = live_callbacks(viewer, on_estimate=seen.append, on_event=seen.append)
    est = ContactEstimate(0.0, np.zeros(3), 0.9, "l1", "l1")
    on_estimate(est)
    on_event(TouchEvent("start", 0.0, "l1", None))
    assert seen[0] is est and viewer._estimate.peek() is est
    viewer.step()
    assert "start" in viewer._gui["events"].content


def test_quit_button_stops_the_collection(
    tmp_path: Path, arm: RobotModel, arm_markers: MarkerSet
) -> None:
    markers = MarkerSet(arm_markers.robot, arm_markers.layout, arm_markers.markers[:2])
    with Viewer(arm, markers=markers, mode="collect", port=0, start=False) as v:
        op = ViewerOperator(v, real=True, timeout_s=20.0)
        cfg = CollectionConfig(
            out=tmp_path / "ds", spec=ProtocolSpec("t", 1, 50.0, 0.1), markers=markers
        )
        session = CollectionSession(
            arm, _StillRecorder(arm), cfg, observer=ViewerObserver(v), operator=op
        )
        v.press("record")  # configuration ready
        v.press("quit")  # instead of recording the no-contact episode
        summary = session.run()
        assert summary.quit and summary.recorded == 0


def _serving(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=2.0):
            return True
    except OSError:
        return False


def test_close_twice_is_harmless(arm: RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    v = Viewer(arm, port=0)
    port, thread = v.port, v._thread
    assert thread is not None and thread.is_alive() and _serving(port)
    stops: list[int] = []
    real_stop = v.server.stop

    def counted_stop() -> None:
        stops.append(1)
        real_stop()

    monkeypatch.setattr(v.server, "stop", counted_stop)
    v.close()
    # the first close stops the drawing thread and the server: the port no longer answers
    assert not thread.is_alive() and stops == [1] and not _serving(port)
    v.close()  # the second is a no-op: no error, the server is not stopped again
    assert stops == [1] and not thread.is_alive()
