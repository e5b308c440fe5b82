"""Region probabilities from the refiner's posterior (`unitac.behaviors.physics_confidence`):
a touch whose torques pin it down is sure of its region next to a boundary where the
residual transfer is not; a touch the torques cannot place (the link at the base) is not;
the probabilities sum to <= 1; the fit and its config round-trip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from inline_robot import make_arm
from unitac.behaviors.confidence import RegionConfidence
from unitac.behaviors.physics_confidence import (
    GATES,
    WEIGHTS,
    PhysicsConfidence,
    PhysicsConfig,
    PhysicsFrames,
    classify_frames,
    fit_physics,
    fit_veto,
    frame_probs,
    log_loss,
    mix,
    physics_probs,
)
from unitac.behaviors.regions import RegionClassifier, parse_region_map
from unitac.errors import BundleError, ConfigError
from unitac.models.model_based import CandidateSet
from unitac.models.refine import LiveRefiner, Posterior, RefineConfig, Refiner
from unitac.robots.model import RobotModel
from unitac.runtime.confidence import Calibration

# the hand's top face and its +y side face (meeting at an edge); two halves of the first link
MAP = """
robot: toy_arm
regions:
  - name: hand_top
    link: l4
    box: {min: [-0.1, -0.039, 0.039], max: [0.2, 0.039, 0.1]}
    action: wave
  - name: hand_side
    link: l4
    box: {min: [-0.1, 0.039, -0.1], max: [0.2, 0.1, 0.1]}
    action: beep
  - name: low
    link: l1
    box: {min: [-0.1, -0.1, -0.1], max: [0.1, 0.1, 0.15]}
    action: wave
  - name: high
    link: l1
    box: {min: [-0.1, -0.1, 0.15], max: [0.1, 0.1, 0.4]}
    action: beep
"""
Q = np.array([0.3, -0.6, 1.1, 0.4])
SIGMA = np.full(4, 0.005)  # [Nm], FR3's torque noise


@pytest.fixture(scope="module")
def arm() -> RobotModel:
    return make_arm()


@pytest.fixture(scope="module")
def setup(arm: RobotModel) -> tuple[Refiner, CandidateSet, np.ndarray, RegionClassifier]:
    cand = CandidateSet.from_points(arm.sample_surface(1500, rng=np.random.default_rng(2)))
    ref = Refiner(arm, cand, sigma=SIGMA, config=RefineConfig(radius_m=0.15))
    labels = np.array([cand.links[int(i)] for i in cand.link_index], dtype=object)
    return ref, cand, labels, parse_region_map(MAP).bind(arm)


def _touch(arm: RobotModel, cand: CandidateSet, i: int) -> np.ndarray:
    """Noisy torques of a 12 N push into the surface at candidate i, (4,) [Nm]."""
    link = cand.links[int(cand.link_index[i])]
    f = -12.0 * arm.normal_base(link, cand.n_link[i], Q)
    tau = -arm.point_jacobian(link, cand.p_link[i], Q).T @ f
    out: np.ndarray = tau + np.random.default_rng(i).normal(scale=0.005, size=4)
    return out


def _wide_residuals(arm: RobotModel, cls: RegionClassifier) -> RegionConfidence:
    """A residual transfer that has seen a quarter of its estimates on the hand's top face
    really 2 cm off across the edge, on the side face: near that edge it is ~0.75 sure of
    the top at best."""
    rot, pos = arm.link_pose("l4", Q)
    xs = np.linspace(0.0, 0.12, 25)
    across = rot @ np.array([0.0, 0.02, -0.02])  # from y 0.02-0.04 on the top to the side
    p_est, p_true, ep = [], [], []
    for x in xs:
        for y in (0.02, 0.03):
            p = pos + rot @ np.array([x, y, 0.04])
            for d in (0.0, 0.0, 0.0, 1.0):
                p_est.append(p)
                p_true.append(p + d * across)
                ep.append(len(ep))
    cal = Calibration(np.array(p_est), np.array(p_true), np.array(ep), k=8)
    return RegionConfidence(cls, cal)


def _top_edge_rows(cand: CandidateSet) -> list[int]:
    """Candidates on the hand's (l4) top face near its edge with the side face."""
    li = cand.links.index("l4")
    return [
        i
        for i in range(len(cand))
        if cand.link_index[i] == li
        and cand.p_link[i][2] > 0.0399
        and 0.02 <= cand.p_link[i][1] <= 0.035
        and cand.p_link[i][0] >= 0.07
    ]


def _on(cand: CandidateSet, link: str, lo: float, hi: float, axis: int) -> list[int]:
    li = cand.links.index(link)
    return [
        i for i in range(len(cand)) if cand.link_index[i] == li and lo <= cand.p_link[i][axis] <= hi
    ]


def test_unambiguous_touch_near_a_boundary_is_sure(arm: RobotModel, setup: tuple) -> None:
    """Touches on the hand's top face 0.5-2 cm from its edge with the side face (and 7 cm or
    more from the forearm: along the link, the model error spreads the posterior ~3 cm), the
    network exact: the residual transfer is unsure (< 0.9), the physics (a push down is no
    push sideways) sure (>= 0.9) of the top, every time."""
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    geo = ref.localizer.geometry(Q[None])
    rows = _top_edge_rows(cand)
    assert len(rows) >= 3
    for i in rows:
        p_true = geo.p_base[0, i]
        out = ref.refine_one(_touch(arm, cand, i), p_true, geo, posterior=True)
        assert out.posterior is not None
        post = out.posterior[0]
        assert post is not None and post.used
        conf = PhysicsConfidence(cls, res, labels=labels, source=lambda p, post=post: post)
        pr_res = res.region_probs(p_true, Q)
        pr = conf.region_probs(p_true, Q)
        assert pr_res.get("hand_top", 0.0) < 0.9
        assert pr["hand_top"] >= 0.9
        assert sum(pr.values()) <= 1.0 + 1e-12
        assert conf.used == 1 and conf.fell_back == 0


def test_ambiguous_touch_at_the_base_is_not_sure(arm: RobotModel, setup: tuple) -> None:
    """A touch on the first link loads joint 1 alone: the posterior spreads along the link
    (over both halves), the refiner falls back, and so does the confidence; even forced to use
    the posterior, neither half is sure."""
    ref, cand, labels, cls = setup
    geo = ref.localizer.geometry(Q[None])
    rows = _on(cand, "l1", 0.2, 0.25, 2)
    assert rows
    fallback = _wide_residuals(arm, cls)
    for i in rows[:3]:
        p_true = geo.p_base[0, i]
        tau = _touch(arm, cand, i)
        out = ref.refine_one(tau, p_true, geo, posterior=True)
        post = None if out.posterior is None else out.posterior[0]
        if post is None:  # too little torque to refine: the fallback, too
            assert out.snr[0] < ref.config.min_snr
            continue
        assert not post.used
        conf = PhysicsConfidence(cls, fallback, labels=labels, source=lambda p, post=post: post)
        assert conf.region_probs(p_true, Q) == fallback.region_probs(p_true, Q)
        assert conf.fell_back == 1
        forced = physics_probs(cls, post, Q, labels)
        assert max(forced.values()) < 0.9
        assert forced.get("low", 0.0) > 0.05 and forced.get("high", 0.0) > 0.05


