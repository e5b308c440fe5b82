"""The model-based refinement of a learned estimate (`unitac.models.refine`) on the small arm."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from refine_live import check_live_equals_offline
from unitac.errors import BundleError, ConfigError, UnknownNameError
from unitac.models.force import FORCE_PRIOR
from unitac.models.model_based import CandidateSet
from unitac.models.refine import (
    REPORT_DEFAULT,
    LiveRefiner,
    RefineConfig,
    Refiner,
    posterior_mean,
    reports,
    tared_external_torque,
)
from unitac.robots.model import RobotModel

Q = np.array([0.3, -0.6, 1.1, 0.4])
SIGMA = np.full(4, 0.01)  # [Nm]


def _refiner(arm: RobotModel, n: int = 300, **kw: Any) -> tuple[Refiner, CandidateSet]:
    cand = CandidateSet.from_points(arm.sample_surface(n, rng=np.random.default_rng(5)))
    return Refiner(arm, cand, sigma=SIGMA, config=RefineConfig(**kw)), cand


def _planted(arm: RobotModel, cand: CandidateSet, i: int, mag: float = 12.0) -> np.ndarray:
    link = cand.links[int(cand.link_index[i])]
    jac = arm.point_jacobian(link, cand.p_link[i], Q)
    f = -mag * arm.normal_base(link, cand.n_link[i], Q)  # straight into the surface
    out: np.ndarray = -jac.T @ f
    return out


def _points(arm: RobotModel, cand: CandidateSet) -> np.ndarray:
    pts = np.array(
        [
            arm.point_base(cand.links[int(j)], p, Q)
            for j, p in zip(cand.link_index, cand.p_link, strict=True)
        ]
    )
    return pts


def test_recovers_planted_contact_near_the_learned_estimate(arm: RobotModel) -> None:
    ref, cand = _refiner(arm)
    pts = _points(arm, cand)
    on_l4 = [i for i in range(len(cand)) if cand.links[int(cand.link_index[i])] == "l4"][:3]
    rng = np.random.default_rng(0)
    for i in on_l4:
        tau = _planted(arm, cand, i)
        off = rng.normal(size=3)
        p_hat = pts[i] + 0.04 * off / np.linalg.norm(off)  # the net: 4 cm off
        out = ref.refine(Q[None], tau[None], p_hat[None])
        assert out.used[0]
        np.testing.assert_allclose(out.p_base[0], pts[i], atol=1e-9)
        link = cand.links[int(cand.link_index[i])]
        f = -12.0 * arm.normal_base(link, cand.n_link[i], Q)
        np.testing.assert_allclose(out.force[0], f, atol=1e-3)


def test_never_leaves_the_surface(arm: RobotModel) -> None:
    """Every output is a candidate surface point at q, or the learned estimate untouched."""
    ref, cand = _refiner(arm, max_spread_m=1.0)
    pts = _points(arm, cand)
    rng = np.random.default_rng(1)
    n = 40
    tau = rng.normal(scale=2.0, size=(n, 4))
    p_hat = pts[rng.integers(len(cand), size=n)] + rng.normal(scale=0.05, size=(n, 3))
    out = ref.refine(np.tile(Q, (n, 1)), tau, p_hat)
    assert out.used.any()
    d = np.min(np.linalg.norm(out.p_base[:, None] - pts[None], axis=2), axis=1)
    np.testing.assert_allclose(d[out.used], 0.0, atol=1e-9)
    np.testing.assert_array_equal(out.p_base[~out.used], p_hat[~out.used])
    assert np.all(np.isnan(out.force[~out.used]))


def test_falls_back_when_ambiguous(arm: RobotModel) -> None:
    """A touch on the first link loads only joint 1: every l1 candidate explains it (a flat
    residual), so the learned estimate is kept; the same touch refines with the check off."""
    ref, cand = _refiner(arm, radius_m=0.3)
    pts = _points(arm, cand)
    on_l1 = [i for i in range(len(cand)) if cand.links[int(cand.link_index[i])] == "l1"]
    i = on_l1[0]
    n_b = arm.normal_base("l1", cand.n_link[i], Q)
    tangent = np.cross([0.0, 0.0, 1.0], n_b)  # about joint 1's axis
    f = 12.0 * (-n_b + 0.4 * tangent / np.linalg.norm(tangent))  # inside the cone (mu 0.5)
    tau = -arm.point_jacobian("l1", cand.p_link[i], Q).T @ f
    assert abs(tau[0]) > 0.1 and np.allclose(tau[1:], 0.0, atol=1e-9)
    p_hat = pts[i] + np.array([0.0, 0.0, 0.03])
    out = ref.refine(Q[None], tau[None], p_hat[None])
    assert not out.used[0] and out.spread[0] > ref.config.max_spread_m
    np.testing.assert_array_equal(out.p_base[0], p_hat)
    loose, _ = _refiner(arm, radius_m=0.3, max_spread_m=10.0)
    assert loose.refine(Q[None], tau[None], p_hat[None]).used[0]


def test_falls_back_on_small_torque(arm: RobotModel) -> None:
    ref, cand = _refiner(arm, min_snr=10.0)
    pts = _points(arm, cand)
    i = int(np.nonzero(cand.link_index == cand.links.index("l4"))[0][0])
    weak = _planted(arm, cand, i, mag=1e-4 * 12.0)  # |τ| well under 10 noise units
    p_hat = pts[i] + 0.02
    out = ref.refine(Q[None], weak[None], p_hat[None])
    assert not out.used[0] and out.snr[0] < 10.0
    np.testing.assert_array_equal(out.p_base[0], p_hat)
    strong = _planted(arm, cand, i)
    assert ref.refine(Q[None], strong[None], p_hat[None]).used[0]


def test_tared_external_torque_takes_the_deflection_out(arm: RobotModel) -> None:
    """τ = g(q) − Jᵀf + offset at a deflected q, tare at q_rest: returns −Jᵀf exactly."""
    q_rest = Q
    q = Q + np.array([0.01, -0.02, 0.015, 0.0])
    offset = np.array([0.3, -0.2, 0.1, 0.05])
    jac = arm.point_jacobian("l3", np.array([0.15, 0.0, 0.04]), q)
    f = np.array([1.0, -2.0, -8.0])
    tau = arm.gravity_torques(q) - jac.T @ f + offset
    tare = arm.gravity_torques(q_rest) + offset
    out = tared_external_torque(arm, q[None], tau[None], tare, q_rest)
    np.testing.assert_allclose(out[0], -jac.T @ f, atol=1e-9)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="radius_m"):
        RefineConfig(radius_m=0.0)
    with pytest.raises(BundleError, match="unknown key 'radius'; valid keys"):
        RefineConfig.from_json({"radius": 0.1})
    doc = RefineConfig(prior_m=0.07).to_json()
    assert RefineConfig.from_json(doc) == RefineConfig(prior_m=0.07)


def test_point_is_one_of_the_named_choices() -> None:
    with pytest.raises(UnknownNameError, match=r"point.*mean_surface"):
        RefineConfig(point="median")
    with pytest.raises(BundleError, match="point"):
        RefineConfig.from_json({"point": "median"})


def test_posterior_mean_and_its_nearest_candidate() -> None:
    """Two candidates of equal cost inside, one outside (inf): the mean is their midpoint and
    the nearest candidate the nearer of the two to it; a row with none inside falls back."""
    p_c = np.array([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.04, 0.0, 0.0]]] * 2)
    cost = np.array([[1.0, 1.0 + 2 * np.log(3.0), np.inf], [np.inf, np.inf, np.inf]])
    mean, k = posterior_mean(cost, p_c)
    # weights 3:1 -> mean at 0.025 m; of the candidates inside, 0.0 is the nearest
    np.testing.assert_allclose(mean[0], [0.025, 0.0, 0.0], atol=1e-12)
    assert k[0] == 0
    np.testing.assert_array_equal(mean[1], p_c[1, 0])


@pytest.mark.parametrize("point", ["mode", "mean", "mean_surface"])
def test_places_a_touch_the_exact_model_places_within_2_cm(arm: RobotModel, point: str) -> None:
    """Planted exact torques on the arm's outer links plus a press's noise: wherever the
    exact model's own posterior over the whole surface (a uniform prior, the same cone fit)
    puts its mean within 2 cm of the truth and spreads less than 2 cm, the refiner, started
    from a learned estimate 6 cm off, places the touch within 2 cm (both with the exact model,
    γ 0: with the default γ 0.05 the physics is tempered by 1 + (γ‖τ‖)² and the learned
    estimate's prior pulls the point 2-4 cm towards itself on these touches: docs/results.md,
    "Session 18 (H4)"); the mean point is the posterior's mean, its candidate the one nearest
    it (the mode's: the least-cost one), and the one-frame path gives the same point."""
    exact_model = {"model_error": 0.0}  # the planted torques are the model's own
    ref, cand = _refiner(arm, n=400, point=point, min_snr=3.0, **exact_model)
    whole, _ = _refiner(arm, n=400, radius_m=10.0, prior_m=1e3, max_spread_m=10.0, **exact_model)
    pts = _points(arm, cand)
    rng = np.random.default_rng(3)
    outer = np.flatnonzero(np.isin(np.array(cand.links)[cand.link_index], ["l3", "l4"]))
    placed = 0
    for i in rng.choice(outer, size=12, replace=False):
        tau = _planted(arm, cand, int(i), mag=8.0) + rng.normal(scale=0.2 * SIGMA)
        every = whole.refine(Q[None], tau[None], pts[i][None], posterior=True).posterior
        assert every is not None and every[0] is not None
        w = every[0].weights()
        exact = w @ every[0].p_base
        spread = np.sqrt(w @ np.sum((every[0].p_base - exact) ** 2, axis=1))
        if np.linalg.norm(exact - pts[i]) > 0.02 or spread > 0.02:
            continue
        off = rng.normal(size=3)
        p_hat = pts[i] + 0.06 * off / np.linalg.norm(off)
        out = ref.refine(Q[None], tau[None], p_hat[None], posterior=True)
        # a candidate nearest a mean 2 cm off may lie up to the samples' spacing further
        tol = 0.025 if point == "mean_surface" else 0.02
        assert out.used[0] and np.linalg.norm(out.p_base[0] - pts[i]) <= tol
        assert out.posterior is not None
        post = out.posterior[0]
        assert post is not None
        mean = post.weights() @ post.p_base
        k_near = post.index[int(np.argmin(np.linalg.norm(post.p_base - mean, axis=1)))]
        k_mode = post.index[int(np.argmin(post.cost))]
        assert out.index[0] == (k_mode if point == "mode" else k_near)
        if point == "mean":
            np.testing.assert_allclose(out.p_base[0], mean, atol=1e-12)
        else:
            np.testing.assert_allclose(out.p_base[0], pts[out.index[0]], atol=1e-12)
        one = ref.refine_one(tau, p_hat, ref.localizer.geometry(Q[None]))
        np.testing.assert_allclose(one.p_base, out.p_base, atol=1e-12)
        placed += 1
    assert placed >= 4  # the check ran on enough touches to mean something


def test_sigma_scale_whitens_the_fit_but_not_the_snr_gate(arm: RobotModel) -> None:
    """sigma_scale s: the residual is whitened by s·σ (its cost over a planted touch with
    noise grows as 1/s² where the model error is off), the SNR stays in rest σ."""
    ref, cand = _refiner(arm, model_error=0.0, max_spread_m=10.0)
    tight, _ = _refiner(arm, model_error=0.0, max_spread_m=10.0, sigma_scale=0.25)
    pts = _points(arm, cand)
    i = int(np.nonzero(cand.link_index == cand.links.index("l4"))[0][0])
    tau = _planted(arm, cand, i) + np.random.default_rng(2).normal(scale=SIGMA)
    a = ref.refine(Q[None], tau[None], pts[i][None], posterior=True)
    b = tight.refine(Q[None], tau[None], pts[i][None], posterior=True)
    np.testing.assert_allclose(b.snr, a.snr, rtol=1e-12)
    assert a.posterior is not None and b.posterior is not None
    pa, pb = a.posterior[0], b.posterior[0]
    assert pa is not None and pb is not None
    d2 = np.sum((pa.p_base - pts[i]) ** 2, axis=1) / ref.config.prior_m**2
    np.testing.assert_allclose(pb.cost - d2, 16.0 * (pa.cost - d2), rtol=1e-6, atol=1e-9)
    with pytest.raises(ConfigError, match="sigma_scale"):
        RefineConfig(sigma_scale=0.0)


def test_sigma_shape_checked(arm: RobotModel) -> None:
    cand = CandidateSet.from_points(arm.sample_surface(10, rng=np.random.default_rng(0)))
    with pytest.raises(ConfigError, match=r"sigma must be \(4,\) positive"):
        Refiner(arm, cand, sigma=np.ones(3))


def test_one_frame_path_equals_the_batch(arm: RobotModel) -> None:
    """`refine_one` fits only the candidates in the radius: the same point, force, index."""
    ref, cand = _refiner(arm, max_spread_m=1.0)
    pts = _points(arm, cand)
    geo = ref.localizer.geometry(Q[None])
    rng = np.random.default_rng(3)
    for i in rng.choice(len(cand), size=8, replace=False):
        tau = _planted(arm, cand, int(i)) + rng.normal(scale=0.05, size=4)
        p_hat = pts[i] + rng.normal(scale=0.03, size=3)
        tf = tau + rng.normal(scale=0.2, size=4)
        a = ref.refine(Q[None], tau[None], p_hat[None], tau_force=tf[None])
        b = ref.refine_one(tau, p_hat, geo, tau_force=tf)
        np.testing.assert_array_equal(a.used, b.used)
        np.testing.assert_array_equal(a.index, b.index)
        np.testing.assert_allclose(a.p_base, b.p_base, atol=1e-12)
        np.testing.assert_allclose(a.force, b.force, atol=1e-9)


@pytest.fixture(scope="module")
def fr3_refined(fr3: RobotModel) -> tuple[Any, Any]:
    import torch

    from unitac.models import TrainOptions, train
    from unitac.models.synthetic import synthetic_frames
    from unitac.robots import MarkerSet

    torch.set_num_threads(1)
    rng = np.random.default_rng(7)
    pts = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in fr3.links[3:8]]
    frames = synthetic_frames(
        fr3, pts, n_configurations=3, frames_per_episode=20, seed=7, noise_nm=0.02,
        spread_rad=0.2, force_n=(8.0, 12.0),
    )  # fmt: skip
    markers = MarkerSet.from_points("fr3", "test", pts)
    opts = TrainOptions(epochs=15, seed=0, augment=0, surface_points=400)
    return train("unitac", frames, robot=fr3, markers=markers, options=opts), frames


