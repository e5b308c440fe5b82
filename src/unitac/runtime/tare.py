"""`Tare`: the rest torques a touch sensor subtracts, and how it captures them from the stream.

A tare is the mean joint torque (n,) [Nm] of the untouched robot in one posture. It is either
given (`Tare.accept`) or captured: frames are averaged over a window of ``tare_s`` seconds; the
window is kept only if it is steady (see `Tare.drift`), else it slides on by half a window,
since the robot is still settling (a stance after a motion takes ~1.5 s on Spot) and its mean
is not the rest torques; after ``max_s`` seconds the latest window is kept anyway. `restart`
captures a new one (after a posture change).

The object holds state only; the sensor owns the kernel buffers it writes the result into.
"""

from __future__ import annotations

import numpy as np

from ..types import FloatArray

#: fewest frames in a tare window for its steadiness check (each half's mean from >= 5)
TARE_MIN_FRAMES = 10


class Tare:
    """The tare state machine of one sensor: accumulate, accept, restart, drift.

    n: joints; tare_s: window length [s]; steady: a window is kept only if its `drift` is at
    most this many times what white noise gives, sqrt(4 / frames) (None: keep the first
    window; a window of fewer than `TARE_MIN_FRAMES` frames is kept too); max_s: after this
    long [s] the latest window is kept anyway; sigma: the torque noise (n,) [Nm] the drift is
    measured in (None: the window's own per-joint std).
    """

    def __init__(
        self,
        n: int,
        *,
        tare_s: float,
        steady: float | None,
        max_s: float,
        sigma: FloatArray | None,
        needed: bool,
    ) -> None:
        self.tare_s = float(tare_s)
        self.steady = steady
        self.max_s = float(max_s)
        #: window and longest wait [s] of the capture in progress (`restart` may set others)
        self._win_s = self.tare_s
        self._max_s = self.max_s
        self.sigma = sigma
        #: True while a tare is being captured (the sensor gives no estimates then)
        self.needed = needed
        #: windows dropped as not steady
        self.slides = 0
        #: frames used for tares so far
        self.frames = 0
        #: posture of the tare (n,) [rad] (NaN: the next frame's)
        self.q = np.full(n, np.nan)
        self._sum = np.zeros(n)
        self._window: list[FloatArray] = []
        self._times: list[float] = []
        self._t0: float | None = None
        self._begin: float | None = None
        self._n = 0

    def accept(self, q: FloatArray | None) -> None:
        """A tare is known (given or captured), in posture q (n,) [rad] (None: the next
        frame's)."""
        self.q[:] = np.nan if q is None else np.asarray(q, dtype=np.float64)
        self.needed = False

    def restart(self, *, window_s: float | None = None, max_s: float | None = None) -> None:
        """Capture a new tare from the next frames, over a window of `window_s` [s] (None:
        ``tare_s``) and waiting at most `max_s` [s] for a steady one (None: ``max_s``)."""
        self._win_s = self.tare_s if window_s is None else float(window_s)
        self._max_s = self.max_s if max_s is None else max(float(max_s), self._win_s)
        self.needed = True
        self._sum[:] = 0.0
        self._t0 = None
        self._n = 0
        self._window.clear()
        self._times.clear()
        self._begin = None

    def add(self, t: float, tau: FloatArray, q: FloatArray) -> FloatArray | None:
        """One finite frame of the untouched robot: t [s], tau (n,) [Nm], q (n,) [rad].

        Returns the rest torques (n,) [Nm] when a window is kept (then call `accept` with
        `q` copied), else None."""
        if self._t0 is None:
            self._t0 = t
            self._n = 0
            self.q[:] = q
        if self._begin is None:
            self._begin = t
        self._window.append(tau.copy())
        self._times.append(t)
        self._sum += tau
        self._n += 1
        self.frames += 1
        if t - self._t0 < self._win_s:
            return None
        if (
            self.steady is not None
            and self._n >= TARE_MIN_FRAMES
            and t - self._begin < self._max_s
            and self.drift() > self.steady * np.sqrt(4.0 / self._n)
        ):
            # still settling: drop the first half of the window and go on
            h = self._n // 2
            del self._window[:h]
            del self._times[:h]
            w = np.asarray(self._window)
            self._sum[:] = w.sum(axis=0)
            self._n = len(w)
            self._t0 = self._times[0]
            self.q[:] = q
            self.slides += 1
            return None
        rest: FloatArray = self._sum / self._n
        self._window.clear()
        self._times.clear()
        self._begin = None
        self._win_s, self._max_s = self.tare_s, self.max_s
        return rest

    def drift(self) -> float:
        """RMS over joints of (mean of the window's second half - its first half) / sigma: how
        much the torques moved during the window in noise units (white noise gives about
        sqrt(4 / frames)); 0 with fewer than 2 frames."""
        if len(self._window) < 2:
            return 0.0
        return window_drift(np.asarray(self._window), self.sigma)

    def moved(self, q: FloatArray, limit: float) -> bool:
        """Whether posture q (n,) [rad] is more than `limit` [rad] from the tare's on some
        joint."""
        return float(np.max(np.abs(q - self.q))) > limit


