"""The floating-base refinement (`unitac.models.refine_floating`) on Spot's model: planted
touches on the body, a leg and the arm are recovered (point and force), noise keeps the error
bounded, and it falls back where the torque is small or the posterior flat."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError, UnknownNameError
from unitac.models.leg_wrench import find_feet, foot_positions
from unitac.models.model_based import CandidateSet
from unitac.models.refine import RefineConfig
from unitac.models.refine_floating import FloatingRefiner
from unitac.robots import load_robot
from unitac.robots.model import RobotModel

#: prior off, no model error, no fallbacks: the physics alone decides
EXACT = RefineConfig(radius_m=0.3, prior_m=100.0, model_error=0.0, min_snr=0.0, max_spread_m=10.0)


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


@pytest.fixture(scope="module")
def cand(spot: RobotModel) -> CandidateSet:
    return CandidateSet.from_points(spot.sample_surface(400, rng=np.random.default_rng(3)))


def _nz(spot: RobotModel) -> int:
    legs = {j for leg in find_feet(spot).joints for j in leg}
    return 6 + spot.n - len(legs)


def _refiner(spot: RobotModel, cand: CandidateSet, config: RefineConfig) -> FloatingRefiner:
    return FloatingRefiner(spot, cand, kind="wrench", scale=np.full(_nz(spot), 0.2), config=config)


def _planted(
    spot: RobotModel, q: np.ndarray, link: str, p_link: np.ndarray, f: np.ndarray
) -> np.ndarray:
    """Δτ of force f [N, body frame] at p_link on `link`, standing quasi-statically: the chain
    from the body to the point sees −J_pᵀ f, the feet carry the wrench (least-norm split)."""
    feet = find_feet(spot)
    pf = foot_positions(spot, feet, q)
    p = spot.point_base(link, p_link, q)
    a = np.zeros((6, 12))
    for k in range(4):
        px, py, pz = pf[k]
        a[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a[3:, 3 * k : 3 * k + 3] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    df = a.T @ np.linalg.solve(a @ a.T, np.r_[-f, -np.cross(p, f)])
    dtau = -spot.point_jacobian(link, p_link, q).T @ f
    for k in range(4):
        dtau -= spot.point_jacobian(feet.links[k], feet.points[k], q).T @ df[3 * k : 3 * k + 3]
    out: np.ndarray = dtau
    return out


def _pick(cand: CandidateSet, link: str) -> int:
    return int(np.nonzero(cand.link_index == cand.links.index(link))[0][0])


@pytest.mark.parametrize("link", ["body", "front_left_lower_leg", "arm_link_el0", "arm_link_wr1"])
def test_recovers_planted_touch(spot: RobotModel, cand: CandidateSet, link: str) -> None:
    ref = _refiner(spot, cand, EXACT)
    q = spot.home.copy()
    i = _pick(cand, link)
    geo = ref.cones(q).geometry
    p_true = geo.p_base[0, i]
    f = geo.e_base[0, i].T @ np.array([4.0, 1.0, 2.0, 3.0])  # inside the cone
    dtau = _planted(spot, q, link, cand.p_link[i], f)
    p_hat = p_true + np.array([0.05, -0.04, 0.03])  # the network: 7 cm off
    out = ref.refine(dtau[None], q[None], q, p_hat[None])
    assert out.used[0]
    assert out.index[0] == i
    np.testing.assert_allclose(out.p_base[0], p_true, atol=1e-9)
    if "leg" in link:
        # a force along the line from a lower-leg point to its foot goes straight to the ground:
        # the joints see only part of it, so the force is not unique; the fitted one explains
        # the torques exactly
        z = ref.measure(dtau[None], np.zeros(spot.n), q)[0]
        np.testing.assert_allclose(ref.truth(q, link, p_true, out.force[0], q), z, atol=1e-4)
    else:
        np.testing.assert_allclose(out.force[0], f, rtol=1e-4, atol=1e-4)  # the 1e-9 ridge


def test_noisy_touches_stay_close(spot: RobotModel, cand: CandidateSet) -> None:
    """Spot-like noise (σ 0.3 Nm per joint) on 15 N touches at 12 body and arm points, the
    learned estimate 8 cm off: the refined point is within 6 cm on average, better than the
    network's 8."""
    cfg = RefineConfig(radius_m=0.2, prior_m=0.1, model_error=0.05, min_snr=0.0, max_spread_m=1.0)
    sigma = 0.3
    probe = _refiner(spot, cand, cfg)
    q = spot.home.copy()
    rng = np.random.default_rng(7)
    # the measurement's noise from the joint noise (the same maps the refiner uses)
    z_noise = probe.measure(rng.normal(scale=sigma, size=(2000, spot.n)), np.zeros(spot.n), q)
    ref = FloatingRefiner(spot, cand, kind="wrench", scale=z_noise.std(axis=0), config=cfg)
    geo = ref.cones(q).geometry
    links = ("body", "arm_link_el0", "arm_link_wr0")
    rows = [i for i in range(len(cand)) if cand.links[int(cand.link_index[i])] in links]
    errs = []
    for i in rng.choice(rows, size=12, replace=False):
        link = cand.links[int(cand.link_index[i])]
        f = 15.0 * geo.e_base[0, i].mean(axis=0)
        dtau = _planted(spot, q, link, cand.p_link[i], f) + rng.normal(scale=sigma, size=spot.n)
        off = rng.normal(size=3)
        p_hat = geo.p_base[0, i] + 0.08 * off / np.linalg.norm(off)
        out = ref.refine(dtau[None], q[None], q, p_hat[None])
        errs.append(np.linalg.norm(out.p_base[0] - geo.p_base[0, i]))
    assert np.mean(errs) < 0.06


