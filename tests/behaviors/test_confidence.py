"""Region probabilities from a planted error model, confidence-gated dispatch, reliability, and
the calibration measured from held-out recordings and stored in a bundle."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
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
    assert len(d.decisions) == 1 and d.decisions[0].t >= 9 / 30  # decided at the end
    # sure of no region early in the press, sure of "far" later: the touch is still being
    # decided, and fires then (the early frames are the least accurate)
    late: list[Mapping[str, float]] = [{"near": 0.05}] * 10 + [{"far": 0.95}] * 20
    d2, ex2 = _press(two_link, late, frames=25)
    assert [a.name for a in ex2.started] == ["beep"] and len(d2.decisions) == 1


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


def _noisy_pairs(
    n: int, sigma: float, seed: int
) -> tuple[FloatArray, FloatArray, list[str | None]]:
    """Touches on top of the link (x in 0.1..0.4 m); a sensor whose estimate is off along the
    link by N(0, sigma) [m]. Returns p_est, p_true (n, 3) [m] and the true regions."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.1, 0.4, n)
    p_true = np.stack([x, np.zeros(n), np.full(n, 0.14)], axis=1)
    p_est = p_true + np.stack([rng.normal(0.0, sigma, n), np.zeros(n), np.zeros(n)], axis=1)
    truth: list[str | None] = ["near" if xi < 0.25 else "far" for xi in x]
    return p_est, p_true, truth


def _measured(p_est: FloatArray, p_true: FloatArray) -> Calibration:
    return Calibration(p_est, p_true, np.arange(p_est.shape[0]), k=48)


def test_a_perfect_sensor_is_sure_and_a_noisy_one_is_not_over_confident(
    two_link: RobotModel,
) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    # a sensor without error, calibrated on its own (error-free) held-out pairs: p ~ 1 on the
    # right region of every fresh touch
    e0, t0, _ = _noisy_pairs(600, 0.0, seed=1)
    exact = RegionConfidence(cls, _measured(e0, t0))
    p_est, _, truth = _noisy_pairs(300, 0.0, seed=2)
    for p, tr in zip(p_est, truth, strict=True):
        assert exact.region_probs(p, Q)[str(tr)] == pytest.approx(1.0)
    # a noisy sensor (5 cm along the link), calibrated on held-out pairs of the same sensor:
    # on fresh touches its probabilities are reliable (predicted ~ observed)
    e1, t1, _ = _noisy_pairs(1500, 0.05, seed=3)
    conf = RegionConfidence(cls, _measured(e1, t1))
    p_est, _, truth = _noisy_pairs(1500, 0.05, seed=4)
    probs = [conf.region_probs(p, Q) for p in p_est]
    rep = reliability(probs, truth)
    assert float(rep["ece"]) < 0.04  # type: ignore[arg-type]
    gate = rep["gates"]["0.9"]  # type: ignore[index]
    assert 0.2 < gate["acted"] < 0.9 and gate["accuracy"] >= 0.9
    # the same sensor calibrated as if it were 4x better: over-confident, and the check says so
    conf_bad = RegionConfidence(cls, _measured(t1 + (e1 - t1) / 4, t1))
    bad = reliability([conf_bad.region_probs(p, Q) for p in p_est], truth)
    assert float(bad["ece"]) > 0.08  # type: ignore[arg-type]


def test_press_decisions_replay_the_dispatcher() -> None:
    from unitac.behaviors.confidence import press_decisions

    ages = np.arange(10) / 30 + 0.25  # 10 decision frames per press, 30 Hz
    presses: list[tuple[list[Mapping[str, float]], str | None]] = [
        ([{"near": 0.95}] * 10, "near"),  # sure and right
        ([{"far": 0.95}] * 10, None),  # sure of a region where there is none: wrong
        ([{"near": 0.5}] * 10, "near"),  # never sure: missed
        ([{}] * 10, None),  # sure of no region, and right
        ([{"far": 0.5}] * 4 + [{"far": 0.99}] + [{"far": 0.5}] * 5, "near"),  # a spike only
        ([{"near": 0.2}] * 2 + [{"far": 0.95}] * 8, "far"),  # sure later in the press: right
    ]
    probs: list[Mapping[str, float]] = [p for seq, _ in presses for p in seq]
    truth: list[str | None] = [tr for seq, tr in presses for _ in seq]
    ep = np.repeat(np.arange(len(presses)), 10)
    out = press_decisions(probs, truth, ep, np.tile(ages, len(presses)), thresholds=(0.9, 0.4))
    assert out["0.9"] == {"right": 3, "missed": 2, "wrong": 1, "presses": 6}
    # at 0.4 the unsure presses fire: one right, the spike press fires "far": wrong
    assert out["0.4"] == {"right": 4, "missed": 0, "wrong": 2, "presses": 6}


