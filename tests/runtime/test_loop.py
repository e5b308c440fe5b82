"""The streaming loop: rate and overruns from an injected clock, the stale-stream event, bad
frames never stopping it, and a failing source reported as a SourceError."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.errors import ConfigError, SourceError
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.events import EventConfig
from unitac.runtime.filters import NoFilter
from unitac.runtime.loop import TouchLoop
from unitac.sources._polling import FakeClock
from unitac.sources.base import Source
from unitac.types import JointFrame, TouchEvent

NAMES = ["a", "b", "c", "d"]


def _sensor(**kw: object) -> TouchSensor:
    return TouchSensor(
        make_spec(4, seed=0, hidden=(16,)), joint_names=NAMES, filter=NoFilter(), **kw
    )  # type: ignore[arg-type]


def _frame(i: int, rate: float = 100.0) -> JointFrame:
    rng = np.random.default_rng(i)
    return JointFrame(i / rate, rng.normal(size=4), rng.normal(size=4))


class ListSource(Source):
    """Yields frames; before frame `gap_at` it waits until `release` is set (a stalled robot)."""

    joint_names = tuple(NAMES)
    rate_hz = 100.0

    def __init__(
        self, frames: list[object], *, gap_at: int | None = None, fail_at: int | None = None
    ) -> None:
        self._frames = frames
        self.gap_at = gap_at
        self.fail_at = fail_at
        self.release = threading.Event()

    def frames(self) -> Iterator[JointFrame]:
        for i, f in enumerate(self._frames):
            if i == self.gap_at and not self.release.wait(timeout=10.0):
                return
            if i == self.fail_at:
                raise RuntimeError("link lost")
            yield f  # type: ignore[misc]


def test_stale_stream_gives_one_event_per_silence(fake_clock: FakeClock) -> None:
    loop = TouchLoop(_sensor(), clock=fake_clock, stale_after=0.2)
    for i in range(5):
        assert loop.feed(_frame(i)) == []
        fake_clock.advance(0.01)
    assert loop.feed(None) == []  # 10 ms of silence: fine
    fake_clock.advance(0.3)
    evs = loop.feed(None)
    assert [e.kind for e in evs] == ["stale"]
    assert evs[0].t == pytest.approx(0.04 + 0.3 + 0.01)
    fake_clock.advance(0.3)
    assert loop.feed(None) == []  # still the same silence
    loop.feed(_frame(5))  # the stream is back
    fake_clock.advance(0.5)
    assert [e.kind for e in loop.feed(None)] == ["stale"]
    assert loop.stats().stale == 2


def test_stale_stream_ends_a_touch_in_progress(fake_clock: FakeClock) -> None:
    s = _sensor(events=EventConfig(on=0.01, off=0.005, dwell_on=0.0))
    got: list[TouchEvent] = []
    loop = TouchLoop(s, clock=fake_clock, stale_after=0.1, on_event=got.append)
    loop.feed(_frame(0))
    loop.feed(_frame(1))
    assert s.touching  # this random net's contact probability is above 0.01
    fake_clock.advance(1.0)
    loop.feed(None)
    assert [e.kind for e in got] == ["start", "stale", "end"]
    assert not s.touching


def test_rate_latency_and_overruns_come_from_the_clock() -> None:
    clock = FakeClock(step=0.002)  # every clock read moves 2 ms: each frame "takes" 2 ms
    loop = TouchLoop(_sensor(), clock=clock, period_s=0.001)
    for i in range(50):
        loop.feed(_frame(i, rate=1000.0))  # stamps 1 ms apart, as period_s says
    st = loop.stats()
    assert st.frames == 50 and st.estimates == 50
    assert st.overruns == 50
    assert st.latency_p50_us == pytest.approx(2000.0)
    assert st.rate_hz == pytest.approx(50 / (99 * 0.002), rel=1e-9)
    clock2 = FakeClock(step=0.0005)
    loop2 = TouchLoop(_sensor(), clock=clock2, period_s=0.001)
    for i in range(50):
        loop2.feed(_frame(i, rate=1000.0))
    assert loop2.stats().overruns == 0


def test_run_notices_a_source_that_stops_yielding() -> None:
    """Real threads and clock, but no timing assertion: the source blocks until the loop has
    reported it stale, then resumes; the run must see exactly one stale event."""
    frames: list[object] = [_frame(i) for i in range(20)]
    src = ListSource(frames, gap_at=10)
    got: list[str] = []

    def on_event(ev: TouchEvent) -> None:
        got.append(ev.kind)
        if ev.kind == "stale":
            src.release.set()

    loop = TouchLoop(_sensor(), stale_after=0.05, on_event=on_event)
    st = loop.run(src)
    assert got.count("stale") == 1
    assert st.frames == 20 and st.estimates == 20
    assert st.period_s == pytest.approx(0.01)


def test_bad_frames_do_not_stop_the_loop() -> None:
    bad_q = np.full(4, np.nan)
    frames: list[object] = [
        _frame(0),
        JointFrame(0.015, bad_q, bad_q),
        _frame(1),
        JointFrame(0.015, np.zeros(3), np.zeros(4)),
        _frame(2),
    ]
    loop = TouchLoop(_sensor(), stale_after=5.0)
    st = loop.run(ListSource(frames), threaded=False)
    assert st.frames == 5 and st.estimates == 3
    assert st.sensor.dropped_nonfinite == 1 and st.sensor.dropped_shape == 1
    assert "dropped 2" in st.summary()


def test_a_failing_source_is_a_source_error() -> None:
    loop = TouchLoop(_sensor(), stale_after=5.0)
    with pytest.raises(SourceError, match="source ListSource failed: link lost"):
        loop.run(ListSource([_frame(i) for i in range(5)], fail_at=3))
    with pytest.raises(SourceError, match="source yielded str, expected JointFrame"):
        TouchLoop(_sensor(), stale_after=5.0).run(ListSource(["not a frame"]))


def test_loop_option_errors_name_the_problem() -> None:
    with pytest.raises(ConfigError, match=r"stale_after=0 must be > 0 \[s\]"):
        TouchLoop(_sensor(), stale_after=0)
    with pytest.raises(ConfigError, match=r"period_s=-1 must be > 0 \[s\]"):
        TouchLoop(_sensor(), period_s=-1)
