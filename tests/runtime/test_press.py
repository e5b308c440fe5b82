"""Whole-press estimation: the press torque (C and numpy agree, noise falls as 1/sqrt(frames),
a slide restarts the mean), the live sensor equals the batch path, and a trained bundle's
location error falls with the press length under noise."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models import TrainOptions, train
from unitac.models.bundle import Bundle
from unitac.models.synthetic import synthetic_frames
from unitac.robots import MarkerSet
from unitac.runtime._fastmlp import load_library
from unitac.runtime.estimator import TouchSensor
from unitac.runtime.filters import NoFilter
from unitac.runtime.press import PressSpec, press_batch, stream_starts
from unitac.types import JointFrame

N = 6
SIGMA = np.full(N, 0.3)


def _press_stream(rng: np.random.Generator, *, frames: int = 60) -> tuple[Any, Any, Any]:
    """Rest, a press along d1 ramping in, then (a slide) along d2; tau (T, n), t (T,), true e."""
    d1 = rng.normal(size=N)
    d2 = rng.normal(size=N)
    e = np.zeros((frames, N))
    e[10:35] = 4.0 * d1 / np.linalg.norm(d1) * np.minimum(1.0, np.arange(25)[:, None] / 5 + 0.2)
    e[35:50] = 4.0 * d2 / np.linalg.norm(d2)
    tare = rng.normal(size=N)
    tau = tare + e + rng.normal(0.0, 0.3, size=e.shape)
    return tau, tare, e


def test_press_batch_c_equals_numpy_and_restarts_on_a_slide() -> None:
    if load_library() is None:
        pytest.skip("no C compiler: the numpy path is the only one")
    rng = np.random.default_rng(3)
    tau, tare, e = _press_stream(rng)
    t = np.arange(len(tau)) / 30.0
    spec = PressSpec(smooth_s=0.1, reset_k=4.0)
    a, za = press_batch(tau, tare, t, sigma=SIGMA, threshold=2.0, spec=spec, backend="c")
    b, zb = press_batch(tau, tare, t, sigma=SIGMA, threshold=2.0, spec=spec, backend="numpy")
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(za, zb, atol=1e-12)
    # the held press: the press torque is nearer the truth than the frame's torque
    held = slice(20, 35)
    assert np.linalg.norm(a[held] - tare - e[held]) < 0.5 * np.linalg.norm(
        tau[held] - tare - e[held]
    )
    # after the slide (frame 35) the press torque follows the new direction within a few frames
    d2 = e[40] / np.linalg.norm(e[40])
    after = (a[40:50] - tare) @ d2 / np.linalg.norm(a[40:50] - tare, axis=1)
    assert np.all(after > 0.9)
    # without the restart, the old direction lingers in the mean
    c, _ = press_batch(tau, tare, t, sigma=SIGMA, threshold=2.0, spec=PressSpec(reset_k=0.0))
    stuck = (c[40:50] - tare) @ d2 / np.linalg.norm(c[40:50] - tare, axis=1)
    assert np.mean(stuck) < np.mean(after) - 0.1


def test_press_noise_falls_with_press_length() -> None:
    rng = np.random.default_rng(5)
    n_frames, trials = 40, 200
    errs = np.zeros((trials, n_frames))
    spec = PressSpec(smooth_s=0.0, reset_k=4.0)
    t = np.arange(n_frames) / 30.0
    for k in range(trials):
        d = rng.normal(size=N)
        e = np.tile(3.0 * d / np.linalg.norm(d), (n_frames, 1))
        tau = e + rng.normal(0.0, 0.3, size=e.shape)
        te, _ = press_batch(tau, np.zeros(N), t, sigma=SIGMA, threshold=1.5, spec=spec)
        errs[k] = np.linalg.norm(te - e, axis=1)
    rms = np.sqrt(np.mean(errs**2, axis=0))
    # mean over k frames: error ~ 1/sqrt(k)
    assert rms[0] / rms[15] == pytest.approx(4.0, rel=0.25)
    assert rms[35] < rms[8] < rms[1]


def test_stream_starts_and_spec_validation() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.0, 0.1, 0.2])
    np.testing.assert_array_equal(stream_starts(None, t), [1, 0, 0, 1, 0, 0])
    ep = np.array([0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(stream_starts(ep, t), [1, 0, 1, 1, 0, 0])
    with pytest.raises(ConfigError, match=r"press\.reset_k"):
        PressSpec(reset_k=-1.0)
    with pytest.raises(ConfigError, match=r"press\.max_frames"):
        PressSpec(max_frames=-2)
    assert PressSpec.from_json(PressSpec(smooth_s=0.2).to_json()) == PressSpec(smooth_s=0.2)
    assert PressSpec.from_json(PressSpec(release=0.6).to_json()) == PressSpec(release=0.6)
    # a bundle written before the release existed: no hysteresis
    old = {k: v for k, v in PressSpec().to_json().items() if k != "release"}
    assert PressSpec.from_json(old).release == 1.0
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ConfigError, match=r"press\.release"):
            PressSpec(release=bad)
    with pytest.raises(ConfigError, match=r"press\.drop"):
        PressSpec(drop=1.0)
    with pytest.raises(ConfigError, match=r"press\.ring\b"):
        PressSpec(ring=-0.1)
    with pytest.raises(ConfigError, match=r"press\.ring_s"):
        PressSpec(ring_s=0.0)
    full = PressSpec(release=0.8, drop=0.3, ring=0.7, ring_s=0.8)
    assert PressSpec.from_json(full.to_json()) == full


def _starts(z: Any, thr: float) -> int:
    """How many times the score z (T,) rises above thr (press onsets)."""
    above = z > thr
    return int(np.sum(above[1:] & ~above[:-1]) + above[0])


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_release_keeps_a_light_press_one_press(backend: str) -> None:
    """A light press whose score hovers at the threshold flickers in and out of the press
    without hysteresis; with release 0.6 it is one press from onset to release, its score
    divided by the release inside (so p(z) >= 0.5 throughout) and C == numpy."""
    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    rng = np.random.default_rng(5)
    d = rng.normal(size=N)
    d /= np.linalg.norm(d)
    thr = 2.0
    e = np.zeros((150, N))
    e[20:110] = d * thr * 0.3 * np.sqrt(N)  # per-joint z of e: exactly the threshold
    tau = e + rng.normal(0.0, 0.3, size=e.shape)
    t = np.arange(150) / 30.0
    tare = np.zeros(N)
    kw: dict[str, Any] = {"sigma": SIGMA, "threshold": thr, "backend": backend}
    _, z1 = press_batch(tau, tare, t, spec=PressSpec(), **kw)
    teff, z6 = press_batch(tau, tare, t, spec=PressSpec(release=0.6), **kw)
    assert _starts(z1, thr) >= 3  # flickers
    assert _starts(z6, thr) == 1
    pressed = z6 > thr
    on = int(np.argmax(pressed))
    off = on + int(np.argmin(pressed[on:]))
    assert 18 <= on <= 30 and 108 <= off <= 120  # one press, the touch's length
    # inside, the score is the unhysteretic one over the release (the same smoothed torque)
    np.testing.assert_allclose(z6[on + 1 : off], z1[on + 1 : off] / 0.6, rtol=1e-12)
    # the press torque is the onset mean all along: near the true press, not the frame
    held = slice(60, 105)
    assert np.linalg.norm(teff[held] - e[held]) < 0.3 * np.linalg.norm(tau[held] - e[held])
    if backend == "c":
        _, zn = press_batch(tau, tare, t, spec=PressSpec(release=0.6), **{**kw, "backend": "numpy"})
        np.testing.assert_allclose(z6, zn, atol=1e-12)


@pytest.fixture(scope="module")
def noisy_fr3(fr3: Any) -> tuple[Any, Any, Any]:
    rng = np.random.default_rng(11)
    pts = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in fr3.links[2:8]]
    markers = MarkerSet.from_points("fr3", "test", pts)
    frames = synthetic_frames(
        fr3, pts, n_configurations=3, frames_per_episode=30, seed=11, noise_nm=1.5,
        spread_rad=0.2, force_n=(8.0, 12.0),
    )  # fmt: skip
    return fr3, markers, frames


@pytest.fixture(
    scope="module",
    params=[
        (False, 1.0, None),
        (True, 1.0, None),
        (False, 0.6, None),
        (False, 1.0, True),
        (False, 1.0, True, 0.4),
    ],
    ids=["per-joint", "subspace", "release-0.6", "rebound", "settle"],
)
def press_bundle(noisy_fr3: tuple[Any, Any, Any], request: pytest.FixtureRequest) -> Any:
    import torch

    torch.set_num_threads(1)
    fr3, markers, frames = noisy_fr3
    subspace, release, rebound, *settle = request.param
    opts = TrainOptions(
        epochs=40,
        seed=0,
        augment=0,
        surface_points=150,
        detector_subspace=subspace,
        press_release=release,
        press_rebound=rebound,
        press_settle_s=settle[0] if settle else 0.0,
    )
    return train("unitac", frames, robot=fr3, markers=markers, options=opts)


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_live_sensor_equals_the_batch_path(
    backend: str, noisy_fr3: tuple[Any, Any, Any], press_bundle: Any
) -> None:
    from unitac.models.frames import rest_torques

    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    _, _, frames = noisy_fr3
    b = press_bundle
    assert b.config["press"]["kind"] == "onset_mean" and "force" in b.config["network"]["heads"]
    opts = b.config["training"]["options"]
    assert b.config["press"]["release"] == opts["press_release"]
    assert b.config["press"].get("settle_s", 0.0) == opts["press_settle_s"]
    # a fixed arm has no rebound logic unless asked for
    assert (b.config["press"]["drop"] > 0.0) == bool(opts["press_rebound"])
    # the subspace detector's fit keeps a projection here (rank 2 on these frames)
    assert (b.config["detector"]["rank"] > 0) == b.config["training"]["options"][
        "detector_subspace"
    ]
    sel = np.nonzero(frames.configuration == 1)[0]
    sub = frames.subset(sel)
    tare = rest_torques(frames)[sel]
    pred = b.predict(sub.q, sub.tau, tare=tare, t=sub.t, episode=sub.episode)
    # `sensor.raw` is the network's point before the refinement: the batch path's without it
    # (new fixed-base bundles report a point refined from 3 rest σ, early frames too)
    unrefined = Bundle({k: v for k, v in b.config.items() if k != "refine"}, dict(b.tensors))
    p_net = unrefined.predict(sub.q, sub.tau, tare=tare, t=sub.t, episode=sub.episode).p_base
    # the given tare throughout (no rest tracking): the batch path has no stream to follow
    sensor = TouchSensor.from_bundle(
        b, filter=NoFilter(), tare=tare[0], project=False, backend=backend, rest_track_s=None
    )
    pts, probs, forces, pressed = [], [], [], []
    for i in range(len(sub)):
        if i and sub.episode[i] != sub.episode[i - 1]:
            sensor.reset()  # a new recording: the batch path restarts its state there too
        est = sensor.update(JointFrame(_t(sub, i), sub.q[i], sub.tau[i]))
        assert est is not None and est.force is not None
        p_raw, prob = sensor.raw
        pts.append(p_raw)
        probs.append(prob)
        forces.append(est.force)
        pressed.append(sensor.press_frames)
    assert np.max(np.abs(np.array(pts) - p_net)) < 1e-5
    assert np.max(np.abs(np.array(probs) - pred.p_contact)) < 1e-6
    assert pred.force is not None
    assert np.max(np.abs(np.array(forces) - pred.force)) < 1e-4
    assert max(pressed) > 10  # the presses were averaged over many frames


def _t(sub: Any, i: int) -> float:
    """A strictly increasing stream clock over the recordings (each starts 1 s after the last)."""
    return float(sub.episode[i]) * 10.0 + float(sub.t[i])


def test_location_error_falls_with_press_length(
    noisy_fr3: tuple[Any, Any, Any], press_bundle: Any
) -> None:
    from unitac.models.frames import rest_torques

    _, _, frames = noisy_fr3
    tare = rest_torques(frames)
    # the press estimate itself: the network's point, without the model-based refinement
    # (whose reported point, refined from 3 rest σ, places early frames too)
    b = press_bundle
    net = Bundle({k: v for k, v in b.config.items() if k != "refine"}, dict(b.tensors))
    pred = net.predict(frames.q, frames.tau, tare=tare, t=frames.t, episode=frames.episode)
    c = frames.contact & (pred.p_contact > 0.5)
    err = np.linalg.norm(pred.p_base - frames.p_base, axis=1)
    k = np.round(frames.t * 30.0).astype(int)  # frames since the press began (all contact)
    early = c & (k <= 3)
    # the same presses late: which presses the detector sees early depends on the detector
    late = c & (k >= 15) & np.isin(frames.episode, np.unique(frames.episode[early]))
    assert early.sum() > 15 and late.sum() > 40
    assert err[late].mean() < 0.85 * err[early].mean()


def test_spot_leg_wrench_feature_live_equals_batch(spot: Any) -> None:
    """A floating-base bundle with the legs' touch wrench as inputs: the kernel's linear maps
    at the tare posture give the batch path's numbers, both backends."""
    import torch

    from unitac.models.frames import rest_postures, rest_torques

    torch.set_num_threads(1)
    rng = np.random.default_rng(2)
    pts = spot.sample_surface(4, rng=rng, regions=["left", "top", "front", "arm"])
    frames = synthetic_frames(
        spot, pts, n_configurations=2, frames_per_episode=12, seed=2, spread_rad=0.05
    )
    opts = TrainOptions(epochs=3, seed=0, surface_points=100, refine=False)  # the network alone
    b = train("unitac", frames, robot=spot, options=opts)
    assert [s["kind"] for s in b.features][-1] == "leg_wrench"
    tare, q_rest = rest_torques(frames), rest_postures(frames)
    sel = np.nonzero(frames.configuration == 1)[0]
    sub = frames.subset(sel)
    pred = b.predict(
        sub.q, sub.tau, tare=tare[sel], t=sub.t, episode=sub.episode, q_rest=q_rest[sel]
    )
    for backend in ("c", "numpy"):
        if backend == "c" and load_library() is None:
            continue
        sensor = TouchSensor.from_bundle(
            b, filter=NoFilter(), project=False, backend=backend, rest_track_s=None
        )
        sensor.set_tare(tare[sel][0], q=q_rest[sel][0])
        pts_live = []
        for i in range(len(sub)):
            if i and sub.episode[i] != sub.episode[i - 1]:
                sensor.reset()
            assert sensor.update(JointFrame(_t(sub, i), sub.q[i], sub.tau[i])) is not None
            pts_live.append(sensor.raw[0])
        assert np.max(np.abs(np.array(pts_live) - pred.p_base)) < 1e-5, backend