def test_check_pairs_scores_presses_not_frames(two_link: RobotModel) -> None:
    from unitac.behaviors.confidence import check_pairs
    from unitac.runtime.confidence import HeldOutPairs

    cls = parse_region_map(MAP).bind(two_link)
    e1, t1, _ = _noisy_pairs(600, 0.0, seed=5)
    conf = RegionConfidence(cls, _measured(e1, t1))  # an exact sensor
    # 3 presses: one long (30 frames), two short (3 frames); all on "near" or "far"
    p_true = np.array([[0.1, 0.0, 0.14]] * 30 + [[0.35, 0.0, 0.14]] * 6)
    ep = np.array([0] * 30 + [1] * 3 + [2] * 3)
    age = np.concatenate([np.arange(30), np.arange(3), np.arange(3)]) / 30 + 0.25
    pairs = HeldOutPairs(p_true.copy(), p_true, np.zeros((36, 1)), ep, np.array(["l1"] * 36), age)
    rep = check_pairs(conf, pairs)
    assert rep["presses"] == 3 and rep["frames"] == 36
    assert rep["n"] == 6 + 3 + 3  # at most 6 frames per press in the reliability table
    assert rep["decisions"]["0.9"] == {"right": 3, "missed": 0, "wrong": 0, "presses": 3}


def _hetero(scale: float) -> Calibration:
    """Held-out estimates all along the link, two kinds at each point: sure ones (certainty
    -5) that were exact, and unsure ones (certainty -1) that were really 0.3 m further out
    half of the time."""
    xs = np.linspace(0.05, 0.45, 40)
    p_est, p_true, ep, cert = [], [], [], []
    for i, x in enumerate(xs):
        p = np.array([x, 0.0, 0.14])
        for j in range(8):
            sure = j < 4
            p_est.append(p)
            p_true.append(p + (0.0 if sure or j % 2 else np.array([0.3, 0.0, 0.0])))
            ep.append(2 * i + int(sure))
            cert.append(-5.0 if sure else -1.0)
    m = len(p_est)
    return Calibration(
        np.array(p_est),
        np.array(p_true),
        np.array(ep),
        k=4,
        q=np.zeros((m, 1)),
        certainty=np.array(cert),
        certainty_scale=scale,
    )


def test_sure_and_unsure_estimates_draw_their_own_residuals(two_link: RobotModel) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    conf = RegionConfidence(cls, _hetero(0.05))
    # a sure estimate draws the 4 sure (exact) neighbours: p = 1; an unsure one the 4 unsure
    # ones, 2 of which were 0.3 m further out (in "far"): p = 0.5
    assert conf.region_probs(NEAR, Q, certainty=-5.0) == pytest.approx({"near": 1.0})
    assert conf.region_probs(NEAR, Q, certainty=-1.0) == pytest.approx({"near": 0.5, "far": 0.5})
    # base-frame search (no postures) chooses by certainty too
    flat = RegionConfidence(cls, replace(_hetero(0.05), q=None))
    assert flat.region_probs(NEAR, Q, certainty=-5.0) == pytest.approx({"near": 1.0})


def test_without_certainty_the_probabilities_are_as_before(two_link: RobotModel) -> None:
    cls = parse_region_map(MAP).bind(two_link)
    cal = _hetero(0.05)
    old = replace(cal, certainty=None, certainty_scale=0.0)  # a calibration of older code
    ref = RegionConfidence(cls, old)
    for pt in (NEAR, np.array([0.3, 0.0, 0.14]), np.array([0.2, 0.01, 0.13])):
        want = ref.region_probs(pt, Q)
        # the same pairs with certainties stored at scale 0, or a frame of unknown certainty
        assert RegionConfidence(cls, replace(cal, certainty_scale=0.0)).region_probs(
            pt, Q, certainty=-5.0
        ) == pytest.approx(want)
        assert RegionConfidence(cls, cal).region_probs(pt, Q) == pytest.approx(want)


def test_certainty_round_trips_through_a_bundle(tmp_path: Path, two_link: RobotModel) -> None:
    from unitac.models.bundle import Bundle

    cal = _hetero(0.05)
    b = Bundle({"format": "x"}, {})
    cal.store(b)
    assert b.config["calibration"]["certainty_scale"] == 0.05
    back = Calibration.from_bundle(b)
    assert back is not None and back.certainty is not None and back.uses_certainty
    np.testing.assert_allclose(back.certainty, cal.certainty)  # type: ignore[arg-type]
    cls = parse_region_map(MAP).bind(two_link)
    for c in (-5.0, -1.0, None):
        assert RegionConfidence(cls, back).region_probs(NEAR, Q, certainty=c) == pytest.approx(
            RegionConfidence(cls, cal).region_probs(NEAR, Q, certainty=c)
        )
    # stored again without certainty: the tensor goes, the bundle reads as an old one
    replace(cal, certainty=None, certainty_scale=0.0).store(b)
    old = Calibration.from_bundle(b)
    assert old is not None and old.certainty is None and not old.uses_certainty
    assert "calibration.certainty" not in b.tensors
    # merged with pairs of unknown certainty: certainty (and its scale) dropped
    both = cal.merged(replace(cal, certainty=None, certainty_scale=0.0))
    assert both.certainty is None and both.certainty_scale == 0.0
    b.config["calibration"]["certainty_scale"] = "big"
    with pytest.raises(Exception, match="certainty_scale"):
        Calibration.from_bundle(b)
    with pytest.raises(ConfigError, match="needs a per-pair certainty"):
        replace(cal, certainty=None)


