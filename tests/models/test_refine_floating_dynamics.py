"""The ``dynamics`` kind's inputs (`refine_floating.press_counts`, `press_motion`): the press's
frame count recovered from `unitac.runtime.press`'s own press torques, the press's mean posture
and mean acceleration since its onset, causal (a frame's values do not change when later
frames are appended); and the kind's measurement: the statics plus the motion term."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.models.leg_wrench import StandingStatics, find_feet
from unitac.models.model_based import CandidateSet
from unitac.models.refine_floating import (
    FloatingRefiner,
    press_counts,
    press_motion,
    sg_velocity_weights,
)
from unitac.robots import load_robot
from unitac.robots.model import RobotModel
from unitac.runtime.press import PressSpec, press_batch
from unitac.sources.sim.postures import BodyPose, body_pose_joints, detect_legs


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


def _stream(n: int, *, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two recordings of rest, a press (a ramp and a hold), rest, a second press: torques
    (N, n) [Nm], the tare (n,), times (N,) [s], recording ids (N,)."""
    rng = np.random.default_rng(seed)
    rate = 60.0
    prof = np.r_[np.zeros(30), np.linspace(0, 1, 10), np.ones(40), np.zeros(30), np.ones(30)]
    d = rng.normal(size=n)
    taus, ts, eps = [], [], []
    for ep in range(2):
        taus.append(prof[:, None] * 3.0 * d + rng.normal(scale=0.1, size=(prof.size, n)))
        ts.append(np.arange(prof.size) / rate)
        eps.append(np.full(prof.size, ep))
    tare = rng.normal(size=n)
    return np.concatenate(taus) + tare, tare, np.concatenate(ts), np.concatenate(eps)


def test_press_counts_recover_the_press_state() -> None:
    """The counts from press_batch's press torques: zero outside the presses, 1, 2, 3, ...
    inside (the press mean is then the mean of the last `count` tared torques), and causal."""
    n = 6
    tau, tare, t, ep = _stream(n, seed=0)
    spec = PressSpec(smooth_s=0.1, reset_k=0.0, max_frames=0)
    press, _ = press_batch(
        tau, tare, t, sigma=np.full(n, 0.1), threshold=3.0, spec=spec, episode=ep
    )
    starts = np.r_[True, ep[1:] != ep[:-1]]
    c = press_counts(press, tau, tare, starts=starts)
    assert c.max() > 30 and np.any(c == 0)
    inside = np.nonzero(c > 0)[0]
    for i in inside[::7]:
        np.testing.assert_allclose(press[i] - tare, (tau[i - c[i] + 1 : i + 1] - tare).mean(axis=0))
        assert c[i] == 1 or c[i - 1] == c[i] - 1
    # causal: the counts of a prefix are the prefix of the counts
    k = 150
    np.testing.assert_array_equal(press_counts(press[:k], tau[:k], tare, starts=starts[:k]), c[:k])


def test_press_motion_mean_posture_and_acceleration(spot: RobotModel) -> None:
    """The body accelerating at a constant a over planted feet from the press's onset (at rest
    before): the press's mean acceleration is a (body frame; the velocity window's lag aside,
    once the press is longer than the window), the mean posture the mean of the frames' q;
    appending frames changes nothing before them."""
    legs = detect_legs(spot)
    q0 = spot.home.copy()
    rate, on = 60.0, 20
    a_w = np.array([0.1, -0.2, 0.05])
    qs = []
    for i in range(60):
        s = max(0, i - on) / rate
        x = 0.5 * a_w * s * s
        qs.append(body_pose_joints(spot, legs, q0, BodyPose(dx=x[0], dy=x[1], dz=x[2])))
    q = np.array(qs)
    t = np.arange(60) / rate
    counts = np.where(np.arange(60) > on, np.arange(60) - on, 0)
    starts = np.zeros(60, dtype=bool)
    starts[0] = True
    qm, acc = press_motion(spot, q, t, counts, starts=starts, window_s=0.1)
    i = 59
    np.testing.assert_allclose(qm[i], q[i - counts[i] + 1 : i + 1].mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(acc[i, :3], a_w, rtol=0.03, atol=2e-3)
    assert np.all(acc[: on + 1] == 0.0)
    qm2, acc2 = press_motion(spot, q[:45], t[:45], counts[:45], starts=starts[:45], window_s=0.1)
    np.testing.assert_array_equal(qm2, qm[:45])
    np.testing.assert_array_equal(acc2, acc[:45])
    w = sg_velocity_weights(5, rate)
    np.testing.assert_allclose(w @ (2.0 * np.arange(5) / rate), 2.0, atol=1e-9)


def test_dynamics_kind_adds_the_motion_term(spot: RobotModel) -> None:
    """The ``dynamics`` kind's z is the ``statics`` kind's plus D ā (`motion_map`); without a
    motion it is the statics."""
    surf = spot.sample_surface(60, rng=np.random.default_rng(0))
    cand = CandidateSet.from_points(surf)
    feet = find_feet(spot)
    nz = StandingStatics(spot, feet).nz
    kw = {"scale": np.ones(nz), "ground_stiffness": 2e4}
    dyn = FloatingRefiner(spot, cand, kind="dynamics", **kw)
    sta = FloatingRefiner(spot, cand, kind="statics", **kw)
    q0 = spot.home.copy()
    rng = np.random.default_rng(1)
    t0 = rng.normal(size=spot.n)
    dtau, dq = rng.normal(size=(3, spot.n)), rng.normal(scale=1e-3, size=(3, spot.n))
    mo = rng.normal(scale=0.1, size=(3, 6 + spot.n))
    np.testing.assert_allclose(dyn.measure(dtau, dq, q0, t0), sta.measure(dtau, dq, q0, t0))
    d = dyn.motion_map(q0, t0)
    np.testing.assert_allclose(
        dyn.measure(dtau, dq, q0, t0, mo), sta.measure(dtau, dq, q0, t0) + mo @ d.T, atol=1e-9
    )
    # the base's linear acceleration: about M a in the force rows (the legs' own inertia,
    # seen by their torques, takes a few per cent off)
    m = spot.total_mass
    np.testing.assert_allclose(d[:3, :3], m * np.eye(3), atol=0.1 * m)
    assert not np.allclose(d[:3, :3], m * np.eye(3), atol=0.01 * m)


def test_bundles_cannot_carry_the_dynamics_kind_yet(spot: RobotModel) -> None:
    """A bundle section of kind ``dynamics`` is refused in one line (its motion input is not
    wired through `Bundle.predict` and the live sensor); ``statics`` still loads."""
    from unitac.errors import BundleError
    from unitac.models.refine import RefineConfig
    from unitac.models.refine_floating import floating_refiner

    cand = CandidateSet.from_points(spot.sample_surface(20, rng=np.random.default_rng(0)))
    nz = StandingStatics(spot, find_feet(spot)).nz
    tensors = {"refine.scale": np.ones(nz), "refine.noise": np.ones(nz)}
    with pytest.raises(BundleError, match="'kind' in"):
        floating_refiner(spot, cand, {"kind": "dynamics"}, tensors, RefineConfig())
    ref = floating_refiner(spot, cand, {"kind": "statics"}, tensors, RefineConfig())
    assert ref.kind == "statics"
