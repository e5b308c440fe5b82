"""Model-generated touches of a standing robot (models/augment.py) against the simulator."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.augment import (
    STIFF_KP,
    _feet_on_ground,
    fit_joint_stiffness,
    floating_augment,
    floating_touches,
    stance_response,
)
from unitac.models.bundle import Bundle
from unitac.models.frames import LabeledFrames
from unitac.models.leg_wrench import find_feet, foot_positions, touch_wrench
from unitac.models.train import TrainOptions, train
from unitac.robots import load_robot
from unitac.robots.model import RobotModel
from unitac.sources.sim.source import SimSource
from unitac.types import SurfacePoint

#: generated vs simulated torque change, ‖Δτ_gen − Δτ_sim‖ / ‖Δτ_sim‖, per touch and mean.
#: Measured 0.06-0.22 on these touches (0.38 on a front-leg one); the rest is the simulator's
#: soft contacts and slow foot creep, which the linear stance model does not have.
TOL_EACH = 0.3
TOL_MEAN = 0.2


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


def _touches(spot: RobotModel) -> list[SurfacePoint]:
    """One seeded touch point on each of the body, two legs and three arm links."""
    pts = spot.sample_surface(400, rng=np.random.default_rng(0))
    want = ("body", "front_left_upper_leg", "rear_right_upper_leg", "arm_link_sh0",
            "arm_link_el0", "arm_link_wr0")  # fmt: skip
    return [next(p for p in pts if p.link == lk) for lk in want]


def _min_norm_split(spot: RobotModel, q: np.ndarray, sp: SurfacePoint, f: np.ndarray) -> np.ndarray:
    """Δτ with the least-norm foot forces that balance the touch (the alternative split)."""
    feet = find_feet(spot)
    pf = foot_positions(spot, feet, q)
    p = spot.point_base(sp.link, sp.p_link, q)
    a = np.zeros((6, 12))
    for i in range(4):
        r = pf[i] - p
        a[:3, 3 * i : 3 * i + 3] = np.eye(3)
        a[3:, 3 * i : 3 * i + 3] = [[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]
    forces = a.T @ np.linalg.solve(a @ a.T, np.r_[-f, np.zeros(3)])
    out = -spot.point_jacobian(sp.link, sp.p_link, q).T @ f
    for jix in feet.joints:
        out[list(jix)] = 0.0
    for i in range(4):
        out -= spot.point_jacobian(feet.links[i], feet.points[i], q).T @ forces[3 * i : 3 * i + 3]
    return out


def test_generated_touches_match_simulated_ones(spot: RobotModel) -> None:
    """Same point, same force: the stance response vs the simulator's settled torques."""
    sim = SimSource(spot, noise=False)
    sim.set_configuration(0)
    rest = sim.step(60)
    q0, tau0 = rest.q, rest.tau
    feet = find_feet(spot)
    resp = stance_response(spot, q0, sim.gains.kp, feet=_feet_on_ground(spot, feet, q0))
    data = mujoco.MjData(spot.model)
    resp.kinematics(spot, data)
    ours, alt = [], []
    for sp in _touches(spot):
        f = -15.0 * spot.normal_base(sp.link, sp.normal_link, q0)
        sim.apply_force(sp, f)
        dtau_sim = sim.step(150).tau - tau0
        sim.apply_force(None)
        sim.step(60)
        dtau, _ = resp.touch(spot, sp, f, data=data)
        scale = np.linalg.norm(dtau_sim)
        ours.append(np.linalg.norm(dtau - dtau_sim) / scale)
        alt.append(np.linalg.norm(_min_norm_split(spot, q0, sp, f) - dtau_sim) / scale)
    assert max(ours) < TOL_EACH, ours
    assert np.mean(ours) < TOL_MEAN, ours
    # the least-norm split of the foot forces is far off (measured 0.4-0.9): stiffness decides
    assert np.mean(alt) > 2.0 * np.mean(ours), (ours, alt)


