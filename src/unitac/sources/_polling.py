"""Clocks and a rate limiter for sources that poll a robot (Spot, Franka) or replay data.

Loops take an injected `Clock`, so tests run on a `FakeClock` without sleeping.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Iterator
from typing import Protocol

from ..errors import ConfigError
from ..types import JointFrame
from .base import Source


class Clock(Protocol):
    """Monotonic time source [s]."""

    def now(self) -> float: ...

    def sleep(self, dt: float) -> None: ...


class SystemClock:
    """`time.monotonic` and `time.sleep`."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


class FakeClock:
    """A clock that only moves when slept on, advanced, or (with `step`) read: for tests.

    It serves both clock shapes of the tree: a `Clock` (``now()``/``sleep()``, the polling
    sources) and a plain ``() -> float`` callable (the runtime's `TouchLoop`). t: the time [s];
    slept: the total slept [s]; step: how far each call ``clock()`` moves it afterwards [s]
    (so that every frame of a loop "takes" that long).
    """

    def __init__(self, start: float = 0.0, *, step: float = 0.0) -> None:
        self.t = float(start)
        self.step = float(step)
        self.slept = 0.0

    def now(self) -> float:
        return self.t

    def __call__(self) -> float:
        now = self.t
        self.t += self.step
        return now

    def sleep(self, dt: float) -> None:
        if dt > 0:
            self.t += dt
            self.slept += dt

    def advance(self, dt: float) -> None:
        self.t += dt


class RateLimiter:
    """Paces a loop at `rate_hz`: `wait()` sleeps until the next tick.

    period: 1 / rate [s]; overruns: ticks that came late by more than one period (the schedule
    then restarts from now instead of bursting to catch up); late_s: how late the last tick was.
    """

    def __init__(self, rate_hz: float, *, clock: Clock | None = None, name: str = "loop") -> None:
        if not rate_hz > 0:
            raise ConfigError(f"{name}: rate must be > 0 Hz, got {rate_hz}", field="rate_hz")
        self.name = name
        self.period = 1.0 / float(rate_hz)
        self.clock: Clock = clock or SystemClock()
        self.overruns = 0
        self.late_s = 0.0
        self._next: float | None = None

    def reset(self) -> None:
        self._next = None

    def wait(self) -> float:
        """Sleep until the next tick; returns the clock time of the tick [s]."""
        now = self.clock.now()
        if self._next is None:
            self._next = now + self.period
            return now
        dt = self._next - now
        if dt > 0:
            self.clock.sleep(dt)
            self.late_s = 0.0
            tick = self._next
            self._next += self.period
            return tick
        self.late_s = -dt
        if self.late_s > self.period:
            self.overruns += 1
            self._next = now + self.period
        else:
            self._next += self.period
        return now


class PolledSource(Source):
    """A source that polls a robot's state at `rate_hz` (Spot, Franka).

    Subclasses set ``self.limiter`` (a `RateLimiter`) and implement `read()`; `frames()` polls
    until `close()`.
    """

    limiter: RateLimiter
    _closed: bool = False

    @abc.abstractmethod
    def read(self) -> JointFrame:
        """One poll of the robot state."""

    def frames(self) -> Iterator[JointFrame]:
        self.limiter.reset()
        while not self._closed:
            self.limiter.wait()
            yield self.read()

    def close(self) -> None:
        self._closed = True