def test_no_posterior_falls_back(arm: RobotModel, setup: tuple) -> None:
    _, _, labels, cls = setup
    res = _wide_residuals(arm, cls)
    conf = PhysicsConfidence(cls, res, labels=labels, source=lambda p: None)
    p = arm.link_pose("l4", Q)[1]
    assert conf.region_probs(p, Q) == res.region_probs(p, Q)


def test_probabilities_sum_to_at_most_one(arm: RobotModel, setup: tuple) -> None:
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    geo = ref.localizer.geometry(Q[None])
    rng = np.random.default_rng(4)
    for i in rng.choice(len(cand), size=20, replace=False):
        p_hat = geo.p_base[0, i] + rng.normal(scale=0.03, size=3)
        out = ref.refine_one(_touch(arm, cand, int(i)), p_hat, geo, posterior=True)
        post = None if out.posterior is None else out.posterior[0]
        for t in (0.25, 1.0, 8.0):
            for w in (0.0, 0.5, 1.0):
                cfg = PhysicsConfig(temperature=t, weight=w)
                conf = PhysicsConfidence(
                    cls, res, labels=labels, source=lambda p, post=post: post, config=cfg
                )
                pr = conf.region_probs(p_hat, Q)
                assert all(v >= 0.0 for v in pr.values())
                assert sum(pr.values()) <= 1.0 + 1e-9


def test_mix_and_log_loss() -> None:
    m = mix({"a": 1.0}, {"a": 0.5, "b": 0.5}, 0.5)
    assert m == pytest.approx({"a": 0.75, "b": 0.25})
    # right and sure costs nothing; a sure "no region" when the truth is a region costs -log 1e-3
    assert log_loss([{"a": 1.0}], ["a"]) == pytest.approx(0.0)
    assert log_loss([{}], ["a"]) == pytest.approx(-np.log(1e-3))
    assert log_loss([{"a": 0.25}], [None]) == pytest.approx(-np.log(0.75))


def test_fit_prefers_the_physics_where_it_is_right(arm: RobotModel, setup: tuple) -> None:
    """Held-out touches on the hand's top and side faces next to their edge, whose posteriors
    peak at the true face, the residual transfer 50/50: the fit gives the physics weight; told
    the other face was true, it gives the residual transfer all the weight."""
    ref, cand, labels, cls = setup
    geo = ref.localizer.geometry(Q[None])
    li = cand.links.index("l4")
    rows, truth = [], []
    for i in range(len(cand)):
        x, y, z = cand.p_link[i]
        if cand.link_index[i] != li or x < 0.07:
            continue
        if z > 0.0399 and 0.02 <= y <= 0.035:
            rows.append(i)
            truth.append("hand_top")
        elif y > 0.0399 and 0.02 <= z <= 0.035:
            rows.append(i)
            truth.append("hand_side")
    assert {"hand_top", "hand_side"} <= set(truth)
    posts: list[Posterior | None] = []
    for i in rows:
        out = ref.refine_one(_touch(arm, cand, i), geo.p_base[0, i], geo, posterior=True)
        assert out.posterior is not None
        posts.append(out.posterior[0])
    n = len(rows)
    half = [{"hand_top": 0.5, "hand_side": 0.5}] * n
    q = np.tile(Q, (n, 1))
    p = geo.p_base[0, rows]
    good = PhysicsFrames(posts, p, q, half, list(truth), np.arange(n))
    cfg, rep = fit_physics(cls, good, labels)
    assert cfg.weight == max(WEIGHTS) and rep["used"] == n
    flipped: list[str | None] = ["hand_side" if t == "hand_top" else "hand_top" for t in truth]
    bad = PhysicsFrames(posts, p, q, half, flipped, np.arange(n))
    cfg_bad, _ = fit_physics(cls, bad, labels)
    assert cfg_bad.weight == 0.0
    # one press of many told the other face: the log loss alone takes a physics that fires a
    # wrong action on it when the dispatcher is replayed on the presses (ages known); with the
    # ages, the fit takes one that fires no more wrong actions than the residual transfer (none)
    one_off = list(truth)
    one_off[0] = flipped[0]
    # the residual transfer 0.8 sure of each touch's face (below every gate alone)
    agree = [{t: 0.8, ("hand_side" if t == "hand_top" else "hand_top"): 0.2} for t in truth]
    loose, _ = fit_physics(cls, PhysicsFrames(posts, p, q, agree, one_off, np.arange(n)), labels)
    timed = PhysicsFrames(posts, p, q, agree, one_off, np.arange(n), np.zeros(n))
    safe, rep_safe = fit_physics(cls, timed, labels, gates=GATES)
    wrong = {(t, w): wr for t, w, _, wr in rep_safe["grid"]}
    assert rep_safe["wrong_residual"] == [0, 0, 0]
    assert max(wrong[(loose.temperature, loose.weight)]) >= 1
    assert wrong[(safe.temperature, safe.weight)] == [0, 0, 0] and safe != loose


def test_config_round_trip_and_errors() -> None:
    cfg = PhysicsConfig(temperature=2.0, weight=0.5)
    assert PhysicsConfig.from_json({**cfg.to_json(), "fit": {"frames": 3}}) == cfg
    with pytest.raises(BundleError, match="unknown key 'temp'"):
        PhysicsConfig.from_json({"temp": 1.0})
    with pytest.raises(BundleError, match="weight"):
        PhysicsConfig.from_json({"weight": 2.0})
    with pytest.raises(ConfigError, match="must be > 0"):
        PhysicsConfig(temperature=0.0)


@pytest.fixture(scope="module")
def toy_bundle(arm: RobotModel) -> tuple[object, object]:
    """A small trained bundle of the toy arm that refines, and its recordings."""
    import torch

    from unitac.models import TrainOptions, train
    from unitac.models.synthetic import synthetic_frames
    from unitac.robots import MarkerSet

    torch.set_num_threads(1)
    pts = arm.sample_surface(6, rng=np.random.default_rng(3), links=("l3", "l4"))
    frames = synthetic_frames(
        arm, pts, n_configurations=3, frames_per_episode=25, seed=5, noise_nm=0.01
    )
    markers = MarkerSet.from_points(arm.name, "test", pts)
    opts = TrainOptions(epochs=8, seed=0, augment=0, surface_points=300)
    b = train("unitac", frames, robot=arm, markers=markers, options=opts)
    assert b.config.get("refine") is not None
    return b, frames


