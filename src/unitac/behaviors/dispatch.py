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
6. **Confidence.** A touch fires only when one action's probability (`RegionProbs`: the
   calibrated ``RegionConfidence``, or, without one, the region of the point estimate with
   probability 1; regions with the same action, `RegionMap.action_groups`, add up: the action,
   not the region, is what is decided) averaged over the last ``sustain_s`` of the press
   reaches ``min_confidence``; the region reported is that action's most probable one.
   A touch that never gets there is logged as ``unsure`` and fires nothing: a wrong action is
   worse than none. Confidently unmapped (the probability of no region >= ``min_confidence``)
   is ``unmapped``; with ``confirm_s`` > 0 that too is decided only when the touch ends (a
   touch keeps being decided while it lasts: it fires as soon as it is sure of a region). The
   frames of a release (contact probability ``release_drop`` below the touch's peak) and, for
   a touch longer than ``confirm_s``, its end decide nothing.
7. **Press-level calibration.** With a `DecisionMap` (fitted on held-out presses for this
   region map, `unitac.behaviors.decision_map`), the gate compares g(p), the probability that
   a press decided at sustained p is right, instead of p (and g_none for "no region"); the
   decision's confidence is g(p). Without one (older bundles, another map) p itself.

With ``confirm_s`` > 0 a touch is decided from when it has lasted ``confirm_s`` (or when it
ends, if shorter), on the sensor's estimates from then on (fed through `Dispatcher.observe`),
not on the first frame of the touch, whose estimate is taken during the force ramp-in; once
released it is decided no more (a live sensor's estimate drifts while the touch is released,
and must not fire it late).

Time comes from the events (``TouchEvent.t`` [s]) and from the executor, so tests drive the
dispatcher with synthetic events and no wall clock.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from ..errors import ConfigError
from ..types import FloatArray, TouchEvent
from .actions import ActionSpec
from .decision_map import DecisionMap
from .regions import DispatchSettings, Region, RegionClassifier, pool_actions

log = logging.getLogger("unitac.behaviors")

DecisionKind = Literal["dispatched", "ignored"]


class RegionProbs(Protocol):
    """Probability of each region of the map for one estimated contact point."""

    def region_probs(
        self, point: FloatArray, q: FloatArray, label: str | None
    ) -> Mapping[str, float]:
        """point: estimate (3,) [m] base frame; q: (n,) [rad]; label: the sensor's region label.
        Returns region name -> probability (sum <= 1; the rest: no region)."""
        ...


class PointRegions:
    """The region of the point estimate (with the sensor's label), with probability 1: no
    error model (the simulator's ground truth, or a sensor without calibration)."""

    def __init__(self, classifier: RegionClassifier) -> None:
        self.classifier = classifier

    def region_probs(
        self, point: FloatArray, q: FloatArray, label: str | None
    ) -> Mapping[str, float]:
        r = self.classifier.classify(point, q, label=label)
        return {} if r is None else {r.name: 1.0}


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
    ``unmapped``, ``unsure``, ``cooldown``, ``already fired``; empty when dispatched); region:
    the mapped region (None if unmapped; for ``unsure``, the most probable one); label: the
    sensor's region label; point: estimated contact point in the base frame, (3,) [m];
    confidence: the region's probability, averaged over the last ``sustain_s`` and read
    through the press-level `DecisionMap` when the dispatcher has one (None: not computed);
    probs: those averaged (raw) probabilities of every region.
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
    confidence: float | None = None
    probs: Mapping[str, float] = field(default_factory=dict)
    #: start time of the touch this decision is about [s] (an unsure touch is decided at its end)
    t_touch: float | None = None

    def __str__(self) -> str:
        where = self.region or f"unmapped ({self.label or 'no label'})"
        p = f" (p {self.confidence:.2f})" if self.confidence is not None else ""
        if self.kind == "dispatched":
            return f"t={self.t:7.3f} s  {where:<20} -> {self.action}{p}"
        return f"t={self.t:7.3f} s  {where:<20} -- ignored: {self.reason}{p}"