def test_certainty_of_a_posterior() -> None:
    from unitac.models.refine import Posterior
    from unitac.runtime.confidence import SPREAD_MAX_M, SPREAD_MIN_M, certainty_of

    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    # two equally likely candidates 0.1 m apart: spread 0.05 m
    even = Posterior(np.array([0, 1]), pts, np.zeros(2), True)
    assert certainty_of(even) == pytest.approx(np.log(0.05))
    # one candidate far likelier: tight, clipped below at SPREAD_MIN_M
    tight = Posterior(np.array([0, 1]), pts, np.array([0.0, 400.0]), True)
    assert certainty_of(tight) == pytest.approx(np.log(SPREAD_MIN_M))
    assert certainty_of(None) == pytest.approx(np.log(SPREAD_MAX_M))


def test_the_physics_confidence_passes_the_frames_certainty(two_link: RobotModel) -> None:
    """Deciding with the physics confidence, the residual transfer draws its neighbours by
    the certainty of the frame's own posterior: a tight posterior -> the sure pairs' residuals,
    none (the torque under the refiner's SNR) -> the unsure ones'."""
    from unitac.behaviors.physics_confidence import PhysicsConfidence, PhysicsConfig
    from unitac.models.refine import Posterior

    cls = parse_region_map(MAP).bind(two_link)
    fallback = RegionConfidence(cls, _hetero(0.05))
    tight = Posterior(np.array([0]), NEAR[None], np.zeros(1), True)  # one candidate: spread 0
    for post, want in ((tight, {"near": 1.0}), (None, {"near": 0.5, "far": 0.5})):
        conf = PhysicsConfidence(
            cls,
            fallback,
            labels=np.array([""], dtype=object),
            source=lambda p, post=post: post,
            config=PhysicsConfig(weight=0.0),  # the residual transfer alone
        )
        assert conf.region_probs(NEAR, Q) == pytest.approx(want)


SAME_ACTION_MAP = MAP.replace("action: beep", "action: wave")


def _press_on(two_link: RobotModel, text: str, probs: Mapping[str, float]) -> Dispatcher:
    ex = Recorder()
    settings = DispatchSettings(confirm_s=0.25, sustain_s=0.25, min_confidence=0.9, cooldown_s=0)
    d = Dispatcher(
        parse_region_map(text).bind(two_link), ex, settings=settings, confidence=Planted([probs])
    )
    d.handle(TouchEvent("start", 0.0, "l1", NEAR), Q)
    for k in range(1, 10):
        d.observe(k / 30, NEAR, "l1", Q)
    d.handle(TouchEvent("end", 0.4, "l1", NEAR), Q)
    return d


def test_regions_of_one_action_decide_together(two_link: RobotModel) -> None:
    probs = {"near": 0.4, "far": 0.55}
    # two actions: neither region reaches the gate
    (dec,) = _press_on(two_link, MAP, probs).decisions
    assert dec.reason == "unsure" and dec.region == "far"
    # one action for both: the action is sure (0.95), the region reported its most probable
    (dec,) = _press_on(two_link, SAME_ACTION_MAP, probs).decisions
    assert dec.kind == "dispatched" and dec.action is not None and dec.action.name == "wave"
    assert dec.region == "far" and dec.confidence == pytest.approx(0.95)


def test_action_groups_and_the_replay_by_action() -> None:
    from unitac.behaviors.decision_map import replay

    rmap = parse_region_map(SAME_ACTION_MAP)
    assert rmap.action_groups() == {"near": "near", "far": "near"}
    assert parse_region_map(MAP).action_groups() == {"near": "near", "far": "far"}
    probs = [{"near": 0.45, "far": 0.5}] * 12 + [{"far": 0.95}] * 12
    truth = ["far"] * 12 + ["near"] * 12
    press = np.repeat([0, 1], 12)
    age = np.tile(np.arange(12) / 30.0, 2)
    kw = {"sustain_s": 0.25, "gates": (0.9,)}
    # per region: the first press is unsure, the second fires the neighbour's region (wrong)
    per_region = replay(probs, truth, press, age, **kw)["0.9"]
    assert (per_region["right"], per_region["missed"], per_region["wrong"]) == (0, 1, 1)
    # per action, as the dispatcher decides: both presses run the asked-for action
    per_action = replay(probs, truth, press, age, groups=rmap.action_groups(), **kw)["0.9"]
    assert (per_action["right"], per_action["missed"], per_action["wrong"]) == (2, 0, 0)
