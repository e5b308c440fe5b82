"""The tare follows the rest torques between touches (`RestTracker`): a standing robot's rest
torques creep (the simulated Spot's by ~0.005 Nm/s), and a tare taken once goes stale; touches,
their release and posture moves never enter it."""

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
from unitac.runtime.tare import RestTracker
from unitac.types import JointFrame

N = 7
NAMES = [f"j{i}" for i in range(N)]
SIGMA = 0.2  # torque noise [Nm]
RATE = 30.0  # [Hz]


def _sensor(**kw: object) -> TouchSensor:
    det = Detector(sigma=np.full(N, SIGMA), threshold=2.2, slope=6.0)
    spec = replace(
        make_spec(N, seed=4, heads=("point",), features=("tau_minus_tare", "q")), detector=det
    )
    return TouchSensor(spec, joint_names=NAMES, filter=NoFilter(), **kw)  # type: ignore[arg-type]


def _creeping_rest(rng: np.random.Generator, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame times (T,) [s] and torques (T, N) [Nm]: a rest that creeps at 0.006 Nm/s along a
    fixed direction (up to 0.54 Nm in 90 s), plus white noise."""
    t = np.arange(0.0, seconds, 1 / RATE)
    rest = rng.normal(0.0, 5.0, N)
    creep = np.linspace(-1.0, 1.0, N) * 0.006
    tau = rest + t[:, None] * creep + rng.normal(0.0, SIGMA, (t.size, N))
    return t, tau


def _run(s: TouchSensor, t: np.ndarray, tau: np.ndarray, q: np.ndarray) -> list[float]:
    probs = []
    for k in range(t.size):
        est = s.update(JointFrame(float(t[k]), q, tau[k]))
        if est is not None:
            probs.append(est.in_contact)
    return probs


def test_the_tare_follows_a_creeping_rest_and_the_robot_stays_untouched() -> None:
    rng = np.random.default_rng(7)
    t, tau = _creeping_rest(rng, 90.0)
    q = np.zeros(N)
    tracked, fixed = _sensor(rest_track_s=5.0), _sensor()
    p_tracked = _run(tracked, t, tau, q)
    p_fixed = _run(fixed, t, tau, q)
    true_rest = tau[-60:].mean(axis=0)  # the last 2 s
    assert tracked.tare is not None and fixed.tare is not None
    # taken once, the tare is ~0.5 Nm off on the outer joints after 90 s; followed, it is not
    assert np.max(np.abs(fixed.tare - true_rest)) > 0.4
    assert np.max(np.abs(tracked.tare - true_rest)) < 0.12
    assert tracked.rest_updates > 0.9 * t.size and fixed.rest_updates == 0
    # the stale tare reads as a touch by the end, the followed one never
    assert np.mean(p_fixed[-300:]) > 0.25
    assert np.mean(p_tracked[-300:]) < 0.05 and max(p_tracked) < 0.4


def test_a_touch_and_its_release_never_enter_the_tare() -> None:
    rng = np.random.default_rng(8)
    t, tau = _creeping_rest(rng, 30.0)
    push = np.linspace(2.0, -2.0, N)  # a touch: ~10 sigma on the outer joints
    during = (t >= 10.0) & (t < 25.0)  # a long, steady press (15 s)
    tau[during] += push
    s = _sensor(rest_track_s=5.0)
    probs = _run(s, t, tau, np.zeros(N))
    assert s.tare is not None
    before = s.rest_updates
    # the press is seen for its whole length (not tared away)
    k0, k1 = int(10.5 * RATE), int(24.5 * RATE)
    assert min(probs[k0 - 15 : k1 - 15]) > 0.9  # probs start after the 0.5 s tare window
    rest_now = tau[-30:].mean(axis=0)
    assert np.max(np.abs(s.tare - rest_now)) < 0.25
    assert before > 0


def test_a_posture_move_restarts_the_quiet_time() -> None:
    tr = RestTracker(2, time_s=1.0, quiet_s=0.5, move_rad=0.01)
    tare = np.zeros(2)
    tau = np.ones(2)
    q = np.zeros(2)
    for k in range(30):  # 1 s still: updates after 0.5 s
        tr.step(k / 30, q, tau, tare, rest=True)
    assert tr.updates > 0 and tare[0] > 0.0
    n, held = tr.updates, tare.copy()
    moved = np.array([0.02, 0.0])
    for k in range(30, 44):  # moved: < 0.5 s since the move, no update
        tr.step(k / 30, moved, tau, tare, rest=True)
    assert tr.updates == n and np.array_equal(tare, held)
    tr.step(2.0, moved, tau, tare, rest=False)  # a touch frame
    tr.step(2.4, moved, tau, tare, rest=True)
    assert tr.updates == n
    tr.step(2.6, moved, tau, tare, rest=True)
    assert tr.updates == n + 1
    # the exponential average: one step of dt = 0.2 s with time_s = 1 s
    assert tare[0] == pytest.approx(held[0] + (1.0 - held[0]) * (1.0 - np.exp(-0.2)))


def test_rest_tracking_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="rest_track_s"):
        SensorOptions(rest_track_s=0.0)
    with pytest.raises(ConfigError, match="rest_quiet_s"):
        SensorOptions(rest_quiet_s=-1.0)


def test_the_simulated_spot_creeps_at_rest_and_the_tare_follows() -> None:
    from unitac.robots import load_robot
    from unitac.sources.sim.source import SimSource

    robot = load_robot("spot_arm")
    n = robot.n
    det = Detector(sigma=np.full(n, 0.3), threshold=1.5, slope=6.0)
    spec = replace(
        make_spec(n, seed=4, heads=("point",), features=("tau_minus_tare",)), detector=det
    )
    sim = SimSource(robot, seed=0, instance=0, noise=False)  # ideal sensors: no drift
    names = robot.joint_names
    tracked = TouchSensor(spec, joint_names=names, filter=NoFilter(), rest_track_s=5.0)
    fixed = TouchSensor(spec, joint_names=names, filter=NoFilter())
    frames = [sim.step() for _ in range(int(45 * sim.rate_hz))]
    for f in frames:
        tracked.update(f)
        fixed.update(f)
    rest = np.mean([f.tau for f in frames[-15:]], axis=0)
    assert fixed.tare is not None and tracked.tare is not None
    # the untouched stance's leg torques move by ~0.2 Nm in 45 s (feet creep under its twist)
    assert np.max(np.abs(fixed.tare - rest)[:12]) > 0.15
    assert np.max(np.abs(tracked.tare - rest)[:12]) < 0.04