def test_arm_touch_loads_the_arm_as_a_fixed_arm(spot: RobotModel) -> None:
    q = spot.home.copy()
    feet = find_feet(spot)
    resp = stance_response(spot, q, np.full(spot.n, 500.0), feet=feet)
    data = mujoco.MjData(spot.model)
    resp.kinematics(spot, data)
    sp = next(p for p in _touches(spot) if p.link == "arm_link_wr0")
    f = np.array([3.0, -8.0, -12.0])
    dtau, dq = resp.touch(spot, sp, f, data=data)
    arm = [i for i, nm in enumerate(spot.joint_names) if nm.startswith("arm0.")]
    want = -spot.point_jacobian(sp.link, sp.p_link, q).T @ f
    # exact up to the arm's own weight moving with the deflection (a few %)
    np.testing.assert_allclose(dtau[arm], want[arm], rtol=0.05, atol=0.05)
    np.testing.assert_allclose(dtau, -500.0 * dq, rtol=1e-9, atol=1e-9)


def test_legs_carry_the_generated_touch(spot: RobotModel) -> None:
    """The leg-wrench computation (an independent one, `models/leg_wrench.py`) recovers a
    generated touch's force within 15 degrees, its size 0.9-1.4x (measured 1.05-1.3x, as on the
    simulator's touches, docs/results.md: it takes the weight shift at the feet plane and leaves
    the legs' own weight and the feet's rolling out)."""
    pts = [p for p in spot.sample_surface(300, rng=np.random.default_rng(1)) if p.link == "body"]
    kp = np.full(spot.n, 600.0)
    gen = floating_touches(spot, spot.home[None], kp, n=20, seed=3, points=pts, spread_rad=0.0)
    feet = find_feet(spot)
    for i in range(20):
        w = touch_wrench(
            spot, feet, gen.q[i], gen.dtau[i], q_rest=gen.q_rest[i], tau_rest=np.zeros(spot.n)
        )
        f = gen.f_base[i]
        ratio = np.linalg.norm(w.force) / np.linalg.norm(f)
        cos = w.force @ f / (np.linalg.norm(w.force) * np.linalg.norm(f))
        assert 0.9 < ratio < 1.4 and cos > np.cos(np.radians(15)), (i, w.force, f)


def test_stiffness_fit_takes_out_the_encoder_noise() -> None:
    rng = np.random.default_rng(0)
    kp = np.array([600.0, 300.0, 100.0])
    motion = np.array([3e-3, 3e-3, 2e-5])  # the last joint barely moves: rigid
    dq_true = rng.normal(size=(4000, 3)) * motion
    dtau = -dq_true * kp + rng.normal(0.0, 0.05, size=(4000, 3))
    sigma = np.full(3, 1e-3)
    dq = dq_true + rng.normal(size=(4000, 3)) * sigma
    got = fit_joint_stiffness(dq, dtau, q_noise=sigma)
    np.testing.assert_allclose(got[:2], kp[:2], rtol=0.05)
    assert got[2] == STIFF_KP
    naive = fit_joint_stiffness(dq, dtau)
    assert naive[0] < 0.93 * kp[0]  # noise in Δq alone biases it low: 1 / (1 + σ²/s²) = 0.9


def test_generated_touches_are_seeded_and_checked(spot: RobotModel) -> None:
    pts = spot.sample_surface(100, rng=np.random.default_rng(2))
    kw = {"n": 30, "points": pts, "tau_noise": np.full(spot.n, 0.2), "press": True}
    a = floating_touches(spot, spot.home[None], np.full(spot.n, 500.0), seed=4, **kw)  # type: ignore[arg-type]
    b = floating_touches(spot, spot.home[None], np.full(spot.n, 500.0), seed=4, **kw)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.dtau, b.dtau)
    np.testing.assert_array_equal(a.p_base, b.p_base)
    with pytest.raises(ConfigError, match="needs surface points"):
        floating_touches(spot, spot.home[None], np.full(spot.n, 500.0), n=3, seed=0, points=[])
    with pytest.raises(ConfigError, match="fixed base"):
        stance_response(load_robot("fr3"), np.zeros(7), np.full(7, 100.0))


