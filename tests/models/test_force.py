"""The force at the contact (`unitac.models.force`): the physics at the point with the
network's force as its prior, alone and through the refiner."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.force import edge_map, fuse_force
from unitac.models.model_based import CandidateSet, ModelBasedLocalizer
from unitac.models.refine import RefineConfig, Refiner
from unitac.robots.model import RobotModel

Q = np.array([0.2, -0.4, 0.1, -2.0, 0.1, 1.8, 0.6])  # an FR3 posture [rad]
SIGMA = np.full(7, 0.02)  # [Nm]


def _candidates(fr3: RobotModel, link: str, n: int = 5) -> CandidateSet:
    return CandidateSet.from_points(
        fr3.sample_surface(n, rng=np.random.default_rng(3), links=[link])
    )


def _force_in_cone(fr3: RobotModel, cand: CandidateSet, i: int, mag: float) -> np.ndarray:
    """A force of `mag` [N] 20° off the inward normal of candidate i (base frame)."""
    link = cand.links[int(cand.link_index[i])]
    n = fr3.normal_base(link, cand.n_link[i], Q)
    t = np.cross(n, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t)
    d = -np.cos(np.radians(20)) * n + np.sin(np.radians(20)) * t
    out: np.ndarray = mag * d
    return out


def _jac(fr3: RobotModel, cand: CandidateSet, i: int) -> np.ndarray:
    out: np.ndarray = fr3.point_jacobian(cand.links[int(cand.link_index[i])], cand.p_link[i], Q)
    return out


def test_edge_map_is_minus_the_jacobian_transpose(fr3: RobotModel) -> None:
    cand = _candidates(fr3, "fr3_link6")
    geo = ModelBasedLocalizer(fr3, cand).geometry(Q[None])
    a = edge_map(geo.a[0], geo.e_base[0])  # (M, n, 3)
    for i in range(len(cand)):
        np.testing.assert_allclose(a[i], -_jac(fr3, cand, i).T, atol=1e-9)


def test_planted_force_is_recovered_exactly_from_a_wrong_prior(fr3: RobotModel) -> None:
    """Fixed base, τ = −J_pᵀ f exactly, no model error: the physics wins over a prior 60 %
    off, to < 0.1 % of |f| at a torque σ of 1 mNm (exact torques: the physics decides)."""
    cand = _candidates(fr3, "fr3_link6")
    for i in range(len(cand)):
        f = _force_in_cone(fr3, cand, i, 12.0)
        a = -_jac(fr3, cand, i).T
        prior = 0.4 * f + np.array([3.0, -2.0, 1.0])
        out = fuse_force(
            a[None], (a @ f)[None], prior[None], weights=np.full(7, 1e3), prior_rel=0.2,
            model_error=0.0,
        )  # fmt: skip
        assert np.linalg.norm(out[0] - f) / 12.0 < 1e-3


def test_directions_the_torques_do_not_see_come_from_the_prior(fr3: RobotModel) -> None:
    """On link 1 only joint 1 moves: one direction of f is seen, two are not. The fused
    force keeps the prior's unseen components and takes the seen one from the torque."""
    cand = _candidates(fr3, "fr3_link1")
    f = _force_in_cone(fr3, cand, 0, 10.0)
    a = -_jac(fr3, cand, 0).T
    _, s, vt = np.linalg.svd(a)
    assert s[1] < 1e-9 * s[0]  # rank 1
    seen, unseen = vt[0], vt[1]
    prior = f + 4.0 * unseen + 3.0 * seen
    out = fuse_force(
        a[None], (a @ f)[None], prior[None], weights=1 / SIGMA, prior_rel=0.2, model_error=0.0
    )[0]
    assert abs((out - f) @ unseen - 4.0) < 1e-6
    assert abs((out - f) @ seen) < 0.05  # 3 N of prior error along the seen axis: gone


def test_force_error_falls_with_press_length(fr3: RobotModel) -> None:
    """Under torque noise, the force fitted to the mean of k frames (a steady press) is off by
    less the longer the press (noise / √k), down to what the weak prior holds."""
    cand = _candidates(fr3, "fr3_link6")
    rng = np.random.default_rng(11)
    sigma = np.full(7, 0.3)  # Spot-like noise [Nm]
    errs = []
    for k in (1, 10, 100):
        e = []
        for trial in range(40):
            i = trial % len(cand)
            f = _force_in_cone(fr3, cand, i, 8.0)
            a = -_jac(fr3, cand, i).T
            tau = (a @ f)[None] + rng.normal(scale=sigma, size=(k, 7))
            prior = f + rng.normal(scale=1.0, size=3)
            out = fuse_force(
                a[None],
                tau.mean(axis=0)[None],
                prior[None],
                weights=1 / sigma,
                prior_rel=1.0,
                model_error=0.0,
            )
            e.append(np.linalg.norm(out[0] - f) / 8.0)
        errs.append(float(np.median(e)))
    assert errs[0] > 2 * errs[1] > 4 * errs[2]


def test_refiner_force_with_the_prior(fr3: RobotModel) -> None:
    """`Refiner` with force_prior > 0 returns the fused force at the chosen candidate; a
    non-finite prior (no force head) falls back to the cone NNLS force, as force_prior 0."""
    cand = _candidates(fr3, "fr3_link6")
    cfg = RefineConfig(model_error=0.0, force_prior=0.2)
    ref = Refiner(fr3, cand, sigma=SIGMA, config=cfg)
    plain = Refiner(fr3, cand, sigma=SIGMA, config=RefineConfig(model_error=0.0))
    i = 2
    f = _force_in_cone(fr3, cand, i, 15.0)
    tau = (-_jac(fr3, cand, i).T @ f)[None]
    p = fr3.point_base(cand.links[int(cand.link_index[i])], cand.p_link[i], Q)[None]
    prior = (f + np.array([5.0, 0.0, -5.0]))[None]
    out = ref.refine(Q[None], tau, p, force_prior=prior)
    assert out.used[0]
    assert np.linalg.norm(out.force[0] - f) / 15.0 < 0.01
    geo = ref.localizer.geometry(Q[None])
    one = ref.refine_one(tau[0], p[0], geo, force_prior=prior[0])
    np.testing.assert_allclose(one.force, out.force, atol=1e-9)
    nan = ref.refine(Q[None], tau, p, force_prior=np.full((1, 3), np.nan))
    np.testing.assert_allclose(nan.force, plain.refine(Q[None], tau, p).force, atol=1e-12)


def test_bad_options_name_the_field() -> None:
    with pytest.raises(ConfigError, match="force_prior"):
        RefineConfig(force_prior=-0.1)
    a = np.zeros((1, 7, 3))
    with pytest.raises(ConfigError, match="force_prior"):
        fuse_force(a, np.zeros((1, 7)), np.zeros((1, 3)), weights=1 / SIGMA, prior_rel=0.0,
                   model_error=0.0)  # fmt: skip
    with pytest.raises(ConfigError, match="a"):
        edge_map(np.zeros((1, 4, 7)), np.zeros((1, 3, 3)))
