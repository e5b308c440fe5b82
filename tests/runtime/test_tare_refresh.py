"""The tare is taken again from still, untouched windows (`TareRefresh`,
``SensorOptions.tare_refresh_s``): after a body motion a stance creeps for far longer than any
re-tare waits, so a tare taken once after the motion goes stale; presses never enter it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.errors import ConfigError
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.filters import NoFilter
from unitac.runtime.network import Detector
from unitac.runtime.sensor_options import SensorOptions
from unitac.runtime.tare import TareRefresh
from unitac.types import JointFrame

N = 7
NAMES = [f"j{i}" for i in range(N)]
SIGMA = 0.2  # torque noise [Nm]
RATE = 60.0  # [Hz]
PUSH = np.linspace(2.0, -2.0, N)  # a press: ~10 sigma on the outer joints [Nm]


def _sensor(**kw: object) -> TouchSensor:
    det = Detector(sigma=np.full(N, SIGMA), threshold=3.0, slope=6.0)  # rest p < 0.01
    spec = replace(
        make_spec(N, seed=4, heads=("point",), features=("tau_minus_tare", "q")), detector=det
    )
    return TouchSensor(spec, joint_names=NAMES, filter=NoFilter(), **kw)  # type: ignore[arg-type]


def _creeping_stance(
    rng: np.random.Generator, seconds: float, *, creep: float = 0.06
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame times (T,) [s], torques (T, N) [Nm] and the true rest (T, N) [Nm] of a stance after
    a body shift: a decaying sway (1.8 Hz, 3 Nm, time constant 0.6 s) and then a creep of
    `creep` [Nm/s] along a twist direction (the simulated Spot after a sidepass: 0.02-0.1
    Nm/s for a minute), plus white noise."""
    t = np.arange(0.0, seconds, 1 / RATE)
    twist = np.array([1.0, -1.0, -1.0, 1.0, 0.5, -0.5, 0.0])
    rest = rng.normal(0.0, 5.0, N) + t[:, None] * creep * twist
    sway = 3.0 * np.exp(-t / 0.6) * np.sin(2 * np.pi * 1.8 * t)
    tau = rest + sway[:, None] * twist[::-1] + rng.normal(0.0, SIGMA, (t.size, N))
    return t, tau, rest


def _presses(t: np.ndarray, starts: list[float], hold_s: float = 0.8) -> np.ndarray:
    """Planted press torques (T, N) [Nm]: 0.2 s ramps, `hold_s` [s] holds of `PUSH`."""
    out = np.zeros((t.size, N))
    for s in starts:
        a = np.clip((t - s) / 0.2, 0.0, 1.0) * np.clip((s + 0.4 + hold_s - t) / 0.2, 0.0, 1.0)
        out += a[:, None] * PUSH
    return out


def _run(s: TouchSensor, t: np.ndarray, tau: np.ndarray) -> tuple[list[float], list[tuple]]:
    """Contact probability per estimate and the touch events (kind, t [s])."""
    q = np.zeros(N)
    probs: list[float] = []
    events: list[tuple] = []
    for k in range(t.size):
        est = s.update(JointFrame(float(t[k]), q, tau[k]))
        if est is not None:
            probs.append(est.in_contact)
        if s.event is not None:
            events.append((s.event.kind, round(s.event.t, 6)))
    return probs, events