def _spot_frames(spot: RobotModel) -> LabeledFrames:
    """Two postures of Spot, each a rest episode and 12 generated touches of 10 frames."""
    rng = np.random.default_rng(7)
    kp = np.array([624.0, 936.0, 286.0] * 4 + [1020, 255, 204, 102, 102, 102, 16.0])
    pts = spot.sample_surface(200, rng=rng)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "tau", "c", "p", "f", "cf", "ep")}
    ep = 0
    for c in range(2):
        q_rest = spot.home + np.r_[np.zeros(12), rng.uniform(-0.2, 0.2, size=7)]
        tare = rng.normal(0.0, 5.0, size=spot.n)
        gen = floating_touches(spot, q_rest[None], kp, n=12, seed=c, points=pts, spread_rad=0.0)
        eps = [(np.zeros(spot.n), np.zeros(spot.n), None, None)]
        eps += [(gen.dtau[i], gen.q[i] - q_rest, gen.p_base[i], gen.f_base[i]) for i in range(12)]
        for dtau, dq, p, f in eps:
            noise = rng.normal(0.0, 0.1, size=(10, spot.n))
            parts["q"].append(np.tile(q_rest + dq, (10, 1)))
            parts["tau"].append(tare + dtau + noise)
            parts["c"].append(np.full(10, p is not None))
            parts["p"].append(np.tile(p if p is not None else np.full(3, np.nan), (10, 1)))
            parts["f"].append(np.tile(f if f is not None else np.full(3, np.nan), (10, 1)))
            parts["cf"].append(np.full(10, c))
            parts["ep"].append(np.full(10, ep))
            ep += 1
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    n = len(cat["c"])
    contact = cat["c"].astype(bool)
    return LabeledFrames(
        q=cat["q"],
        tau=cat["tau"],
        contact=contact,
        p_base=cat["p"],
        marker=np.full(n, -1),
        configuration=cat["cf"].astype(np.int64),
        episode=cat["ep"].astype(np.int64),
        instance=np.zeros(n, dtype=np.int64),
        kind=np.where(contact, "point", "no_contact"),
        t=np.tile(np.arange(10) / 60.0, n // 10),
        link=np.where(contact, "body", ""),
        region=np.where(contact, "body", ""),
        f_base=cat["f"],
    )


def test_floating_base_training_uses_generated_touches(spot: RobotModel, tmp_path: Path) -> None:
    frames = _spot_frames(spot)
    specs = [{"kind": k} for k in ("tau_minus_tare_unit", "tau_minus_tare_norm", "leg_wrench")]
    aug = floating_augment(
        spot, frames, specs, n=40, seed=0, spread_rad=0.1, force_n=(5.0, 20.0), press=True
    )
    assert aug is not None
    assert aug.x.shape == (40, spot.n + 1 + 6) and aug.p_base.shape == (40, 3)
    # the legs' stiffness is fitted from the frames' own touches (planted: 624 / 936 / 286)
    kp = np.array(aug.summary["kp_fitted"])
    np.testing.assert_allclose(kp[:3], [624.0, 936.0, 286.0], rtol=0.1)
    surface = spot.sample_surface(100, rng=np.random.default_rng(0))
    opts = TrainOptions(epochs=1, augment=50, augment_floating=True)
    b = train("unitac", frames, robot=spot, options=opts, surface=surface)
    assert b.config["augment"]["frames"] == 50
    assert b.config["augment"]["kind"].startswith("floating")
    # the bundle's record of it survives the schema on save and load
    loaded = Bundle.load(b.save(tmp_path / "spot_aug"))
    assert loaded.config["augment"]["frames"] == 50
    off = train("unitac", frames, robot=spot, options=replace(opts, augment_floating=False))
    assert off.config["augment"]["frames"] == 0 and "off" in off.config["augment"]["why"]
    raw = replace(opts, features=("tau", "q"), press=False)
    b2 = train("unitac", frames, robot=spot, options=raw, surface=surface)
    assert b2.config["augment"]["frames"] == 0
    assert "absolute torque" in b2.config["augment"]["why"]
