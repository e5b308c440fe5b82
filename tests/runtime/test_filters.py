"""Filters: the kernel's incremental filters equal direct references; the paper's EMA is the
windowed EMA; the edge-reset EMA lags less at touch onset for the same steadiness."""

from __future__ import annotations

import numpy as np
import pytest
from runtime_helpers import make_spec

from unitac.errors import ConfigError
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.filters import (
    EmaReset,
    EmaWindow,
    FilterConfig,
    NoFilter,
    OneEuro,
    filter_series,
    measure_step,
    parse_filter,
    step_signal,
)
from unitac.runtime.network import Head, NetworkSpec
from unitac.types import JointFrame


def _identity_sensor(flt: FilterConfig, backend: str) -> TouchSensor:
    """A 'network' that outputs its input: joints 0-2 -> point, joint 3 -> contact logit."""
    eye = np.eye(4, dtype=np.float32)
    spec = NetworkSpec(
        n_joints=4,
        features=("q",),
        in_scale=np.ones(4),
        in_offset=np.zeros(4),
        trunk=(),
        heads=(
            Head("point", eye[:3].copy(), np.zeros(3, np.float32)),
            Head("contact", eye[3:].copy(), np.zeros(1, np.float32)),
        ),
    )
    return TouchSensor(spec, joint_names=["a", "b", "c", "d"], filter=flt, backend=backend)


def _through_sensor(flt: FilterConfig, t: np.ndarray, x: np.ndarray, backend: str) -> np.ndarray:
    """Feed x (T, 4) (point, probability) through the kernel's filter."""
    s = _identity_sensor(flt, backend)
    logit = np.log(np.clip(x[:, 3], 1e-9, 1 - 1e-9) / np.clip(1 - x[:, 3], 1e-9, 1))
    out = []
    for i in range(t.shape[0]):
        q = np.array([x[i, 0], x[i, 1], x[i, 2], logit[i]])
        est = s.update(JointFrame(float(t[i]), q, np.zeros(4)))
        assert est is not None
        out.append([*est.p_contact, est.in_contact])
    return np.array(out)


@pytest.mark.parametrize(
    "flt", [EmaWindow(), EmaReset(), OneEuro(min_cutoff=3.0, beta=2.0), NoFilter()]
)
@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_kernel_filter_equals_reference(flt: FilterConfig, backend: str) -> None:
    t, x = step_signal(rate_hz=500.0, seed=3, n_before=150, n_after=250)
    x[:, :3] = x[:, :3].astype(np.float32)  # the identity net is float32
    ref = filter_series(flt, t, x)
    got = _through_sensor(flt, t, x, backend)
    assert np.max(np.abs(got[:, :3] - ref[:, :3])) < 1e-6
    assert np.max(np.abs(got[:, 3] - ref[:, 3])) < 1e-6


def test_paper_ema_is_pandas_ewm_over_the_last_40() -> None:
    pd = pytest.importorskip("pandas", reason="needs the dev extra")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(120, 4))
    y = filter_series(EmaWindow(alpha=0.1, window=40), np.arange(120.0), x)
    for i in (0, 5, 39, 40, 41, 119):
        win = pd.DataFrame(x[max(0, i - 39) : i + 1])
        expect = win.ewm(alpha=0.1, adjust=True).mean().iloc[-1].to_numpy()
        assert np.allclose(y[i], expect, atol=1e-12)


def test_ema_window_forgets_beyond_40_frames() -> None:
    """A spike older than the window has no weight at all (a plain EMA would keep 0.9^k)."""
    x = np.zeros((100, 4))
    x[10] = 1.0
    y = filter_series(EmaWindow(), np.arange(100.0), x)
    assert y[49, 0] > 0.0
    assert y[50, 0] == 0.0


def test_edge_reset_lags_less_for_the_same_steadiness() -> None:
    ema = measure_step(EmaWindow(), rate_hz=1000.0, seed=1)
    reset = measure_step(EmaReset(), rate_hz=1000.0, seed=1)
    raw = measure_step(NoFilter(), rate_hz=1000.0, seed=1)
    # the paper's EMA needs ~20 frames to reach 90 % of a step; the edge reset 1-2 frames
    assert 15 <= ema.lag_frames <= 30
    assert reset.lag_frames <= 3
    # steady state: both smooth the same way (same weights once the window is full)
    assert reset.jitter == pytest.approx(ema.jitter, rel=1e-6)
    assert ema.jitter < 0.5 * raw.jitter


def test_filter_config_errors_name_the_problem() -> None:
    with pytest.raises(ConfigError, match=r"alpha=1.5 must be in \(0, 1\]"):
        EmaWindow(alpha=1.5)
    with pytest.raises(ConfigError, match="window=0 must be an integer >= 1"):
        EmaWindow(window=0)
    with pytest.raises(ConfigError, match=r"need 0 <= off < on <= 1, got off=0\.7, on=0\.6"):
        EmaReset(off=0.7)
    with pytest.raises(ConfigError, match="one-euro needs min_cutoff > 0"):
        OneEuro(min_cutoff=0.0)
    with pytest.raises(
        ConfigError,
        match=r"unknown filter 'kalman'; valid filters: \['ema', 'ema-reset', 'one-euro', 'none'\]",
    ):
        parse_filter("kalman")
    assert parse_filter("ema-reset") == EmaReset()


def test_filters_keep_state_per_sensor() -> None:
    """Two sensors on one network do not share filter state."""
    spec = make_spec(4, seed=0, hidden=(16,))
    a = TouchSensor(spec, joint_names=list("abcd"))
    b = TouchSensor(spec, joint_names=list("abcd"))
    rng = np.random.default_rng(0)
    for i in range(10):
        a.update(JointFrame(float(i), rng.normal(size=4), rng.normal(size=4)))
    q, tau = np.ones(4), np.ones(4)
    ea = a.update(JointFrame(20.0, q, tau))
    eb = b.update(JointFrame(20.0, q, tau))
    assert ea is not None and eb is not None
    assert not np.allclose(ea.p_contact, eb.p_contact)


def test_sensor_events_equal_the_detector_on_its_estimates() -> None:
    """The sensor skips the detector on frames that cannot change it; nothing is lost."""
    from unitac.runtime.events import EventConfig, TouchEventDetector

    cfg = EventConfig(dwell_on=0.004, dwell_off=0.006, move_dwell=0.003)
    s = TouchSensor(
        _identity_sensor(NoFilter(), "auto").spec,
        joint_names=["a", "b", "c", "d"],
        filter=NoFilter(),
        events=cfg,
    )
    det = TouchEventDetector(cfg)
    rng = np.random.default_rng(5)
    prob = np.clip(np.repeat(rng.uniform(0, 1, 400), 5) + rng.normal(0, 0.1, 2000), 1e-6, 1 - 1e-6)
    got, ref = [], []
    for i, pr in enumerate(prob):
        q = np.array([0.1, 0.2, 0.3, np.log(pr / (1 - pr))])
        est = s.update(JointFrame(0.001 * i, q, np.zeros(4)))
        assert est is not None
        if s.event is not None:
            got.append((s.event.kind, s.event.t))
        ev = det.update(est.t, est.in_contact, est.region, est.p_contact)
        if ev is not None:
            ref.append((ev.kind, ev.t))
    assert len(ref) > 10
    assert got == ref
