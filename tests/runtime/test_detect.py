"""The signal-subspace contact detector (`unitac.models.detector`, which the runtime's press
state and kernel twin call): the whitener whitens, the fitted subspace holds the planted touch
directions, light touches under correlated noise are found far more often than by the per-joint
score at the same precision, the bundle's detector section reads the projection, and the press
kernel (C and numpy) computes the same score."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from unitac.errors import BundleError, ConfigError
from unitac.models import detector as model_detector
from unitac.models.detector import Detector, detector_z, subspace_projection, whitener
from unitac.models.train import _fit_detector
from unitac.runtime._fastmlp import load_library
from unitac.runtime.press import PressSpec, press_batch

N = 12


def _noise(rng: np.random.Generator, rows: int) -> Any:
    """Rest noise (rows, N) [Nm] with a strong common mode (a legged robot's shared load)."""
    common = rng.normal(0.0, 0.4, (rows, 1)) * np.linspace(0.5, 1.5, N)
    return common + rng.normal(0.0, 0.1, (rows, N))


def test_whitener_whitens_correlated_noise() -> None:
    rng = np.random.default_rng(0)
    e = _noise(rng, 20000)
    w = whitener(e)
    cov = np.cov((e @ w.T).T)
    np.testing.assert_allclose(cov, np.eye(N), atol=1e-4)  # up to the small ridge
    with pytest.raises(ConfigError, match="rest frames"):
        whitener(e[:1])


def test_detector_z_per_joint_and_projected() -> None:
    rng = np.random.default_rng(1)
    e = rng.normal(size=(50, N))
    sigma = rng.uniform(0.1, 0.5, N)
    np.testing.assert_allclose(detector_z(e, sigma), np.sqrt(np.mean((e / sigma) ** 2, axis=1)))
    # the per-joint score is the projected one with P = diag(1 / sigma)
    np.testing.assert_allclose(detector_z(e, sigma, np.diag(1.0 / sigma)), detector_z(e, sigma))
    p = rng.normal(size=(3, N))
    np.testing.assert_allclose(detector_z(e, sigma, p), np.sqrt(np.mean((e @ p.T) ** 2, axis=1)))


class _Frames(SimpleNamespace):
    """The fields of `LabeledFrames` the detector fit reads."""

    def __len__(self) -> int:
        return int(self.tau.shape[0])


def _touch_frames(seed: int) -> tuple[Any, Any]:
    """Recordings of light touches whose torques lie in a planted 3-D subspace, under the
    correlated noise: (frames, basis (N, 3))."""
    rng = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(rng.normal(size=(N, 3)))
    n_ep, per_ep, rest_ep = 120, 30, 20
    tau, contact, ep, t, kind = [], [], [], [], []
    for i in range(n_ep + rest_ep):
        x = _noise(rng, per_ep)
        c = np.zeros(per_ep, dtype=bool)
        if i < n_ep:
            c[5:] = True
            # 0.6-1.2 Nm along the subspace: about 0.2-0.35 Nm per joint, under the rest noise
            x[5:] += (basis @ rng.normal(size=3)) / np.sqrt(3.0) * rng.uniform(0.6, 1.2)
        tau.append(x)
        contact.append(c)
        ep.append(np.full(per_ep, i))
        t.append(np.arange(per_ep) / 30.0)
        kind.append(np.full(per_ep, "marker" if i < n_ep else "no_contact"))
    frames = _Frames(
        tau=np.concatenate(tau),
        contact=np.concatenate(contact),
        episode=np.concatenate(ep),
        t=np.concatenate(t),
        kind=np.concatenate(kind),
    )
    return frames, basis


def _recall_at(z: Any, frames: Any, thr: float) -> tuple[float, float]:
    det = z > thr
    c = frames.contact
    return float(np.mean(det[c])), float(np.sum(det & c) / max(np.sum(det), 1))


def test_subspace_holds_the_planted_directions() -> None:
    frames, basis = _touch_frames(2)
    e = frames.tau
    w = whitener(e[~frames.contact])
    p = subspace_projection(w, e[frames.contact], 3)
    # the touch torques that P sees are the planted ones: P annihilates the complement of the
    # whitened subspace, so a torque in span(basis) keeps its whitened norm through P
    v = basis @ np.array([1.0, -0.5, 0.3])
    assert np.linalg.norm(p @ v) == pytest.approx(np.linalg.norm(w @ v), rel=0.05)
    with pytest.raises(ConfigError, match="rank"):
        subspace_projection(w, e[frames.contact], N + 1)


def test_subspace_detector_finds_light_touches_per_joint_misses() -> None:
    frames, _ = _touch_frames(3)
    tare = np.zeros_like(frames.tau)
    cfg_j: dict[str, Any] = {}
    ten_j: dict[str, Any] = {}
    z_j = _fit_detector(frames, tare, cfg_j, ten_j)
    cfg_s: dict[str, Any] = {}
    ten_s: dict[str, Any] = {}
    z_s = _fit_detector(frames, tare, cfg_s, ten_s, ranks=(2, 3, 4))
    assert cfg_j["detector"]["rank"] == 0 and "detector.proj" not in ten_j
    k = cfg_s["detector"]["rank"]
    assert k in (2, 3, 4)
    assert ten_s["detector.proj"].shape == (k, N) and cfg_s["detector"]["proj"] == "detector.proj"
    rec_j, _ = _recall_at(z_j, frames, cfg_j["detector"]["threshold"])
    rec_s, prec_s = _recall_at(z_s, frames, cfg_s["detector"]["threshold"])
    assert prec_s >= 0.98
    assert rec_s > 0.8 and rec_j < 0.05  # measured: 0.85 against 0.002
    # the score the fit returns is the one the detector computes
    np.testing.assert_allclose(
        z_s, detector_z(frames.tau, ten_s["detector.sigma"], ten_s["detector.proj"])
    )


@pytest.mark.parametrize("smooth_s", [0.0, 0.1])
def test_press_kernel_projected_score_c_equals_numpy(smooth_s: float) -> None:
    if load_library() is None:
        pytest.skip("no C compiler")
    frames, _ = _touch_frames(4)
    w = whitener(frames.tau[~frames.contact])
    p = subspace_projection(w, frames.tau[frames.contact], 3)
    sigma = np.full(N, 0.3)
    spec = PressSpec(smooth_s=smooth_s)
    kw: dict[str, Any] = dict(sigma=sigma, threshold=1.0, spec=spec, episode=frames.episode)
    te_c, z_c = press_batch(frames.tau, np.zeros(N), frames.t, backend="c", proj=p, **kw)
    te_n, z_n = press_batch(frames.tau, np.zeros(N), frames.t, backend="numpy", proj=p, **kw)
    np.testing.assert_allclose(z_c, z_n, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(te_c, te_n, rtol=1e-10, atol=1e-12)
    if smooth_s == 0.0:  # unsmoothed: the score of each frame alone
        np.testing.assert_allclose(z_n, detector_z(frames.tau, sigma, p), rtol=1e-10)
    with pytest.raises(ConfigError, match="proj"):
        press_batch(frames.tau, np.zeros(N), frames.t, proj=p[:, :-1], **kw)


def test_one_formula_and_the_config_reads_the_projection() -> None:
    from unitac.runtime import _fastmlp, press
    from unitac.runtime.network import Detector as RuntimeDetector

    assert press.detector_z is model_detector.detector_z
    assert _fastmlp.detector_z is model_detector.detector_z
    assert RuntimeDetector is Detector
    frames, _ = _touch_frames(5)
    tare = np.zeros_like(frames.tau)
    cfg: dict[str, Any] = {}
    ten: dict[str, Any] = {}
    _fit_detector(frames, tare, cfg, ten, ranks=(3,))
    det = Detector.from_config(cfg, ten)
    assert det is not None and det.proj is not None and det.proj.shape == (3, N)
    np.testing.assert_allclose(
        det.score(frames.tau, tare), detector_z(frames.tau, det.sigma, ten["detector.proj"])
    )
    # without the projection the same section scores per joint, as bundles before it did
    per_joint = Detector.from_config({"detector": {**cfg["detector"], "proj": None}}, ten)
    assert per_joint is not None and per_joint.proj is None
    np.testing.assert_allclose(
        per_joint.score(frames.tau, tare),
        np.sqrt(np.mean((frames.tau / det.sigma) ** 2, axis=1)),
    )
    with pytest.raises(BundleError, match=r"detector\.proj names tensor 'detector\.proj'"):
        Detector.from_config(cfg, {"detector.sigma": ten["detector.sigma"]})