def test_live_sensor_posteriors_equal_offline(toy_bundle: tuple) -> None:
    """The held-out pairs' posteriors from refining while streaming through the live sensor
    (`TouchSensor.posterior`) equal those of refining the kept frames afterwards, and most
    kept frames have one (so this can fail)."""
    from unitac.runtime.confidence import stream_pairs

    b, frames = toy_bundle
    live = stream_pairs(b, frames, posterior=True, defer_refine=False, whole=True)
    after = stream_pairs(b, frames, posterior=True, defer_refine=True, whole=True)
    assert live.posterior is not None and after.posterior is not None
    np.testing.assert_allclose(live.p_est, after.p_est, atol=1e-9)
    have = [p is not None for p in live.posterior]
    assert sum(have) > 0.5 * len(have)
    for a, c in zip(live.posterior, after.posterior, strict=True):
        assert (a is None) == (c is None)
        if a is not None and c is not None:
            np.testing.assert_array_equal(a.index, c.index)
            np.testing.assert_allclose(a.cost, c.cost, rtol=1e-9, atol=1e-9)
            assert a.used == c.used
            # the posterior over every candidate too (fitted lazily, after the stream)
            assert a.whole is not None and c.whole is not None
            np.testing.assert_allclose(a.whole.cost, c.whole.cost, rtol=1e-9, atol=1e-9)
            assert a.whole.cost.size == b._surface().p_link.shape[0]


def test_bundle_confidence_uses_the_physics_only_when_recorded(
    arm: RobotModel, toy_bundle: tuple
) -> None:
    """A bundle without ``physics_confidence`` decides with the residual transfer, as before;
    with one, `PhysicsConfidence` on the sensor's posteriors (its refiner asked for them);
    a sensor without a refiner falls back too; a bad section names its key."""
    from unitac.behaviors.physics_confidence import CONFIG_KEY, bundle_confidence
    from unitac.models.bundle import Bundle
    from unitac.runtime.estimator import TouchSensor

    b, frames = toy_bundle
    cls = parse_region_map(MAP).bind(arm)
    res = RegionConfidence(cls, Calibration.exact())
    sensor = TouchSensor.from_bundle(b, tare=frames.tau[0])
    assert bundle_confidence(b, cls, res, sensor) is res
    assert not sensor.refiner.posterior
    with_phys = Bundle(dict(b.config, **{CONFIG_KEY: {"temperature": 2.0}}), b.tensors)
    with_phys.attach_robot(arm)
    conf = bundle_confidence(with_phys, cls, res, sensor)
    assert isinstance(conf, PhysicsConfidence) and conf.config.temperature == 2.0
    assert sensor.refiner.posterior and not sensor.refiner.whole
    # a veto (or the whole scope) asks the refiner for the posterior over every candidate
    vetoing = Bundle(dict(b.config, **{CONFIG_KEY: {"veto": 0.01}}), b.tensors)
    vetoing.attach_robot(arm)
    assert isinstance(bundle_confidence(vetoing, cls, res, sensor), PhysicsConfidence)
    assert sensor.refiner.whole
    sensor.set_refiner(None)
    assert bundle_confidence(with_phys, cls, res, sensor) is res
    bad = Bundle(dict(b.config, **{CONFIG_KEY: {"temp": 2.0}}), b.tensors)
    with pytest.raises(BundleError, match=r"physics_confidence.*unknown key 'temp'"):
        bundle_confidence(bad, cls, res, TouchSensor.from_bundle(b, tare=frames.tau[0]))


def test_stored_config_survives_save_and_load(toy_bundle: tuple, tmp_path: object) -> None:
    from pathlib import Path

    from unitac.behaviors.physics_confidence import CONFIG_KEY, store
    from unitac.models.bundle import Bundle

    b, _ = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    cfg = PhysicsConfig(temperature=0.5, weight=0.75)
    store(copy, cfg, {"frames": 10, "used": 4, "log_loss": 0.3, "grid": [(1.0, 1.0, 0.3)]})
    path = copy.save(Path(str(tmp_path)) / "b")
    loaded = Bundle.load(path)
    assert PhysicsConfig.from_json(loaded.config[CONFIG_KEY]) == cfg
    assert loaded.config[CONFIG_KEY]["fit"] == {"frames": 10, "used": 4, "log_loss": 0.3}
    assert CONFIG_KEY not in b.config


def _exact_residuals(arm: RobotModel, cls: RegionClassifier) -> RegionConfidence:
    """A residual transfer whose held-out estimates on the hand's top face were all exact:
    sure (>= 0.9) of ``hand_top`` for an estimate there, whatever the torques say."""
    rot, pos = arm.link_pose("l4", Q)
    pts = [
        pos + rot @ np.array([x, y, 0.04]) for x in np.linspace(0.0, 0.12, 13) for y in (0.0, 0.02)
    ]
    p = np.array(pts)
    return RegionConfidence(cls, Calibration(p, p.copy(), np.arange(len(pts)), k=8))


def _live(ref: Refiner) -> LiveRefiner:
    live = LiveRefiner(ref, cache_tol=1e-12, posterior=True)
    live.whole = True
    return live


def test_whole_posterior_covers_every_candidate_and_sums_to_one(
    arm: RobotModel, setup: tuple
) -> None:
    """The posterior over every candidate: one weight per surface sample, summing to 1 at any
    temperature, its cost the cone fit's residual over its variance (no network prior), and
    peaked near the planted touch even when the network's estimate is 1 m off (no candidate
    in the radius: no radius posterior, the whole one all the same)."""
    ref, cand, _, _ = setup
    live = _live(ref)
    geo = ref.localizer.geometry(Q[None])
    li = cand.links.index("l4")
    i = next(k for k in range(len(cand)) if cand.link_index[k] == li and cand.p_link[k][0] > 0.07)
    tau = _touch(arm, cand, i)
    for p_hat in (geo.p_base[0, i], geo.p_base[0, i] + np.array([1.0, 0.0, 0.0])):
        out = live.step(Q, tau, np.zeros(4), Q, p_hat)
        assert out.posterior is not None and out.posterior[0] is not None
        whole = out.posterior[0].whole
        assert whole is not None and whole.used
        np.testing.assert_array_equal(whole.index, np.arange(len(cand)))
        for t in (0.25, 1.0, 8.0):
            w = whole.weights(t)
            assert w.shape == (len(cand),) and np.all(w >= 0.0)
            assert float(w.sum()) == pytest.approx(1.0)
        d = np.linalg.norm(geo.p_base[0] - geo.p_base[0, i], axis=1)
        # 4 joints and the model error spread it along the hand; near the touch it is dense
        assert float(whole.weights()[d < 0.03].sum()) > 5.0 * float(np.mean(d < 0.03))
    # the estimate far off: nothing in the radius, so the radius posterior is empty and unused
    assert not out.posterior[0].used and out.posterior[0].index.size == 0
    # without asking for it: none attached
    plain = LiveRefiner(ref, cache_tol=1e-12, posterior=True).step(Q, tau, np.zeros(4), Q, p_hat)
    assert plain.posterior == (None,)