class Dispatcher:
    """Touch events in, actions out (see the module docstring for the rules).

    classifier: region map bound to the robot; executor: runs the actions; settings: timing
    and confidence (default: the map's ``dispatch:`` block); confidence: the region
    probabilities to decide on (default `PointRegions`: the point estimate's region, p = 1);
    release_drop: once a touch's contact probability (given to `observe`) has fallen this far
    below its peak, the touch is being released: its estimate drifts (measured on Spot: sure,
    wrong sidepasses decided on release frames), so it is decided no more. decision: the
    press-level calibration the gate reads p through (None: p itself, as before).
    """

    def __init__(
        self,
        classifier: RegionClassifier,
        executor: Executor,
        *,
        settings: DispatchSettings | None = None,
        confidence: RegionProbs | None = None,
        release_drop: float = 0.25,
        decision: DecisionMap | None = None,
    ) -> None:
        self.classifier = classifier
        self.decision = decision
        self.release_drop = float(release_drop)
        self.executor = executor
        s = settings if settings is not None else classifier.map.dispatch
        for name in ("debounce_s", "cooldown_s", "settle_s", "confirm_s", "sustain_s"):
            v = getattr(s, name)
            if not np.isfinite(v) or v < 0:
                raise ConfigError(
                    f"must be a finite number >= 0, got {v!r}", field=f"dispatch.{name}"
                )
        if not 0.0 < s.min_confidence <= 1.0:
            raise ConfigError(
                f"must be in (0, 1], got {s.min_confidence!r}", field="dispatch.min_confidence"
            )
        self.settings = s
        self._groups = classifier.map.action_groups()
        self.confidence: RegionProbs = (
            confidence if confidence is not None else PointRegions(classifier)
        )
        self.decisions: list[Decision] = []
        #: region probabilities of the last frame the dispatcher looked at (for viewers/logs)
        self.last_probs: Mapping[str, float] | None = None
        self._busy_until = -np.inf  # end of the last action + settle_s
        self._last_fire = -np.inf
        self._last_end = -np.inf
        self._active = False
        self._gated = False  # this touch started while the robot moved
        self._fired = False  # this touch is decided (fired, unmapped, unsure or cooldown)
        self._pending: TouchEvent | None = None  # latest estimate of a touch awaiting confirm_s
        self._unsure: Decision | None = None  # confirm_s = 0: last unsure event of this touch
        self._hist: list[tuple[float, Mapping[str, float]]] = []  # (t, probs) of this touch
        self._start_t = -np.inf
        self._touch_t0: float | None = None  # start event time of the current touch [s]
        self._peak = 0.0  # highest contact probability of this touch
        self._releasing = False
        self._sure_none = 0.0  # highest sure probability of no region seen in this touch

    # -- state ---------------------------------------------------------------------------------
    def gated(self, t: float) -> bool:
        """Whether touches starting at time t [s] are ignored (action running or settling)."""
        return self.executor.busy(t) or t < self._busy_until

    @property
    def deciding(self) -> bool:
        """True while a touch is on and not decided yet (region probabilities are wanted)."""
        return self._active and not self._fired and not self._gated and not self._releasing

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
                    # never sure while it lasted: unsure. Only a pat shorter than confirm_s,
                    # never looked at, may still fire now (on its frames before the release)
                    short = t - self._start_t < self.settings.confirm_s
                    out = self._confirm(self._pending, q, final=True, fire=short)
                elif self._unsure is not None and not self._fired:
                    out = self._keep(self._unsure)
                self._active = False
                self._last_end = t
            return out
        if event.kind == "stale":
            # The stream stopped: whatever touch was going on is over (no bounce merge).
            self._active = False
            self._pending = None
            self._unsure = None
            self._last_end = -np.inf
            return None
        if event.kind == "start":
            if not self._active:
                self._touch_t0 = t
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
                self._hist = []
                self._unsure = None
                self._peak = 0.0
                self._releasing = False
                self._sure_none = 0.0
            if self._gated:
                return self._record(event, t, "ignored", "busy", q, region=self._name(event, q))
            if self.settings.confirm_s > 0.0 and not self._fired:
                self._start_t = t
                self._pending = event
                self._add(event, q)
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
        self,
        t: float,
        point: FloatArray | None,
        label: str | None,
        q: FloatArray,
        *,
        probs: Mapping[str, float] | None = None,
        contact: float | None = None,
    ) -> Decision | None:
        """The sensor's estimate of one frame while a touch is on (t [s], point (3,) [m] base
        frame, region label; probs: its region probabilities if already computed; contact: its
        contact probability, to notice the release, see ``release_drop``). With
        ``confirm_s`` > 0 a touch fires once it has lasted confirm_s and one region's
        probability over the last ``sustain_s`` reaches ``min_confidence`` (the first frames
        of a touch, during the ramp-in, are the least accurate); without, this does nothing."""
        if self._pending is None or not self._active or self._releasing:
            return None
        if contact is not None:
            self._peak = max(self._peak, float(contact))
            if float(contact) < self._peak - self.release_drop:
                self._releasing = True  # decided at the end, on the frames before
                return None
        self._pending = TouchEvent("move", float(t), label, point)
        self._add(self._pending, q, probs)
        if float(t) - self._start_t >= self.settings.confirm_s:
            return self._confirm(self._pending, q, final=False)
        return None

    def _add(
        self, event: TouchEvent, q: FloatArray, probs: Mapping[str, float] | None = None
    ) -> Mapping[str, float]:
        if probs is None:
            probs = (
                self.confidence.region_probs(event.point, q, event.region)
                if event.point is not None
                else {}
            )
        self.last_probs = probs
        self._hist.append((float(event.t), probs))
        return probs

    def _sustained(self, t: float) -> tuple[str | None, float, float, dict[str, float]]:
        """Most probable region over the last sustain_s before t [s]: (name, p, p_none, all),
        p and p_none read through the decision map when there is one (all: the raw means)."""
        t0 = t - self.settings.sustain_s
        window = [p for tt, p in self._hist if tt >= t0 - 1e-9] or [p for _, p in self._hist[-1:]]
        mean: dict[str, float] = {}
        for p in window:
            for k, v in p.items():
                mean[k] = mean.get(k, 0.0) + float(v) / len(window)
        if not mean:
            p0 = 1.0 if window else 0.0
            return None, 0.0, p0 if self.decision is None else self.decision.none(p0), mean
        pooled = pool_actions(mean, self._groups)
        group = max(pooled, key=lambda k: pooled[k])
        # the action's most probable region is the one reported
        best = max((k for k in mean if self._groups.get(k, k) == group), key=lambda k: mean[k])
        p_best, p_none = pooled[group], max(0.0, 1.0 - sum(mean.values()))
        if self.decision is not None:
            p_best, p_none = self.decision.region(p_best), self.decision.none(p_none)
        return best, p_best, p_none, mean

    def _confirm(
        self, event: TouchEvent, q: FloatArray, *, final: bool, fire: bool = True
    ) -> Decision | None:
        t = float(event.t)
        best, p, p_none, mean = self._sustained(t)
        thr = self.settings.min_confidence
        if p < thr and not final:
            # not sure of a region yet: wait for more of the press. Sure of *no* region is
            # not final either: the estimate improves as the press goes on (its early frames
            # are the least accurate), so the touch is decided "unmapped" only when it ends
            self._sure_none = max(self._sure_none, p_none if p_none >= thr else 0.0)
            return None
        self._pending = None
        # One decision per confirmed touch: the estimate drifts as the touch is released (the
        # sensor's filter lags), so a later move must not fire the touch after all.
        self._fired = True
        if p >= thr and best is not None and fire:
            return self._fire(event, q, t, self.classifier.map.region(best), p, mean)
        if p_none >= thr or best is None or self._sure_none > 0.0:
            p_none = max(p_none, self._sure_none)
            return self._record(event, t, "ignored", "unmapped", q, confidence=p_none, probs=mean)
        return self._record(event, t, "ignored", "unsure", q, region=best, confidence=p, probs=mean)

    def _try_fire(self, event: TouchEvent, q: FloatArray, t: float) -> Decision | None:
        """confirm_s = 0: decide on this one event's estimate."""
        if self._fired:
            if event.kind == "move":
                return None
            return self._record(event, t, "ignored", "already fired", q)
        if self.gated(t):
            self._gated = True
            return self._record(event, t, "ignored", "busy", q, region=self._name(event, q))
        self._hist = []
        self._add(event, q)
        best, p, p_none, mean = self._sustained(t)
        thr = self.settings.min_confidence
        if best is not None and p >= thr:
            self._unsure = None
            return self._fire(event, q, t, self.classifier.map.region(best), p, mean)
        if p_none >= thr or best is None:
            return self._record(event, t, "ignored", "unmapped", q, confidence=p_none, probs=mean)
        # unsure: logged if the touch ends without a sure estimate
        self._unsure = Decision(
            t,
            "ignored",
            "unsure",
            event.kind,
            best,
            event.region,
            None,
            event.point,
            confidence=p,
            probs=mean,
            t_touch=self._touch_t0,
        )
        return None

    def _fire(
        self,
        event: TouchEvent,
        q: FloatArray,
        t: float,
        region: Region,
        p: float,
        probs: Mapping[str, float],
    ) -> Decision:
        self._fired = True
        if t - self._last_fire < self.settings.cooldown_s:
            return self._record(
                event,
                t,
                "ignored",
                "cooldown",
                q,
                region=region.name,
                action=region.action,
                confidence=p,
                probs=probs,
            )
        if self.gated(t):
            self._gated = True
            return self._record(event, t, "ignored", "busy", q, region=region.name)
        duration = float(self.executor.start(region.action, t))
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
            confidence=p,
            probs=probs,
        )

    def _keep(self, d: Decision) -> Decision:
        self._unsure = None
        self._fired = True
        self.decisions.append(d)
        log.info("unsure touch ignored: %s", d)
        return d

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
        confidence: float | None = None,
        probs: Mapping[str, float] | None = None,
    ) -> Decision:
        del q
        d = Decision(
            t,
            kind,
            reason,
            event.kind,
            region,
            event.region,
            action,
            event.point,
            duration_s,
            confidence,
            dict(probs) if probs else {},
            self._touch_t0,
        )
        self.decisions.append(d)
        if kind == "dispatched":
            log.info("%s", d)
        elif reason == "unmapped":
            log.info("touch in an unmapped region (label %s) ignored at t=%.3f s", event.region, t)
        elif reason == "unsure":
            log.info("unsure touch ignored: %s", d)
        else:
            log.debug("%s", d)
        return d
