"""The refiner's posterior over the contact point (`unitac.models.refine.Posterior`): the same
from the batch, the one-frame and the live paths, for the fixed and the floating base; it
sums to 1 and peaks at the chosen point."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.models.model_based import CandidateSet
from unitac.models.refine import LiveRefiner, Posterior, RefineConfig, Refiner
from unitac.models.refine_floating import FloatingRefiner, LiveFloatingRefiner
from unitac.robots import load_robot
from unitac.robots.model import RobotModel

Q = np.array([0.3, -0.6, 1.1, 0.4])
SIGMA = np.full(4, 0.01)  # [Nm]


def _arm_refiner(arm: RobotModel) -> tuple[Refiner, np.ndarray, CandidateSet]:
    cand = CandidateSet.from_points(arm.sample_surface(300, rng=np.random.default_rng(5)))
    ref = Refiner(arm, cand, sigma=SIGMA, config=RefineConfig(max_spread_m=1.0))
    pts = ref.localizer.geometry(Q[None]).p_base[0]
    return ref, pts, cand


def _frames(
    arm: RobotModel, cand: CandidateSet, pts: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n planted touches (12 N into the surface, noisy torques) and learned estimates 3 cm
    off: tau_ext (n, 4) [Nm], p_hat (n, 3) [m], the touched candidates (n,)."""
    rng = np.random.default_rng(3)
    idx = rng.choice(len(cand), size=n, replace=False)
    taus, p_hat = [], []
    for i in idx:
        link = cand.links[int(cand.link_index[i])]
        f = -12.0 * arm.normal_base(link, cand.n_link[i], Q)
        taus.append(-arm.point_jacobian(link, cand.p_link[i], Q).T @ f)
        p_hat.append(pts[i] + rng.normal(scale=0.03, size=3))
    tau = np.array(taus) + rng.normal(scale=0.01, size=(n, 4))
    return tau, np.array(p_hat), idx


def _same(a: Posterior | None, b: Posterior | None, *, atol: float = 1e-9) -> None:
    assert (a is None) == (b is None)
    if a is None or b is None:
        return
    order_a, order_b = np.argsort(a.index), np.argsort(b.index)
    np.testing.assert_array_equal(a.index[order_a], b.index[order_b])
    # live: one prepared inverse per active set and posture (`PreparedCones`); offline: per
    # frame (measured apart by <= 5e-7 of a cost since the cone NNLS skips dependent sets)
    np.testing.assert_allclose(a.cost[order_a], b.cost[order_b], rtol=0.0, atol=atol)
    np.testing.assert_allclose(a.weights()[order_a], b.weights()[order_b], atol=atol)
    assert a.index[int(np.argmin(a.cost))] == b.index[int(np.argmin(b.cost))]
    assert a.used == b.used


def test_fixed_base_batch_one_frame_and_live_agree(arm: RobotModel) -> None:
    ref, pts, cand = _arm_refiner(arm)
    tau, p_hat, _ = _frames(arm, cand, pts, 12)
    n = tau.shape[0]
    batch = ref.refine(np.tile(Q, (n, 1)), tau, p_hat, posterior=True, chunk=5)
    assert batch.posterior is not None and len(batch.posterior) == n
    geo = ref.localizer.geometry(Q[None])
    live = LiveRefiner(ref, cache_tol=1e-12, posterior=True)
    zero = np.zeros(4)
    for i in range(n):
        one = ref.refine_one(tau[i], p_hat[i], geo, posterior=True)
        # LiveRefiner takes the measured torque and the tare: tau = tare + tau_ext at q_rest = q
        step = live.step(Q, tau[i], zero, Q, p_hat[i])
        assert one.posterior is not None and step.posterior is not None
        _same(batch.posterior[i], one.posterior[0])
        _same(batch.posterior[i], step.posterior[0], atol=1e-5)
    # without asking: no posterior, the same points
    plain = ref.refine(np.tile(Q, (n, 1)), tau, p_hat, chunk=5)
    assert plain.posterior is None
    np.testing.assert_array_equal(plain.index, batch.index)