def test_veto_removes_a_region_the_torques_rule_out(arm: RobotModel, setup: tuple) -> None:
    """A touch on the second link (joints 1-2 loaded, not 3-4) that the network puts on the
    hand: the residual transfer alone is sure of ``hand_top`` (a wrong action at 0.9); the
    veto, from the posterior over every candidate (a push on the hand would load joints 3-4),
    takes ``hand_top`` away. A touch on the hand itself keeps its sure ``hand_top`` under the
    same veto."""
    ref, cand, labels, cls = setup
    res = _exact_residuals(arm, cls)
    live = _live(ref)
    geo = ref.localizer.geometry(Q[None])
    rot, pos = arm.link_pose("l4", Q)
    on_hand = pos + rot @ np.array([0.06, 0.0, 0.04])
    alone = PhysicsConfig(weight=0.0)  # the residual transfer alone
    veto = PhysicsConfig(weight=0.0, veto=0.01)
    li2 = cand.links.index("l2")
    tried = 0
    for i in [k for k in range(len(cand)) if cand.link_index[k] == li2][:6]:
        out = live.step(Q, _touch(arm, cand, i), np.zeros(4), Q, on_hand)
        post = None if out.posterior is None else out.posterior[0]
        if post is None:
            continue  # too little torque to refine, or to veto
        tried += 1
        before = PhysicsConfidence(
            cls, res, labels=labels, source=lambda p, post=post: post, config=alone
        )
        assert before.region_probs(on_hand, Q).get("hand_top", 0.0) >= 0.9
        after = PhysicsConfidence(
            cls, res, labels=labels, source=lambda p, post=post: post, config=veto
        )
        assert after.region_probs(on_hand, Q).get("hand_top", 0.0) == 0.0
        assert after.vetoes == 1
    assert tried >= 4
    li = cand.links.index("l4")
    hand = [
        k
        for k in range(len(cand))
        if cand.link_index[k] == li and cand.p_link[k][2] > 0.0399 and cand.p_link[k][0] > 0.04
    ]
    for i in hand[:4]:
        p_true = geo.p_base[0, i]
        out = live.step(Q, _touch(arm, cand, i), np.zeros(4), Q, p_true)
        assert out.posterior is not None
        post = out.posterior[0]
        conf = PhysicsConfidence(
            cls, res, labels=labels, source=lambda p, post=post: post, config=veto
        )
        assert conf.region_probs(p_true, Q).get("hand_top", 0.0) >= 0.9


def test_whole_scope_and_veto_offline_equal_live(arm: RobotModel, setup: tuple) -> None:
    """`frame_probs` (the fit's and the benchmark's path) gives what `PhysicsConfidence`
    gives live, for the whole posterior's scope and the veto; probabilities sum to <= 1."""
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    live = _live(ref)
    geo = ref.localizer.geometry(Q[None])
    rng = np.random.default_rng(6)
    rows = rng.choice(len(cand), size=16, replace=False)
    posts, p_hat = [], []
    for i in rows:
        ph = geo.p_base[0, i] + rng.normal(scale=0.04, size=3)
        out = live.step(Q, _touch(arm, cand, int(i)), np.zeros(4), Q, ph)
        posts.append(None if out.posterior is None else out.posterior[0])
        p_hat.append(ph)
    assert sum(p is not None and p.whole is not None for p in posts) >= 8
    p_est = np.array(p_hat)
    q = np.tile(Q, (len(rows), 1))
    resid = [res.region_probs(p, Q) for p in p_est]
    frames = PhysicsFrames(posts, p_est, q, resid, [None] * len(rows), np.arange(len(rows)))
    for cfg in (
        PhysicsConfig(temperature=2.0, weight=0.5, scope="whole"),
        PhysicsConfig(temperature=0.5, weight=1.0, scope="whole", veto=0.05),
        PhysicsConfig(temperature=1.0, weight=0.5, veto=0.05),
    ):
        offline = frame_probs(cls, frames, labels, cfg)
        for k, post in enumerate(posts):
            conf = PhysicsConfidence(
                cls, res, labels=labels, source=lambda p, post=post: post, config=cfg
            )
            got = conf.region_probs(p_est[k], Q)
            assert sum(got.values()) <= 1.0 + 1e-9
            assert set(got) == set(offline[k])
            for r, v in got.items():
                assert offline[k][r] == pytest.approx(v, abs=1e-9)


def test_fallback_whole_reads_the_whole_posterior_where_the_refiner_fell_back(
    arm: RobotModel, setup: tuple
) -> None:
    """Where the refiner fell back (its radius posterior not used), ``fallback: whole`` mixes
    the whole posterior with the residual transfer (the residual transfer alone under
    ``residual``, and wherever a frame has no whole posterior), offline as live; a frame the
    refiner used is the same under both."""
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    live = _live(ref)
    geo = ref.localizer.geometry(Q[None])
    rng = np.random.default_rng(7)
    posts, p_hat = [], []
    for i in rng.choice(len(cand), size=16, replace=False):
        ph = geo.p_base[0, i] + rng.normal(scale=0.04, size=3)
        out = live.step(Q, _touch(arm, cand, int(i)), np.zeros(4), Q, ph)
        post = None if out.posterior is None else out.posterior[0]
        if post is not None and post.whole is not None:
            posts.append(post)  # (a touch no torque sees has no posterior)
            p_hat.append(ph)
    rows = np.arange(len(posts))
    assert rows.size >= 8
    fell = [dataclasses.replace(p, used=False) for p in posts]  # as if the disc had missed
    p_est = np.array(p_hat)
    q = np.tile(Q, (len(rows), 1))
    resid = [res.region_probs(p, Q) for p in p_est]
    whole_cfg = PhysicsConfig(temperature=1.0, weight=0.5, fallback="whole")
    resid_cfg = PhysicsConfig(temperature=1.0, weight=0.5)
    changed = 0
    for kind in (posts, fell):
        frames = PhysicsFrames(kind, p_est, q, resid, [None] * len(rows), np.arange(len(rows)))
        offline = frame_probs(cls, frames, labels, whole_cfg)
        base = frame_probs(cls, frames, labels, resid_cfg)
        for k, post in enumerate(kind):
            conf = PhysicsConfidence(
                cls, res, labels=labels, source=lambda p, post=post: post, config=whole_cfg
            )
            got = conf.region_probs(p_est[k], Q)
            assert set(got) == set(offline[k])
            for r, v in got.items():
                assert offline[k][r] == pytest.approx(v, abs=1e-9)
            if kind is posts:
                assert offline[k] == pytest.approx(base[k])  # used: radius posterior either way
            else:
                assert base[k] == resid[k]  # fell back, residual: the residual transfer alone
                phys = physics_probs(cls, post.whole, Q, labels, temperature=1.0)
                want = mix(phys, resid[k], 0.5)
                assert set(want) == set(offline[k])
                for r, v in want.items():
                    assert offline[k][r] == pytest.approx(v, abs=1e-9)
                changed += offline[k] != pytest.approx(resid[k])
    assert changed >= 4
    no_whole = [dataclasses.replace(p, whole=None) for p in fell]
    frames = PhysicsFrames(no_whole, p_est, q, resid, [None] * len(rows), np.arange(len(rows)))
    assert frame_probs(cls, frames, labels, whole_cfg) == resid