def test_bundle_records_the_refinement_on_fixed_bases(fr3_refined: tuple[Any, Any]) -> None:
    b, _ = fr3_refined
    # new bundles fit the force with the network's as its prior (`unitac.models.force`); the
    # point is the posterior's mode (the mean is an option: docs/results.md "Session 18 (H4)")
    # (session 19: it reports the posterior's mean, `REPORT_DEFAULT`)
    want = RefineConfig(force_prior=FORCE_PRIOR, **REPORT_DEFAULT)
    assert RefineConfig.from_json(b.config["refine"]) == want
    assert b.tensor("surface.p_link").shape == (400, 3)
    # a bundle written before the keys existed loads with the cone NNLS force alone, its
    # least-cost candidate and the whole rest σ
    new = ("force_prior", "point", "sigma_scale", "report", "report_min_snr", "report_sigma_scale")
    old = RefineConfig.from_json({k: v for k, v in b.config["refine"].items() if k not in new})
    assert (old.force_prior, old.point, old.sigma_scale, old.report) == (0.0, "mode", 1.0, "")
    assert (old.report_min_snr, old.report_sigma_scale) == (None, None)
    assert not reports(old)  # it reports its decision point, as before


def test_refusals_name_the_option(arm: RobotModel, arm_frames: Any) -> None:
    from unitac.models import TrainOptions, train

    opts = TrainOptions(epochs=1, augment=0, detector="head", refine=True)
    with pytest.raises(ConfigError, match=r"refinement needs .* 'tare_norm' detector"):
        train("unitac", arm_frames, robot=arm, options=opts)
    off = train(
        "unitac", arm_frames, robot=arm, options=TrainOptions(epochs=1, augment=0, refine=False)
    )
    assert "refine" not in off.config


