"""Dispatcher rules with synthetic touch events (times come from the events: no wall clock)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import DispatchSettings, parse_region_map
from unitac.errors import ConfigError
from unitac.robots.model import RobotModel
from unitac.types import TouchEvent

MAP = """
robot: two_link
dispatch: {debounce_s: 0.3, cooldown_s: 1.0, settle_s: 0.5}
regions:
  - name: near
    link: l1
    box: {min: [0.0, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: wave
  - name: far
    link: l1
    box: {min: [0.25, -0.1, -0.1], max: [0.6, 0.1, 0.1]}
    action: {name: beep, volume: 2}
"""

NEAR = np.array([0.1, 0.0, 0.14])
FAR = np.array([0.4, 0.0, 0.14])
NOWHERE = np.array([-1.0, 0.0, 0.14])
Q = np.array([0.0])


class FixedDurationExecutor:
    """Runs every action for `duration` seconds and remembers what it ran."""

    def __init__(self, duration: float) -> None:
        self.duration = duration
        self.started: list[tuple[float, ActionSpec]] = []

    def start(self, action: ActionSpec, t: float) -> float:
        self.started.append((t, action))
        return self.duration

    def busy(self, t: float) -> bool:
        return any(t0 <= t < t0 + self.duration for t0, _ in self.started)


def _dispatcher(
    two_link: RobotModel, duration: float = 2.0
) -> tuple[Dispatcher, FixedDurationExecutor]:
    ex = FixedDurationExecutor(duration)
    return Dispatcher(parse_region_map(MAP).bind(two_link), ex), ex


def _touch(d: Dispatcher, t0: float, t1: float, point: np.ndarray, *, moves: int = 5) -> None:
    d.handle(TouchEvent("start", t0, "l1", point), Q)
    for k in range(moves):
        t = t0 + (t1 - t0) * (k + 1) / (moves + 1)
        d.handle(TouchEvent("move", t, "l1", point + 0.005 * k), Q)
    d.handle(TouchEvent("end", t1, "l1", point), Q)


def test_one_pat_fires_once(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link)
    _touch(d, 0.0, 0.6, NEAR, moves=20)
    assert [a.name for _, a in ex.started] == ["wave"]
    assert len(d.dispatched) == 1
    assert d.dispatched[0].region == "near"
    assert d.dispatched[0].duration_s == 2.0


def test_flicker_within_debounce_is_the_same_touch(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link, duration=0.0)
    _touch(d, 0.0, 0.3, NEAR)
    _touch(d, 0.5, 0.8, NEAR)  # 0.2 s gap < debounce 0.3 s
    assert len(ex.started) == 1
    assert [x.reason for x in d.decisions if x.kind == "ignored"] == ["bounce"]


def test_cooldown_then_a_new_touch_fires(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link, duration=0.0)  # no gating: only the cooldown acts
    _touch(d, 0.0, 0.1, NEAR)
    _touch(d, 0.5, 0.6, FAR)  # 0.4 s after the end: not a bounce, but within the 1 s cooldown
    _touch(d, 1.5, 1.6, FAR)
    assert [(t, a.name) for t, a in ex.started] == [(0.0, "wave"), (1.5, "beep")]
    cool = [x for x in d.decisions if x.reason == "cooldown"]
    assert len(cool) == 1 and cool[0].region == "far"
    assert dict(ex.started[1][1].params) == {"volume": 2.0}


def test_self_motion_during_an_action_fires_nothing(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link, duration=2.0)
    _touch(d, 0.0, 0.2, NEAR)
    assert len(ex.started) == 1
    assert d.gated(1.0) and d.gated(2.4)  # running, then settling (settle_s = 0.5)
    assert not d.gated(2.6)
    # the robot's own motion makes the sensor report touches everywhere while it moves
    _touch(d, 0.7, 1.0, FAR)
    _touch(d, 1.5, 1.9, NEAR)
    _touch(d, 2.3, 3.5, FAR)  # starts while settling and lasts beyond: ignored as a whole
    assert len(ex.started) == 1
    assert [x.reason for x in d.decisions if x.kind == "ignored"] == ["busy", "busy", "busy"]
    _touch(d, 4.0, 4.2, FAR)  # a real touch once the robot is still again
    assert [a.name for _, a in ex.started] == ["wave", "beep"]


def test_unmapped_is_ignored_and_logged_and_a_move_into_a_region_fires(
    two_link: RobotModel, caplog: pytest.LogCaptureFixture
) -> None:
    d, ex = _dispatcher(two_link)
    with caplog.at_level(logging.INFO, logger="unitac.behaviors"):
        d.handle(TouchEvent("start", 0.0, "base", NOWHERE), Q)
    assert not ex.started
    assert d.decisions[-1].reason == "unmapped" and d.decisions[-1].region is None
    assert "unmapped region (label base)" in caplog.text
    # the same touch slides onto a mapped region: it fires there, once
    d.handle(TouchEvent("move", 0.2, "l1", FAR), Q)
    d.handle(TouchEvent("move", 0.3, "l1", NEAR), Q)
    d.handle(TouchEvent("end", 0.4, "l1", NEAR), Q)
    assert [a.name for _, a in ex.started] == ["beep"]
    # a touch with no point is unmapped too
    d2, ex2 = _dispatcher(two_link)
    d2.handle(TouchEvent("start", 0.0, "l1", None), Q)
    assert not ex2.started and d2.decisions[-1].reason == "unmapped"


def test_stale_stream_ends_the_touch(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link, duration=0.0)
    d.handle(TouchEvent("start", 0.0, "l1", NEAR), Q)
    d.handle(TouchEvent("stale", 0.1), Q)
    # moves after the stream went stale belong to no touch
    assert d.handle(TouchEvent("move", 0.2, "l1", FAR), Q) is None
    d.handle(TouchEvent("start", 1.2, "l1", FAR), Q)  # after the cooldown: a new touch
    assert [a.name for _, a in ex.started] == ["wave", "beep"]


def test_decision_text(two_link: RobotModel) -> None:
    d, _ = _dispatcher(two_link)
    _touch(d, 0.0, 0.2, NEAR)
    d.handle(TouchEvent("start", 5.0, "base", NOWHERE), Q)
    assert str(d.decisions[0]) == "t=  0.000 s  near                 -> wave (p 1.00)"
    assert str(d.decisions[-1]).endswith("unmapped (base)      -- ignored: unmapped (p 1.00)")


def test_bad_settings_are_refused(two_link: RobotModel) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    with pytest.raises(
        ConfigError, match=r"dispatch.cooldown_s: must be a finite number >= 0, got nan"
    ):
        Dispatcher(
            cls, FixedDurationExecutor(1.0), settings=DispatchSettings(cooldown_s=float("nan"))
        )


def test_confirm_decides_once_on_the_settled_estimate(two_link: RobotModel) -> None:
    ex = FixedDurationExecutor(0.0)
    cls = parse_region_map(MAP).bind(two_link)
    d = Dispatcher(
        cls,
        ex,
        settings=DispatchSettings(debounce_s=0.3, cooldown_s=0.0, settle_s=0.0, confirm_s=0.25),
    )
    # the first frame of a touch is estimated badly (ramp-in); later frames land on "far"
    assert d.handle(TouchEvent("start", 0.0, "l1", NOWHERE), Q) is None  # pending
    assert d.observe(0.1, FAR, "l1", Q) is None  # not yet confirmed
    fired = d.observe(0.3, FAR, "l1", Q)
    assert fired is not None and fired.kind == "dispatched" and fired.region == "far"
    assert d.observe(0.4, NEAR, "l1", Q) is None  # decided: later estimates change nothing
    d.handle(TouchEvent("end", 0.6, "l1", NEAR), Q)
    # an unmapped touch is decided when it ends (it could still become sure of a region); one
    # frame drifting into a region on release is not sure of it: the touch stays unmapped
    d.handle(TouchEvent("start", 2.0, "base", NOWHERE), Q)
    assert d.observe(2.3, NOWHERE, "base", Q) is None
    assert d.handle(TouchEvent("move", 2.5, "l1", NEAR), Q) is None
    end = d.handle(TouchEvent("end", 2.7, "l1", NEAR), Q)
    assert end is not None and end.reason == "unmapped"
    # a pat shorter than confirm_s is decided at its end, on its estimates so far
    d.handle(TouchEvent("start", 4.0, "l1", NEAR), Q)
    d.observe(4.1, NEAR, "l1", Q)
    last = d.handle(TouchEvent("end", 4.15, "l1", NOWHERE), Q)
    assert last is not None and last.region == "near"
    assert [a.name for _, a in ex.started] == ["beep", "wave"]


def test_retare_once_the_robot_is_still_after_an_action(two_link: RobotModel) -> None:
    from unitac.behaviors.scenario import Retare

    class TaringSensor:
        """Counts re-tares (the real `TouchSensor.retare` captures new rest torques)."""

        event = None

        def __init__(self) -> None:
            self.retares: list[float] = []
            self.now = 0.0

        def update(self, frame: object) -> None:
            return None

        def retare(self) -> None:
            self.retares.append(self.now)

    ex = FixedDurationExecutor(2.0)
    d = Dispatcher(parse_region_map(MAP).bind(two_link), ex)
    sensor = TaringSensor()
    rt = Retare(sensor, d, delay_s=0.3)  # type: ignore[arg-type]
    d.handle(TouchEvent("start", 1.0, "l1", NEAR), Q)  # action from 1.0 s to 3.0 s
    for k in range(300):
        sensor.now = k * 0.02
        rt.tick(sensor.now, Q)
    assert sensor.retares == [pytest.approx(3.3)]  # 0.3 s after the action ended, once
    assert rt.count == 1


def test_a_second_start_inside_a_touch_is_part_of_it(two_link: RobotModel) -> None:
    ex = FixedDurationExecutor(1.0)
    cls = parse_region_map(MAP).bind(two_link)
    d = Dispatcher(cls, ex, settings=DispatchSettings(confirm_s=0.25, cooldown_s=0.0, settle_s=0.0))
    d.handle(TouchEvent("start", 0.0, "l1", NOWHERE), Q)
    assert d.handle(TouchEvent("start", 0.1, "l1", NEAR), Q) is None  # no early decision
    assert not ex.started
    assert d.handle(TouchEvent("start", 0.3, "l1", NEAR), Q).region == "near"  # type: ignore[union-attr]
    # while the robot moves, a touch and a missed-end restart of it stay ignored
    d.handle(TouchEvent("end", 0.5, "l1", NEAR), Q)
    d.handle(TouchEvent("start", 0.9, "l1", FAR), Q)
    assert d.handle(TouchEvent("start", 1.0, "l1", FAR), Q) is None
    assert [a.name for _, a in ex.started] == ["wave"]
