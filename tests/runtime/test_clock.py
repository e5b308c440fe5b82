"""Clock jumps on the live path (issue 13, item 4): a single frame stamped t + 1e6 s, and a
clock that steps back 1.45 s (a Franka reconnect, a Spot time-sync step), at Franka-like
(1 kHz, steady) and Spot-like (60 Hz, jittery polling) rates. The loop emits one ``clock``
event, keeps the filter, tare and touch, and goes on estimating from the frames after it."""

from __future__ import annotations

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.runtime.estimator import TouchSensor
from unitac.runtime.events import EventConfig
from unitac.runtime.filters import NoFilter
from unitac.runtime.loop import TouchLoop
from unitac.sources._polling import FakeClock
from unitac.types import JointFrame, TouchEvent

NAMES = ["a", "b", "c", "d"]
#: (name, rate [Hz], stamp jitter as a fraction of the period)
CLOCKS = [("franka", 1000.0, 0.0), ("spot", 60.0, 0.2)]


def _sensor(**kw: object) -> TouchSensor:
    return TouchSensor(
        make_spec(4, seed=0, hidden=(16,)), joint_names=NAMES, filter=NoFilter(), **kw
    )  # type: ignore[arg-type]


def _stamps(rate: float, jitter: float, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (np.arange(n) + rng.uniform(-jitter, jitter, size=n)) / rate + 100.0


def _feed(
    loop: TouchLoop, clock: FakeClock, stamps: np.ndarray, rate: float
) -> tuple[list[TouchEvent], list[float]]:
    """Feed frames with these stamps, the clock advancing one period per frame; returns the
    events and the time of every estimate."""
    rng = np.random.default_rng(1)
    events: list[TouchEvent] = []
    times: list[float] = []
    loop.on_estimate = lambda est: times.append(est.t)
    for t in stamps:
        q, tau = rng.normal(size=4) * 0.01, rng.normal(size=4) * 0.01
        events += loop.feed(JointFrame(float(t), q, tau))
        clock.advance(1.0 / rate)
    return events, times


@pytest.mark.parametrize(("name", "rate", "jitter"), CLOCKS)
def test_one_frame_stamped_a_million_seconds_ahead(name: str, rate: float, jitter: float) -> None:
    clock = FakeClock()
    loop = TouchLoop(_sensor(), clock=clock, period_s=1.0 / rate, stale_after=1.0)
    stamps = _stamps(rate, jitter, 300)
    stamps[100] += 1e6
    events, times = _feed(loop, clock, stamps, rate)
    st = loop.stats()
    assert [e.kind for e in events] == ["clock"], name
    assert events[0].t == pytest.approx(stamps[99])
    # every good frame after the glitch is estimated; only the glitch itself is dropped
    assert st.estimates == 299 and st.sensor.dropped_time == 0
    assert st.clock_jumps == 1 and st.clock_dropped == 1 and st.clock_offset_s == 0.0
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(stamps[-1])


@pytest.mark.parametrize(("name", "rate", "jitter"), CLOCKS)
def test_clock_steps_back(name: str, rate: float, jitter: float) -> None:
    clock = FakeClock()
    loop = TouchLoop(_sensor(), clock=clock, period_s=1.0 / rate, stale_after=1.0)
    stamps = _stamps(rate, jitter, 300)
    stamps[100:] -= 1.45
    events, times = _feed(loop, clock, stamps, rate)
    st = loop.stats()
    assert [e.kind for e in events] == ["clock"], name
    # no frame lost (was: 290 of the next 300 dropped at 200 Hz)
    assert st.estimates == 300 and st.sensor.dropped == 0 and st.clock_dropped == 0
    # one continuous stream time: the step is bridged by one frame's worth of clock time
    assert np.all(np.diff(times) > 0)
    # (one typical stamp step: the period, within the jitter)
    assert times[100] - times[99] == pytest.approx(1.0 / rate, rel=jitter + 1e-9)
    assert loop.clock_offset_s == pytest.approx(times[100] - stamps[100])
    np.testing.assert_allclose(np.diff(times[100:]), np.diff(stamps[100:]))


@pytest.mark.parametrize(("name", "rate", "jitter"), CLOCKS)
def test_clock_steps_forward(name: str, rate: float, jitter: float) -> None:
    clock = FakeClock()
    loop = TouchLoop(_sensor(), clock=clock, period_s=1.0 / rate, stale_after=1.0)
    stamps = _stamps(rate, jitter, 200)
    stamps[50:] += 37.0  # frames kept arriving at the usual pace: the stamps stepped
    events, times = _feed(loop, clock, stamps, rate)
    assert [e.kind for e in events] == ["clock"], name
    assert loop.stats().estimates == 200
    assert times[50] - times[49] == pytest.approx(1.0 / rate, rel=jitter + 1e-9)


def test_a_real_gap_and_duplicates_are_not_clock_jumps() -> None:
    rate = 1000.0
    clock = FakeClock()
    loop = TouchLoop(_sensor(), clock=clock, period_s=1.0 / rate, stale_after=1.0)
    stamps = list(_stamps(rate, 0.0, 50))
    _feed(loop, clock, np.array(stamps), rate)
    clock.advance(0.08)  # 80 ms without frames (lost packets): the stamps show the same gap
    events, _ = _feed(loop, clock, np.array([stamps[-1] + 0.081, stamps[-1] + 0.081]), rate)
    assert events == [] and loop.stats().clock_jumps == 0
    assert loop.stats().sensor.dropped_time == 1  # the duplicate stamp, as before


def test_a_touch_in_progress_survives_a_step_and_ends_normally() -> None:
    rate = 1000.0
    s = _sensor(events=EventConfig(on=0.01, off=0.005, dwell_on=0.0, dwell_off=0.002))
    clock = FakeClock()
    got: list[TouchEvent] = []
    loop = TouchLoop(s, clock=clock, period_s=1.0 / rate, stale_after=1.0, on_event=got.append)
    stamps = _stamps(rate, 0.0, 100)
    stamps[40:] -= 1.45
    _feed(loop, clock, stamps, rate)
    assert s.touching  # this random net's contact probability is above 0.01
    assert [e.kind for e in got] == ["start", "clock"]  # the step ended nothing
    assert got[1].t == pytest.approx(stamps[39])


def test_tare_is_kept_across_a_step_and_a_window_in_progress_completes() -> None:
    rate = 1000.0
    spec = make_spec(4, seed=0, hidden=(16,), features=("tau_minus_tare", "q"))
    s = TouchSensor(spec, joint_names=NAMES, filter=NoFilter(), tare_s=0.05, tare_steady=None)
    clock = FakeClock()
    loop = TouchLoop(s, clock=clock, period_s=1.0 / rate, stale_after=1.0)
    stamps = _stamps(rate, 0.0, 200)
    stamps[30:] -= 1.45  # inside the 50 ms tare window
    stamps[120:] += 5.0  # and a forward step once tared
    _feed(loop, clock, stamps, rate)
    st = loop.stats()
    assert st.clock_jumps == 2
    # the tare took its 50 ms of stream time across the step (51 frames, 52 where rounding of
    # the re-based stamps puts frame 50 a hair short), then every frame was estimated
    assert st.sensor.taring in (51, 52) and st.estimates == 200 - st.sensor.taring
    tare = s.tare
    assert tare is not None
    _feed(loop, clock, _stamps(rate, 0.0, 10) + 3.0, rate)  # back again: one more step
    np.testing.assert_array_equal(s.tare, tare)


def test_clock_jump_periods_is_checked() -> None:
    from unitac.errors import ConfigError

    with pytest.raises(ConfigError, match="clock_jump_periods"):
        TouchLoop(_sensor(), clock_jump_periods=1.0)