def test_offline_equals_live_on_recorded_frames(fr3_refined: tuple[Any, Any]) -> None:
    """`Bundle.predict` (refined) and `TouchSensor` (refined per contact frame) agree, and the
    refinement changed the point on most contact frames (so this can fail)."""
    b, frames = fr3_refined
    check_live_equals_offline(b, frames, moved_share=0.5)


def test_refined_force_has_the_network_force_as_prior(fr3_refined: tuple[Any, Any]) -> None:
    """The bundle's refined force (``force_prior`` > 0, live == offline above) is not the cone
    NNLS force alone on the refined frames (whether it is closer to the true force is
    measured on the demo's held-out data: benchmarks/force_compare.py)."""
    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_postures, rest_torques

    b, frames = fr3_refined
    kw = {
        "tare": rest_torques(frames),
        "t": frames.t,
        "episode": frames.episode,
        "q_rest": rest_postures(frames),
    }
    fused = b.predict(frames.q, frames.tau, **kw)
    nnls_cfg = dict(b.config, refine=dict(b.config["refine"], force_prior=0.0))
    nnls = Bundle(nnls_cfg, b.tensors).predict(frames.q, frames.tau, **kw)
    assert fused.force is not None and nnls.force is not None
    rows = (fused.p_contact > 0.5) & frames.contact
    changed = np.linalg.norm(fused.force - nnls.force, axis=1) > 1e-6
    assert rows.sum() > 40 and changed[rows].mean() > 0.5


