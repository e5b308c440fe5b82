"""The legs as a six-axis force sensor: a planted touch wrench is recovered exactly."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.leg_wrench import find_feet, foot_positions, touch_wrench, up_from_feet
from unitac.robots import load_robot


def test_planted_wrench_is_recovered_exactly() -> None:
    spot = load_robot("spot_arm")
    feet = find_feet(spot)
    assert len(feet.links) == 4
    q = spot.home.copy()
    p_feet = foot_positions(spot, feet, q)
    rng = np.random.default_rng(0)
    for _ in range(5):
        f_touch = rng.normal(0.0, 10.0, size=3)
        p_c = np.array([0.3, 0.1, 0.05]) + rng.normal(0.0, 0.1, size=3)
        # foot-force changes that carry the touch (min-norm over 12 unknowns, 6 equations)
        a = np.zeros((6, 12))
        for k in range(4):
            a[:3, 3 * k : 3 * k + 3] = np.eye(3)
            px, py, pz = p_feet[k]
            a[3:, 3 * k : 3 * k + 3] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
        rhs = np.r_[-f_touch, -np.cross(p_c, f_touch)]
        df = np.linalg.lstsq(a, rhs, rcond=None)[0].reshape(4, 3)
        dtau = np.zeros(spot.n)
        for k, (lk, p, jix) in enumerate(zip(feet.links, feet.points, feet.joints, strict=True)):
            jac = spot.point_jacobian(lk, p, q)
            dtau -= jac.T @ df[k]
            assert set(np.nonzero(np.abs(jac.T @ df[k]) > 1e-12)[0]) <= set(jix)
        tau_rest = rng.normal(size=spot.n)
        w = touch_wrench(spot, feet, q, tau_rest + dtau, q_rest=q, tau_rest=tau_rest)
        np.testing.assert_allclose(w.force, f_touch, atol=1e-8)
        np.testing.assert_allclose(w.moment, np.cross(p_c, f_touch), atol=1e-8)
        # the line of action passes through the touched point
        np.testing.assert_allclose(np.cross(w.point_on_line - p_c, f_touch), 0.0, atol=1e-8)


def test_up_from_the_feet_plane() -> None:
    feet = np.array([[0.3, 0.2, -0.5], [0.3, -0.2, -0.5], [-0.3, 0.2, -0.5], [-0.3, -0.2, -0.5]])
    np.testing.assert_allclose(up_from_feet(feet), [0.0, 0.0, 1.0], atol=1e-12)
    th = 0.05  # the body pitched by th: the ground plane tilts the other way in the body frame
    rot = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    np.testing.assert_allclose(up_from_feet(feet @ rot.T), rot @ [0.0, 0.0, 1.0], atol=1e-12)
    with pytest.raises(ConfigError, match="fixed base"):
        find_feet(load_robot("fr3"))