def test_scope_and_veto_config() -> None:
    cfg = PhysicsConfig(temperature=0.5, weight=1.0, scope="whole", veto=0.02)
    assert PhysicsConfig.from_json(cfg.to_json()) == cfg
    # an old bundle's section (no scope, no veto) reads as the radius posterior, no veto
    old = PhysicsConfig.from_json(
        {"temperature": 1.0, "weight": 0.5, "min_weight": 1e-4, "version": 1}
    )
    assert old.scope == "radius" and old.veto == 0.0 and old.fallback == "residual"
    fb = PhysicsConfig(fallback="whole")
    assert PhysicsConfig.from_json(fb.to_json()) == fb
    with pytest.raises(
        BundleError, match=r"unknown fallback 'net'; valid: \['residual', 'whole'\]"
    ):
        PhysicsConfig.from_json({"fallback": "net"})
    with pytest.raises(BundleError, match=r"unknown scope 'all'; valid: \['radius', 'whole'\]"):
        PhysicsConfig.from_json({"scope": "all"})
    with pytest.raises(ConfigError, match="veto"):
        PhysicsConfig(veto=1.0)


def test_fit_veto_keeps_true_regions(arm: RobotModel, setup: tuple) -> None:
    """`fit_veto` takes the least temperature whose veto removes at most 1 % of the held-out
    true regions: hand touches labelled with their face keep T = 1; labelled with a region
    the torques rule out (the first link, which no torque sees), no temperature is safe and
    the veto stays off, in `fit_physics` too."""
    ref, cand, labels, cls = setup
    live = _live(ref)
    geo = ref.localizer.geometry(Q[None])
    li = cand.links.index("l4")
    rows = [
        k
        for k in range(len(cand))
        if cand.link_index[k] == li and cand.p_link[k][2] > 0.0399 and cand.p_link[k][0] > 0.04
    ][:6]
    posts = []
    for i in rows:
        out = live.step(Q, _touch(arm, cand, i), np.zeros(4), Q, geo.p_base[0, i])
        assert out.posterior is not None
        posts.append(out.posterior[0])
    n = len(rows)
    p = geo.p_base[0, rows]
    res = [{"hand_top": 0.5}] * n
    right = PhysicsFrames(posts, p, np.tile(Q, (n, 1)), res, ["hand_top"] * n, np.arange(n))
    cl = classify_frames(cls, right, labels, max_temperature=32.0)
    t, shares = fit_veto(right, cl, veto=0.01)
    assert t == 1.0 and shares[0] == (1.0, 0.0)
    wrong = PhysicsFrames(posts, p, np.tile(Q, (n, 1)), res, ["low"] * n, np.arange(n))
    t_bad, shares_bad = fit_veto(wrong, cl, veto=0.01)
    assert t_bad is None and all(s > 0.5 for _, s in shares_bad)
    cfg, rep = fit_physics(cls, wrong, labels, veto=0.01)
    assert cfg.veto == 0.0 and rep["veto_false"] == shares_bad


def test_fit_on_frames_fits_the_veto_when_asked(arm: RobotModel, toy_bundle: tuple) -> None:
    """`fit_on_frames` (the demo's and `calibrate --calib-only`'s fit) fits no veto by default;
    asked for one (`calibrate --veto`), it checks it on the held-out touches (its shares per
    temperature reported) and keeps it only at a safe temperature."""
    from unitac.behaviors.physics_confidence import DEFAULT_VETO, MAX_FALSE_VETO, fit_on_frames
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import measure_calibration

    assert DEFAULT_VETO == 0.0
    b, frames = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    copy.attach_robot(arm)
    measure_calibration(copy, frames).store(copy)
    cls = parse_region_map(MAP).bind(arm)
    cfg, rep = fit_on_frames(copy, cls, frames, veto=0.01)
    assert rep["whole"] > 0 and len(rep["veto_false"]) == 5
    if cfg.veto > 0.0:
        assert cfg.veto == 0.01
        assert dict(rep["veto_false"])[cfg.veto_temperature] <= MAX_FALSE_VETO
    else:
        assert all(s > MAX_FALSE_VETO for _, s in rep["veto_false"])
    off, rep_off = fit_on_frames(copy, cls, frames)
    assert off.veto == 0.0 and rep_off["veto_false"] == []


def test_fit_confidence_fits_the_decision_map(
    arm: RobotModel, toy_bundle: tuple, tmp_path: object
) -> None:
    """`fit_confidence` (the demo's and `calibrate --calib-only`'s fit) fits the press-level
    decision map on the same held-out frames: monotone, keyed to the region map, and the same
    physics config as `fit_on_frames`; stored, it survives the bundle's save and load."""
    from pathlib import Path

    from unitac.behaviors.decision_map import DecisionMap, map_key
    from unitac.behaviors.physics_confidence import fit_confidence, fit_on_frames
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import measure_calibration

    b, frames = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    copy.attach_robot(arm)
    measure_calibration(copy, frames).store(copy)
    rmap = parse_region_map(MAP)
    cls = rmap.bind(arm)
    few = fit_confidence(copy, cls, frames, decision=True)  # few presses: no map, said why
    assert few.decision is None and "too few" in few.report["decision_map"]
    fit = fit_confidence(copy, cls, frames, decision=True, decision_min_presses=2)
    cfg, _ = fit_on_frames(copy, cls, frames)
    assert fit.physics == cfg
    d = fit.decision
    assert d is not None and d.key == map_key(rmap)
    assert d.fit is not None and d.fit["presses"] == len(np.unique(frames.episode[frames.contact]))
    vals = [d.region(p) for p in np.linspace(0, 1, 51)]
    assert np.all(np.diff(vals) >= -1e-12)
    assert fit_confidence(copy, cls, frames).decision is None  # opt-in
    d.store(copy)
    path = copy.save(Path(str(tmp_path)) / "b")
    loaded = DecisionMap.from_bundle(Bundle.load(path))
    assert loaded is not None and loaded.for_map(rmap) is not None