def test_prepared_cones_equal_the_enumeration(arm: RobotModel) -> None:
    """The live form of the cone NNLS (inverses per active set, per posture) gives the same
    residuals and forces as `candidate_fits`."""
    from unitac.models.model_based import PreparedCones

    ref, cand = _refiner(arm)
    geo = ref.localizer.geometry(Q[None])
    cones = PreparedCones(geo, ref.weights, ref.localizer.subsets)
    idx = np.arange(0, len(cand), 3)
    # the force is unique where the point's Jacobian has rank 3 (the last link of 4 joints)
    distal = cand.link_index[idx] == cand.links.index("l4")
    for tau in np.random.default_rng(4).normal(scale=1.5, size=(5, 4)):
        a = ref.localizer.candidate_fits(None, tau[None], weights=ref.weights, geometry=geo)
        b = cones.fits(tau, idx)
        # rank-deficient points (the first links) have ill-conditioned sets: ~1e-4 relative
        np.testing.assert_allclose(b.res2[0], a.res2[0, idx], rtol=1e-3, atol=1e-6)
        np.testing.assert_allclose(b.res2[0, distal], a.res2[0, idx[distal]], rtol=1e-7)
        np.testing.assert_allclose(b.f_base[0, distal], a.f_base[0, idx[distal]], atol=1e-6)


