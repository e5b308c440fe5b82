"""The tare-norm detector's threshold puts the still robot well under contact, also when the
recordings are mostly contact frames (the F1 optimum then lies below the rest noise)."""

from __future__ import annotations

import importlib
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from unitac.models.train import _fit_detector, detector_score
from unitac.runtime.network import Detector


def test_rest_frames_sit_well_under_contact_with_mostly_contact_recordings() -> None:
    rng = np.random.default_rng(8)
    n, sigma = 19, 0.3
    n_rest, n_ramp, n_touch = 300, 3000, 6000  # 90 % contact frames, a third with no signal
    tau = rng.normal(0.0, sigma, (n_rest + n_ramp + n_touch, n))
    tau[n_rest + n_ramp :] += rng.uniform(0.5, 3.0, (n_touch, n))  # pressed: a few Nm
    contact = np.arange(tau.shape[0]) >= n_rest
    kind = np.where(contact, "marker", "no_contact")
    frames: Any = SimpleNamespace(tau=tau, contact=contact, kind=kind)
    tare = np.zeros_like(tau)
    config: dict[str, Any] = {}
    tensors: dict[str, Any] = {}
    _fit_detector(frames, tare, config, tensors)
    det_cfg = config["detector"]
    det = Detector(tensors["detector.sigma"], det_cfg["threshold"], det_cfg["slope"])
    z = detector_score(tau, tare, tensors["detector.sigma"])
    # the trap: everything called contact has F1 2*0.9/1.9 = 0.95, a threshold under the rest
    # noise would win on F1 alone
    rest_p = det.probability(tau[:n_rest], tare[:n_rest])
    assert np.quantile(rest_p, 0.995) <= 0.2 + 1e-9 and np.median(rest_p) < 0.05
    assert det_cfg["threshold"] >= det_cfg["threshold_floor"] > np.quantile(z[:n_rest], 0.995)
    # pressed frames are still found
    assert np.mean(det.probability(tau[n_rest + n_ramp :], tare[n_rest + n_ramp :]) > 0.5) > 0.95


def _light_press_frames(rng: np.random.Generator) -> Any:
    """30 rest recordings and 60 press recordings (2 s at 30 Hz, contact from 0.3 s to the
    end): a third of the presses strong, the others light: per-joint z 1.4, about where the
    threshold lands above the rest noise, so their smoothed score hovers around it."""
    n, sigma, m = 8, 0.3, 60
    d = rng.normal(size=n)
    d /= np.linalg.norm(d)
    taus, contact, kind, ep, t = [], [], [], [], []
    for i in range(90):
        tau = rng.normal(0.0, sigma, (m, n))
        c = np.zeros(m, bool)
        if i >= 30:
            c[9:] = True
            amp = 2.5 if i % 3 == 0 else 1.4
            tau[9:] += amp * sigma * np.sqrt(n) * d * rng.uniform(0.9, 1.1)
        taus.append(tau)
        contact.append(c)
        kind.append(np.full(m, "marker" if i >= 30 else "no_contact"))
        ep.append(np.full(m, i))
        t.append(np.arange(m) / 30.0)
    cat = np.concatenate
    return SimpleNamespace(
        tau=cat(taus), contact=cat(contact), kind=cat(kind), episode=cat(ep), t=cat(t)
    )


def test_release_is_fitted_where_light_presses_flicker(monkeypatch: pytest.MonkeyPatch) -> None:
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector
    from unitac.models.train import PRESS_RELEASES

    # the floor over every rest frame (the default), which puts the threshold at the light
    # presses' score (with the settled floor it lies under them: they do not flicker)
    monkeypatch.setattr(importlib.import_module("unitac.models.train"), "DETECTOR_REST_SETTLE", 0.0)
    frames = _light_press_frames(np.random.default_rng(2))
    tare = np.zeros_like(frames.tau)
    parts = BundleParts()
    # the per-joint score (a fixed base's default is the subspace one since session 15)
    cfg = UnitacConfig(press_release=None, detector_subspace=False)
    press, z = fit_press_detector(frames, tare, cfg, parts)
    det = parts.sections["detector"]
    choice = det["release_choice"]
    assert sorted(choice) == sorted(f"train_f1_release_{r:g}" for r in PRESS_RELEASES)
    # the light presses' frames are kept in the press: a release below 1 wins on F1
    assert press.release < 1.0
    assert choice[f"train_f1_release_{press.release:g}"] > choice["train_f1_release_1"]
    assert parts.sections["press"]["release"] == press.release
    # and the scores returned are the ones of that press (the point head's frame mask)
    hit = z > det["threshold"]
    assert np.sum(hit & frames.contact) / np.sum(hit) >= 0.98
    # a given release is used as given
    fixed = BundleParts()
    cfg1 = UnitacConfig(press_release=1.0, detector_subspace=False)
    press1, _ = fit_press_detector(frames, tare, cfg1, fixed)
    assert press1.release == 1.0
    assert list(fixed.sections["detector"]["release_choice"]) == ["train_f1_release_1"]


