"""A yaw moment carried by the feet's friction early in a press (session 17 H3): planted on
Spot's model, the settle-weighted press mean (`PressSpec.settle_s`) lets the floating refiner
place a side touch fore and aft where the plain press mean does not."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.models.leg_wrench import find_feet, foot_positions
from unitac.models.model_based import CandidateSet
from unitac.models.refine import RefineConfig
from unitac.models.refine_floating import FloatingRefiner
from unitac.robots.model import RobotModel
from unitac.runtime.press import PressSpec, press_batch

#: prior off, no model error, no fallbacks: the physics alone decides
EXACT = RefineConfig(radius_m=0.5, prior_m=100.0, model_error=0.0, min_snr=0.0, max_spread_m=10.0)
RATE = 30.0


def _legs_torque(spot: RobotModel, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Δτ (n,) [Nm] of the legs carrying the touch wrench (6,) [N, Nm about the body origin]
    (least-norm split of the four feet's forces)."""
    feet = find_feet(spot)
    pf = foot_positions(spot, feet, q)
    a = np.zeros((6, 12))
    for k in range(4):
        px, py, pz = pf[k]
        a[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a[3:, 3 * k : 3 * k + 3] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    df = a.T @ np.linalg.solve(a @ a.T, -wrench)
    dtau = np.zeros(spot.n)
    for k in range(4):
        dtau -= spot.point_jacobian(feet.links[k], feet.points[k], q).T @ df[3 * k : 3 * k + 3]
    return dtau


@pytest.fixture(scope="module")
def side(spot: RobotModel) -> CandidateSet:
    """Candidates on the body's left side (outward normal +y), dense along x."""
    pts = spot.sample_surface(6000, rng=np.random.default_rng(5))
    keep = [p for p in pts if p.link == spot.base_link and p.normal_link[1] > 0.95]
    assert len(keep) > 40
    return CandidateSet.from_points(keep)


def test_settle_mean_places_a_side_touch_the_plain_mean_does_not(
    spot: RobotModel, side: CandidateSet
) -> None:
    q = spot.home.copy()
    nz = 6 + spot.n - 12
    ref = FloatingRefiner(spot, side, kind="wrench", scale=np.full(nz, 0.2), config=EXACT)
    geo = ref.cones(q).geometry
    i = int(np.argmin(np.abs(geo.p_base[0, :, 0] - 0.3)))  # a front-side point, x ≈ 0.3 m
    p_true = geo.p_base[0, i]
    f = np.array([0.0, -12.0, 0.0])  # a push on the left side, along its inward normal
    wrench = np.r_[f, np.cross(p_true, f)]
    # 0.3 s at rest, then 1.5 s of the push; the legs see the yaw moment's share
    # 1 - exp(-s / 0.25), the feet's torsional friction carrying the rest (no joint sees it)
    n_rest, n_press = 9, round(1.5 * RATE)
    t = np.arange(n_rest + n_press) / RATE
    s = np.r_[np.zeros(n_rest), t[n_rest:] - t[n_rest - 1]]
    tau = np.zeros((t.size, spot.n))
    for k in range(n_rest, t.size):
        w = wrench.copy()
        w[5] *= 1.0 - np.exp(-s[k] / 0.25)
        tau[k] = _legs_torque(spot, q, w)
    sigma = np.full(spot.n, 0.05)
    points = {}
    for name, settle in (("plain", 0.0), ("settle", 0.5)):
        spec = PressSpec(smooth_s=0.0, reset_k=0.0, settle_s=settle)
        teff, z = press_batch(tau, np.zeros(spot.n), t, sigma=sigma, threshold=1.0, spec=spec)
        assert np.all(z[n_rest:] > 1.0) and np.all(z[:n_rest] < 1.0)  # one press, from its start
        last = teff[-1:]
        out = ref.refine(last, q[None], q, (p_true + np.array([0.08, 0.0, 0.0]))[None])
        assert out.used[0]
        points[name] = out.p_base[0]
    err = {k: float(np.linalg.norm(v - p_true)) for k, v in points.items()}
    # the plain mean's yaw moment is 0.83 of the true one at 1.5 s (the fitted point slides
    # back along the side, x ≈ 0.83 x_true); the weighted mean's 0.92
    assert points["plain"][0] < p_true[0] - 0.035
    assert err["settle"] < 0.6 * err["plain"]