def test_prepared_cones_residual_at_press_noise(arm: RobotModel) -> None:
    """At a press's whitening (torques ~1e3 noise units) the live NNLS's residuals equal the
    brute-force min over feasible active sets of ‖z − A λ‖² (`np.linalg.lstsq`), on the
    rank-deficient links near the base too, where an inverse of the singular Gram matrix
    (regularised by 1e-9 I) made the explained part exceed ‖z‖² (by up to ~1e3 on FR3)."""
    from unitac.models.model_based import PreparedCones

    ref, cand = _refiner(arm)
    geo = ref.localizer.geometry(Q[None])
    weights = np.full(arm.n, 1.0 / 1e-3)  # σ 1 mNm: a press's mean of ~30 frames at 5 mNm
    cones = PreparedCones(geo, weights, ref.localizer.subsets)
    idx = np.arange(len(cand))
    a = geo.a[0] * weights  # (M, K, n)
    rng = np.random.default_rng(7)
    for _ in range(3):
        i = int(rng.integers(len(cand)))
        z = geo.a[0, i].T @ rng.uniform(0.0, 5.0, a.shape[1]) + rng.normal(0.0, 1e-3, arm.n)
        zw = z * weights
        got = cones.fits(z, idx).res2[0]
        want = np.full(len(cand), float(zw @ zw))
        for sub in ref.localizer.subsets:
            for m in range(len(cand)):
                lam, *_ = np.linalg.lstsq(a[m, sub].T, zw, rcond=None)
                if np.all(lam >= 0.0):
                    want[m] = min(want[m], float(np.sum((zw - a[m, sub].T @ lam) ** 2)))
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-3)


