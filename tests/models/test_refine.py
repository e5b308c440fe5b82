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
    RefineConfig,
    Refiner,
    posterior_mean,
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
    assert RefineConfig.from_json(b.config["refine"]) == RefineConfig(force_prior=FORCE_PRIOR)
    assert b.tensor("surface.p_link").shape == (400, 3)
    # a bundle written before the keys existed loads with the cone NNLS force alone, its
    # least-cost candidate and the whole rest σ
    new = ("force_prior", "point", "sigma_scale")
    old = RefineConfig.from_json({k: v for k, v in b.config["refine"].items() if k not in new})
    assert (old.force_prior, old.point, old.sigma_scale) == (0.0, "mode", 1.0)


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