def test_fit_confidence_fits_the_certainty_scale_when_asked(
    arm: RobotModel, toy_bundle: tuple
) -> None:
    """A bundle that refines stores each calibration pair's certainty (at scale 0: deciding
    as before); `fit_confidence(certainty=True)` tries every scale cross-fitted on the held-out
    touches, keeps one that acts wrongly no more often than scale 0, and stores it in the
    bundle's calibration; off, the calibration stays as it was."""
    from unitac.behaviors.physics_confidence import CERTAINTY_SCALES, fit_confidence
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import Calibration, measure_calibration

    b, frames = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    copy.attach_robot(arm)
    cal = measure_calibration(copy, frames)
    assert cal.certainty is not None and cal.certainty.shape == (cal.p_est.shape[0],)
    assert cal.certainty_scale == 0.0 and not cal.uses_certainty
    cal.store(copy)
    cls = parse_region_map(MAP).bind(arm)
    off = fit_confidence(copy, cls, frames)
    assert "certainty" not in off.report
    back = Calibration.from_bundle(copy)
    assert back is not None and back.certainty_scale == 0.0
    fit = fit_confidence(copy, cls, frames, certainty=True)
    rep = fit.report["certainty"]
    assert [r["scale"] for r in rep["scales"]] == sorted(CERTAINTY_SCALES)
    base = rep["scales"][0]["wrong"]
    chosen = next(r for r in rep["scales"] if r["scale"] == rep["scale"])
    assert all(a <= w for a, w in zip(chosen["wrong"], base, strict=True))
    assert chosen["log_loss"] <= rep["scales"][0]["log_loss"]
    stored = Calibration.from_bundle(copy)
    assert stored is not None and stored.certainty_scale == rep["scale"]


def _top_edge_posteriors(ref: Refiner, cand: CandidateSet, arm: RobotModel) -> list[tuple]:
    """(true point (3,) [m], its posterior) of pushes on the hand's top face near its edge
    with the side face: tight posteriors the refiner uses, peaked on the top face."""
    geo = ref.localizer.geometry(Q[None])
    rows = _top_edge_rows(cand)
    out = []
    for i in rows:
        res = ref.refine_one(_touch(arm, cand, i), geo.p_base[0, i], geo, posterior=True)
        assert res.posterior is not None and res.posterior[0] is not None
        out.append((geo.p_base[0, i], res.posterior[0]))
    assert len(out) >= 3 and all(p.used for _, p in out)
    return out


def _top_edge_frames(ref: Refiner, cand: CandidateSet, arm: RobotModel) -> PhysicsFrames:
    """Held-out frames of `_top_edge_posteriors`, one press each, truly on the top face, the
    residual transfer 0.8 sure of it (the physics right, the residual transfer agreeing)."""
    got = _top_edge_posteriors(ref, cand, arm)
    n = len(got)
    return PhysicsFrames(
        [post for _, post in got],
        np.array([pt for pt, _ in got]),
        np.tile(Q, (n, 1)),
        [{"hand_top": 0.8, "hand_side": 0.2}] * n,
        ["hand_top"] * n,
        np.arange(n),
        np.zeros(n),
    )


def test_physics_weight_by_certainty_lifts_a_tight_posterior(arm: RobotModel, setup: tuple) -> None:
    """Planted frames: a tight physics posterior on the top face and a broad residual pool
    (~0.75 sure). The weight by certainty (1 where the log spread is under the cut) gives a
    higher p than the fixed weight 0.5; a flat step (tight weight = weight), a cut under the
    frame's certainty, and a posterior the refiner did not use give the fixed weight's p
    exactly; the offline replay (`frame_probs`) equals the live one."""
    from unitac.runtime.confidence import certainty_of

    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    fixed = PhysicsConfig(weight=0.5)
    pts, posts, live_tight = [], [], []
    for p, post in _top_edge_posteriors(ref, cand, arm):
        c = certainty_of(post)

        def probs(cfg: PhysicsConfig, post: Posterior = post, p: np.ndarray = p) -> dict:
            conf = PhysicsConfidence(cls, res, labels=labels, source=lambda _: post, config=cfg)
            return dict(conf.region_probs(p, Q))

        tight = dataclasses.replace(fixed, tight_weight=1.0, tight_certainty=c + 1e-6)
        base = probs(fixed)
        lifted = probs(tight)
        assert base["hand_top"] < 0.95 and lifted["hand_top"] > base["hand_top"] + 0.05
        assert sum(lifted.values()) <= 1.0 + 1e-12
        assert probs(dataclasses.replace(fixed, tight_weight=0.5, tight_certainty=c + 1)) == base
        assert probs(dataclasses.replace(tight, tight_certainty=c - 0.01)) == base
        pts.append(p)
        posts.append(post)
        live_tight.append((tight, lifted))
    # a posterior the refiner fell back from: the residual transfer alone, whatever the cut
    unused = dataclasses.replace(posts[0], used=False)
    conf = PhysicsConfidence(
        cls,
        res,
        labels=labels,
        source=lambda _: unused,
        config=dataclasses.replace(fixed, tight_weight=1.0, tight_certainty=10.0),
    )
    assert conf.region_probs(pts[0], Q) == res.region_probs(pts[0], Q)
    # offline, each frame with its own cut: the same numbers
    n = len(pts)
    resid = [res.region_probs(p, Q) for p in pts]
    frames = PhysicsFrames(
        posts, np.array(pts), np.tile(Q, (n, 1)), resid, ["hand_top"] * n, np.arange(n)
    )
    for i, (cfg, lifted) in enumerate(live_tight):
        off = frame_probs(cls, frames, labels, cfg)[i]
        assert off == pytest.approx(lifted, abs=1e-9)


def test_fit_certainty_weight_keeps_only_a_safe_step(arm: RobotModel, setup: tuple) -> None:
    """Held-out presses whose physics is right and the residual transfer 0.8 sure: the fit
    takes a larger weight for the tight posteriors (lower log loss, no more wrong presses);
    told one press was the other face, every step that fires it at more gates than the fixed
    weight is refused (here: all, so the weight stays fixed)."""
    from unitac.behaviors.physics_confidence import fit_certainty_weight

    ref, cand, labels, cls = setup
    good = _top_edge_frames(ref, cand, arm)
    fixed = PhysicsConfig(weight=0.25)
    cfg, rep = fit_certainty_weight(cls, good, labels, fixed)
    assert cfg.tight_weight is not None and cfg.tight_weight > fixed.weight
    chosen = next(
        r
        for r in rep["steps"]
        if (r["weight"], r["cut"]) == (cfg.tight_weight, cfg.tight_certainty)
    )
    assert chosen["log_loss"] < rep["fixed"]["log_loss"]
    assert all(a <= b for a, b in zip(chosen["wrong"], rep["fixed"]["wrong"], strict=True))
    assert sum(chosen["right"]) > sum(rep["fixed"]["right"])
    one_off = list(good.truth)
    one_off[0] = "hand_side"
    bad = dataclasses.replace(good, truth=one_off)
    cfg_bad, rep_bad = fit_certainty_weight(cls, bad, labels, fixed)
    worse = [
        r
        for r in rep_bad["steps"]
        if any(a > b for a, b in zip(r["wrong"], rep_bad["fixed"]["wrong"], strict=True))
    ]
    assert worse  # the rule has something to refuse
    assert cfg_bad.tight_weight is None and cfg_bad == fixed


