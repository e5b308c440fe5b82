"""Region probabilities from a planted error model, confidence-gated dispatch, reliability, and
the calibration measured from held-out recordings and stored in a bundle."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.confidence import RegionConfidence, reliability
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import DispatchSettings, parse_region_map
from unitac.errors import ConfigError
from unitac.robots.model import RobotModel
from unitac.runtime.confidence import Calibration
from unitac.types import FloatArray, TouchEvent

MAP = """
robot: two_link
regions:
  - name: near
    link: l1
    box: {min: [0.0, -0.1, -0.1], max: [0.25, 0.1, 0.1]}
    action: wave
  - name: far
    link: l1
    box: {min: [0.25, -0.1, -0.1], max: [0.6, 0.1, 0.1]}
    action: beep
"""
Q = np.array([0.0])
NEAR = np.array([0.1, 0.0, 0.14])


def _planted(n_ok: int, n_off: int, shift: FloatArray, *, q: bool = False) -> Calibration:
    """Held-out estimates all along the link; n_ok of every n_ok + n_off are exact, the rest
    were really `shift` [m] away (base frame)."""
    xs = np.linspace(0.05, 0.45, 40)
    p_est, p_true, ep = [], [], []
    for i, x in enumerate(xs):
        for j in range(n_ok + n_off):
            p = np.array([x, 0.0, 0.14])
            p_est.append(p)
            p_true.append(p + (shift if j >= n_ok else 0.0))
            ep.append(i)
    m = len(p_est)
    return Calibration(
        np.array(p_est),
        np.array(p_true),
        np.array(ep),
        k=n_ok + n_off,
        q=np.zeros((m, 1)) if q else None,
    )


@pytest.mark.parametrize("link_frame", [False, True])
def test_region_probabilities_follow_the_planted_errors(
    two_link: RobotModel, link_frame: bool
) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    conf = RegionConfidence(cls, _planted(3, 1, np.array([0.3, 0.0, 0.0]), q=link_frame))
    # an estimate at x = 0.1 (near): 3 of 4 such estimates were right, 1 was 0.3 m further out
    pr = conf.region_probs(NEAR, Q)
    assert pr["near"] == pytest.approx(0.75) and pr["far"] == pytest.approx(0.25)
    # the error model moves with the link: the link turned by 90 degrees, the same estimate
    # on it (x -> y) gets the same probabilities
    if link_frame:
        q90 = np.array([np.pi / 2])
        p90 = np.array([0.0, 0.1, 0.14])
        assert conf.region_probs(p90, q90) == pytest.approx(pr)
    # errors that leave the robot's regions altogether: the rest is "no region"
    off = RegionConfidence(cls, _planted(1, 1, np.array([0.0, 0.0, 1.0])))
    pr_off = off.region_probs(NEAR, Q)
    assert pr_off == pytest.approx({"near": 0.5})
    # a sensor without error: the point's own region, p = 1
    exact = RegionConfidence(cls, Calibration.exact())
    assert exact.region_probs(NEAR, Q) == {"near": 1.0}


class Planted:
    """Region probabilities chosen by the test, one per call, in order."""

    def __init__(self, seq: list[Mapping[str, float]]) -> None:
        self.seq = list(seq)

    def region_probs(
        self, point: FloatArray, q: FloatArray, label: str | None
    ) -> Mapping[str, float]:
        return self.seq.pop(0) if len(self.seq) > 1 else self.seq[0]


class Recorder:
    def __init__(self) -> None:
        self.started: list[ActionSpec] = []

    def start(self, action: ActionSpec, t: float) -> float:
        self.started.append(action)
        return 0.0

    def busy(self, t: float) -> bool:
        return False


def _press(
    two_link: RobotModel,
    seq: list[Mapping[str, float]],
    *,
    thr: float = 0.8,
    t0: float = 0.0,
    frames: int = 9,
) -> tuple[Dispatcher, Recorder]:
    ex = Recorder()
    settings = DispatchSettings(confirm_s=0.25, sustain_s=0.25, min_confidence=thr, cooldown_s=0)
    d = Dispatcher(
        parse_region_map(MAP).bind(two_link), ex, settings=settings, confidence=Planted(seq)
    )
    d.handle(TouchEvent("start", t0, "l1", NEAR), Q)
    for k in range(1, frames + 1):  # 30 Hz frames
        d.observe(t0 + k / 30, NEAR, "l1", Q)
    d.handle(TouchEvent("end", t0 + (frames + 3) / 30, "l1", NEAR), Q)
    return d, ex


def test_a_sure_press_fires(two_link: RobotModel) -> None:
    d, ex = _press(two_link, [{"far": 0.9, "near": 0.05}])
    assert [a.name for a in ex.started] == ["beep"]
    assert d.dispatched[0].confidence == pytest.approx(0.9)


def test_an_unsure_press_is_logged_and_fires_nothing(
    two_link: RobotModel, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="unitac.behaviors"):
        d, ex = _press(two_link, [{"far": 0.6, "near": 0.3}])
    assert ex.started == []
    (dec,) = d.decisions
    assert dec.reason == "unsure" and dec.region == "far"
    assert dec.confidence == pytest.approx(0.6)
    # decided when the touch ended, and it says which touch it was about
    assert dec.t >= 0.3 and dec.t_touch == 0.0
    assert "unsure" in caplog.text
    # the same press acts when the map accepts less certainty
    _, ex2 = _press(two_link, [{"far": 0.6, "near": 0.3}], thr=0.55)
    assert [a.name for a in ex2.started] == ["beep"]


def test_confidence_must_be_sustained_not_a_spike(two_link: RobotModel) -> None:
    # one frame at 0.95 among frames at 0.5: the mean over sustain_s stays below 0.8
    seq: list[Mapping[str, float]] = [{"far": 0.5}] * 5 + [{"far": 0.95}] + [{"far": 0.5}] * 5
    d, ex = _press(two_link, seq)
    assert ex.started == [] and d.decisions[-1].reason == "unsure"
    # a press that becomes sure later in the touch fires then, on its later frames
    late: list[Mapping[str, float]] = [{"near": 0.2}] * 4 + [{"far": 0.95}] * 20
    d2, ex2 = _press(two_link, late, frames=20)
    assert [a.name for a in ex2.started] == ["beep"] and d2.dispatched[0].t > 0.25


def test_sure_of_no_region_is_unmapped(two_link: RobotModel) -> None:
    d, ex = _press(two_link, [{"near": 0.05}])
    assert ex.started == [] and d.decisions[-1].reason == "unmapped"


def test_bad_threshold_is_refused(two_link: RobotModel) -> None:
    with pytest.raises(ConfigError, match="min_confidence"):
        Dispatcher(
            parse_region_map(MAP).bind(two_link),
            Recorder(),
            settings=DispatchSettings(min_confidence=1.5),
        )
    with pytest.raises(ConfigError, match=r"dispatch.min_confidence: must be a probability"):
        parse_region_map(MAP.replace("regions:", "dispatch: {min_confidence: 0}\nregions:"))


def test_reliability_of_calibrated_and_overconfident_predictions() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(0.5, 1.0, 4000)
    right = rng.uniform(size=p.size) < p
    probs = [{"a": float(x), "b": float(1 - x)} for x in p]
    truth: list[str | None] = ["a" if r else "b" for r in right]
    good = reliability(probs, truth)
    assert good["ece"] < 0.03
    # the same predictions when the truth is right only half the time: far off
    coin = ["a" if r else "b" for r in rng.uniform(size=p.size) < 0.5]
    bad = reliability(probs, list(coin))
    assert bad["ece"] > 0.15
    assert good["gates"]["0.9"]["accuracy"] > 0.9  # type: ignore[index]


def test_calibration_round_trips_through_a_bundle(tmp_path: Path) -> None:
    from unitac.models.bundle import Bundle

    cal = _planted(2, 1, np.array([0.1, 0.0, 0.0]), q=True)
    b = Bundle({"format": "x"}, {})
    assert Calibration.from_bundle(b) is None
    cal.store(b)
    back = Calibration.from_bundle(b)
    assert back is not None and back.k == cal.k
    np.testing.assert_allclose(back.residuals, cal.residuals, atol=1e-6)
    assert back.q is not None and back.q.shape == (cal.p_est.shape[0], 1)
    both = cal.merged(_planted(1, 1, np.array([0.0, 0.2, 0.0]), q=True))
    assert both.p_est.shape[0] == cal.p_est.shape[0] + 80 and both.q is not None
    np.testing.assert_allclose(both.residuals[-1], [0.0, 0.2, 0.0])
    b.config["calibration"]["version"] = 9
    with pytest.raises(Exception, match="calibration version 9 not supported"):
        Calibration.from_bundle(b)


def test_release_frames_decide_nothing(two_link: RobotModel) -> None:
    # unsure while pressed (p 0.5), then the release: contact falls from 1 to 0.6 while the
    # drifting estimate looks sure of "near"; those frames must not fire it
    ex = Recorder()
    settings = DispatchSettings(confirm_s=0.25, sustain_s=0.25, min_confidence=0.8)
    seq: list[Mapping[str, float]] = [{"far": 0.5}] * 12 + [{"near": 0.99}] * 12
    d = Dispatcher(
        parse_region_map(MAP).bind(two_link), ex, settings=settings, confidence=Planted(seq)
    )
    d.handle(TouchEvent("start", 0.0, "l1", NEAR), Q)
    for k in range(1, 24):
        contact = 1.0 if k < 12 else 0.7
        d.observe(k / 30, NEAR, "l1", Q, contact=contact)
    assert not d.deciding  # released: no region probabilities wanted any more
    d.handle(TouchEvent("end", 0.9, "l1", NEAR), Q)
    assert ex.started == [] and d.decisions[-1].reason == "unsure"