def test_falls_back_on_small_torque_and_flat_residual(spot: RobotModel, cand: CandidateSet) -> None:
    q = spot.home.copy()
    i = _pick(cand, "body")
    probe = _refiner(spot, cand, EXACT)
    geo = probe.cones(q).geometry
    f = geo.e_base[0, i].sum(axis=0)
    dtau = _planted(spot, q, "body", cand.p_link[i], 10.0 * f)
    p_hat = geo.p_base[0, i][None] + 0.03
    # small torque: below min_snr noise units, the network's point is kept
    small = _refiner(spot, cand, RefineConfig(min_snr=1e6))
    out = small.refine(dtau[None], q[None], q, p_hat)
    assert not out.used[0]
    np.testing.assert_array_equal(out.p_base, p_hat)
    assert np.all(np.isnan(out.force))
    # a flat residual: every candidate explains it equally (huge model error), spread > limit
    flat = _refiner(spot, cand, RefineConfig(model_error=1e6, max_spread_m=0.05, min_snr=0.0))
    out = flat.refine(dtau[None], q[None], q, p_hat)
    assert not out.used[0]
    assert out.spread[0] > 0.05
    np.testing.assert_array_equal(out.p_base, p_hat)


def test_stance_kind_recovers_its_own_touch(spot: RobotModel, cand: CandidateSet) -> None:
    """The stance response model: a touch generated by the same response is recovered."""
    kp = np.full(spot.n, 600.0)
    ref = FloatingRefiner(
        spot, cand, kind="stance", scale=np.full(spot.n, 0.2), kp=kp, config=EXACT
    )
    q = spot.home.copy()
    i = _pick(cand, "body")
    geo = ref.cones(q).geometry
    lam = np.array([1.0, 3.0, 2.0, 0.5])
    dtau = geo.a[0, i].T @ lam
    out = ref.refine(dtau[None], q[None], q, geo.p_base[0, i][None] + 0.05)
    assert out.index[0] == i
    np.testing.assert_allclose(out.force[0], geo.e_base[0, i].T @ lam, rtol=1e-4, atol=1e-4)


def test_calibration_and_bad_arguments(spot: RobotModel, cand: CandidateSet) -> None:
    nz = _nz(spot)
    q = spot.home.copy()
    ref = _refiner(spot, cand, EXACT)
    dtau = np.random.default_rng(0).normal(size=(3, spot.n))
    z = ref.measure(dtau, np.zeros(spot.n), q)
    cal = np.diag(np.linspace(0.5, 1.5, nz))
    np.testing.assert_allclose(
        ref.with_calibration(cal).measure(dtau, np.zeros(spot.n), q), z @ cal
    )
    with pytest.raises(ConfigError, match="fixed base"):
        FloatingRefiner(load_robot("fr3"), cand, kind="wrench", scale=np.ones(nz))
    with pytest.raises(UnknownNameError, match="stance"):
        FloatingRefiner(spot, cand, kind="legs", scale=np.ones(nz))
    with pytest.raises(ConfigError, match="scale"):
        FloatingRefiner(spot, cand, kind="wrench", scale=np.ones(nz - 1))
    with pytest.raises(ConfigError, match="kp"):
        FloatingRefiner(spot, cand, kind="stance", scale=np.ones(spot.n))
    with pytest.raises(ConfigError, match="calibration"):
        FloatingRefiner(spot, cand, kind="wrench", scale=np.ones(nz), calibration=np.eye(3))
