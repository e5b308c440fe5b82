"""The streaming loop: frames from any `Source` through a `TouchSensor`, with an injected clock.

`TouchLoop.feed(frame)` is one step (what tests drive with a fake clock); `TouchLoop.run(source)`
reads the source on a thread into a queue and feeds the main thread's loop, so a source that
stops yielding is noticed: no frame within ``stale_after`` seconds of the clock gives one
``TouchEvent(kind="stale")`` (and ends a touch in progress), once per silence.

The loop measures its rate, the processing time of every frame (latency), and counts an
*overrun* when a frame took longer than the source's period (1 / rate_hz); it logs by name
(``unitac.runtime.loop``) when it runs late, at most once a second.

Clock checks. The sensor accepts a frame only when its time is after the last one, so one bad
stamp would blind it: a single frame at t + 1e6 s, or a clock that steps back 1.45 s (a
Franka reconnect, a Spot time-sync step). The loop therefore watches the source's stamps: a
step back, or a step forward of more than ``clock_jump_periods`` periods that the arrival clock
does not show (frames kept arriving at the usual pace), breaks the timeline. The loop emits one
``TouchEvent(kind="clock")`` (t = stream time of the last good frame), holds that frame, and
looks at the next one:

- it continues the old timeline: the held frame was a glitch, dropped (``clock_dropped``);
- it continues from the held frame: the clock really stepped. The loop re-bases: from now on
  the sensor sees ``stream time = source stamp + clock_offset_s``, continuing from the last good
  frame by the arrival time between them (at least one period); the held frame and this one
  are processed, so no frame is lost.

The frames on both sides of a step are consecutive samples of the same robot (only the stamps
changed), so the filter, the tare and a touch in progress are kept, and the dwell times, the
tare window and everything downstream (debounce, cooldowns) stay in one continuous stream
time. When the stream also went silent (``stale_after``), the stale path has already reset the
filter and the touch (the robot may have moved meanwhile); the tare is kept either way, since
it belongs to the posture (``retare_move`` re-tares a new one). After a clock event, estimate
times are stream times, offset from the source's stamps by `TouchLoop.clock_offset_s`.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np

from ..errors import ConfigError, SourceError
from ..sources.base import Source
from ..types import ContactEstimate, JointFrame, TouchEvent
from .estimator import SensorStats

log = logging.getLogger(__name__)

Clock = Callable[[], float]
_END = object()


class LoopSensor(Protocol):
    """What the loop needs of a touch sensor (`TouchSensor` has it).

    `update` gives the estimate of one frame (None: dropped or used for the tare) and leaves
    that frame's touch event in `event`; `taring`: capturing the tare; `reset`: forget the
    filter and the touch (after a stale stream); `close_touch(t)`: end a touch in progress."""

    @property
    def event(self) -> TouchEvent | None: ...

    @property
    def taring(self) -> bool: ...

    @property
    def stats(self) -> SensorStats: ...

    def update(self, frame: JointFrame) -> ContactEstimate | None: ...

    def reset(self) -> None: ...

    def close_touch(self, t: float) -> TouchEvent | None: ...


class Subscriber(Protocol):
    """A consumer of the loop's stream (dispatch, the scenario runner, a viewer).

    on_frame: each frame the sensor was given, re-stamped onto the stream time, with its
    estimate (None: dropped or taring) and its touch event (or None); on_stream_event: an event
    the loop itself made, not a frame's: ``stale``, the ``end`` of a touch a stale stream cut,
    ``clock``. Each event reaches a subscriber once."""

    def on_frame(
        self, frame: JointFrame, est: ContactEstimate | None, event: TouchEvent | None
    ) -> None: ...

    def on_stream_event(self, event: TouchEvent) -> None: ...


@dataclass(frozen=True)
class LoopStats:
    """What a run did. Times are clock seconds; latencies are per-frame processing times [us]
    (over the latest 1-2 million frames of a long run)."""

    frames: int
    estimates: int
    events: dict[str, int]
    stale: int
    overruns: int
    elapsed_s: float
    rate_hz: float
    latency_p50_us: float
    latency_p99_us: float
    latency_max_us: float
    sensor: SensorStats
    period_s: float | None = None
    backlog_max: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)
    clock_jumps: int = 0
    clock_dropped: int = 0
    clock_offset_s: float = 0.0

    def summary(self) -> str:
        ev = ", ".join(f"{k} {v}" for k, v in sorted(self.events.items())) or "none"
        s = self.sensor
        return (
            f"{self.frames} frames in {self.elapsed_s:.2f} s ({self.rate_hz:,.0f} Hz), "
            f"{self.estimates} estimates, latency p50 {self.latency_p50_us:.1f} us / p99 "
            f"{self.latency_p99_us:.1f} us / max {self.latency_max_us:.1f} us, overruns "
            f"{self.overruns}, stale {self.stale}, clock jumps {self.clock_jumps} (glitch frames "
            f"dropped {self.clock_dropped}), dropped {s.dropped} (nonfinite "
            f"{s.dropped_nonfinite}, shape {s.dropped_shape}, time {s.dropped_time}), posture "
            f"refreshes {s.refreshes}; events: {ev}"
        )


_Sub = TypeVar("_Sub", bound=Subscriber)


class TouchLoop:
    """Drive a `TouchSensor` from frames, with an injected clock (seconds, monotonic): the one
    per-frame loop; whatever needs the stream subscribes to it (`subscribe`).

    clock: default `time.perf_counter`; stale_after: silence [s] that makes the stream stale;
    period_s: expected frame period [s] for overruns and clock checks (default: 1 / the
    source's rate in `run`; else the stamps' own typical step); clock_jump_periods: a stamp step
    forward larger than this many periods (beyond the arrival clock's) is a clock jump (see the
    module docstring); on_estimate / on_event: callbacks (kept off the sensor's hot path; on_event
    gets every event, the frames' and the loop's).
    """

    def __init__(
        self,
        sensor: LoopSensor,
        *,
        clock: Clock = time.perf_counter,
        stale_after: float = 0.25,
        period_s: float | None = None,
        clock_jump_periods: float = 5.0,
        on_estimate: Callable[[ContactEstimate], None] | None = None,
        on_event: Callable[[TouchEvent], None] | None = None,
    ) -> None:
        if not stale_after > 0:
            raise ConfigError(f"stale_after={stale_after} must be > 0 [s]", field="stale_after")
        if period_s is not None and not period_s > 0:
            raise ConfigError(f"period_s={period_s} must be > 0 [s]", field="period_s")
        if not clock_jump_periods > 1:
            raise ConfigError(
                f"clock_jump_periods={clock_jump_periods} must be > 1", field="clock_jump_periods"
            )
        self.sensor = sensor
        self.clock = clock
        self.clock_jump_periods = float(clock_jump_periods)
        self._clock = _ClockCheck()
        self.stale_after = float(stale_after)
        self.period_s = period_s
        self.on_estimate = on_estimate
        self.on_event = on_event
        self._latency = array("d")
        self._events: dict[str, int] = {}
        self._frames = 0
        self._estimates = 0
        self._overruns = 0
        self._stale_count = 0
        self._stale = False
        self._last_arrival: float | None = None
        self._last_t: float | None = None
        self._t0: float | None = None
        self._t_end: float | None = None
        self._last_late_log = -np.inf
        self._backlog_max = 0
        self._subs: list[Subscriber] = []
        self.last_estimate: ContactEstimate | None = None

    def subscribe(self, subscriber: _Sub) -> _Sub:
        """Give `subscriber` every frame and every event from now on (in subscription order);
        returns it."""
        self._subs.append(subscriber)
        return subscriber

    # -- one step ---------------------------------------------------------------------------
    def feed(self, frame: JointFrame | None) -> list[TouchEvent]:
        """Process one frame, or check for a stale stream when `frame` is None (nothing came).

        Returns the events of this step (usually none).
        """
        now = self.clock()
        if self._t0 is None:
            self._t0 = now
        if frame is None:
            return self._check_stale(now)
        events: list[TouchEvent] = []
        if self._stale:
            self._stale = False  # the stream is back; the sensor restarts from a clean filter
            self.sensor.reset()
        self._last_arrival = now
        ck = self._clock
        t_src = frame.t
        if t_src == t_src and abs(t_src) != np.inf and ck.last is not None:  # finite, not first
            dt = t_src - ck.last
            period = ck.dt if ck.dt is not None else self.period_s
            if dt < 0.0 or (
                period is not None and dt > self.clock_jump_periods * period + (now - ck.arrival)
            ):
                return events + self._clock_break(frame, now)
            if ck.held is not None:  # the old timeline goes on: the held frame was a glitch
                ck.held = None
                ck.dropped += 1
        return events + self._process(frame, now)

    def _jump_limit(self) -> float | None:
        period = self._clock.dt if self._clock.dt is not None else self.period_s
        return None if period is None else self.clock_jump_periods * period

    def _clock_break(self, frame: JointFrame, now: float) -> list[TouchEvent]:
        """A frame off the timeline: confirm a clock step with the held frame, or hold it."""
        ck = self._clock
        held = ck.held
        limit = self._jump_limit()
        if held is not None:
            dc = frame.t - held[0].t
            if dc > 0.0 and (limit is None or dc <= limit + (now - held[1])):
                # the clock stepped: continue the stream time from the last good frame
                period = ck.dt if ck.dt is not None else (self.period_s or 0.0)
                step = max(period, held[1] - ck.arrival)
                last = ck.last if ck.last is not None else held[0].t - step
                ck.offset = (last + ck.offset + step) - held[0].t
                ck.last = None  # re-anchored by the held frame
                ck.held = None
                out = self._process(held[0], held[1])
                return out + self._process(frame, now)
            ck.dropped += 1  # the held frame was on neither timeline
        ck.held = (frame, now)
        if held is not None:
            return []
        ck.jumps += 1
        t_stream = (ck.last if ck.last is not None else 0.0) + ck.offset
        ev = TouchEvent("clock", t_stream, None, None)
        log.warning(
            "TouchLoop: source clock jumped from %.6f s to %.6f s; resynchronising",
            ck.last if ck.last is not None else float("nan"),
            frame.t,
        )
        self._emit(ev, stream=True)
        return [ev]

    def _process(self, frame: JointFrame, now: float) -> list[TouchEvent]:
        """Hand one frame (re-stamped onto the stream time) to the sensor; its events."""
        events: list[TouchEvent] = []
        ck = self._clock
        t_src = frame.t
        if ck.offset:
            frame = JointFrame(t_src + ck.offset, frame.q, frame.tau)
        self._frames += 1
        est = self.sensor.update(frame)
        if (est is not None or self.sensor.taring) and (ck.last is None or t_src > ck.last):
            # the sensor took the frame (a dropped one, e.g. NaN torques, moves no clock)
            if ck.last is not None:
                d = t_src - ck.last
                ck.dt = d if ck.dt is None else 0.9 * ck.dt + 0.1 * d
            ck.last = t_src
            ck.arrival = now
        done = self.clock()
        dt = done - now
        lat = self._latency
        lat.append(dt * 1e6)
        if len(lat) > 2_000_000:  # long runs: percentiles over the latest million frames
            del lat[:1_000_000]
        if self.period_s is not None and dt > self.period_s:
            self._overruns += 1
            if done - self._last_late_log > 1.0:
                self._last_late_log = done
                log.warning(
                    "TouchLoop is late: a frame took %.3f ms, the period is %.3f ms (%d overruns)",
                    dt * 1e3,
                    self.period_s * 1e3,
                    self._overruns,
                )
        self._t_end = done
        if est is not None:
            self._estimates += 1
            self._last_t = est.t
            self.last_estimate = est
            if self.on_estimate is not None:
                self.on_estimate(est)
        ev = self.sensor.event
        if ev is not None:
            events.append(ev)
            self._emit(ev)
        for sub in self._subs:
            sub.on_frame(frame, est, ev)
        return events

    def _check_stale(self, now: float) -> list[TouchEvent]:
        self._t_end = now
        since = self._last_arrival if self._last_arrival is not None else self._t0
        if self._stale or since is None or now - since <= self.stale_after:
            return []
        self._stale = True
        self._stale_count += 1
        # stream time of the silence: the last frame's time plus the clock time since it
        t_last = self._last_t if self._last_t is not None else 0.0
        t = t_last + (now - since)
        out: list[TouchEvent] = []
        ended = self.sensor.close_touch(t)
        stale = TouchEvent("stale", t, None, None)
        out.append(stale)
        self._emit(stale, stream=True)
        if ended is not None:
            out.append(ended)
            self._emit(ended, stream=True)
        return out

    def _emit(self, ev: TouchEvent, *, stream: bool = False) -> None:
        """Count and pass on an event; stream: the loop made it (subscribers get the frames'
        events with their frame)."""
        self._events[ev.kind] = self._events.get(ev.kind, 0) + 1
        if self.on_event is not None:
            self.on_event(ev)
        if stream:
            for sub in self._subs:
                sub.on_stream_event(ev)

    # -- a whole stream -----------------------------------------------------------------------
    def run(
        self,
        source: Source,
        *,
        max_frames: int | None = None,
        duration_s: float | None = None,
        threaded: bool = True,
        until: Callable[[JointFrame], bool] | None = None,
    ) -> LoopStats:
        """Feed every frame of `source` until it ends, `max_frames`, `duration_s` (clock) or
        `until(frame)` is true after a frame.

        threaded: read the source on a thread (notices a source that blocks); False iterates
        in this thread (staleness is then noticed when the next frame arrives).
        """
        if self.period_s is None and getattr(source, "rate_hz", 0) > 0:
            self.period_s = 1.0 / float(source.rate_hz)
        start = self.clock()
        if self._t0 is None:
            self._t0 = start

        last: list[JointFrame] = []  # the latest frame fed, for `until`

        def done() -> bool:
            if max_frames is not None and self._frames >= max_frames:
                return True
            if until is not None and last and until(last[0]):
                return True
            return duration_s is not None and self.clock() - start >= duration_s

        def feed(frame: JointFrame) -> None:
            self.feed(frame)
            if until is not None:
                last[:] = [frame]

        if not threaded:
            for frame in source.frames():
                now = self.clock()
                if self._last_arrival is not None and now - self._last_arrival > self.stale_after:
                    self._check_stale(now)
                feed(frame)
                if done():
                    break
            return self.stats()
        self._run_threaded(source, done, feed)
        return self.stats()

    def _run_threaded(
        self, source: Source, done: Callable[[], bool], feed: Callable[[JointFrame], None]
    ) -> None:
        """Read `source` on a thread into a queue; feed its frames here, and None (the stale
        check) whenever nothing came for a poll period, until done() or the source ends."""
        q: queue.Queue[object] = queue.Queue(maxsize=4096)
        stop = threading.Event()
        errors: list[BaseException] = []
        th = threading.Thread(
            target=_read_into, args=(source, q, stop, errors), name="unitac-source", daemon=True
        )
        th.start()
        poll = min(self.stale_after / 4.0, 0.05)
        try:
            while not done():
                try:
                    item = q.get(timeout=poll)
                except queue.Empty:
                    self.feed(None)
                    continue
                if item is _END:
                    break
                self._backlog_max = max(self._backlog_max, q.qsize())
                if not isinstance(item, JointFrame):
                    raise SourceError(f"source yielded {type(item).__name__}, expected JointFrame")
                feed(item)
        finally:
            stop.set()
            th.join(timeout=1.0)
        if errors:
            e = errors[0]
            if isinstance(e, SourceError):
                raise e
            raise SourceError(f"source {type(source).__name__} failed: {e}") from e

    def stats(self) -> LoopStats:
        lat = np.frombuffer(self._latency, dtype=np.float64) if len(self._latency) else np.zeros(1)
        t0 = self._t0 if self._t0 is not None else 0.0
        t1 = self._t_end if self._t_end is not None else t0
        elapsed = max(t1 - t0, 0.0)
        return LoopStats(
            frames=self._frames,
            estimates=self._estimates,
            events=dict(self._events),
            stale=self._stale_count,
            overruns=self._overruns,
            elapsed_s=elapsed,
            rate_hz=self._frames / elapsed if elapsed > 0 else 0.0,
            latency_p50_us=float(np.percentile(lat, 50)),
            latency_p99_us=float(np.percentile(lat, 99)),
            latency_max_us=float(lat.max()),
            sensor=self.sensor.stats,
            period_s=self.period_s,
            backlog_max=self._backlog_max,
            clock_jumps=self._clock.jumps,
            clock_dropped=self._clock.dropped,
            clock_offset_s=self._clock.offset,
        )

    @property
    def clock_offset_s(self) -> float:
        """Stream time minus the source's stamp [s] (0 until a clock step)."""
        return self._clock.offset


def _read_into(
    source: Source, q: queue.Queue[object], stop: threading.Event, errors: list[BaseException]
) -> None:
    """The reader thread: the source's frames into `q`, then `_END`; an exception into
    `errors` (reported in the main thread); returns once `stop` is set."""
    try:
        for frame in source.frames():
            while not stop.is_set():
                try:
                    q.put(frame, timeout=0.05)
                    break
                except queue.Full:
                    continue
            if stop.is_set():
                return
    except BaseException as e:  # reported in the main thread
        errors.append(e)
    finally:
        # wake the main thread; drop the marker when nobody is listening any more
        while not stop.is_set():
            try:
                q.put(_END, timeout=0.05)
                break
            except queue.Full:
                continue


@dataclass
class _ClockCheck:
    """The loop's view of the source's stamps: last [s] and arrival (clock) of the last frame
    passed on, typical step dt [s], offset [s] of stream time over source time, a held frame
    (frame, arrival) off the timeline, and counters."""

    last: float | None = None
    arrival: float = 0.0
    dt: float | None = None
    offset: float = 0.0
    held: tuple[JointFrame, float] | None = None
    jumps: int = 0
    dropped: int = 0