def test_weight_by_certainty_round_trip_and_old_config(arm: RobotModel, setup: tuple) -> None:
    """The step round-trips through JSON; a section without it (bundles before) reads as
    the fixed weight, and decides with exactly the mixture w phys + (1 - w) res as before."""
    cfg = PhysicsConfig(temperature=2.0, weight=0.25, tight_weight=0.75, tight_certainty=-4.5)
    assert PhysicsConfig.from_json(cfg.to_json()) == cfg
    assert cfg.weight_for(-5.0) == 0.75 and cfg.weight_for(-4.0) == 0.25
    assert cfg.weight_for(None) == 0.25
    with pytest.raises(BundleError, match="tight_weight"):
        PhysicsConfig.from_json({"tight_weight": 1.5})
    old = PhysicsConfig.from_json({"temperature": 2.0, "weight": 0.25, "fallback": "whole"})
    assert old.tight_weight is None and old.weight_for(-9.0) == 0.25
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    for p, post in _top_edge_posteriors(ref, cand, arm):
        conf = PhysicsConfidence(cls, res, labels=labels, source=lambda _, s=post: s, config=old)
        want = mix(
            physics_probs(cls, post, Q, labels, temperature=2.0), res.region_probs(p, Q), 0.25
        )
        assert conf.region_probs(p, Q) == want


def test_fit_confidence_fits_the_weight_by_certainty_only_when_asked(
    arm: RobotModel, toy_bundle: tuple
) -> None:
    """`fit_confidence(weight_by_certainty=True)` reports the steps it tried and keeps one
    only if it acts wrongly no more often than the fixed weight; off, no step."""
    from unitac.behaviors.physics_confidence import fit_confidence
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import measure_calibration

    b, frames = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    copy.attach_robot(arm)
    measure_calibration(copy, frames).store(copy)
    cls = parse_region_map(MAP).bind(arm)
    off = fit_confidence(copy, cls, frames)
    assert off.physics.tight_weight is None and "weight_by_certainty" not in off.report
    on = fit_confidence(copy, cls, frames, weight_by_certainty=True)
    rep = on.report["weight_by_certainty"]
    assert rep["steps"] and on.physics.weight == off.physics.weight
    if on.physics.tight_weight is not None:
        chosen = next(
            r
            for r in rep["steps"]
            if (r["weight"], r["cut"]) == (on.physics.tight_weight, on.physics.tight_certainty)
        )
        assert all(a <= b for a, b in zip(chosen["wrong"], rep["fixed"]["wrong"], strict=True))


def test_log_pool_maths() -> None:
    """The log-linear pool: two members that agree give a surer p than either (where the
    linear mixture, always between them, cannot); a zero in one member is its floor, not a
    veto: the other member still orders the classes; a = 1, b = 0 is the residual transfer up
    to its floor; the (N, K + 1) form used by the fit is the same pool."""
    from unitac.behaviors.physics_confidence import _matrix, log_pool, log_pool_matrix

    names = ["A", "B", "C"]
    res, phys = {"A": 0.85, "B": 0.1}, {"A": 1.0}
    pooled = log_pool(phys, res, names, a=1.0, b=1.0, floor=0.01)
    assert pooled["A"] > res["A"] and pooled["A"] >= 0.9
    assert mix(phys, res, 0.25)["A"] < 0.9  # the linear pool of the same members
    # both members 0.8 sure: the pool is surer than either
    two = log_pool({"A": 0.8, "B": 0.1}, {"A": 0.8, "C": 0.1}, names, a=1.0, b=1.0, floor=0.01)
    assert two["A"] > 0.8 + 0.1 and 0.0 <= sum(two.values()) <= 1.0 + 1e-12
    # the physics gives A and B nothing (all its mass "no region"): not a veto of either, the
    # residual transfer orders them, p(A)/p(B) = (res A / res B)^a
    for a in (0.5, 1.0):
        out = log_pool({}, {"A": 0.6, "B": 0.2}, names, a=a, b=1.0, floor=0.01)
        assert out["A"] > 0.0 and out["B"] > 0.0
        assert out["A"] / out["B"] == pytest.approx(3.0**a)
        # the zero is the floor: no less than a physics that gives A exactly the floor
        at_floor = log_pool({"A": 0.01}, {"A": 0.6, "B": 0.2}, names, a=a, b=1.0, floor=0.01)
        assert out["A"] / out["B"] == pytest.approx(at_floor["A"] / at_floor["B"])
    # a = 1, b = 0: the residual transfer (the classes under the floor raised to it)
    alone = log_pool({"C": 1.0}, res, names, a=1.0, b=0.0, floor=0.001)
    assert alone == pytest.approx({**res, "C": 0.0}, abs=0.002)
    # the floor caps the pool: both members sure of A, A gets 1 / (1 + K eps^(a+b)) over the
    # K = 3 other classes (B, C and no region)
    sure = log_pool({"A": 1.0}, {"A": 1.0}, names, a=0.5, b=0.5, floor=0.05)
    assert sure["A"] == pytest.approx(1.0 / (1.0 + 3 * 0.05))
    # the matrix form: the same numbers
    cases = [({"A": 0.3}, {"B": 0.5, "C": 0.2}), ({}, {"A": 0.9}), ({"B": 1.0}, {})]
    r_mat = _matrix([r for _, r in cases], names)
    p_mat = _matrix([p for p, _ in cases], names)
    m = log_pool_matrix(r_mat, p_mat, 0.75, 0.5, 0.05)
    for row, (p, r) in zip(m, cases, strict=True):
        want = log_pool(p, r, names, a=0.75, b=0.5, floor=0.05)
        assert dict(zip(names, row[:-1], strict=True)) == pytest.approx(want)


def test_log_pool_config_and_old_sections() -> None:
    """``pool`` round-trips; a section without it (bundles before session 18) reads as the
    linear pool; bad values are one-line errors naming the key."""
    cfg = PhysicsConfig(
        temperature=2.0,
        weight=0.25,
        pool="log",
        pool_residual=0.75,
        pool_physics=0.5,
        pool_temperature=4.0,
        pool_floor=0.01,
    )
    assert PhysicsConfig.from_json({**cfg.to_json(), "fit": {"log_pool": {}}}) == cfg
    old = PhysicsConfig.from_json({"temperature": 2.0, "weight": 0.25, "fallback": "whole"})
    assert old.pool == "linear"
    with pytest.raises(BundleError, match="unknown pool 'geometric'"):
        PhysicsConfig.from_json({"pool": "geometric"})
    with pytest.raises(BundleError, match="pool_floor"):
        PhysicsConfig.from_json({"pool": "log", "pool_floor": 0.0})
    with pytest.raises(BundleError, match="pool_physics"):
        PhysicsConfig.from_json({"pool": "log", "pool_physics": -1.0})
    with pytest.raises(ConfigError, match="tight_weight"):
        PhysicsConfig(pool="log", tight_weight=0.5)