def _two_candidates(arm: RobotModel) -> tuple[CandidateSet, np.ndarray, np.ndarray]:
    """Two surface points 1.5 cm apart on link l4 (the candidates), their base-frame points
    (2, 3) [m] at Q, and the exact torque (4,) [Nm] of a light push at the first, which the
    second explains almost as well (a two-candidate ambiguity)."""
    pool = CandidateSet.from_points(arm.sample_surface(400, rng=np.random.default_rng(5)))
    pts = _points(arm, pool)
    on = np.flatnonzero(np.array(pool.links)[pool.link_index] == "l4")
    a = int(on[0])
    d = np.linalg.norm(pts[on] - pts[a], axis=1)
    b = int(on[np.argmin(np.abs(d - 0.015))])
    surf = arm.sample_surface(400, rng=np.random.default_rng(5))
    cand = CandidateSet.from_points([surf[a], surf[b]])
    return cand, _points(arm, cand), _planted(arm, cand, 0, mag=0.4)


@pytest.mark.parametrize("decide", ["mode", "mean"])
def test_reported_point_is_the_weighted_mean_the_decision_the_mode(
    arm: RobotModel, decide: str
) -> None:
    """Planted torques with a two-candidate ambiguity: with ``report`` mean the reported point
    is the posterior's weighted mean of the two candidates, while the decision point (p_base,
    its index and force) is what `point` alone gives (the least-cost candidate for ``mode``),
    the same in the batch, one-frame and live paths; ``report`` "" reports the decision
    point (p_report None)."""
    cand, pts, tau = _two_candidates(arm)
    kw: dict[str, Any] = {"min_snr": 0.0, "prior_m": 1e3, "max_spread_m": 1.0, "model_error": 0}
    p_hat = pts.mean(axis=0)[None]
    # the noise at which the second candidate's cost exceeds the first's by 1 (weights ~5:3)
    probe = Refiner(arm, cand, sigma=SIGMA, config=RefineConfig(**kw))
    got = probe.refine(Q[None], tau[None], p_hat, posterior=True).posterior
    assert got is not None and got[0] is not None
    sigma = SIGMA * np.sqrt(np.ptp(got[0].cost))
    plain = Refiner(arm, cand, sigma=sigma, config=RefineConfig(point=decide, **kw))
    both = Refiner(arm, cand, sigma=sigma, config=RefineConfig(point=decide, report="mean", **kw))
    a = plain.refine(Q[None], tau[None], p_hat, posterior=True)
    r = both.refine(Q[None], tau[None], p_hat, posterior=True)
    assert a.p_report is None and r.used[0]
    assert a.posterior is not None and a.posterior[0] is not None
    w = a.posterior[0].weights()
    assert 0.1 < w.min() < w.max() < 0.9  # an ambiguity, not a certainty
    mean = w @ a.posterior[0].p_base
    np.testing.assert_allclose(r.reported[0], mean, atol=1e-12)
    # the decision is untouched by the report
    np.testing.assert_array_equal(r.p_base, a.p_base)
    np.testing.assert_array_equal(r.index, a.index)
    np.testing.assert_allclose(r.force, a.force, atol=1e-12)
    if decide == "mode":
        k = int(np.argmin(a.posterior[0].cost))
        np.testing.assert_allclose(r.p_base[0], a.posterior[0].p_base[k], atol=1e-12)
        assert np.linalg.norm(r.reported[0] - r.p_base[0]) > 1e-3  # so this can fail
    one = both.refine_one(tau, p_hat[0], both.localizer.geometry(Q[None]))
    live = LiveRefiner(both, cache_tol=1e-9).step(Q, tau, np.zeros(4), Q, p_hat[0])
    for out in (one, live):
        np.testing.assert_allclose(out.reported, r.reported, atol=1e-9)
        np.testing.assert_allclose(out.p_base, r.p_base, atol=1e-12)


