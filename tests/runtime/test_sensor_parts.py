"""The parts `TouchSensor` is built from: `Tare` (the tare state machine), `SensorOptions` (its
options, validated once) and the event detector's `would_change` (the hot path's skip)."""

from __future__ import annotations

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.errors import ConfigError
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.events import EventConfig, TouchEventDetector
from unitac.runtime.filters import NoFilter
from unitac.runtime.sensor_options import SensorOptions
from unitac.runtime.tare import TARE_MIN_FRAMES, Tare
from unitac.types import JointFrame

N = 3


def _tare(**kw: object) -> Tare:
    args: dict[str, object] = {"tare_s": 0.1, "steady": 1.5, "max_s": 1.0, "sigma": None}
    args.update(kw)
    return Tare(N, needed=True, **args)  # type: ignore[arg-type]


def test_a_steady_window_gives_its_mean_and_its_posture() -> None:
    rng = np.random.default_rng(0)
    rest = np.array([1.0, -2.0, 3.0])
    tare = _tare()
    q = np.array([0.1, 0.2, 0.3])
    out = None
    k = 0
    while out is None:
        out = tare.add(k / 100.0, rest + rng.normal(0.0, 0.01, N), q)
        k += 1
    assert k == 11  # frames at 0 ... 0.1 s
    np.testing.assert_allclose(out, rest, atol=0.02)
    assert tare.slides == 0 and tare.frames == 11
    np.testing.assert_array_equal(tare.q, q)
    tare.accept(tare.q.copy())
    assert not tare.needed


def test_a_ramp_slides_the_window_until_max_s() -> None:
    tare = _tare(sigma=np.full(N, 0.01))
    out = None
    k = 0
    while out is None:
        t = k / 100.0
        out = tare.add(t, np.full(N, 5.0 * t), np.zeros(N))  # drifts 50 sigma per second
        k += 1
    assert tare.slides > 0
    assert (k - 1) / 100.0 >= 1.0  # kept only at max_s
    assert tare.drift() == 0.0  # the kept window is cleared


def test_drift_is_in_noise_units_and_restart_clears_the_window() -> None:
    tare = _tare(sigma=np.full(N, 0.5), tare_s=10.0)
    for k in range(TARE_MIN_FRAMES):
        tare.add(k * 0.01, np.full(N, 0.0 if k < TARE_MIN_FRAMES // 2 else 1.0), np.zeros(N))
    assert tare.drift() == pytest.approx(2.0)  # halves 1 Nm apart, sigma 0.5 Nm
    tare.restart()
    assert tare.needed and tare.drift() == 0.0


def test_moved_compares_with_the_tare_posture() -> None:
    tare = _tare()
    tare.accept(np.zeros(N))
    assert not tare.moved(np.array([0.0, 0.04, 0.0]), 0.05)
    assert tare.moved(np.array([0.0, -0.06, 0.0]), 0.05)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"cache_tol": 0.0}, "cache_tol"),
        ({"tare_steady": 0.0}, "tare_steady"),
        ({"tare_s": 2.0, "tare_max_s": 1.0}, "tare_max_s"),
        ({"retare_move": 0.005}, "retare_move"),
    ],
)
def test_options_are_validated_once_with_their_field(kw: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=field) as e:
        SensorOptions(**kw)  # type: ignore[arg-type]
    assert e.value.field == field


def test_options_and_keywords_give_the_same_sensor() -> None:
    spec = make_spec(4, seed=1, hidden=(8,))
    names = ["a", "b", "c", "d"]
    opts = SensorOptions(filter=NoFilter(), events=EventConfig(on=0.3, off=0.2), tare_s=0.2)
    a = TouchSensor(spec, joint_names=names, options=opts)
    b = TouchSensor(spec, joint_names=names, filter=NoFilter(), events=opts.events, tare_s=0.2)
    c = TouchSensor(
        spec,
        joint_names=names,
        options=SensorOptions(tare_s=0.9),
        filter=NoFilter(),
        events=opts.events,
        tare_s=0.2,
    )  # keywords override the options
    assert a.options == b.options == c.options
    rng = np.random.default_rng(3)
    events = 0
    for k in range(50):
        f = JointFrame(k * 0.01, rng.normal(size=4), rng.normal(size=4))
        ea, eb, ec = a.update(f), b.update(f), c.update(f)
        assert (ea is None) == (eb is None) == (ec is None)
        if ea is not None and eb is not None and ec is not None:
            assert ea.in_contact == eb.in_contact == ec.in_contact
        kinds = [None if s.event is None else (s.event.kind, s.event.t) for s in (a, b, c)]
        assert kinds[0] == kinds[1] == kinds[2]
        events += kinds[0] is not None
    assert events > 0


def test_would_change_is_false_only_when_update_would_do_nothing() -> None:
    rng = np.random.default_rng(7)
    det = TouchEventDetector(EventConfig(dwell_on=0.02, dwell_off=0.02, move_dwell=0.02))
    idle = 0
    t = 0.0
    for _ in range(3000):
        t += 0.01
        prob = float(rng.choice([0.1, 0.5, 0.9]))
        region = str(rng.choice(["a", "b"])) if rng.random() < 0.3 else "a"
        if not det.would_change(prob, region):
            idle += 1
            state = dict(vars(det))
            assert det.update(t, prob, region, np.zeros(3)) is None
            assert vars(det) == state  # nothing changed
        else:
            det.update(t, prob, region, np.zeros(3))
    assert idle > 300  # both branches were taken
    det.reset()
    assert not det.would_change(0.1, None)
    assert det.would_change(0.9, None)