class RestTracker:
    """Follows slow changes of the rest torques between touches (the tare goes stale).

    Why: a standing robot's rest torques do not stay put. The simulated Spot's feet creep
    under the stance's own twist (its leg rest torques move by ~0.005 Nm/s, 0.4 Nm in 90 s of
    standing untouched; `benchmarks/react_diagnose.py`) and a real robot's torque estimates
    drift with temperature. A dataset's recordings are each a few seconds from a fresh rest,
    so a network never learns that offset; live, a tare taken once at the start is off by
    more with every minute, and the network reads the offset as part of every touch.

    On a rest frame (not touching, contact probability below the events' ``off``) that comes
    at least `quiet_s` [s] after the last frame that was not (a touch, its release and the
    stance's sway after it, a posture move of more than `move_rad` [rad]), the tare moves
    towards the frame's torques: tare += (1 - exp(-dt / time_s)) (tau - tare), an exponential
    average with time constant `time_s` [s]. Touches never enter it; a creep of rate r
    [Nm/s] is followed with a lag of r * time_s.
    """

    def __init__(self, n: int, *, time_s: float, quiet_s: float, move_rad: float) -> None:
        self.time_s = float(time_s)
        self.quiet_s = float(quiet_s)
        self.move_rad = float(move_rad)
        #: tare updates so far
        self.updates = 0
        self._t_active = np.nan  # last frame that was not rest [s] (NaN: the next frame)
        self._t_prev = np.nan
        self._q_ref = np.full(n, np.nan)
        self._d = np.zeros(n)

    def hold(self) -> None:
        """A new tare: start the quiet time again from the next frame."""
        self._t_active = np.nan
        self._q_ref[:] = np.nan

    def step(
        self, t: float, q: FloatArray, tau: FloatArray, tare: FloatArray, *, rest: bool
    ) -> None:
        """One frame after its estimate: t [s], q (n,) [rad], tau (n,) [Nm]; `tare` (n,) [Nm]
        is updated in place when the frame is rest (see the class doc)."""
        dt = t - self._t_prev
        self._t_prev = t
        q_ref = self._q_ref
        if q_ref[0] != q_ref[0] or float(np.max(np.abs(q - q_ref))) > self.move_rad:
            q_ref[:] = q
            rest = False
        if not rest or self._t_active != self._t_active:
            self._t_active = t
            return
        if t - self._t_active < self.quiet_s or not dt > 0.0:
            return
        d = self._d
        np.subtract(tau, tare, out=d)
        d *= 1.0 - np.exp(-dt / self.time_s)
        tare += d
        self.updates += 1