def test_log_pool_live_equals_offline_and_lifts_agreeing_members(
    arm: RobotModel, setup: tuple
) -> None:
    """Tight posteriors on the hand's top face and a residual transfer ~0.75 sure of it: the
    log pool is surer of the top than the residual transfer and than the linear pool (which
    stays under 0.9); b = 0 gives the residual transfer exactly; a posterior the refiner did
    not use gives the residual transfer alone; `frame_probs` equals the live numbers."""
    ref, cand, labels, cls = setup
    res = _wide_residuals(arm, cls)
    log = PhysicsConfig(temperature=2.0, weight=0.25, pool="log", pool_temperature=2.0)
    lin = dataclasses.replace(log, pool="linear")
    got = _top_edge_posteriors(ref, cand, arm)
    live = []
    for p, post in got:

        def probs(cfg: PhysicsConfig, post: Posterior = post, p: np.ndarray = p) -> dict:
            conf = PhysicsConfidence(cls, res, labels=labels, source=lambda _: post, config=cfg)
            return dict(conf.region_probs(p, Q))

        r = res.region_probs(p, Q)
        pooled = probs(log)
        assert pooled["hand_top"] > r.get("hand_top", 0.0)
        assert pooled["hand_top"] > probs(lin)["hand_top"]
        assert sum(pooled.values()) <= 1.0 + 1e-12
        assert probs(dataclasses.replace(log, pool_physics=0.0)) == r
        unused = dataclasses.replace(post, used=False)
        assert probs(log, post=unused) == r
        live.append(pooled)
    assert max(probs(lin, post=post, p=p)["hand_top"] for p, post in got) < 0.9
    assert min(x["hand_top"] for x in live) >= 0.9
    n = len(got)
    frames = PhysicsFrames(
        [post for _, post in got],
        np.array([p for p, _ in got]),
        np.tile(Q, (n, 1)),
        [res.region_probs(p, Q) for p, _ in got],
        ["hand_top"] * n,
        np.arange(n),
    )
    for off, want in zip(frame_probs(cls, frames, labels, log), live, strict=True):
        assert off == pytest.approx(want, abs=1e-9)


def test_fit_log_pool_keeps_only_a_safe_pool(arm: RobotModel, setup: tuple) -> None:
    """Held-out presses whose physics is right and the residual transfer 0.8 sure of the top:
    the fit takes a log pool (lower log loss than the linear pool, no more wrong presses, more
    right ones) and its probabilities are `frame_probs`' of the chosen config; told one press
    of 20 was the other face, the pools that fire it are refused (here every one replayed:
    the linear pool stays)."""
    from unitac.behaviors.physics_confidence import fit_log_pool

    ref, cand, labels, cls = setup
    good = _top_edge_frames(ref, cand, arm)
    lin = PhysicsConfig(temperature=2.0, weight=0.25)
    probs: list = []
    cfg, rep = fit_log_pool(cls, good, labels, lin, probs_out=probs)
    assert cfg.pool == "log" and rep["chosen"] is not None
    chosen = rep["replayed"][-1]
    assert chosen["log_loss"] < rep["linear"]["log_loss"]
    assert all(a <= b for a, b in zip(chosen["wrong"], rep["linear"]["wrong"], strict=True))
    assert sum(chosen["right"]) > sum(rep["linear"]["right"])
    for a, b in zip(probs, frame_probs(cls, good, labels, cfg), strict=True):
        assert a == pytest.approx(dict(b), abs=1e-9)
    # five presses per posterior, one of them told the other face, the residual transfer 0.7
    # sure (the linear pool fires none): every pool surer than it fires the wrong one too
    m = 5 * len(good.truth)
    one_off = ["hand_top"] * m
    one_off[0] = "hand_side"
    bad = PhysicsFrames(
        list(good.posterior) * 5,
        np.tile(good.p_est, (5, 1)),
        np.tile(Q, (m, 1)),
        [{"hand_top": 0.7, "hand_side": 0.3}] * m,
        one_off,
        np.arange(m),
        np.zeros(m),
    )
    cfg_bad, rep_bad = fit_log_pool(cls, bad, labels, lin)
    assert rep_bad["linear"]["wrong"] == [0, 0, 0, 0]
    assert rep_bad["replayed"]  # the rule had pools to refuse
    assert all(sum(r["wrong"]) > 0 for r in rep_bad["replayed"])
    assert cfg_bad == lin and rep_bad["chosen"] is None


def test_fit_confidence_fits_the_log_pool_only_when_asked(
    arm: RobotModel, toy_bundle: tuple
) -> None:
    """`fit_confidence(log_pool=True)` reports the pools it replayed and keeps one only if it
    acts wrongly no more often than the linear pool fitted first; off, the linear pool."""
    from unitac.behaviors.physics_confidence import fit_confidence
    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import measure_calibration

    b, frames = toy_bundle
    copy = Bundle(dict(b.config), b.tensors)
    copy.attach_robot(arm)
    measure_calibration(copy, frames).store(copy)
    cls = parse_region_map(MAP).bind(arm)
    off = fit_confidence(copy, cls, frames)
    assert off.physics.pool == "linear" and "log_pool" not in off.report
    on = fit_confidence(copy, cls, frames, log_pool=True)
    rep = on.report["log_pool"]
    assert rep["pools"] > 0 and on.physics.weight == off.physics.weight
    assert on.physics.temperature == off.physics.temperature
    if on.physics.pool == "log":
        chosen = rep["replayed"][-1]
        assert all(a <= b for a, b in zip(chosen["wrong"], rep["linear"]["wrong"], strict=True))
    else:
        assert on.physics == off.physics


def test_calibrate_log_pool_flag_refuses_the_weight_by_certainty(tmp_path: object) -> None:
    """`unitac calibrate --log-pool` with `--physics-weight-by-certainty`: a one-line error
    before any work (the log pool has no weight by certainty)."""
    import argparse

    from unitac.cli import calibrate

    p = argparse.ArgumentParser(prog="unitac")
    calibrate.register(p.add_subparsers(dest="command"))
    argv = ["calibrate", str(tmp_path), "--data", str(tmp_path), "--log-pool"]
    args = p.parse_args([*argv, "--physics-weight-by-certainty"])
    with pytest.raises(ConfigError, match="--log-pool and --physics-weight-by-certainty"):
        args.func(args)
    assert p.parse_args(argv).log_pool is True