def test_report_is_checked_and_defaults_to_the_point() -> None:
    assert RefineConfig().report == "" and RefineConfig.from_json({}).report == ""
    assert not reports(RefineConfig(report="mode", report_min_snr=10.0, report_sigma_scale=1.0))
    assert reports(RefineConfig(report_min_snr=3.0)) and reports(RefineConfig(report="mean"))
    assert RefineConfig(report_min_snr=3.0).gate_snr == 3.0
    assert RefineConfig(report_min_snr=30.0).gate_snr == 10.0
    with pytest.raises(ConfigError, match="report_min_snr"):
        RefineConfig(report_min_snr=-1.0)
    with pytest.raises(ConfigError, match="report_sigma_scale"):
        RefineConfig(report_sigma_scale=0.0)
    with pytest.raises(UnknownNameError, match="report"):
        RefineConfig(report="median")
    with pytest.raises(BundleError, match="report"):
        RefineConfig.from_json({"report": "median"})


def test_live_sensor_reports_the_mean_and_decides_as_before(fr3_refined: tuple[Any, Any]) -> None:
    """A bundle with ``report`` mean (alone, and the default `REPORT_DEFAULT`): the live
    sensor's p_contact is the offline reported point (the posterior mean), while its decision
    point, link, region and touch events are those of the same bundle without the keys,
    frame by frame; the two points differ on some contact frames (so this can fail)."""
    from dataclasses import replace

    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.runtime.estimator import TouchSensor
    from unitac.runtime.filters import NoFilter
    from unitac.types import JointFrame

    new, frames = fr3_refined
    cfg = RefineConfig.from_json(new.config["refine"])
    off = replace(cfg, report="", report_min_snr=None, report_sigma_scale=None)
    b = Bundle(dict(new.config, refine=off.to_json()), new.tensors)  # as before session 19
    for rep in ({"report": "mean"}, REPORT_DEFAULT):
        mean_b = Bundle(dict(new.config, refine=replace(off, **rep).to_json()), new.tensors)
        check_live_equals_offline(mean_b, frames, moved_share=0.5)
    # the default: the mean, its own SNR gate and noise scale
    sel = np.nonzero(frames.configuration == 1)[0]
    sub = frames.subset(sel)
    tare, q_rest = rest_torques(frames)[sel], rest_postures(frames)[sel]
    sensors = [
        TouchSensor.from_bundle(x, filter=NoFilter(), tare=tare[0], cache_tol=1e-12)
        for x in (b, mean_b)
    ]
    for s in sensors:
        s.set_tare(tare[0], q=q_rest[0])
    apart = 0
    for i in range(len(sub)):
        frame = JointFrame(10.0 * float(sub.episode[i]) + sub.t[i], sub.q[i], sub.tau[i])
        if i and sub.episode[i] != sub.episode[i - 1]:
            for s in sensors:
                s.reset()
        old, new = (s.update(frame) for s in sensors)
        assert old is not None and new is not None and old.p_decision is None
        np.testing.assert_array_equal(new.decision_point, old.p_contact)
        assert (new.link, new.region) == (old.link, old.region)
        ev_old, ev_new = sensors[0].event, sensors[1].event
        assert (ev_old is None) == (ev_new is None)
        if ev_old is not None and ev_new is not None:
            assert (ev_new.kind, ev_new.region) == (ev_old.kind, ev_old.region)
            np.testing.assert_array_equal(ev_new.point, ev_old.point)
        apart += int(np.linalg.norm(new.p_contact - old.p_contact) > 1e-4)
    assert apart > 10


