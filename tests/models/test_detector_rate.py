"""The whitened signal-subspace score's statistics on planted torques (`unitac.models.detector`):
at rest k z² is χ² with k degrees of freedom, so its false-alarm rate at a threshold is the χ²
tail; a planted touch of whitened size λ inside the fitted subspace is detected at the
non-central χ²(k, λ) tail, one within the noise level (λ near the threshold) about half the
time; correlated joint noise is whitened, so the per-joint score detects the same touch less
often; and the press kernel's score of a constant torque is the same formula."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from unitac.models.detector import detector_z, subspace_projection, whitener
from unitac.runtime._fastmlp import load_library
from unitac.runtime.press import PressSpec, press_batch

N_JOINTS = 8
RANK = 2
M = 20000


def _planted(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Σ (n, n) correlated rest noise [Nm²], V (n, k) touch directions [Nm], fitted P (k, n))."""
    a = rng.normal(size=(N_JOINTS, N_JOINTS))
    cov = 0.04 * (a @ a.T / N_JOINTS + 0.2 * np.eye(N_JOINTS))
    v = rng.normal(size=(N_JOINTS, RANK))
    rest = rng.multivariate_normal(np.zeros(N_JOINTS), cov, size=M)
    touch = rng.normal(0.0, 3.0, (M // 4, RANK)) @ v.T
    touch += rng.multivariate_normal(np.zeros(N_JOINTS), cov, size=M // 4)
    proj = subspace_projection(whitener(rest), touch, RANK)
    return cov, v, proj


def _binomial_tol(p: float, n: int) -> float:
    return 4.0 * float(np.sqrt(p * (1.0 - p) / n)) + 2e-3


@pytest.mark.parametrize("alpha", [0.01, 0.1])
def test_rest_false_alarms_follow_the_chi2_tail(alpha: float) -> None:
    rng = np.random.default_rng(11)
    cov, _, proj = _planted(rng)
    thr = float(np.sqrt(stats.chi2.isf(alpha, RANK) / RANK))
    rest = rng.multivariate_normal(np.zeros(N_JOINTS), cov, size=M)
    rate = float(np.mean(detector_z(rest, np.ones(N_JOINTS), proj) > thr))
    assert abs(rate - alpha) < _binomial_tol(alpha, M)


@pytest.mark.parametrize("lam", [4.0, 9.0, 20.0])
def test_a_planted_touch_is_detected_at_the_noncentral_chi2_rate(lam: float) -> None:
    rng = np.random.default_rng(12)
    cov, v, proj = _planted(rng)
    thr = float(np.sqrt(stats.chi2.isf(0.01, RANK) / RANK))  # 1 % false alarms at rest
    # a touch along V with whitened size λ: |W s|² = s' Σ⁻¹ s = λ
    d = v @ np.array([1.0, -0.5])
    s = d * np.sqrt(lam / float(d @ np.linalg.solve(cov, d)))
    frames = s + rng.multivariate_normal(np.zeros(N_JOINTS), cov, size=M)
    rate = float(np.mean(detector_z(frames, np.ones(N_JOINTS), proj) > thr))
    want = float(stats.ncx2.sf(RANK * thr**2, RANK, lam))
    assert abs(rate - want) < _binomial_tol(want, M)
    if lam == 9.0:  # within the noise level: about half of the frames
        assert 0.35 < rate < 0.65
        # per joint, at its own 1 % false-alarm level, the same touch is found less often
        sigma = np.sqrt(np.diag(cov))
        rest = rng.multivariate_normal(np.zeros(N_JOINTS), cov, size=M)
        thr_pj = float(np.quantile(detector_z(rest, sigma), 0.99))
        assert float(np.mean(detector_z(frames, sigma) > thr_pj)) < rate - 0.1


@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_the_press_score_of_a_held_torque_is_the_formula(backend: str) -> None:
    if backend == "c" and load_library() is None:
        pytest.skip("the C kernel does not build here")
    rng = np.random.default_rng(13)
    _, v, proj = _planted(rng)
    tau = np.tile(v @ np.array([0.4, 0.2]), (90, 1))
    t = np.arange(90) / 30.0
    spec = PressSpec(smooth_s=0.1)
    _, z = press_batch(
        tau,
        np.zeros(N_JOINTS),
        t,
        sigma=np.ones(N_JOINTS),
        threshold=np.inf,
        spec=spec,
        proj=proj,
        backend=backend,
    )
    np.testing.assert_allclose(z[-1], detector_z(tau[-1], np.ones(N_JOINTS), proj)[0], rtol=1e-9)


def test_the_blind_per_joint_score_is_the_per_joint_score_without_the_ignored_directions() -> None:
    from unitac.models.detector import complement, per_joint_projection

    rng = np.random.default_rng(14)
    sigma = rng.uniform(0.1, 0.5, N_JOINTS)
    basis = np.linalg.qr(rng.normal(size=(N_JOINTS, 3)))[0]  # (n, 3) orthonormal
    proj = per_joint_projection(sigma, basis)
    assert proj.shape == (N_JOINTS - 3, N_JOINTS)
    e = rng.normal(size=(50, N_JOINTS))
    kept = e - (e @ basis) @ basis.T
    np.testing.assert_allclose(detector_z(e, sigma, proj), detector_z(kept, sigma), rtol=1e-10)
    # blind to the ignored directions, the per-joint score on the rest
    np.testing.assert_allclose(detector_z(basis.T * 5.0, sigma, proj), 0.0, atol=1e-10)
    inside = rng.normal(size=(20, N_JOINTS - 3)) @ complement(basis).T
    np.testing.assert_allclose(detector_z(inside, sigma, proj), detector_z(inside, sigma))
