"""The settle-weighted press mean (`PressSpec.settle_s`, session 17): the maths of its weights,
a planted press whose early frames carry a decaying transient (the settle-weighted mean
recovers the settled torque, the plain mean does not), causality, C == numpy, and the spec's
JSON (documents without the key read as the plain mean, the plain mean writes no key)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.runtime._fastmlp import load_library
from unitac.runtime.press import SETTLE_W_MIN, PressSpec, press_batch

N = 6
SIGMA = np.full(N, 0.3)
RATE = 30.0


def _transient_press(rng: np.random.Generator, *, noise: float = 0.3) -> tuple[Any, Any, Any]:
    """Rest (10 frames), then a 1.5 s press: the settled tared torque e_set (n,) [Nm] plus,
    along another direction, a transient 3 × |e_set| decaying with 0.25 s (the stance's
    response while a push builds up). tau (T, n), t (T,) [s], e_set (n,)."""
    d1, d2 = rng.normal(size=N), rng.normal(size=N)
    d2 -= d2 @ d1 / (d1 @ d1) * d1
    e_set = 3.0 * d1 / np.linalg.norm(d1)
    frames = 10 + round(1.5 * RATE)
    t = np.arange(frames) / RATE
    s = np.clip(t - t[10], 0.0, None)
    e = np.zeros((frames, N))
    e[10:] = e_set + 9.0 * (d2 / np.linalg.norm(d2)) * np.exp(-s[10:] / 0.25)[:, None]
    return e + rng.normal(0.0, noise, size=e.shape), t, e_set


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_settle_weights_are_exact(backend: str) -> None:
    """Noise-free, the press torque is Σ w e / Σ w with w = 1 − exp(−(t − t0) / settle_s),
    t0 the frame before the press's first (one detected press from frame 3 on)."""
    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    t = np.arange(20) / RATE
    e = np.zeros((20, N))
    e[3:] = np.linspace(4.0, 1.0, 17)[:, None] * np.ones(N)
    spec = PressSpec(smooth_s=0.0, reset_k=0.0, settle_s=0.2)
    teff, _ = press_batch(e, np.zeros(N), t, sigma=SIGMA, threshold=1.0, spec=spec, backend=backend)
    w = np.maximum(1.0 - np.exp(-(t[3:] - t[2]) / 0.2), SETTLE_W_MIN)
    want = np.cumsum(w[:, None] * e[3:], axis=0) / np.cumsum(w)[:, None]
    np.testing.assert_allclose(teff[3:], want, rtol=1e-12)
    plain, _ = press_batch(e, np.zeros(N), t, sigma=SIGMA, threshold=1.0, spec=PressSpec(
        smooth_s=0.0, reset_k=0.0), backend=backend)  # fmt: skip
    mean = np.cumsum(e[3:], axis=0) / np.arange(1, 18)[:, None]
    np.testing.assert_allclose(plain[3:], mean, rtol=1e-12)


def test_settle_mean_recovers_the_settled_press_and_the_plain_mean_does_not() -> None:
    rng = np.random.default_rng(17)
    errs: dict[str, list[float]] = {"plain": [], "settle": []}
    for _ in range(20):
        tau, t, e_set = _transient_press(rng)
        for name, settle in (("plain", 0.0), ("settle", 0.5)):
            spec = PressSpec(smooth_s=0.1, reset_k=0.0, settle_s=settle)
            teff, _ = press_batch(tau, np.zeros(N), t, sigma=SIGMA, threshold=2.0, spec=spec)
            late = t >= t[10] + 1.0  # a second into the press
            errs[name].append(float(np.linalg.norm(teff[late] - e_set, axis=1).mean()))
    plain, settle = np.mean(errs["plain"]), np.mean(errs["settle"])
    # the plain mean keeps a share of the transient, 9 × 0.25 s / 1.2 s ≈ 1.9 Nm at 1.2 s;
    # the settle-weighted one weighs the transient's frames less: ∫ w 9 e^(−s/0.25) / ∫ w ≈ 1.0
    assert plain > 1.6
    assert settle < 0.6 * plain


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_settle_mean_is_causal_and_c_equals_numpy(backend: str) -> None:
    """Appending frames never changes a past frame's press torque or score; C == numpy."""
    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    rng = np.random.default_rng(23)
    tau, t, _ = _transient_press(rng)
    spec = PressSpec(smooth_s=0.1, reset_k=4.0, settle_s=0.4, max_frames=30, drop=0.3, ring=0.7)
    kw: dict[str, Any] = {"sigma": SIGMA, "threshold": 2.0, "spec": spec, "backend": backend}
    full, z_full = press_batch(tau, np.zeros(N), t, **kw)
    for cut in (12, 25, 40):
        part, z_part = press_batch(tau[:cut], np.zeros(N), t[:cut], **kw)
        np.testing.assert_array_equal(part, full[:cut])
        np.testing.assert_array_equal(z_part, z_full[:cut])
    if backend == "c":
        other, z_other = press_batch(tau, np.zeros(N), t, **{**kw, "backend": "numpy"})
        np.testing.assert_allclose(full, other, atol=1e-12)
        np.testing.assert_allclose(z_full, z_other, atol=1e-12)
    assert np.sum(z_full > 2.0) > 20  # one long press
    assert not np.allclose(full[z_full > 2.0], press_batch(tau, np.zeros(N), t, **{
        **kw, "spec": PressSpec(smooth_s=0.1, reset_k=4.0, max_frames=30, drop=0.3, ring=0.7)
    })[0][z_full > 2.0])  # fmt: skip


def test_settle_spec_json_and_validation() -> None:
    # the plain mean writes no settle key: the documents of bundles written before stay as
    # they were, and a document without the key reads as the plain mean
    assert "settle_s" not in PressSpec().to_json()
    assert PressSpec.from_json(PressSpec().to_json()).settle_s == 0.0
    spec = PressSpec(settle_s=0.5, drop=0.3, ring=0.7)
    assert spec.to_json()["settle_s"] == 0.5
    assert PressSpec.from_json(spec.to_json()) == spec
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match=r"press\.settle_s"):
            PressSpec(settle_s=bad)