def test_report_gates_and_noise_scale_are_the_reports_own(arm: RobotModel) -> None:
    """``report_min_snr`` 3 and ``report_sigma_scale`` 0.2 under the decision's 10 and 1: the
    reported point is what a refiner deciding with those settings chooses (where it uses the
    physics; the decision point elsewhere), and the decision (point, index, force, whether a
    posterior is kept) is the plain refiner's, in the batch, one-frame and live paths; some
    frames are refined for the report alone (so this can fail)."""
    kw: dict[str, Any] = {"max_spread_m": 0.3}
    dec, cand = _refiner(arm, **kw)
    both, _ = _refiner(arm, report="mean", report_min_snr=3.0, report_sigma_scale=0.2, **kw)
    alt, _ = _refiner(arm, point="mean", min_snr=3.0, sigma_scale=0.2, **kw)
    pts = _points(arm, cand)
    rng = np.random.default_rng(4)
    idx = rng.choice(len(cand), size=24, replace=False)
    mags = np.geomspace(0.05, 2.0, idx.size)
    tau = np.array([_planted(arm, cand, int(i), mag=m) for i, m in zip(idx, mags, strict=True)])
    tau += rng.normal(scale=SIGMA, size=tau.shape)
    p_hat = pts[idx] + rng.normal(scale=0.02, size=(idx.size, 3))
    q = np.repeat(Q[None], idx.size, axis=0)
    a = dec.refine(q, tau, p_hat, posterior=True)
    r = both.refine(q, tau, p_hat, posterior=True)
    c = alt.refine(q, tau, p_hat)
    np.testing.assert_array_equal(r.p_base, a.p_base)
    np.testing.assert_array_equal(r.index, a.index)
    np.testing.assert_array_equal(r.force, a.force)
    assert r.posterior is not None and a.posterior is not None
    assert [p is None for p in r.posterior] == [p is None for p in a.posterior]
    want = np.where(c.used[:, None], c.p_base, a.p_base)
    np.testing.assert_allclose(r.reported, want, atol=1e-12)
    alone = c.used & ~a.used
    assert alone.sum() >= 2 and (a.used & c.used).sum() >= 2
    geo = both.localizer.geometry(Q[None])
    live = LiveRefiner(both, cache_tol=1e-9)
    for j in range(idx.size):
        one = both.refine_one(tau[j], p_hat[j], geo)
        step = live.step(Q, tau[j], np.zeros(4), Q, p_hat[j])
        for out in (one, step):
            np.testing.assert_allclose(out.reported[0], r.reported[j], atol=1e-9)
            np.testing.assert_allclose(out.p_base[0], r.p_base[j], atol=1e-12)
            assert out.index[0] == r.index[j]


def test_calibration_pairs_are_the_decision_points(fr3_refined: tuple[Any, Any]) -> None:
    """The region confidence is calibrated on the decision point: the held-out pairs of a
    bundle that reports its posterior's mean are those of the same bundle without the keys
    (deferred and streamed refinement alike)."""
    from dataclasses import replace

    from unitac.models.bundle import Bundle
    from unitac.runtime.confidence import stream_pairs

    new, frames = fr3_refined
    cfg = RefineConfig.from_json(new.config["refine"])
    assert reports(cfg)  # the default reports the mean
    off = replace(cfg, report="", report_min_snr=None, report_sigma_scale=None)
    old = Bundle(dict(new.config, refine=off.to_json()), new.tensors)
    for defer in (True, False):
        a = stream_pairs(old, frames, skip_s=0.0, per_recording=4, defer_refine=defer)
        b = stream_pairs(new, frames, skip_s=0.0, per_recording=4, defer_refine=defer)
        np.testing.assert_array_equal(b.p_est, a.p_est)
        np.testing.assert_array_equal(b.age, a.age)
