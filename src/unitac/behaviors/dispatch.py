"""Turning touch events into actions: one action per touch, a cooldown, self-motion gating.

The rules, in the order they are checked for each touch:

1. **Gating.** While the robot runs an action, and for ``settle_s`` after it ends, every joint
   torque changes with the robot's own motion, so the sensor may report touches that are not
   there. A touch that *starts* in that window is ignored as a whole, even if it lasts past it.
2. **Debounce.** A touch that starts within ``debounce_s`` of the end of the previous one is the
   same touch (the estimate flickered), so it fires nothing new.
3. **One action per touch.** A touch fires at most once. With ``confirm_s`` = 0: on the first
   event whose point falls in a mapped region (its ``start``, or a later ``move`` into one).
4. **Cooldown.** No action within ``cooldown_s`` of the previous one; such a touch is dropped.
5. **Unmapped** touches are ignored and logged.

With ``confirm_s`` > 0 a touch is decided once, when it has lasted ``confirm_s`` (or when it
ends, if shorter), on the sensor's estimate of that moment (fed through `Dispatcher.observe`),
not on the first frame of the touch, whose estimate is taken during the force ramp-in; an
unmapped touch then stays unmapped (a live sensor's estimate drifts while the touch is released,
and must not fire it late).

Time comes from the events (``TouchEvent.t`` [s]) and from the executor, so tests drive the
dispatcher with synthetic events and no wall clock.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from ..errors import ConfigError
from ..types import FloatArray, TouchEvent
from .actions import ActionSpec
from .regions import DispatchSettings, Region, RegionClassifier

log = logging.getLogger("unitac.behaviors")

DecisionKind = Literal["dispatched", "ignored"]


class Executor(Protocol):
    """Runs actions on a robot (simulated or real) or only logs them."""

    def start(self, action: ActionSpec, t: float) -> float:
        """Begin `action` at time t [s]; returns its expected duration [s]."""
        ...

    def busy(self, t: float) -> bool:
        """Whether an action is still running at time t [s]."""
        ...


@dataclass(frozen=True)
class Decision:
    """What the dispatcher did with one touch event.

    kind: dispatched or ignored; reason: why it was ignored (``busy``, ``bounce``,
    ``unmapped``, ``cooldown``, ``already fired``; empty when dispatched); region: the mapped
    region (None if unmapped); label: the sensor's region label; point: estimated contact point
    in the base frame, (3,) [m].
    """

    t: float
    kind: DecisionKind
    reason: str
    event: str
    region: str | None = None
    label: str | None = None
    action: ActionSpec | None = None
    point: FloatArray | None = None
    duration_s: float = 0.0

    def __str__(self) -> str:
        where = self.region or f"unmapped ({self.label or 'no label'})"
        if self.kind == "dispatched":
            return f"t={self.t:7.3f} s  {where:<20} -> {self.action}"
        return f"t={self.t:7.3f} s  {where:<20} -- ignored: {self.reason}"


class Dispatcher:
    """Touch events in, actions out (see the module docstring for the rules).

    classifier: region map bound to the robot; executor: runs the actions; settings: timing
    (default: the map's ``dispatch:`` block).
    """

    def __init__(
        self,
        classifier: RegionClassifier,
        executor: Executor,
        *,
        settings: DispatchSettings | None = None,
    ) -> None:
        self.classifier = classifier
        self.executor = executor
        s = settings if settings is not None else classifier.map.dispatch
        for name in ("debounce_s", "cooldown_s", "settle_s", "confirm_s"):
            v = getattr(s, name)
            if not np.isfinite(v) or v < 0:
                raise ConfigError(
                    f"must be a finite number >= 0, got {v!r}", field=f"dispatch.{name}"
                )
        self.settings = s
        self.decisions: list[Decision] = []
        self._busy_until = -np.inf  # end of the last action + settle_s
        self._last_fire = -np.inf
        self._last_end = -np.inf
        self._active = False
        self._gated = False  # this touch started while the robot moved
        self._fired = False  # this touch already fired (or was dropped by the cooldown)
        self._pending: TouchEvent | None = None  # latest estimate of a touch awaiting confirm_s
        self._start_t = -np.inf

    # -- state ---------------------------------------------------------------------------------
    def gated(self, t: float) -> bool:
        """Whether touches starting at time t [s] are ignored (action running or settling)."""
        return self.executor.busy(t) or t < self._busy_until

    @property
    def dispatched(self) -> list[Decision]:
        return [d for d in self.decisions if d.kind == "dispatched"]

    # -- events --------------------------------------------------------------------------------
    def handle(self, event: TouchEvent, q: FloatArray) -> Decision | None:
        """Process one touch event; q: joint positions at the event, (n,) [rad].

        Returns the decision taken for a start/move event (None for end/stale events).
        """
        t = float(event.t)
        if event.kind == "end":
            out = None
            if self._active:
                if self._pending is not None:
                    # a pat shorter than confirm_s: decide on the last estimate of it
                    out = self._confirm(self._pending, q)
                self._active = False
                self._last_end = t
            return out
        if event.kind == "stale":
            # The stream stopped: whatever touch was going on is over (no bounce merge).
            self._active = False
            self._pending = None
            self._last_end = -np.inf
            return None
        if event.kind == "start":
            if self._active:
                # A start inside a touch (missed end): treat as a move of the same touch.
                if self._gated:
                    return None
                if self._pending is not None:
                    return self.observe(t, event.point, event.region, q)
                return self._try_fire(event, q, t)
            self._active = True
            if t - self._last_end <= self.settings.debounce_s:
                if self._fired or self._gated:
                    return self._record(
                        event, t, "ignored", "bounce", q, region=self._name(event, q)
                    )
            else:
                self._fired = False
                self._gated = self.gated(t)
            if self._gated:
                return self._record(event, t, "ignored", "busy", q, region=self._name(event, q))
            if self.settings.confirm_s > 0.0 and not self._fired:
                self._start_t = t
                self._pending = event
                return None
            return self._try_fire(event, q, t)
        if event.kind != "move":
            return None  # "clock": the stream's stamps jumped; no touch, the touch goes on
        if not self._active:
            return None
        if self._gated:
            return None  # already logged once at the start
        if self._pending is not None:
            return self.observe(event.t, event.point, event.region, q)
        return self._try_fire(event, q, t)

    def observe(
        self, t: float, point: FloatArray | None, label: str | None, q: FloatArray
    ) -> Decision | None:
        """The sensor's estimate of one frame while a touch is on (t [s], point (3,) [m] base
        frame, region label). With ``confirm_s`` > 0 a touch fires once it has lasted
        confirm_s, on the estimate of that moment (the first frames of a touch, during the
        ramp-in, are the least accurate); without, this does nothing."""
        if self._pending is None or not self._active:
            return None
        self._pending = TouchEvent("move", float(t), label, point)
        if float(t) - self._start_t >= self.settings.confirm_s:
            return self._confirm(self._pending, q)
        return None

    def _confirm(self, event: TouchEvent, q: FloatArray) -> Decision | None:
        self._pending = None
        d = self._try_fire(event, q, float(event.t))
        # One decision per confirmed touch: the estimate drifts as the touch is released (the
        # sensor's filter lags), so a later move must not fire the touch after all.
        self._fired = True
        return d

    def _try_fire(self, event: TouchEvent, q: FloatArray, t: float) -> Decision | None:
        if self._fired:
            if event.kind == "move":
                return None
            return self._record(event, t, "ignored", "already fired", q)
        if self.gated(t):
            self._gated = True
            return self._record(event, t, "ignored", "busy", q, region=self._name(event, q))
        region = self._classify(event, q)
        if region is None:
            return self._record(event, t, "ignored", "unmapped", q)
        if t - self._last_fire < self.settings.cooldown_s:
            self._fired = True
            return self._record(
                event, t, "ignored", "cooldown", q, region=region.name, action=region.action
            )
        duration = float(self.executor.start(region.action, t))
        self._fired = True
        self._last_fire = t
        self._busy_until = t + max(duration, 0.0) + self.settings.settle_s
        return self._record(
            event,
            t,
            "dispatched",
            "",
            q,
            region=region.name,
            action=region.action,
            duration_s=duration,
        )

    def _name(self, event: TouchEvent, q: FloatArray) -> str | None:
        """The region an ignored touch is in (for the record only)."""
        r = self._classify(event, q)
        return r.name if r is not None else None

    def _classify(self, event: TouchEvent, q: FloatArray) -> Region | None:
        if event.point is None:
            return None
        return self.classifier.classify(event.point, q, label=event.region)

    def _record(
        self,
        event: TouchEvent,
        t: float,
        kind: DecisionKind,
        reason: str,
        q: FloatArray,
        *,
        region: str | None = None,
        action: ActionSpec | None = None,
        duration_s: float = 0.0,
    ) -> Decision:
        del q
        d = Decision(
            t, kind, reason, event.kind, region, event.region, action, event.point, duration_s
        )
        self.decisions.append(d)
        if kind == "dispatched":
            log.info("%s", d)
        elif reason == "unmapped":
            log.info("touch in an unmapped region (label %s) ignored at t=%.3f s", event.region, t)
        else:
            log.debug("%s", d)
        return d
