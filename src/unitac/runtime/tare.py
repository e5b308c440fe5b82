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

    def restart(self) -> None:
        """Capture a new tare from the next frames."""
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
        if t - self._t0 < self.tare_s:
            return None
        if (
            self.steady is not None
            and self._n >= TARE_MIN_FRAMES
            and t - self._begin < self.max_s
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
        return rest

    def drift(self) -> float:
        """RMS over joints of (mean of the window's second half - its first half) / sigma: how
        much the torques moved during the window in noise units (white noise gives about
        sqrt(4 / frames)); 0 with fewer than 2 frames."""
        n = len(self._window)
        if n < 2:
            return 0.0
        w = np.asarray(self._window)
        h = n // 2
        sigma = self.sigma if self.sigma is not None else w.std(axis=0)
        d = (w[h:].mean(axis=0) - w[:h].mean(axis=0)) / np.maximum(sigma, 1e-3)
        return float(np.sqrt(np.mean(d**2)))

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