def _rebound_stream(rng: np.random.Generator, *, n: int = N) -> tuple[Any, Any, Any]:
    """A 1 s press (frames 20-50 at 30 Hz), then the stance's rebound: a 1.8 Hz swing against the
    press, as large, decaying with 0.6 s; a second press in another direction from frame
    110. Returns tau (T, n), t (T,), contact (T,)."""
    d1, d2 = rng.normal(size=n), rng.normal(size=n)
    d1, d2 = d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2)
    t = np.arange(160) / 30.0
    e = np.zeros((160, n))
    amp = 6.0 * 0.3 * np.sqrt(n)  # per-joint z 6 for 0.3 Nm noise
    e[20:50] = amp * d1
    dt = t[50:110] - t[50]
    e[50:110] = -1.0 * amp * d1 * (np.exp(-dt / 0.6) * np.sin(2 * np.pi * 1.8 * dt))[:, None]
    e[110:140] = amp * d2
    contact = np.zeros(160, bool)
    contact[20:50] = contact[110:140] = True
    return e + rng.normal(0.0, 0.3, size=e.shape), t, contact


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_drop_and_ring_end_a_press_at_its_release(backend: str) -> None:
    """Without release logic the rebound after a press reads as press frames (the swing's score
    is above the threshold); with drop and ring the press ends at the release, the rebound
    starts no press, the next touch does, and C == numpy."""
    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    tau, t, _ = _rebound_stream(np.random.default_rng(9))
    kw: dict[str, Any] = {"sigma": SIGMA, "threshold": 1.5, "backend": backend}
    _, z0 = press_batch(tau, np.zeros(N), t, spec=PressSpec(), **kw)
    spec = PressSpec(drop=0.3, ring=0.7, ring_s=0.8)
    teff, z1 = press_batch(tau, np.zeros(N), t, spec=spec, **kw)
    rebound = slice(52, 110)
    assert np.sum(z0[rebound] > 1.5) >= 8  # the swing reads as contact without the logic
    assert np.sum(z1[rebound] > 1.5) == 0
    assert _starts(z1, 1.5) == 2  # the two touches, each one press
    assert np.all(z1[np.r_[23:50, 113:140]] > 1.5)  # pressed frames kept (past the ramp-in)
    if backend == "c":
        tn, zn = press_batch(tau, np.zeros(N), t, spec=spec, **{**kw, "backend": "numpy"})
        np.testing.assert_allclose(z1, zn, atol=1e-12)
        np.testing.assert_allclose(teff, tn, atol=1e-12)