def test_posterior_sums_to_one_and_peaks_at_the_chosen_point(arm: RobotModel) -> None:
    ref, pts, cand = _arm_refiner(arm)
    tau, p_hat, idx = _frames(arm, cand, pts, 12)
    out = ref.refine(np.tile(Q, (12, 1)), tau, p_hat, posterior=True)
    assert out.posterior is not None
    near_w, near_share = [], []
    # a touch near the base loads the joints too little to refine (no posterior)
    assert sum(p is not None for p in out.posterior) >= 8
    for i, post in enumerate(out.posterior):
        if post is None:
            assert out.snr[i] < ref.config.min_snr
            continue
        for t in (0.5, 1.0, 4.0):
            w = post.weights(t)
            assert w.shape == post.cost.shape and np.all(w >= 0)
            assert float(w.sum()) == pytest.approx(1.0)
        assert post.used == bool(out.used[i])
        if out.used[i]:
            assert post.index[int(np.argmax(post.weights()))] == out.index[i]
        # the weight within 2 cm of the planted touch, against those candidates' share
        close = np.linalg.norm(post.p_base - pts[idx[i]], axis=1) < 0.02
        near_w.append(float(post.weights()[close].sum()))
        near_share.append(float(close.mean()))
        # every candidate within the radius of the learned estimate, none outside
        d = np.linalg.norm(pts[post.index] - p_hat[i], axis=1)
        assert np.all(d <= ref.config.radius_m + 1e-12)
        assert np.sum(np.linalg.norm(pts - p_hat[i], axis=1) <= ref.config.radius_m) == d.size
    # the torques put the weight near the touch (4 joints, 0.01 Nm noise: within 2 cm ~45 %)
    assert np.mean(near_w) > 3.0 * np.mean(near_share)
    # a higher temperature flattens it
    post = next(p for p in out.posterior if p is not None)
    assert post.weights(4.0).max() < post.weights(1.0).max()


def test_small_torque_has_no_posterior(arm: RobotModel) -> None:
    ref, pts, cand = _arm_refiner(arm)
    tau, p_hat, _ = _frames(arm, cand, pts, 2)
    out = ref.refine(np.tile(Q, (2, 1)), 1e-5 * tau, p_hat, posterior=True)
    assert out.posterior == (None, None)
    live = LiveRefiner(ref, cache_tol=1e-12, posterior=True)
    assert live.step(Q, 1e-5 * tau[0], np.zeros(4), Q, p_hat[0]).posterior == (None,)


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


def test_floating_base_batch_and_live_agree(spot: RobotModel) -> None:
    """Standing Spot, random tared torques of touch size and estimates on the body and arm:
    `FloatingRefiner.refine` in chunks and `LiveFloatingRefiner.step` frame by frame give the
    same posteriors."""
    from unitac.models.leg_wrench import find_feet

    cand = CandidateSet.from_points(spot.sample_surface(300, rng=np.random.default_rng(3)))
    legs = {j for leg in find_feet(spot).joints for j in leg}
    nz = 6 + spot.n - len(legs)
    cfg = RefineConfig(radius_m=0.2, min_snr=0.0, max_spread_m=1.0)
    ref = FloatingRefiner(spot, cand, kind="wrench", scale=np.full(nz, 0.2), config=cfg)
    q = spot.home.copy()
    geo = ref.cones(q).geometry
    rng = np.random.default_rng(9)
    n = 6
    idx = rng.choice(len(cand), size=n, replace=False)
    dtau = rng.normal(scale=3.0, size=(n, spot.n))
    p_hat = geo.p_base[0, idx] + rng.normal(scale=0.03, size=(n, 3))
    batch = ref.refine(dtau, np.tile(q, (n, 1)), q, p_hat, posterior=True, chunk=4)
    assert batch.posterior is not None
    live = LiveFloatingRefiner(ref, posterior=True)
    zero = np.zeros(spot.n)
    for i in range(n):
        step = live.step(q, dtau[i], zero, q, p_hat[i])
        assert step.posterior is not None
        _same(batch.posterior[i], step.posterior[0], atol=1e-5)
    assert any(p is not None for p in batch.posterior)
