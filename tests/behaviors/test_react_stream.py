"""`unitac react` on a robot runs the one per-frame loop (`TouchLoop`), like `unitac live`: a
stream that stalls gives ``stale`` (and ends the touch in progress), a source clock that steps
gives ``clock``, and the dispatcher sees the same events that `live` prints."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import parse_region_map
from unitac.behaviors.scenario import live_loop
from unitac.robots.model import RobotModel
from unitac.runtime.estimator import SensorStats
from unitac.runtime.events import TouchEventDetector
from unitac.runtime.loop import TouchLoop
from unitac.sources._polling import FakeClock
from unitac.sources.base import Source
from unitac.types import ContactEstimate, FloatArray, JointFrame, TouchEvent

MAP = """
robot: two_link
dispatch: {debounce_s: 0.1, cooldown_s: 0.2, settle_s: 0.1}
regions:
  - name: near
    link: l1
    box: {min: [0.0, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: wave
"""
NEAR = np.array([0.1, 0.0, 0.14])
RATE = 100.0
STALL_AT, JUMP_AT, N = 80, 120, 200


class PressSensor:
    """In contact (at NEAR, label l1) while the first torque is above 0.5 Nm: the loop's
    wiring under test, not the sensing."""

    def __init__(self) -> None:
        self._det = TouchEventDetector()
        self.event: TouchEvent | None = None
        self.taring = False
        self.resets = 0
        self._frames = 0

    @property
    def stats(self) -> SensorStats:
        return SensorStats(self._frames, self._frames, 0, 0, 0, 0, 0)

    def update(self, frame: JointFrame) -> ContactEstimate | None:
        self._frames += 1
        prob = 1.0 if frame.tau[0] > 0.5 else 0.0
        self.event = self._det.update(frame.t, prob, "l1" if prob else None, NEAR)
        return ContactEstimate(frame.t, NEAR.copy(), prob, "l1", "l1" if prob else None)

    def reset(self) -> None:
        self.resets += 1
        self._det.reset()

    def close_touch(self, t: float) -> TouchEvent | None:
        return self._det.close(t, NEAR)


class StallingSource(Source):
    """100 Hz frames on a fake clock; touched from frame 50 to 150; before frame STALL_AT the
    stream is silent for 1 s; from frame JUMP_AT on the stamps are 100 s ahead (a clock step)."""

    joint_names = ("j1",)
    rate_hz = RATE

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock

    def frames(self) -> Iterator[JointFrame]:
        for i in range(N):
            if i == STALL_AT:
                self.clock.advance(1.0)
            t = i / RATE + (100.0 if i >= JUMP_AT else 0.0)
            tau = np.array([1.0 if 50 <= i < 150 else 0.0])
            yield JointFrame(t, np.zeros(1), tau)
            self.clock.advance(1.0 / RATE)


class Executor:
    def __init__(self) -> None:
        self.started: list[float] = []

    def start(self, action: object, t: float) -> float:
        self.started.append(t)
        return 0.1

    def busy(self, t: float) -> bool:
        return any(t0 <= t < t0 + 0.1 for t0 in self.started)


class RecordingDispatcher(Dispatcher):
    """Remembers every event it is handed."""

    def handle(self, event: TouchEvent, q: FloatArray) -> object:  # type: ignore[override]
        self.seen.append(event)
        return super().handle(event, q)


def _key(evs: list[TouchEvent]) -> list[tuple[str, float, str | None]]:
    return [(e.kind, round(e.t, 9), e.region) for e in evs]


def test_a_stalled_and_jumping_stream_gives_react_the_events_of_live(two_link: RobotModel) -> None:
    live_clock, react_clock = FakeClock(), FakeClock()
    got: list[TouchEvent] = []
    live_sensor = PressSensor()
    TouchLoop(live_sensor, clock=live_clock, stale_after=0.5, on_event=got.append).run(
        StallingSource(live_clock), threaded=False
    )

    ex = Executor()
    disp = RecordingDispatcher(parse_region_map(MAP).bind(two_link), ex)
    disp.seen = []  # type: ignore[attr-defined]
    react_sensor = PressSensor()
    decisions = live_loop(
        StallingSource(react_clock),
        react_sensor,
        disp,
        clock=react_clock,
        stale_after=0.5,
        threaded=False,
    )
    seen: list[TouchEvent] = disp.seen  # type: ignore[attr-defined]
    assert _key(seen) == _key(got)
    kinds = [e.kind for e in got]
    # touch, the stall ends it (stale + end), the touch goes on after it (start), the clock
    # step, the release
    assert kinds == ["start", "stale", "end", "start", "clock", "end"]
    assert react_sensor.resets == live_sensor.resets == 1
    # the stream time goes on across the clock step: the release 0.3 s after the step
    t_clock, t_end = got[4].t, got[5].t
    assert 0.29 < t_end - t_clock < 0.4
    assert [d.kind for d in decisions][:1] == ["dispatched"] and len(ex.started) == 2