@pytest.mark.parametrize("press_bundle", [(False, 1.0, True)], indirect=True, ids=["rebound"])
@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_live_sensor_runs_the_rebound_logic(
    backend: str, noisy_fr3: tuple[Any, Any, Any], press_bundle: Any
) -> None:
    """The live sensor's per-frame score equals the batch path's on a press with a rebound,
    and the rebound logic changes it there (so the kernel reads the press's drop and ring)."""
    if backend == "c" and load_library() is None:
        pytest.skip("no C compiler")
    b = press_bundle
    spec = PressSpec.from_json(b.config["press"])
    assert spec.drop > 0.0  # the rebound bundle runs the logic
    _, _, frames = noisy_fr3
    sigma = np.asarray(b.tensors["detector.sigma"])
    thr = float(b.config["detector"]["threshold"])
    n = sigma.shape[0]
    tau_u, t, _ = _rebound_stream(np.random.default_rng(4), n=n)  # in units of 0.3 Nm noise
    tare = frames.tau[0]
    tau = tare + tau_u / 0.3 * sigma * thr / 1.5  # scaled so that the swing crosses thr
    q = np.tile(frames.q[0], (len(t), 1))
    sensor = TouchSensor.from_bundle(
        b, filter=NoFilter(), tare=tare, project=False, backend=backend, rest_track_s=None
    )
    live = []
    for i in range(len(t)):
        assert sensor.update(JointFrame(float(t[i]), q[i], tau[i])) is not None
        live.append(sensor.last_score)
    kw: dict[str, Any] = {"sigma": sigma, "threshold": thr, "proj": b.tensors.get("detector.proj")}
    _, z = press_batch(tau, tare, t, spec=spec, **kw)
    _, z_off = press_batch(tau, tare, t, spec=PressSpec(smooth_s=spec.smooth_s), **kw)
    np.testing.assert_allclose(live, z, rtol=1e-9, atol=1e-9)
    assert np.sum(z[52:110] > thr) < np.sum(z_off[52:110] > thr)