def test_a_refreshed_tare_follows_the_creep_after_a_shift_and_one_taken_once_does_not() -> None:
    rng = np.random.default_rng(17)
    t, tau, rest = _creeping_stance(rng, 40.0)
    starts = [float(x) for x in np.arange(5.0, 38.0, 3.0)]  # a press every 3 s
    tau = tau + _presses(t, starts)
    # both re-tared right after the shift, with the steadiness check (they wait for the sway)
    once, refreshed = _sensor(), _sensor(tare_refresh_s=0.5)
    p_once, ev_once = _run(once, t, tau)
    p_ref, ev_ref = _run(refreshed, t, tau)
    assert once.tare is not None and refreshed.tare is not None
    assert once.tare_slides > 0  # the sway was waited for
    end = rest[-1]
    # taken once: 2 Nm off after ~38 s of creep (a contact-level offset); refreshed: in the noise
    assert np.max(np.abs(once.tare - end)) > 1.5
    assert np.max(np.abs(refreshed.tare - end)) < 0.25
    assert refreshed.tare_refreshes > 5 and once.tare_refreshes == 0
    # every press is one touch with refresh; the stale tare merges them into endless ones
    assert [k for k, _ in ev_ref].count("start") == len(starts)
    assert [k for k, _ in ev_once].count("start") < len(starts)
    assert np.mean(p_once[-int(2 * RATE) :]) > 0.5  # reads the creep as a touch
    assert np.mean(p_ref[-int(0.3 * RATE) :]) < 0.1  # between the last presses: rest


def test_a_press_never_enters_the_refreshed_tare() -> None:
    rng = np.random.default_rng(18)
    t, tau, _ = _creeping_stance(rng, 20.0, creep=0.0)
    starts = [4.0, 4.55, 9.0]  # the second one starts inside the window after the first
    tau = tau + _presses(t, starts, hold_s=3.0)
    s = _sensor(tare_refresh_s=0.5)
    tares: list[np.ndarray] = []
    q = np.zeros(N)
    for k in range(t.size):
        s.update(JointFrame(float(t[k]), q, tau[k]))
        if s.tare is not None:
            tares.append(s.tare)
    quiet = tau[(t > 2.5) & (t < 3.9)].mean(axis=0)
    # at no frame is the tare more than the noise away from the rest (no press absorbed)
    assert max(float(np.max(np.abs(x - quiet))) for x in tares) < 0.25
    assert s.tare_refreshes > 0


def test_a_press_while_the_stance_settles_after_an_action_gets_no_estimate() -> None:
    """After an action the sensor re-tares (no estimates until a steady window is in): a press
    in the sway is missed, never decided on a stale tare."""
    rng = np.random.default_rng(19)
    t, tau, _ = _creeping_stance(rng, 10.0, creep=0.0)
    tau = tau + _presses(t, [1.0], hold_s=0.6)
    s = _sensor(tare_refresh_s=0.5, tare_s=0.5)
    q = np.zeros(N)
    seen: list[float] = []
    for k in range(t.size):
        est = s.update(JointFrame(float(t[k]), q, tau[k]))
        assert s.event is None or s.event.t > 2.2  # no touch event of the press
        if est is not None:
            seen.append(float(t[k]))
    assert seen and seen[0] > 2.2  # the first tare waited for the sway and the press to end
    assert s.tare is not None


def test_a_settled_rest_gives_the_same_touches_with_and_without_the_refresh() -> None:
    """Fixed-base (FR3-like) rest that does not creep: the refresh changes no touch event."""
    rng = np.random.default_rng(20)
    t = np.arange(0.0, 30.0, 1 / RATE)
    tau = rng.normal(0.0, 5.0, N) + rng.normal(0.0, SIGMA, (t.size, N))
    tau = tau + _presses(t, [3.0, 7.0, 9.5, 15.0, 22.0], hold_s=1.0)
    s0, s1 = _sensor(), _sensor(tare_refresh_s=0.5)
    _, ev0 = _run(s0, t, tau)
    _, ev1 = _run(s1, t, tau)
    assert s1.tare_refreshes > 10
    assert [k for k, _ in ev0].count("start") == 5
    assert [k for k, _ in ev1] == [k for k, _ in ev0]
    assert np.allclose([x for _, x in ev1], [x for _, x in ev0], atol=0.05)


