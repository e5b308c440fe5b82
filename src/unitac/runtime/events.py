"""Touch events from per-frame estimates: ``start``, ``move``, ``end``.

Hysteresis on the (filtered) contact probability and minimum dwell times, both in stream time:

- a touch *starts* when the probability has stayed above ``off`` since it first reached ``on``,
  for at least ``dwell_on`` seconds;
- it *ends* when the probability has stayed below ``on`` since it first fell under ``off``, for
  at least ``dwell_off`` seconds;
- while touching, a new region that persists for ``move_dwell`` seconds with the probability
  above ``on`` gives ``move`` (not while a touch ramps out, when the point drifts).

So noise around one threshold, or a dip shorter than ``dwell_off``, cannot split one pat into
two touches. Events carry the region and a copy of the point at the frame that confirmed them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..types import FloatArray, TouchEvent


@dataclass(frozen=True)
class EventConfig:
    """on/off: probability thresholds (0 <= off < on <= 1); dwell_on, dwell_off, move_dwell [s]."""

    on: float = 0.6
    off: float = 0.4
    dwell_on: float = 0.03
    dwell_off: float = 0.06
    move_dwell: float = 0.08

    def __post_init__(self) -> None:
        if not 0.0 <= self.off < self.on <= 1.0:
            raise ConfigError(
                f"need 0 <= off < on <= 1, got off={self.off}, on={self.on}", field="events"
            )
        for name in ("dwell_on", "dwell_off", "move_dwell"):
            v = getattr(self, name)
            if not v >= 0.0:
                raise ConfigError(f"{name}={v} must be >= 0 [s]", field="events")


class TouchEventDetector:
    """Turns (t, probability, region, point) per frame into at most one `TouchEvent`."""

    def __init__(self, config: EventConfig | None = None) -> None:
        self.config = config or EventConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the current touch (no event)."""
        self.touching = False
        self.region: str | None = None
        self._pending: float | None = None  # start (not touching) or end (touching) pending since
        self._cand: str | None = None
        self._cand_since = 0.0
        self._set_idle()

    def would_change(self, prob: float, region: str | None) -> bool:
        """Whether a frame with contact probability `prob` and region `region` could change the
        state or give an event; False means `update` with them would do nothing (callers on
        the hot path skip the call then).

        Idle means: no start or end pending and no move candidate, and either not touching
        with ``prob < on``, or touching in the same region with ``prob >= off``. The same test
        as attributes, for a hot path that cannot afford the call: `update` does nothing when
        ``idle_lo <= prob < idle_hi and (idle_any or region == idle_region)``."""
        return not (
            self.idle_lo <= prob < self.idle_hi and (self.idle_any or region == self.idle_region)
        )

    def _set_idle(self) -> None:
        """The idle band of the current state (see `would_change`)."""
        c = self.config
        self.idle_region = self.region
        self.idle_any = False
        if self._pending is not None or (self.touching and self._cand is not None):
            self.idle_lo, self.idle_hi = np.inf, -np.inf  # nothing is idle
        elif self.touching:
            self.idle_lo, self.idle_hi = c.off, np.inf
        else:
            self.idle_lo, self.idle_hi = -np.inf, c.on
            self.idle_any = True

    def update(
        self,
        t: float,
        prob: float,
        region: str | None,
        point: FloatArray,
        force: FloatArray | None = None,
    ) -> TouchEvent | None:
        """One frame: t [s], contact probability, region (or None), point (3,) [m] base frame,
        estimated force on the robot (3,) [N] base frame (None: not estimated)."""
        ev = self._update(t, prob, region, point, force)
        self._set_idle()
        return ev

    def _update(
        self,
        t: float,
        prob: float,
        region: str | None,
        point: FloatArray,
        force: FloatArray | None,
    ) -> TouchEvent | None:
        c = self.config
        if not self.touching:
            if prob >= c.on:
                if self._pending is None:
                    self._pending = t
                if t - self._pending >= c.dwell_on:
                    self.touching = True
                    self._pending = None
                    self.region = region
                    self._cand = None
                    return TouchEvent("start", t, region, _copy(point), _copy(force))
            elif prob <= c.off:
                self._pending = None
            return None
        if prob < c.off:
            if self._pending is None:
                self._pending = t
            if t - self._pending >= c.dwell_off:
                self.touching = False
                self._pending = None
                ended, self.region = self.region, None
                return TouchEvent("end", t, ended, _copy(point), _copy(force))
            return None
        if prob < c.on:
            # between the thresholds (a touch ramping in or out): the point is unreliable, no move
            self._cand = None
            return None
        self._pending = None
        if region != self.region:
            if region != self._cand:
                self._cand = region
                self._cand_since = t
            if t - self._cand_since >= c.move_dwell:
                self.region = region
                self._cand = None
                return TouchEvent("move", t, region, _copy(point), _copy(force))
        else:
            self._cand = None
        return None

    def close(self, t: float, point: FloatArray | None = None) -> TouchEvent | None:
        """End the current touch now (stream stale or closed); None when not touching."""
        if not self.touching:
            return None
        ended = self.region
        self.reset()
        return TouchEvent("end", t, ended, _copy(point))


def _copy(v: FloatArray | None) -> FloatArray | None:
    return None if v is None else np.array(v, dtype=np.float64)
