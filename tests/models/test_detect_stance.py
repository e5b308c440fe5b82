"""The subspace detector on a standing robot ignores the stance's internal foot forces
(`unitac.models.detector.stance_internal_torques`): the basis is the torques of foot forces with
no net wrench (planted through the legs' Jacobians), the fitted projection annihilates it, and
after a press an internal-force offset that persists (the feet keep pulling against each
other) starts no new press, while the same detector fitted without it reads the offset as a
touch; the press kernel computes the same in C and numpy."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from unitac.models.detector import complement, detector_z, stance_internal_torques
from unitac.models.leg_wrench import find_feet, touch_wrench
from unitac.models.train import _fit_detector
from unitac.robots import load_robot
from unitac.runtime._fastmlp import load_library
from unitac.runtime.press import PressSpec, press_batch


@pytest.fixture(scope="module")
def spot() -> Any:
    return load_robot("spot_arm")


def _leg_torques(robot: Any, feet: Any, q: Any, df: Any) -> Any:
    """Joint torque changes (n,) [Nm] of foot-force changes df (feet, 3) [N]: −J_kᵀ Δf_k."""
    dtau = np.zeros(robot.n)
    for k, (lk, p, jix) in enumerate(zip(feet.links, feet.points, feet.joints, strict=True)):
        jac = robot.point_jacobian(lk, p, q)[:, list(jix)]
        dtau[list(jix)] -= jac.T @ df[k]
    return dtau


def _internal_forces(robot: Any, feet: Any, q: Any, rng: np.random.Generator) -> Any:
    """Random foot forces (feet, 3) [N] with zero net force and zero moment about the origin."""
    from unitac.models.leg_wrench import foot_positions

    p = foot_positions(robot, feet, q)
    # the map from stacked foot forces to the net wrench, and a random vector in its null space
    a = np.zeros((6, 3 * len(p)))
    for k, pk in enumerate(p):
        a[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a[3:, 3 * k : 3 * k + 3] = [[0, -pk[2], pk[1]], [pk[2], 0, -pk[0]], [-pk[1], pk[0], 0]]
    _, _, vt = np.linalg.svd(a)
    return (vt[6:].T @ rng.normal(size=vt.shape[0] - 6)).reshape(len(p), 3) * 20.0


def test_internal_basis_is_the_torques_of_forces_without_net_wrench(spot: Any) -> None:
    feet = find_feet(spot)
    q = spot.home.copy()
    basis = stance_internal_torques(spot, q)
    assert basis.shape == (spot.n, 3 * len(feet.links) - 6)
    np.testing.assert_allclose(basis.T @ basis, np.eye(basis.shape[1]), atol=1e-9)
    legs = sorted({j for leg in feet.joints for j in leg})
    others = [j for j in range(spot.n) if j not in legs]
    assert np.abs(basis[others]).max() == 0.0  # the arm does not feel the feet
    rng = np.random.default_rng(0)
    for _ in range(3):
        dtau = _leg_torques(spot, feet, q, _internal_forces(spot, feet, q, rng))
        assert np.linalg.norm(dtau) > 1.0
        # in the basis, and no touch wrench: the legs' wrench computation sees nothing
        resid = dtau - basis @ (basis.T @ dtau)
        assert np.linalg.norm(resid) < 1e-6 * np.linalg.norm(dtau)
        w = touch_wrench(spot, feet, q, dtau, q_rest=q, tau_rest=np.zeros(spot.n), tilt=False)
        assert np.linalg.norm(w.force) < 1e-6 and np.linalg.norm(w.moment) < 1e-6
    # a push on the body (one net force shared by the feet) is mostly outside it
    push = np.tile([0.0, 0.0, -5.0], (len(feet.links), 1))
    dtau = _leg_torques(spot, feet, q, push)
    assert np.linalg.norm(basis.T @ dtau) < 0.5 * np.linalg.norm(dtau)


def test_no_feet_no_internal_forces_and_the_complement() -> None:
    fr3 = load_robot("fr3")
    assert stance_internal_torques(fr3, fr3.home.copy()).shape == (fr3.n, 0)
    np.testing.assert_array_equal(complement(np.zeros((5, 0))), np.eye(5))
    rng = np.random.default_rng(1)
    b, _ = np.linalg.qr(rng.normal(size=(7, 2)))
    c = complement(b)
    assert c.shape == (7, 5)
    np.testing.assert_allclose(c.T @ c, np.eye(5), atol=1e-12)
    np.testing.assert_allclose(b.T @ c, 0.0, atol=1e-12)


class _Frames(SimpleNamespace):
    """The fields of `LabeledFrames` the detector fit reads."""

    def __len__(self) -> int:
        return int(self.tau.shape[0])


def _recordings(spot: Any, rng: np.random.Generator) -> Any:
    """Short recordings as the datasets hold them (rest, then a held push on the body; they end
    at the release, so no internal-force offset is ever in them), at 60 Hz, under noise."""
    feet = find_feet(spot)
    q = spot.home.copy()
    n_ep, per_ep = 60, 48
    tau, contact, ep, t, kind = [], [], [], [], []
    for i in range(n_ep + 6):
        x = rng.normal(0.0, 0.3, (per_ep, spot.n))
        c = np.zeros(per_ep, dtype=bool)
        if i < n_ep:
            f = rng.normal(size=3) * np.array([1.0, 1.0, 0.5])
            f *= rng.uniform(3.0, 12.0) / np.linalg.norm(f)
            share = rng.dirichlet(np.ones(len(feet.links)))[:, None]
            c[12:] = True
            x[12:] += _leg_torques(spot, feet, q, share * f)
        tau.append(x)
        contact.append(c)
        ep.append(np.full(per_ep, i))
        t.append(np.arange(per_ep) / 60.0)
        kind.append(np.full(per_ep, "marker" if i < n_ep else "no_contact"))
    return _Frames(
        tau=np.concatenate(tau),
        contact=np.concatenate(contact),
        episode=np.concatenate(ep),
        t=np.concatenate(t),
        kind=np.concatenate(kind),
        q=np.tile(q, (n_ep + 6) * per_ep).reshape(-1, spot.n),
    )


def _fit(frames: Any, ignore: Any) -> tuple[float, Any, Any]:
    cfg: dict[str, Any] = {}
    ten: dict[str, Any] = {}
    _fit_detector(frames, np.zeros_like(frames.tau), cfg, ten, ranks=(3,), ignore=ignore)
    return float(cfg["detector"]["threshold"]), ten["detector.sigma"], ten["detector.proj"]


def test_an_internal_force_offset_after_a_press_starts_no_press(spot: Any) -> None:
    rng = np.random.default_rng(2)
    frames = _recordings(spot, rng)
    feet = find_feet(spot)
    q = spot.home.copy()
    basis = stance_internal_torques(spot, q)
    thr, sigma, proj = _fit(frames, basis)
    thr_0, sigma_0, proj_0 = _fit(frames, None)
    np.testing.assert_allclose(proj @ basis, 0.0, atol=1e-9)  # blind to internal forces
    # a live stream: 1 s rest, a 1 s push, then the feet keep internal forces (no touch)
    n = spot.n
    t = np.arange(240) / 60.0
    tau = rng.normal(0.0, 0.3, (240, n))
    push = _leg_torques(spot, feet, q, np.tile([0.0, 2.0, -2.0], (len(feet.links), 1)))
    tau[60:120] += push
    offset = _leg_torques(spot, feet, q, _internal_forces(spot, feet, q, rng))
    offset *= 3.0 / np.linalg.norm(offset)  # 3 Nm over the legs
    tau[120:] += offset
    spec = PressSpec(drop=0.3, ring=0.8, ring_s=1.0)
    after = t >= 3.0  # the push's ringing is over
    for backend in ("numpy", "c"):
        if backend == "c" and load_library() is None:
            continue
        kw: dict[str, Any] = dict(spec=spec, backend=backend)
        _, z = press_batch(tau, np.zeros(n), t, sigma=sigma, threshold=thr, proj=proj, **kw)
        assert np.mean(z[70:120] > thr) > 0.9  # the push is a press
        assert not np.any(z[after] > thr)  # the offset is not
        _, z0 = press_batch(tau, np.zeros(n), t, sigma=sigma_0, threshold=thr_0, proj=proj_0, **kw)
        assert np.mean(z0[after] > thr_0) > 0.5  # fitted on the torques alone, it is a touch
    # the kernel's score is the detector's formula
    np.testing.assert_allclose(detector_z(offset, sigma, proj), 0.0, atol=1e-9)


def test_training_leaves_the_internal_forces_out_on_feet_only(spot: Any) -> None:
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector

    frames = _recordings(spot, np.random.default_rng(3))
    tare = np.zeros_like(frames.tau)
    basis = stance_internal_torques(spot, spot.home.copy())

    def fit(floating: bool, **kw: Any) -> Any:
        parts = BundleParts()
        cfg = UnitacConfig(detector_subspace=True, **kw)
        fit_press_detector(frames, tare, cfg, parts, floating=floating, robot=spot)
        return parts

    on = fit(True)
    assert on.sections["detector"]["rank"] > 0
    assert on.sections["detector"]["ignored_directions"] == basis.shape[1]
    np.testing.assert_allclose(on.tensors["detector.proj"] @ basis, 0.0, atol=1e-9)
    for parts in (fit(True, detector_stance=False), fit(False)):  # as before session 15
        assert "ignored_directions" not in parts.sections["detector"]
        assert np.abs(parts.tensors["detector.proj"] @ basis).max() > 1e-3


def test_the_default_detector_is_the_subspace_on_fixed_bases_only(spot: Any) -> None:
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector
    from unitac.models.train import TrainOptions

    assert TrainOptions().detector_subspace is None and UnitacConfig().detector_subspace is None
    frames = _recordings(spot, np.random.default_rng(4))
    tare = np.zeros_like(frames.tau)
    ranks = {}
    for floating in (False, True):
        parts = BundleParts()
        fit_press_detector(frames, tare, UnitacConfig(), parts, floating=floating, robot=spot)
        ranks[floating] = parts.sections["detector"]["rank"]
        assert ("detector.proj" in parts.tensors) == (ranks[floating] > 0)
    assert ranks[False] > 0 and ranks[True] == 0  # a standing robot keeps the per-joint score