def test_an_unsteady_window_or_a_posture_move_is_not_a_tare() -> None:
    r = TareRefresh(2, window_s=0.5, quiet_s=0.0, guard_s=0.0, steady=1.5, sigma=np.ones(2))
    q = np.zeros(2)
    rng = np.random.default_rng(21)
    out = None
    for k in range(40):  # a ramp of 10 sigma across the window: not steady
        tau = np.array([10.0 * k / 40, 0.0]) + rng.normal(0.0, 1.0, 2)
        out = out or r.step(k / 60, q, tau, rest=True)
    assert out is None and r.unsteady >= 1
    r.hold()
    for k in range(40):  # the posture moves by 0.05 rad: each move restarts the window
        out = out or r.step(1.0 + k / 60, q + 0.05 * (k % 2), rng.normal(0.0, 1.0, 2), rest=True)
    assert out is None and r.refreshes == 0
    for k in range(40):  # still and steady: a tare, the window's mean
        tau = np.array([3.0, -1.0]) + rng.normal(0.0, 1.0, 2)
        out = out or r.step(2.0 + k / 60, q, tau, rest=True)
    assert out is not None and r.refreshes == 1
    assert np.allclose(out[0], [3.0, -1.0], atol=0.6) and np.allclose(out[1], q)


def test_tare_refresh_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="tare_refresh_s"):
        SensorOptions(tare_refresh_s=0.0)
    with pytest.raises(ConfigError, match="tare_refresh_quiet_s"):
        SensorOptions(tare_refresh_quiet_s=-1.0)
    with pytest.raises(ConfigError, match="tare_refresh_guard_s"):
        SensorOptions(tare_refresh_guard_s=-0.1)
    with pytest.raises(ConfigError, match="tare_refresh_rate"):
        SensorOptions(tare_refresh_rate=0.0)
    with pytest.raises(ConfigError, match="tare_refresh_steady"):
        SensorOptions(tare_refresh_steady=0.0)


def test_a_replay_of_the_frames_refreshes_the_same_tares() -> None:
    """Live == offline: the refresh depends on the frames only (their times, not a clock), so
    the recorded frames played again through a new sensor give the same tares and events."""
    rng = np.random.default_rng(22)
    t, tau, _ = _creeping_stance(rng, 20.0)
    tau = tau + _presses(t, [5.0, 8.0, 11.0, 14.0])
    q = np.zeros(N)
    runs = []
    for _ in range(2):
        s = _sensor(tare_refresh_s=0.5)
        tares, events = [], []
        for k in range(t.size):
            s.update(JointFrame(float(t[k]), q, tau[k]))
            tares.append(s.tare if s.tare is not None else np.full(N, np.nan))
            if s.event is not None:
                events.append((s.event.kind, s.event.t))
        runs.append((np.array(tares), events, s.tare_refreshes))
    assert runs[0][2] > 3
    assert np.array_equal(runs[0][0], runs[1][0], equal_nan=True)
    assert runs[0][1] == runs[1][1]


def test_a_light_touch_the_detector_misses_enters_the_tare_only_at_the_creep_rate() -> None:
    rng = np.random.default_rng(23)
    t = np.arange(0.0, 12.0, 1 / RATE)
    rest = rng.normal(0.0, 5.0, N)
    light = np.zeros(N)
    light[:2] = 0.6  # 3 sigma on two joints: below the detector's threshold
    held = (t >= 4.0) & (t < 5.5)
    tau = rest + held[:, None] * light + rng.normal(0.0, SIGMA, (t.size, N))
    moved = {}
    for rate in (0.15, 1000.0):
        s = _sensor(tare_refresh_s=0.5, tare_refresh_rate=rate)
        probs, events = _run(s, t, tau)
        if rate < 1.0:  # never seen as a touch, nor its release (unbounded, that may be)
            assert events == [] and float(np.mean(probs)) < 0.1
        k = int(5.5 * RATE)  # the tare at the release: how much of the touch it took in
        s2 = _sensor(tare_refresh_s=0.5, tare_refresh_rate=rate)
        _run(s2, t[:k], tau[:k])
        assert s2.tare is not None
        moved[rate] = float(np.max(s2.tare[:2] - rest[:2]))
    assert moved[1000.0] > 0.5  # unbounded, the refresh takes the held touch in
    # bounded: the rate times the hold and one refresh period before it (~1.1 s), + noise
    assert moved[0.15] < 0.15 * (1.5 + 1.1) + 0.05