@pytest.mark.parametrize("press_bundle", [(False, 1.0, True, 0.4)], indirect=True, ids=["settle"])
def test_settle_bundle_round_trip(
    tmp_path: Any, noisy_fr3: tuple[Any, Any, Any], press_bundle: Any
) -> None:
    """A bundle trained with press_settle_s records it in its press section, keeps it through
    save and load (the same predictions), and its press torque differs from the plain mean's;
    a plain-mean bundle's press section has no such key (as the bundles written before)."""
    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_torques

    b = press_bundle
    assert b.config["press"]["settle_s"] == 0.4
    loaded = Bundle.load(b.save(tmp_path / "settle"))
    assert PressSpec.from_json(loaded.config["press"]).settle_s == 0.4
    _, _, frames = noisy_fr3
    tare = rest_torques(frames)
    kw: dict[str, Any] = {"tare": tare, "t": frames.t, "episode": frames.episode}
    a = b.predict(frames.q, frames.tau, **kw)
    c = loaded.predict(frames.q, frames.tau, **kw)
    np.testing.assert_array_equal(a.p_base, c.p_base)
    plain = dict(b.config, press={k: v for k, v in b.config["press"].items() if k != "settle_s"})
    d = Bundle(plain, b.tensors).predict(frames.q, frames.tau, **kw)
    assert np.max(np.abs(d.p_base - a.p_base)) > 1e-4  # the weighting reaches the network
    assert "settle_s" not in PressSpec.from_json(plain["press"]).to_json()