def test_rebound_logic_is_on_for_floating_bases_only() -> None:
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector

    frames = _light_press_frames(np.random.default_rng(3))
    tare = np.zeros_like(frames.tau)
    cfg = UnitacConfig(detector_subspace=False)
    fixed, _ = fit_press_detector(frames, tare, cfg, BundleParts(), floating=False)
    legged, _ = fit_press_detector(frames, tare, cfg, BundleParts(), floating=True)
    assert (fixed.drop, fixed.ring) == (0.0, 0.0)
    assert (legged.drop, legged.ring, legged.ring_s) == (
        cfg.press_drop,
        cfg.press_ring,
        cfg.press_ring_s,
    )
    assert legged.drop > 0.0 and legged.ring > 0.0
    forced, _ = fit_press_detector(
        frames,
        tare,
        UnitacConfig(press_rebound=True, detector_subspace=False),
        BundleParts(),
        floating=False,
    )
    assert forced.drop == cfg.press_drop


def test_the_settled_floor_is_the_still_robot_not_each_recordings_start(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A smoothed stream starts from its first, unsmoothed frame: in short rest recordings those
    starts set the rest score's 99.5th percentile. The settled floor leaves them out, so it is
    the still robot's level in a continuous stream, which stays at p <= 0.2 there; off (the
    default) the floor is over every rest frame."""
    from unitac.models.methods.base import BundleParts
    from unitac.models.methods.unitac import UnitacConfig, fit_press_detector
    from unitac.runtime.network import Detector
    from unitac.runtime.press import press_batch

    rng = np.random.default_rng(5)
    frames = _light_press_frames(rng)
    tare = np.zeros_like(frames.tau)
    cfg = UnitacConfig(detector_subspace=False, press_rebound=False)
    off = BundleParts()
    fit_press_detector(frames, tare, cfg, off)
    assert off.sections["detector"]["rest_settle_s"] == 0.0
    monkeypatch.setattr(importlib.import_module("unitac.models.train"), "DETECTOR_REST_SETTLE", 3.0)
    parts = BundleParts()
    press, z = fit_press_detector(frames, tare, cfg, parts)
    det = parts.sections["detector"]
    assert det["threshold_floor"] < 0.8 * off.sections["detector"]["threshold_floor"]
    assert press.smooth_s > 0.0 and det["rest_settle_s"] == pytest.approx(3.0 * press.smooth_s)
    rest = frames.kind == "no_contact"
    start = rest & (frames.t < det["rest_settle_s"])
    settled = rest & ~start
    assert np.quantile(z[start], 0.9) > 1.4 * np.quantile(z[settled], 0.9)  # the starts' noise
    assert det["rest_z_q995"] == pytest.approx(np.quantile(z[settled], 0.995))
    assert det["rest_z_q995"] < 0.8 * np.quantile(z[rest], 0.995)
    # one continuous rest stream (what a live tare sees): the still robot stays under p = 0.2
    n = frames.tau.shape[1]
    tau = rng.normal(0.0, 0.3, (6000, n))
    sigma = parts.tensors["detector.sigma"]
    _, z_live = press_batch(
        tau,
        np.zeros(n),
        np.arange(6000) / 30.0,
        sigma=sigma,
        threshold=det["threshold"],
        spec=press,
    )
    p = Detector(sigma, det["threshold"], det["slope"]).probability_of_score(z_live[30:])
    assert np.quantile(p, 0.995) <= 0.2 + 1e-9