class TareRefresh:
    """Takes the tare again, in the background, while the robot stays still and untouched.

    Why: after a motion that moves a standing robot's body over its planted feet (Spot's
    sidepass, turns, a leg lift, sitting) the stance first sways for ~2 s and then creeps for
    far longer than a scenario waits: the simulated Spot's leg rest torques move on at
    0.02-0.1 Nm/s for 35 s and more (a sidepass: 1.0-1.3 Nm 2 s after it, 0.1-0.3 Nm 30 s
    after, relative to 35-40 s; `benchmarks/stance_creep.py`, docs/behaviors.md "Issue 11,
    session 17 (H2)"). No single re-tare,
    however long it waits for the sway to end, stays right: a minute later it is 1-3 Nm off,
    a contact-level offset that reads as a touch for good. So the tare is taken again from
    every still, untouched stretch instead, without blanking the estimates.

    A candidate window starts after `quiet_s` [s] of rest frames (not touching, contact
    probability below the events' ``off``: the release of a touch rings the stance for ~2 s;
    a posture move of more than `move_rad` [rad] from the window's first frame is not rest),
    collects `window_s` [s] of rest frames, and is kept only if it is steady (its `drift`, as
    `Tare`'s, at most `steady` times the white-noise value sqrt(4 / frames)) and only after a
    further `guard_s` [s] of rest frames whose mean torque stays at the window's (the same
    steadiness test between the two; a press begins below the events' threshold: its ramp
    throws the window away). A kept window's mean torque (n,) [Nm] and mean posture (n,)
    [rad] are returned: the sensor moves its tare towards it (by at most its rate bound,
    ``tare_refresh_rate``); an unsteady window drops its first half and goes on (the stance
    still rings from a release). Any non-rest frame throws the candidate away. Touches the
    detector sees never enter a tare; one it misses enters at most at the rate bound; a tare
    that is already off by a contact-level offset is not followed (no frame is rest then):
    this refresh keeps the tare from getting there.
    """

    def __init__(
        self,
        n: int,
        *,
        window_s: float,
        quiet_s: float,
        guard_s: float,
        steady: float,
        sigma: FloatArray | None,
        move_rad: float = 0.01,
    ) -> None:
        self.window_s = float(window_s)
        self.quiet_s = float(quiet_s)
        self.guard_s = float(guard_s)
        self.steady = float(steady)
        self.sigma = sigma
        self.move_rad = float(move_rad)
        #: tares taken by the refresh so far
        self.refreshes = 0
        #: candidate windows thrown away as not steady
        self.unsteady = 0
        self._quiet_since = np.nan  # first rest frame of the current rest stretch [s]
        self._tau: list[FloatArray] = []
        self._q: list[FloatArray] = []
        self._times: list[float] = []
        self._t0 = np.nan  # first frame of the candidate window [s]
        self._done: tuple[FloatArray, FloatArray] | None = None  # a steady window, guarded
        self._n_done = 0  # its frames
        self._t_done = np.nan
        self._guard: list[FloatArray] = []  # torques of the guard frames after it

    def hold(self) -> None:
        """A new tare (or a reset): start the quiet time again from the next rest frame."""
        self._quiet_since = np.nan
        self._drop()

    def _drop(self) -> None:
        self._tau.clear()
        self._q.clear()
        self._times.clear()
        self._t0 = np.nan
        self._done = None
        self._t_done = np.nan
        self._guard.clear()

    def _guard_steady(self, mean: FloatArray) -> bool:
        """Whether the guard frames' mean torque stays at the window's `mean` (n,) [Nm]: RMS
        over joints of their difference in noise units at most `steady` times what white noise
        gives, sqrt(1 / window frames + 1 / guard frames)."""
        g = np.asarray(self._guard)
        if len(g) == 0:
            return True
        s = self.sigma if self.sigma is not None else g.std(axis=0)
        d = (g.mean(axis=0) - mean) / np.maximum(s, 1e-3)
        white = np.sqrt(1.0 / self._n_done + 1.0 / len(g))
        return bool(float(np.sqrt(np.mean(d**2))) <= self.steady * white)

    def step(
        self, t: float, q: FloatArray, tau: FloatArray, *, rest: bool
    ) -> tuple[FloatArray, FloatArray] | None:
        """One frame after its estimate: t [s], q (n,) [rad], tau (n,) [Nm], `rest`: untouched
        (see the class doc). Returns (tare (n,) [Nm], its posture (n,) [rad]) when a window is
        kept, else None."""
        if rest and self._q and float(np.max(np.abs(q - self._q[0]))) > self.move_rad:
            rest = False
        if not rest:
            self.hold()
            return None
        if self._quiet_since != self._quiet_since:
            self._quiet_since = t
        if t - self._quiet_since < self.quiet_s:
            return None
        if self._done is not None:  # a steady window waits for its guard time
            self._guard.append(tau.copy())
            if t - self._t_done < self.guard_s:
                return None
            out = self._done
            if not self._guard_steady(out[0]):
                # the torques left the window's mean (a press beginning below the events'
                # threshold): no tare; a new window from the next frame
                self.unsteady += 1
                self._drop()
                return None
            self._drop()
            self.refreshes += 1
            return out
        if self._t0 != self._t0:
            self._t0 = t
        self._tau.append(tau.copy())
        self._q.append(q.copy())
        self._times.append(t)
        if t - self._t0 < self.window_s or len(self._tau) < TARE_MIN_FRAMES:
            return None
        w = np.asarray(self._tau)
        if window_drift(w, self.sigma) > self.steady * np.sqrt(4.0 / len(w)):
            # still moving: drop the window's first half and go on (as `Tare` does)
            self.unsteady += 1
            h = len(w) // 2
            del self._tau[:h], self._q[:h], self._times[:h]
            self._t0 = self._times[0]
            return None
        self._done = (w.mean(axis=0), np.asarray(self._q).mean(axis=0))
        self._n_done = len(w)
        self._t_done = t
        self._tau.clear()
        self._q.clear()
        self._times.clear()
        return None


def window_drift(w: FloatArray, sigma: FloatArray | None) -> float:
    """RMS over joints of (mean of the second half of torque window w (N, n) [Nm] - its first
    half) / sigma (n,) [Nm] (None: the window's own per-joint std): white noise gives about
    sqrt(4 / N); 0 with fewer than 2 frames."""
    n = len(w)
    if n < 2:
        return 0.0
    h = n // 2
    s = sigma if sigma is not None else w.std(axis=0)
    d = (w[h:].mean(axis=0) - w[:h].mean(axis=0)) / np.maximum(s, 1e-3)
    return float(np.sqrt(np.mean(d**2)))
