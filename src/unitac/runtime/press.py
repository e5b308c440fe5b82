"""Whole-press estimation: the tared torque of the press so far, per frame and causal.

A touch lasts 0.4-3 s; one frame's torque carries the full sensor noise. `press_batch` (and the
live kernel, ``press_step`` in `_kernel.c`, the same maths) turns each frame's torque into the
*press torque* the network sees:

- the tared torque e = τ − τ_rest, low-passed with time constant ``smooth_s`` [s] (exact
  exponential over each frame's dt), gives the detector score z = RMS_j(ē_j / σ_j), or, with a
  signal-subspace projection P (k, n), z = RMS_r((P ē)_r) (`unitac.models.detector`);
- a press starts when z > threshold and goes on while z > ``release`` × threshold (hysteresis,
  ``release`` in (0, 1]; 1: none): a light press whose score hovers around the threshold stays
  one press instead of flickering in and out. Inside a press the returned score is z / release,
  so the detector's probability p(z) (0.5 at the threshold) stays >= 0.5 until the press ends;
- the end of a press on a standing robot (``drop``, ``ring``, ``ring_s``; 0: off): after a
  release the body rebounds (Spot's stance mode, ~1.8 Hz) and the rebound's score stays above
  the threshold, so one touch would run into the next. A press also ends when ē's component
  along the press mean falls below ``drop`` × the mean (and ē has not left the mean's
  direction: that is a slide); after it, a new press starts only above ``ring`` × its peak
  score decaying as exp(−Δt / ``ring_s``) (outside a press the returned score is z × threshold
  / that onset level, so p(z) < 0.5 below it);
- while in a press, the press torque is τ_rest + the mean of e since the detected
  onset (noise falls as 1/√frames); the mean restarts at the current frame when e departs from
  it, orthogonally to its direction, by more than ``reset_k`` noise units (RMS over joints): a
  slide moved the contact (a change of magnitude along the same direction does not restart it);
  ``max_frames`` caps the frames in the mean (older ones fade), 0 for no cap;
- with ``settle_s`` > 0 the mean is weighted towards the settled part of the press: a frame
  at time t, s = t − t₀ after the frame before the mean's first (t₀; at a stream's first
  frame, the frame itself), weighs w = max(1 − exp(−s / ``settle_s``), `SETTLE_W_MIN`), fixed
  when it arrives, so the press torque is Σ w e / Σ w (causal, one sum more). The stance's
  transient while a push builds up and the feet's torsional friction, which carries part of
  the yaw moment for the first ~0.5 s (docs/results.md, session 17 H3), weigh less the longer
  the press lasts (0: the plain mean, as before);
- outside a press it is τ_rest + ē.

Everything is computed from the stream alone (no labels), so recorded data and a live stream
give the same numbers (`tests/runtime/test_press.py` compares live and batch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..models.detector import detector_z
from ..types import FloatArray

#: press state layout: [count, t_prev, have, peak, last peak, t_release, t0 of the mean, weight
#: sum, sum (n), smooth (n), teff (n)] (with ``settle_s`` > 0 the sum is Σ w e, else Σ e)
PS_COUNT, PS_TPREV, PS_HAVE, PS_PEAK, PS_LAST, PS_TREL, PS_T0, PS_WSUM = range(8)
PS_HDR = 8


@dataclass(frozen=True)
class PressSpec:
    """How the press torque is formed (see the module docstring).

    smooth_s: time constant of the smoothing of the tared torque [s] (0: none); reset_k: restart
    threshold in noise units (0: never restart); max_frames: most frames in the mean (0: all);
    release: a press goes on while the score exceeds release × the detector's threshold, in
    (0, 1] (1: no hysteresis, the previous behaviour); drop: a press also ends when the smoothed
    tared torque's component along the press mean falls below this share of the mean (a
    release, though the stance's rebound keeps the score up; in [0, 1), 0: off); ring, ring_s
    [s]: after a press ends, a new one starts only above ring × the ended press's peak score,
    decaying with time constant ring_s (the standing robot's free response to the release;
    ring 0: off); settle_s [s]: the mean weighs a frame s after the mean's start by
    1 − exp(−s / settle_s), towards the settled part of the press (0: the plain mean).
    """

    smooth_s: float = 0.1
    reset_k: float = 4.0
    max_frames: int = 0
    release: float = 1.0
    drop: float = 0.0
    ring: float = 0.0
    ring_s: float = 0.6
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("smooth_s", "reset_k", "settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"must be a finite number >= 0, got {v!r}", field=f"press.{name}")
        if not isinstance(self.max_frames, int) or self.max_frames < 0:
            raise ConfigError(
                f"must be an integer >= 0, got {self.max_frames!r}", field="press.max_frames"
            )
        r = self.release
        if not (isinstance(r, (int, float)) and math.isfinite(r) and 0.0 < r <= 1.0):
            raise ConfigError(f"must be a number in (0, 1], got {r!r}", field="press.release")
        for name, lo, hi in (("drop", 0.0, 1.0), ("ring", 0.0, math.inf)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v < hi):
                raise ConfigError(f"must be in [{lo:g}, {hi:g}), got {v!r}", field=f"press.{name}")
        if not (isinstance(self.ring_s, (int, float)) and 0.0 < self.ring_s < math.inf):
            raise ConfigError(
                f"must be a finite number > 0 [s], got {self.ring_s!r}", field="press.ring_s"
            )

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": "onset_mean",
            "smooth_s": float(self.smooth_s),
            "reset_k": float(self.reset_k),
            "max_frames": int(self.max_frames),
            "release": float(self.release),
            "drop": float(self.drop),
            "ring": float(self.ring),
            "ring_s": float(self.ring_s),
        }
        if self.settle_s > 0.0:  # only when on: the plain mean's document is the one it was
            out["settle_s"] = float(self.settle_s)
        return out

    @staticmethod
    def from_json(d: Any) -> PressSpec:
        if not isinstance(d, dict) or d.get("kind", "onset_mean") != "onset_mean":
            raise ConfigError(f"must be an object with kind 'onset_mean', got {d!r}", field="press")
        return PressSpec(
            smooth_s=float(d.get("smooth_s", 0.1)),
            reset_k=float(d.get("reset_k", 4.0)),
            max_frames=int(d.get("max_frames", 0)),
            release=float(d.get("release", 1.0)),
            drop=float(d.get("drop", 0.0)),
            ring=float(d.get("ring", 0.0)),
            ring_s=float(d.get("ring_s", 0.6)),
            settle_s=float(d.get("settle_s", 0.0)),
        )


#: the least weight of a frame in a settle-weighted press mean (`PressSpec.settle_s`): the
#: first frame of a stream has no frame before it, s = 0
SETTLE_W_MIN = 1e-3


def state_size(n: int) -> int:
    """Length of the press state of n joints."""
    return PS_HDR + 3 * n


def press_step_numpy(
    ps: FloatArray,
    tau: FloatArray,
    tare: FloatArray,
    sigma: FloatArray,
    t: float,
    threshold: float,
    spec: PressSpec,
    proj: FloatArray | None = None,
) -> float:
    """One frame of ``press_step`` (`_kernel.c`) in numpy: updates `ps` (the press torque in
    ``ps[PS_HDR + 2n:]``) and returns the detector score z of the smoothed tared torque (per joint,
    or through the subspace projection `proj` (k, n) [1/Nm] when given), divided by
    ``spec.release`` while a press goes on (see the module docstring)."""
    n = tau.shape[0]
    s_sum = ps[PS_HDR : PS_HDR + n]
    s_sm = ps[PS_HDR + n : PS_HDR + 2 * n]
    s_te = ps[PS_HDR + 2 * n : PS_HDR + 3 * n]
    a = 0.0
    t_prev = float(ps[PS_TPREV]) if ps[PS_HAVE] != 0.0 else t
    if ps[PS_HAVE] != 0.0 and t > ps[PS_TPREV] and spec.smooth_s > 0.0:
        a = math.exp(-(t - ps[PS_TPREV]) / spec.smooth_s)
    e = tau - tare
    s_sm[:] = a * s_sm + (1.0 - a) * e
    ps[PS_TPREV] = t
    ps[PS_HAVE] = 1.0
    if proj is None:
        z = math.sqrt(float(np.sum((s_sm / sigma) ** 2)) / n)
    else:
        z = float(detector_z(s_sm, sigma, proj)[0])
    cnt = float(ps[PS_COUNT])
    z_raw = z
    if cnt > 0.0:  # in a press: it goes on down to the release, unless it dropped
        z = z_raw / spec.release
        den = float(ps[PS_WSUM]) if spec.settle_s > 0.0 else cnt
        if not z > threshold or _dropped(s_sm, s_sum, den, sigma, spec):
            ps[PS_LAST] = ps[PS_PEAK]
            ps[PS_TREL] = t
            ps[PS_COUNT] = 0.0
            s_te[:] = tare + s_sm
            on = _onset(ps, t, threshold, spec)
            return min(z_raw * threshold / on if on > threshold else z_raw, threshold)
    else:  # a new press starts above the threshold and the last press's ringing
        on = _onset(ps, t, threshold, spec)
        if not z > on:
            s_te[:] = tare + s_sm
            return z * threshold / on if on > threshold else z
        ps[PS_PEAK] = 0.0
    ps[PS_PEAK] = max(ps[PS_PEAK], z_raw)
    settle = spec.settle_s > 0.0
    if cnt > 0.0 and spec.reset_k > 0.0:
        u = e / sigma
        m = s_sum / ((ps[PS_WSUM] if settle else cnt) * sigma)
        uu, um, mm = float(u @ u), float(u @ m), float(m @ m)
        r2 = uu - um * um / mm if mm > 0.0 else uu
        if r2 > spec.reset_k**2 * n:
            cnt = 0.0
    if cnt == 0.0:
        s_sum[:] = 0.0
        ps[PS_WSUM] = 0.0
        ps[PS_T0] = t_prev
    mf = float(spec.max_frames)
    if mf > 0.0 and cnt >= mf:
        s_sum *= (mf - 1.0) / mf
        ps[PS_WSUM] *= (mf - 1.0) / mf
        cnt = mf - 1.0
    cnt += 1.0
    if settle:
        w = max(1.0 - math.exp(-(t - float(ps[PS_T0])) / spec.settle_s), SETTLE_W_MIN)
        s_sum += w * e
        ps[PS_WSUM] += w
        s_te[:] = tare + s_sum / ps[PS_WSUM]
    else:
        s_sum += e
        s_te[:] = tare + s_sum / cnt
    ps[PS_COUNT] = cnt
    return z


def _onset(ps: FloatArray, t: float, threshold: float, spec: PressSpec) -> float:
    """The score a new press must exceed at time t [s]: the threshold, or the ringing of the
    last press, ``ring`` × its peak score decaying with ``ring_s`` since its end."""
    if spec.ring <= 0.0 or ps[PS_LAST] <= 0.0:
        return threshold
    env = spec.ring * float(ps[PS_LAST]) * math.exp(-(t - float(ps[PS_TREL])) / spec.ring_s)
    return max(threshold, env)


def _dropped(
    s_sm: FloatArray, s_sum: FloatArray, cnt: float, sigma: FloatArray, spec: PressSpec
) -> bool:
    """Whether the smoothed tared torque s_sm (n,) [Nm] fell, along the press mean s_sum / cnt,
    below ``drop`` × the mean, without departing from its direction (that is a slide: the
    mean restarts instead; noise units, RMS over joints, as ``reset_k``)."""
    if spec.drop <= 0.0:
        return False
    u = s_sm / sigma
    m = s_sum / (cnt * sigma)  # s_sum / cnt: the press torque's mean (weighted: Σ w e / Σ w)
    mm = float(m @ m)
    if not mm > 0.0:
        return False
    um = float(u @ m)
    if not um < spec.drop * mm:
        return False
    return spec.reset_k <= 0.0 or float(u @ u) - um * um / mm <= spec.reset_k**2 * u.shape[0]


def stream_starts(episode: NDArray[Any] | None, t: FloatArray) -> NDArray[np.uint8]:
    """Where a new stream begins, (N,) uint8: the first row, each change of `episode` and each
    time that does not increase (a recording restarts its clock)."""
    n = t.shape[0]
    out = np.zeros(n, dtype=np.uint8)
    if n == 0:
        return out
    out[0] = 1
    new = t[1:] <= t[:-1]
    if episode is not None:
        ep = np.asarray(episode)
        new = new | (ep[1:] != ep[:-1])
    out[1:] = new
    return out


def press_batch(
    tau: FloatArray,
    tare: FloatArray,
    t: FloatArray,
    *,
    sigma: FloatArray,
    threshold: float,
    spec: PressSpec,
    episode: NDArray[Any] | None = None,
    backend: str = "auto",
    proj: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Press torques (N, n) [Nm] and detector scores z (N,) of N frames in time order.

    tau: (N, n) [Nm]; tare: (n,) or (N, n) [Nm]; t: (N,) [s]; sigma: (n,) torque noise [Nm];
    threshold: detector z of a press (`PressSpec.release`: where it ends); proj: (k, n) [1/Nm]
    signal-subspace projection of the detector (`unitac.models.detector`; None: per joint); episode:
    (N,) recording id (a change restarts the state; so does a time that does not increase);
    backend: ``auto`` (compiled helper when it builds), ``c`` or ``numpy``.
    """
    tau = np.ascontiguousarray(np.atleast_2d(np.asarray(tau, dtype=np.float64)))
    n_rows, n = tau.shape
    tare_a = np.ascontiguousarray(
        np.broadcast_to(np.asarray(tare, dtype=np.float64), tau.shape), dtype=np.float64
    )
    t = np.ascontiguousarray(np.asarray(t, dtype=np.float64).reshape(-1))
    if t.shape != (n_rows,):
        raise ConfigError(f"t has shape {t.shape}, expected ({n_rows},)", field="t")
    sig = np.ascontiguousarray(np.asarray(sigma, dtype=np.float64).reshape(-1))
    if sig.shape != (n,):
        raise ConfigError(f"sigma has shape {sig.shape}, expected ({n},)", field="sigma")
    starts = stream_starts(episode, t)
    pj = None
    if proj is not None:
        pj = np.ascontiguousarray(np.asarray(proj, dtype=np.float64))
        if pj.ndim != 2 or pj.shape[1] != n or not 1 <= pj.shape[0] <= n:
            raise ConfigError(
                f"proj has shape {pj.shape}, expected (k, {n}), 1 <= k <= {n}", field="proj"
            )
    # the kernel reads k rows of an (n, n) buffer; k = 0: per joint
    pbuf = np.zeros((n, n))
    if pj is not None:
        pbuf[: pj.shape[0]] = pj
    teff = np.empty_like(tau)
    z = np.empty(n_rows)
    ps = np.zeros(state_size(n))
    lib = None
    if backend != "numpy":
        from ._fastmlp import load_library

        lib = load_library()
        if lib is None and backend == "c":
            raise ConfigError(
                "backend 'c' was asked for but the kernel cannot be built", field="backend"
            )
    if lib is not None and n_rows:
        k_rows = 0.0 if pj is None else float(pj.shape[0])
        prm = np.array(
            [
                *(threshold, spec.smooth_s, spec.reset_k, float(spec.max_frames), k_rows),
                *(spec.release, spec.drop, spec.ring, spec.ring_s, spec.settle_s),
            ]
        )
        lib.ut_press_batch(
            tau.ctypes.data,
            tare_a.ctypes.data,
            t.ctypes.data,
            starts.ctypes.data,
            n_rows,
            n,
            sig.ctypes.data,
            pbuf.ctypes.data,
            prm.ctypes.data,
            ps.ctypes.data,
            teff.ctypes.data,
            z.ctypes.data,
        )
        return teff, z
    for i in range(n_rows):
        if starts[i]:
            ps[:PS_HDR] = 0.0
        z[i] = press_step_numpy(ps, tau[i], tare_a[i], sig, float(t[i]), threshold, spec, pj)
        teff[i] = ps[PS_HDR + 2 * n :]
    return teff, z
