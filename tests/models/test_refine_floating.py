"""The floating-base refinement (`unitac.models.refine_floating`) on Spot's model: planted
touches on the body, a leg and the arm are recovered (point and force), noise keeps the error
bounded, and it falls back where the torque is small or the posterior flat."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from refine_live import check_live_equals_offline
from unitac.errors import BundleError, ConfigError, UnknownNameError
from unitac.models.force import FORCE_PRIOR
from unitac.models.leg_wrench import find_feet, foot_positions
from unitac.models.model_based import CandidateSet
from unitac.models.refine import RefineConfig
from unitac.models.refine_floating import OUTSIDE_MARGIN, FloatingRefiner, batch_fits, window_fits
from unitac.robots import load_robot
from unitac.robots.model import RobotModel

#: prior off, no model error, no fallbacks: the physics alone decides
EXACT = RefineConfig(radius_m=0.3, prior_m=100.0, model_error=0.0, min_snr=0.0, max_spread_m=10.0)


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


@pytest.fixture(scope="module")
def cand(spot: RobotModel) -> CandidateSet:
    return CandidateSet.from_points(spot.sample_surface(400, rng=np.random.default_rng(3)))


def _nz(spot: RobotModel) -> int:
    legs = {j for leg in find_feet(spot).joints for j in leg}
    return 6 + spot.n - len(legs)


def _refiner(
    spot: RobotModel,
    cand: CandidateSet,
    config: RefineConfig,
    *,
    outside_margin: float = OUTSIDE_MARGIN,
) -> FloatingRefiner:
    return FloatingRefiner(
        spot,
        cand,
        kind="wrench",
        scale=np.full(_nz(spot), 0.2),
        config=config,
        outside_margin=outside_margin,
    )


def _planted(
    spot: RobotModel, q: np.ndarray, link: str, p_link: np.ndarray, f: np.ndarray
) -> np.ndarray:
    """Δτ of force f [N, body frame] at p_link on `link`, standing quasi-statically: the chain
    from the body to the point sees −J_pᵀ f, the feet carry the wrench (least-norm split)."""
    feet = find_feet(spot)
    pf = foot_positions(spot, feet, q)
    p = spot.point_base(link, p_link, q)
    a = np.zeros((6, 12))
    for k in range(4):
        px, py, pz = pf[k]
        a[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a[3:, 3 * k : 3 * k + 3] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    df = a.T @ np.linalg.solve(a @ a.T, np.r_[-f, -np.cross(p, f)])
    dtau = -spot.point_jacobian(link, p_link, q).T @ f
    for k in range(4):
        dtau -= spot.point_jacobian(feet.links[k], feet.points[k], q).T @ df[3 * k : 3 * k + 3]
    out: np.ndarray = dtau
    return out


def _pick(cand: CandidateSet, link: str) -> int:
    return int(np.nonzero(cand.link_index == cand.links.index(link))[0][0])


def _planted_at_home(
    spot: RobotModel, cand: CandidateSet, ref: Any, link: str
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray]:
    """A touch planted at the home posture on `link`'s first candidate, its force inside the
    friction cone: (q, candidate index, contact point [m], force [N], torque change [Nm])."""
    q = spot.home.copy()
    i = _pick(cand, link)
    geo = ref.cones(q).geometry
    p_true = geo.p_base[0, i]
    f = geo.e_base[0, i].T @ np.array([4.0, 1.0, 2.0, 3.0])  # inside the cone
    return q, i, p_true, f, _planted(spot, q, link, cand.p_link[i], f)


@pytest.mark.parametrize("link", ["body", "front_left_lower_leg", "arm_link_el0", "arm_link_wr1"])
def test_recovers_planted_touch(spot: RobotModel, cand: CandidateSet, link: str) -> None:
    ref = _refiner(spot, cand, EXACT)
    q, i, p_true, f, dtau = _planted_at_home(spot, cand, ref, link)
    p_hat = p_true + np.array([0.05, -0.04, 0.03])  # the network: 7 cm off
    out = ref.refine(dtau[None], q[None], q, p_hat[None])
    assert out.used[0]
    assert out.index[0] == i
    np.testing.assert_allclose(out.p_base[0], p_true, atol=1e-9)
    if "leg" in link:
        # a force along the line from a lower-leg point to its foot goes straight to the ground:
        # the joints see only part of it, so the force is not unique; the fitted one explains
        # the torques exactly
        z = ref.measure(dtau[None], np.zeros(spot.n), q)[0]
        np.testing.assert_allclose(ref.truth(q, link, p_true, out.force[0], q), z, atol=1e-4)
    else:
        np.testing.assert_allclose(out.force[0], f, rtol=1e-4, atol=1e-4)  # the 1e-9 ridge


def test_statics_kind_recovers_a_touch_at_a_deflected_posture(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """The body swayed and tilted under a 20 N push, the feet carrying the weight (the planted
    quasi-static stand of `test_leg_wrench_statics`): the ``statics`` kind finds the touched
    candidate and its force within 1 %; the first-order ``wrench`` kind's force is off by more
    than 10 %. Without the rest torques the ``statics`` kind refuses, naming them."""
    from test_leg_wrench_statics import _stand

    from unitac.sources.sim.postures import BodyPose, body_pose_joints, detect_legs

    feet, legs = find_feet(spot), detect_legs(spot)
    q0 = spot.home.copy()
    rest = _stand(spot, feet, q0, np.eye(3))
    pose = BodyPose(dz=-0.002, roll=-0.006, pitch=0.004, yaw=0.005, dx=-0.003, dy=0.003)
    q1 = body_pose_joints(spot, legs, q0, pose)
    i = _pick(cand, "body")
    statics = FloatingRefiner(
        spot, cand, kind="statics", scale=np.full(_nz(spot), 0.2), config=EXACT
    )
    geo = statics.cones(q0, rest.tau).geometry
    f = 20.0 * geo.e_base[0, i].mean(axis=0)
    pushed = _stand(spot, feet, q1, pose.rotation(), ("body", cand.p_link[i], f))
    dtau, p_hat = pushed.tau - rest.tau, geo.p_base[0, i] + np.array([0.04, -0.03, 0.02])
    out = statics.refine(dtau[None], q1[None], q0, p_hat[None], tau_rest=rest.tau)
    assert out.used[0] and out.index[0] == i
    assert np.linalg.norm(out.force[0] - f) < 0.01 * np.linalg.norm(f)
    first = _refiner(spot, cand, EXACT).refine(dtau[None], q1[None], q0, p_hat[None])
    assert np.linalg.norm(first.force[0] - f) > 0.1 * np.linalg.norm(f)
    with pytest.raises(ConfigError, match="tau_rest"):
        statics.refine(dtau[None], q1[None], q0, p_hat[None])


def test_noisy_touches_stay_close(spot: RobotModel, cand: CandidateSet) -> None:
    """Spot-like noise (σ 0.3 Nm per joint) on 15 N touches at 12 body and arm points, the
    learned estimate 8 cm off: the refined point is within 6 cm on average, better than the
    network's 8."""
    cfg = RefineConfig(radius_m=0.2, prior_m=0.1, model_error=0.05, min_snr=0.0, max_spread_m=1.0)
    sigma = 0.3
    probe = _refiner(spot, cand, cfg)
    q = spot.home.copy()
    rng = np.random.default_rng(7)
    # the measurement's noise from the joint noise (the same maps the refiner uses)
    z_noise = probe.measure(rng.normal(scale=sigma, size=(2000, spot.n)), np.zeros(spot.n), q)
    ref = FloatingRefiner(spot, cand, kind="wrench", scale=z_noise.std(axis=0), config=cfg)
    geo = ref.cones(q).geometry
    links = ("body", "arm_link_el0", "arm_link_wr0")
    rows = [i for i in range(len(cand)) if cand.links[int(cand.link_index[i])] in links]
    errs = []
    for i in rng.choice(rows, size=12, replace=False):
        link = cand.links[int(cand.link_index[i])]
        f = 15.0 * geo.e_base[0, i].mean(axis=0)
        dtau = _planted(spot, q, link, cand.p_link[i], f) + rng.normal(scale=sigma, size=spot.n)
        off = rng.normal(size=3)
        p_hat = geo.p_base[0, i] + 0.08 * off / np.linalg.norm(off)
        out = ref.refine(dtau[None], q[None], q, p_hat[None])
        errs.append(np.linalg.norm(out.p_base[0] - geo.p_base[0, i]))
    assert np.mean(errs) < 0.06


def test_falls_back_on_small_torque_and_flat_residual(spot: RobotModel, cand: CandidateSet) -> None:
    q = spot.home.copy()
    i = _pick(cand, "body")
    probe = _refiner(spot, cand, EXACT)
    geo = probe.cones(q).geometry
    f = geo.e_base[0, i].sum(axis=0)
    dtau = _planted(spot, q, "body", cand.p_link[i], 10.0 * f)
    p_hat = geo.p_base[0, i][None] + 0.03
    # small torque: below min_snr noise units, the network's point is kept
    small = _refiner(spot, cand, RefineConfig(min_snr=1e6))
    out = small.refine(dtau[None], q[None], q, p_hat)
    assert not out.used[0]
    np.testing.assert_array_equal(out.p_base, p_hat)
    assert np.all(np.isnan(out.force))
    # a flat residual: every candidate explains it equally (huge model error), spread > limit
    flat = _refiner(spot, cand, RefineConfig(model_error=1e6, max_spread_m=0.05, min_snr=0.0))
    out = flat.refine(dtau[None], q[None], q, p_hat)
    assert not out.used[0]
    assert out.spread[0] > 0.05
    np.testing.assert_array_equal(out.p_base, p_hat)
    # a torque no candidate in the disc explains (a touch elsewhere): kept with max_fit (the
    # check against the candidates outside the disc off: it is tested on its own below)
    cfg = RefineConfig(radius_m=0.3, min_snr=0.0, max_spread_m=10.0, model_error=0.0)
    odd = np.random.default_rng(5).normal(scale=3.0, size=spot.n)
    assert (
        _refiner(spot, cand, cfg, outside_margin=0.0).refine(odd[None], q[None], q, p_hat).used[0]
    )
    strict = _refiner(
        spot, cand, RefineConfig(**{**cfg.to_json(), "max_fit": 50.0}), outside_margin=0.0
    )
    assert not strict.refine(odd[None], q[None], q, p_hat).used[0]
    assert strict.refine(dtau[None], q[None], q, p_hat).used[0]  # exact: residual 0


def test_stance_kind_recovers_its_own_touch(spot: RobotModel, cand: CandidateSet) -> None:
    """The stance response model: a touch generated by the same response is recovered."""
    kp = np.full(spot.n, 600.0)
    ref = FloatingRefiner(
        spot, cand, kind="stance", scale=np.full(spot.n, 0.2), kp=kp, config=EXACT
    )
    q = spot.home.copy()
    i = _pick(cand, "body")
    geo = ref.cones(q).geometry
    lam = np.array([1.0, 3.0, 2.0, 0.5])
    dtau = geo.a[0, i].T @ lam
    out = ref.refine(dtau[None], q[None], q, geo.p_base[0, i][None] + 0.05)
    assert out.index[0] == i
    np.testing.assert_allclose(out.force[0], geo.e_base[0, i].T @ lam, rtol=1e-4, atol=1e-4)


def test_calibration_and_bad_arguments(spot: RobotModel, cand: CandidateSet) -> None:
    nz = _nz(spot)
    q = spot.home.copy()
    ref = _refiner(spot, cand, EXACT)
    dtau = np.random.default_rng(0).normal(size=(3, spot.n))
    z = ref.measure(dtau, np.zeros(spot.n), q)
    cal = np.diag(np.linspace(0.5, 1.5, nz))
    np.testing.assert_allclose(
        ref.with_calibration(cal).measure(dtau, np.zeros(spot.n), q), z @ cal
    )
    with pytest.raises(ConfigError, match="fixed base"):
        FloatingRefiner(load_robot("fr3"), cand, kind="wrench", scale=np.ones(nz))
    with pytest.raises(UnknownNameError, match="stance"):
        FloatingRefiner(spot, cand, kind="legs", scale=np.ones(nz))
    with pytest.raises(ConfigError, match="scale"):
        FloatingRefiner(spot, cand, kind="wrench", scale=np.ones(nz - 1))
    with pytest.raises(ConfigError, match="kp"):
        FloatingRefiner(spot, cand, kind="stance", scale=np.ones(spot.n))
    with pytest.raises(ConfigError, match="calibration"):
        FloatingRefiner(spot, cand, kind="wrench", scale=np.ones(nz), calibration=np.eye(3))


def _standing_frames(spot: RobotModel, *, seed: int) -> tuple[Any, Any]:
    """Touch recordings of a standing robot generated on its quasi-static stance model (the
    simulator's kind of joint PD stance): 2 postures, each a no-contact episode and 8 touch
    episodes of 24 frames (a ramp to a held force in the cone, 8-20 N) at body and arm points,
    with Spot-like torque noise (0.2 Nm); and the touched points."""
    import mujoco

    from unitac.models.augment import _feet_on_ground, stance_response
    from unitac.models.synthetic import _frames_of

    rng = np.random.default_rng(seed)
    feet = find_feet(spot)
    pts = [
        p
        for p in spot.sample_surface(300, rng=np.random.default_rng(seed + 1))
        if p.link in ("body", "arm_link_el0", "arm_link_wr0", "arm_link_wr1")
    ][:8]
    kp = np.full(spot.n, 600.0)
    keys = ("q", "tau", "contact", "p", "f", "marker", "conf", "ep", "kind", "link", "region")
    cols: dict[str, list[object]] = {k: [] for k in keys}
    data = mujoco.MjData(spot.model)
    t, ep = 24, 0
    for c in range(2):
        q0 = spot.home + rng.uniform(-0.05, 0.05, size=spot.n)
        tare = rng.normal(0.0, 5.0, size=spot.n)
        resp = stance_response(spot, q0, kp, feet=_feet_on_ground(spot, feet, q0))
        resp.kinematics(spot, data)
        for mid, sp in [(-1, None), *enumerate(pts)]:
            tau = tare + rng.normal(0.0, 0.2, size=(t, spot.n))
            q = np.tile(q0, (t, 1))
            p = np.full((t, 3), np.nan)
            f = np.full((t, 3), np.nan)
            if sp is not None:
                inward = -spot.normal_base(sp.link, sp.normal_link, q0)
                f1 = rng.uniform(8.0, 20.0) * (inward + 0.2 * rng.normal(size=3))
                dtau, dq = resp.touch(spot, sp, f1, data=data)
                ramp = np.minimum(1.0, (np.arange(t) + 1) / 6.0)[:, None]
                tau, q = tau + ramp * dtau, q + ramp * dq
                p[:] = spot.point_base(sp.link, sp.p_link, q0)
                f = ramp * f1
            cols["q"].append(q)
            cols["tau"].append(tau)
            cols["contact"].append(np.full(t, sp is not None))
            cols["p"].append(p)
            cols["f"].append(f)
            cols["marker"].append(np.full(t, mid, dtype=np.int64))
            cols["conf"].append(np.full(t, c, dtype=np.int64))
            cols["ep"].append(np.full(t, ep, dtype=np.int64))
            cols["kind"].append(np.full(t, "no_contact" if sp is None else "marker"))
            cols["link"].append(np.full(t, "" if sp is None else sp.link, dtype=object))
            cols["region"].append(np.full(t, "" if sp is None else sp.region, dtype=object))
            ep += 1
    return _frames_of(cols, instance=0, rate_hz=30.0), pts


@pytest.fixture(scope="module")
def spot_refined(spot: RobotModel) -> tuple[Any, Any]:
    import torch

    from unitac.models import TrainOptions, train
    from unitac.robots import MarkerSet

    torch.set_num_threads(1)
    frames, pts = _standing_frames(spot, seed=11)
    markers = MarkerSet.from_points("spot_arm", "test", pts)
    opts = TrainOptions(epochs=10, seed=0, augment=0, surface_points=400)
    return train("unitac", frames, robot=spot, markers=markers, options=opts), frames


def test_bundle_records_the_floating_refinement(spot_refined: tuple[Any, Any]) -> None:
    from unitac.models.bundle import Bundle
    from unitac.models.refine import bundle_refiner
    from unitac.models.refine_floating import (
        CONFIDENCE_SPREAD_M,
        FLOATING_DEFAULT,
        POINT_SPREAD_M,
    )

    b, _ = spot_refined
    # the refined force with the network's as its prior (`unitac.models.force`); the point
    # refined to a wider spread than the physics confidence reads (session 19 H2)
    want = replace(FLOATING_DEFAULT, force=True, force_prior=FORCE_PRIOR, max_spread_m=0.15)
    assert RefineConfig.from_json(b.config["refine"]) == want
    assert POINT_SPREAD_M == 0.15 and FLOATING_DEFAULT.max_spread_m == CONFIDENCE_SPREAD_M
    assert b.config["refine_floating"]["confidence_spread_m"] == CONFIDENCE_SPREAD_M
    assert bundle_refiner(b).confidence_spread_m == CONFIDENCE_SPREAD_M
    assert b.config["refine_floating"]["kind"] == "wrench"
    assert b.config["refine_floating"]["model_error_fitted"] is True
    assert b.tensor("refine.scale").shape == (_nz(b.robot_model()),)
    assert isinstance(bundle_refiner(b), FloatingRefiner)
    broken = Bundle(dict(b.config, refine_floating={"kind": "legs"}), b.tensors)
    with pytest.raises(BundleError, match="'kind' in"):
        bundle_refiner(broken)
    bad = dict(b.config["refine_floating"], ground_stiffness_n_per_m="soft")
    with pytest.raises(BundleError, match="ground_stiffness_n_per_m"):
        bundle_refiner(Bundle(dict(b.config, refine_floating=bad), b.tensors))


@pytest.fixture(scope="module")
def spot_statics(spot_refined: tuple[Any, Any]) -> tuple[Any, Any]:
    """The same bundle with the ``statics`` kind fitted on its training frames."""
    from unitac.models.bundle import Bundle
    from unitac.models.refine_floating import fit_floating

    b, frames = spot_refined
    section, tensors = fit_floating(b.robot_model(), frames, b._surface(), kind="statics")
    return Bundle(dict(b.config, refine_floating=section), dict(b.tensors, **tensors)), frames


def test_statics_bundle_records_its_kind_and_ground(
    spot_refined: tuple[Any, Any], spot_statics: tuple[Any, Any], tmp_path: Any
) -> None:
    """A ``statics`` bundle records its kind and fitted ground stiffness, round-trips, and
    refines differently from the ``wrench`` bundle (session 13's section, no rest torques in
    the measurement and no ground key, which still loads and refines)."""
    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_postures, rest_torques
    from unitac.models.refine import bundle_refiner
    from unitac.models.refine_floating import GROUND_GRID_N_PER_M

    old, frames = spot_refined
    b, _ = spot_statics
    section = b.config["refine_floating"]
    assert section["kind"] == "statics"
    assert section["ground_stiffness_n_per_m"] in GROUND_GRID_N_PER_M
    assert set(old.config["refine_floating"]) == {
        "kind",
        "f0_n",
        "model_error_fitted",
        "calibrated",
        "confidence_spread_m",
    }  # as session 13 wrote it, + session 19's confidence spread
    ref = bundle_refiner(b)
    assert ref.kind == "statics" and ref.statics is not None
    assert bundle_refiner(old).statics is None
    kw = {"tare": rest_torques(frames), "t": frames.t, "episode": frames.episode}
    kw["q_rest"] = rest_postures(frames)
    new, was = b.predict(frames.q, frames.tau, **kw), old.predict(frames.q, frames.tau, **kw)
    assert not np.allclose(new.p_base, was.p_base)
    b.save(tmp_path / "s")
    back = Bundle.load(tmp_path / "s")
    np.testing.assert_array_equal(back.predict(frames.q, frames.tau, **kw).p_base, new.p_base)


def test_statics_offline_equals_live(spot_statics: tuple[Any, Any]) -> None:
    """The ``statics`` kind live (its tare's rest torques passed per frame) == offline."""
    b, frames = spot_statics
    check_live_equals_offline(b, frames, moved_share=0.2)


def test_offline_equals_live_on_a_standing_robot(spot_refined: tuple[Any, Any]) -> None:
    """`Bundle.predict` (refined) and `TouchSensor` (refined per contact frame) agree on the
    recorded frames, and the refinement changed the point on some contact frames (so this can
    fail)."""
    b, frames = spot_refined
    check_live_equals_offline(b, frames, moved_share=0.2)


def test_bundle_round_trip_and_schema(spot_refined: tuple[Any, Any], tmp_path: Any) -> None:
    """Saved and loaded, the refined bundle predicts the same; a bad section is refused with a
    one-line error naming the key."""
    import json

    from unitac.models.bundle import Bundle
    from unitac.models.frames import rest_postures, rest_torques

    b, frames = spot_refined
    b.save(tmp_path / "b")
    back = Bundle.load(tmp_path / "b")
    kw = {"tare": rest_torques(frames), "t": frames.t, "episode": frames.episode}
    kw["q_rest"] = rest_postures(frames)
    np.testing.assert_array_equal(
        back.predict(frames.q, frames.tau, **kw).p_base,
        b.predict(frames.q, frames.tau, **kw).p_base,
    )
    cfg = json.loads((tmp_path / "b" / "config.json").read_text())
    cfg["refine_floating"]["kind"] = "legs"
    (tmp_path / "b" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(BundleError, match=r"refine_floating.*'kind' must be one of"):
        Bundle.load(tmp_path / "b")


def test_geometry_is_the_statics_of_each_point(spot: RobotModel, cand: CandidateSet) -> None:
    """Each candidate's column for edge d is [d; p × d] + M(−J_pᵀ d), J_p the point's own
    Jacobian (the per-link affine form used to build them all at once)."""
    ref = _refiner(spot, cand, EXACT)
    q = spot.home + 0.02
    geo = ref.geometry(q)
    lmap, _ = ref.maps(q)
    for i in range(0, len(cand), 23):
        link = cand.links[int(cand.link_index[i])]
        jac = spot.point_jacobian(link, cand.p_link[i], q)
        e = geo.e_base[0, i]
        want = -(e @ jac) @ lmap.T
        want[:, :6] += np.concatenate([e, np.cross(geo.p_base[0, i], e)], axis=1)
        np.testing.assert_allclose(geo.a[0, i], want, atol=1e-12)
        np.testing.assert_allclose(geo.p_base[0, i], spot.point_base(link, cand.p_link[i], q))


def test_statics_without_forces_uses_the_defaults(spot_refined: tuple[Any, Any]) -> None:
    """A user's recording carries no forces: the ``statics`` section keeps a rigid floor and
    the default model error (`DEFAULT_ERROR_STATICS`), and says so."""
    from dataclasses import replace

    from unitac.models.refine_floating import (
        DEFAULT_ERROR_STATICS,
        DEFAULT_F0_N,
        DEFAULT_GROUND_N_PER_M,
        fit_floating,
    )

    b, frames = spot_refined
    bare = replace(frames, f_base=np.full((len(frames), 3), np.nan))
    section, tensors = fit_floating(b.robot_model(), bare, b._surface(), kind="statics")
    assert section["model_error_fitted"] is False
    assert section["ground_stiffness_n_per_m"] == DEFAULT_GROUND_N_PER_M
    noise, scale = tensors["refine.noise"], tensors["refine.scale"]
    np.testing.assert_allclose(
        scale[:6], np.sqrt(noise[:6] ** 2 + (np.array(DEFAULT_ERROR_STATICS) * DEFAULT_F0_N) ** 2)
    )
    with pytest.raises(UnknownNameError, match="statics"):
        fit_floating(b.robot_model(), bare, b._surface(), kind="legs")


@pytest.mark.parametrize("link", ["body", "front_left_lower_leg", "arm_link_wr1"])
def test_planted_force_with_the_network_force_as_prior(
    spot: RobotModel, cand: CandidateSet, link: str
) -> None:
    """A planted touch, the force refined with a prior 30 % off (`force_prior`): the force
    comes back within 5 % of |f| where the measurement sees all of it (body, arm); on a lower
    leg, where a force along the line to the foot goes to the ground unseen, the fused force
    explains the measurement and takes the unseen part from the prior (the NNLS alone cannot
    know it)."""
    ref = _refiner(spot, cand, replace(EXACT, force_prior=0.2))
    q, i, p_true, f, dtau = _planted_at_home(spot, cand, ref, link)
    prior = f + 0.3 * np.linalg.norm(f) * np.array([0.6, -0.8, 0.0])
    out = ref.refine(dtau[None], q[None], q, p_true[None], force_prior=prior[None])
    assert out.used[0] and out.index[0] == i
    z = ref.measure(dtau[None], np.zeros(spot.n), q)[0]
    fit = ref.truth(q, link, p_true, out.force[0], q)
    assert np.linalg.norm((fit - z) * ref.weights) < 0.1 * np.linalg.norm(z * ref.weights)
    if "leg" not in link:
        assert np.linalg.norm(out.force[0] - f) < 0.05 * np.linalg.norm(f)
    plain = ref.with_config(EXACT).refine(dtau[None], q[None], q, p_true[None])
    if "leg" in link:  # the prior's part along the unseen direction is kept
        assert np.linalg.norm(out.force[0] - prior) < np.linalg.norm(plain.force[0] - prior)


#: the network's prior at its default weight, no fallbacks but the one tested
PRIOR = RefineConfig(radius_m=0.3, prior_m=0.1, model_error=0.05, min_snr=0.0, max_spread_m=10.0)
#: the links distal to the wrist's pitch joint (wr0): a push there loads it
DISTAL = ("arm_link_wr0", "arm_link_wr1", "arm_link_fngr")


def _on(cand: CandidateSet, k: int) -> str:
    return cand.links[int(cand.link_index[k])]


def test_wrist_torques_separate_a_gripper_touch_from_the_forearm(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """A push on the forearm (el1) loads no wrist joint; a push on the gripper (wr1) loads
    the wrist's pitch: with the network's estimate on the forearm, both in its disc, the
    refiner puts each touch on its own link, and the forearm's candidates cannot explain
    the gripper's torques (their fit is worse by far)."""
    ref = _refiner(spot, cand, EXACT)
    wr0, wr1 = spot.joint_names.index("arm0.wr0"), spot.joint_names.index("arm0.wr1")
    q, ig, pg, _, dg = _planted_at_home(spot, cand, ref, "arm_link_wr1")
    _, ie, pe, _, de = _planted_at_home(spot, cand, ref, "arm_link_el1")
    assert np.linalg.norm(pg - pe) < 0.3  # both in the disc around the forearm's point
    np.testing.assert_allclose(de[[wr0, wr1]], 0.0, atol=1e-9)
    assert abs(dg[wr0]) > 0.1  # [Nm], a 9 N push
    for dtau, want in ((dg, ig), (de, ie)):
        out = ref.refine(dtau[None], q[None], q, pe[None])
        assert out.used[0] and out.index[0] == want
    z = ref.measure(dg[None], np.zeros(spot.n), q)
    cones = ref.cones(q)
    fits = window_fits(batch_fits(cones, z, np.arange(len(cand))), EXACT)[0]
    forearm = cand.link_index == cand.links.index("arm_link_el1")
    assert fits[ig] < 1e-9 and fits[forearm].min() > 100.0


def test_a_window_that_misses_the_physics_falls_back(spot: RobotModel, cand: CandidateSet) -> None:
    """The network's estimate far off a gripper touch (30+ cm, towards the body): no
    candidate in its disc loads the wrist, so the disc's best fit is an arm link nearer the
    body, which the posterior normalised over the disc is sure of. Candidates outside the
    disc explain the torques better by more than the margin: the frame falls back (the
    network's point, no force, the posterior marked unused). Without the check (margin 0)
    the wrong link is kept."""
    q = spot.home.copy()
    i = _pick(cand, "arm_link_wr1")
    ref = _refiner(spot, cand, PRIOR)
    geo = ref.cones(q).geometry
    f = geo.e_base[0, i].T @ np.array([4.0, 1.0, 2.0, 3.0])
    dtau = _planted(spot, q, "arm_link_wr1", cand.p_link[i], f)
    p_hat = np.array([[0.0, 0.03, 0.28]])  # [m] body frame, over the body's front
    distal = np.isin(np.array(cand.links)[cand.link_index], DISTAL)
    assert np.linalg.norm(geo.p_base[0, distal] - p_hat, axis=1).min() > PRIOR.radius_m
    kept = _refiner(spot, cand, PRIOR, outside_margin=0.0).refine(
        dtau[None], q[None], q, p_hat, posterior=True
    )
    assert kept.used[0] and _on(cand, kept.index[0]) not in DISTAL
    assert kept.posterior is not None and kept.posterior[0] is not None
    assert kept.posterior[0].used
    out = ref.refine(dtau[None], q[None], q, p_hat, posterior=True)
    assert not out.used[0] and out.index[0] == -1
    np.testing.assert_array_equal(out.p_base, p_hat)
    assert np.all(np.isnan(out.force))
    assert out.posterior is not None and out.posterior[0] is not None
    assert not out.posterior[0].used


def test_the_outside_check_changes_nothing_where_the_disc_explains_the_torques(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """The network's estimate 7 cm off the gripper touch: the disc holds the touched
    candidate, so the check changes nothing; in one batch with a frame whose disc misses
    the physics, each frame gets its own result (the batch's order and company do not
    matter)."""
    ref = _refiner(spot, cand, PRIOR)
    plain = _refiner(spot, cand, PRIOR, outside_margin=0.0)
    q, i, p_true, _, dtau = _planted_at_home(spot, cand, ref, "arm_link_wr1")
    near = p_true + np.array([0.05, -0.04, 0.03])
    far = np.array([0.0, 0.03, 0.28])
    a = ref.refine(dtau[None], q[None], q, near[None])
    b = plain.refine(dtau[None], q[None], q, near[None])
    assert a.used[0] and a.index[0] == i == b.index[0]
    np.testing.assert_array_equal(a.p_base, b.p_base)
    both = ref.refine(np.stack([dtau, dtau]), np.stack([q, q]), q, np.stack([far, near]))
    assert list(both.used) == [False, True] and both.index[1] == i
    np.testing.assert_array_equal(both.p_base[1], a.p_base[0])
    np.testing.assert_array_equal(both.p_base[0], far)


def test_outside_margin_must_not_be_negative(spot: RobotModel, cand: CandidateSet) -> None:
    with pytest.raises(ConfigError, match="outside_margin"):
        _refiner(spot, cand, PRIOR, outside_margin=-1.0)


def test_reports_the_posterior_mean_and_decides_on_the_mode(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """``report`` mean on the floating refiner: on noisy touches the reported point is the
    weighted mean of the frame's posterior where the physics chose the point (the network's
    elsewhere), while the decision (point, index, force) is the same refiner's without the
    key; the two differ on some touch (so this can fail)."""
    cfg = RefineConfig(radius_m=0.2, prior_m=0.1, model_error=0.05, min_snr=0.0, max_spread_m=1.0)
    ref = _refiner(spot, cand, cfg)
    both = ref.with_config(replace(cfg, report="mean"))
    q = spot.home.copy()
    geo = ref.cones(q).geometry
    rng = np.random.default_rng(11)
    rows = [i for i in range(len(cand)) if cand.links[int(cand.link_index[i])] == "body"]
    apart = 0
    for i in rng.choice(rows, size=6, replace=False):
        f = 15.0 * geo.e_base[0, i].mean(axis=0)
        dtau = _planted(spot, q, "body", cand.p_link[i], f) + rng.normal(scale=0.3, size=spot.n)
        p_hat = geo.p_base[0, i][None] + rng.normal(scale=0.05, size=(1, 3))
        a = ref.refine(dtau[None], q[None], q, p_hat, posterior=True)
        r = both.refine(dtau[None], q[None], q, p_hat, posterior=True)
        assert a.p_report is None and r.p_report is not None
        np.testing.assert_array_equal(r.p_base, a.p_base)
        np.testing.assert_array_equal(r.index, a.index)
        np.testing.assert_array_equal(r.force, a.force)
        post = a.posterior[0] if a.posterior is not None else None
        if not a.used[0] or post is None:
            np.testing.assert_array_equal(r.reported, a.p_base)
            continue
        np.testing.assert_allclose(r.reported[0], post.weights() @ post.p_base, atol=1e-12)
        apart += int(np.linalg.norm(r.reported[0] - a.p_base[0]) > 1e-3)
    assert apart >= 1


def _realistic(spot: RobotModel, cand: CandidateSet, spread: str) -> FloatingRefiner:
    """The floating default gates (radius 30 cm, prior 10 cm, min_snr 10, max_spread 10 cm)
    with the whitening `fit_floating` writes where a dataset carries no forces (the default
    model error per newton at a typical 10 N, a 0.3 rest noise)."""
    from unitac.models.refine_floating import (
        DEFAULT_ERROR_OFF_LEGS,
        DEFAULT_ERROR_WRENCH,
        DEFAULT_F0_N,
        FLOATING_DEFAULT,
    )

    nz = _nz(spot)
    err = np.r_[DEFAULT_ERROR_WRENCH, np.full(nz - 6, DEFAULT_ERROR_OFF_LEGS)]
    noise = np.full(nz, 0.3)
    scale = np.sqrt(noise**2 + (err * DEFAULT_F0_N) ** 2)
    return FloatingRefiner(
        spot, cand, kind="wrench", scale=scale, noise=noise, config=FLOATING_DEFAULT, spread=spread
    )


def _body_presses(
    spot: RobotModel, cand: CandidateSet, ref: FloatingRefiner
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """15 N presses along the inward cone axis at every body candidate, standing at home, with
    the network's estimate 5 cm off (seeded): q, Δτ (B, n), estimates (B, 3), truths (B, 3)."""
    q = spot.home.copy()
    geo = ref.cones(q).geometry
    rows = np.flatnonzero(cand.link_index == cand.links.index("body"))
    rng = np.random.default_rng(0)
    dtau, p_hat = [], []
    for i in rows:
        axis = geo.e_base[0, i].mean(axis=0)
        dtau.append(_planted(spot, q, "body", cand.p_link[i], 15.0 * axis / np.linalg.norm(axis)))
        off = rng.normal(size=3)
        p_hat.append(geo.p_base[0, i] + 0.05 * off / np.linalg.norm(off))
    return q, np.array(dtau), np.array(p_hat), geo.p_base[0, rows]


def test_a_touch_the_model_places_is_refined_there_with_the_posterior_spread(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """Planted body presses the exact model places within 3 cm: the spread gate read on the
    posterior the physics confidence reads (the network's prior in) refines nearly all of them
    there; read on the physics alone over the 30 cm disc it falls back on a third or more."""
    phys = _realistic(spot, cand, "physics")
    post = _realistic(spot, cand, "posterior")
    q, dtau, p_hat, truth = _body_presses(spot, cand, post)
    n = dtau.shape[0]
    out_phys = phys.refine(dtau, np.broadcast_to(q, (n, q.size)), q, p_hat)
    out_post = post.refine(dtau, np.broadcast_to(q, (n, q.size)), q, p_hat)
    err = np.linalg.norm(out_post.p_base - truth, axis=1)
    placed = out_post.used & (err <= 0.03)
    assert np.mean(placed) >= 0.9  # refined within 3 cm, not fallen back
    assert np.mean(out_phys.used) <= 0.7  # the physics-only spread: falls back more
    # where both refine they choose the same point (the gate only, not the choice, differs)
    both = out_phys.used & out_post.used
    np.testing.assert_array_equal(out_phys.index[both], out_post.index[both])
    # the spread reported is the gated one, and it is the posterior's
    assert np.all(out_post.spread[out_post.used] <= post.config.max_spread_m)


def test_gates_name_why_a_frame_falls_back(spot: RobotModel, cand: CandidateSet) -> None:
    from unitac.models.refine_floating import GATES

    ref = _realistic(spot, cand, "posterior")
    q, dtau, p_hat, _ = _body_presses(spot, cand, ref)
    d = np.vstack([dtau[:3], 1e-4 * dtau[3:4], dtau[4:5]])
    p = np.vstack([p_hat[:4], p_hat[4:5] + np.array([0.0, 0.0, 5.0])])  # far from every candidate
    n = d.shape[0]
    g = ref.gates(d, np.broadcast_to(q, (n, q.size)), q, p)
    np.testing.assert_array_equal(g.used, ref.refine(d, np.broadcast_to(q, (n, q.size)), q, p).used)
    reason = g.reason()
    assert reason[3] == "snr" and g.snr[3] < ref.config.min_snr
    assert reason[4] == "no_candidate" and g.inside[4] == 0
    assert set(reason) <= {"used", *GATES}
    for i in range(3):
        assert (reason[i] == "used") == bool(g.used[i])
        if not g.used[i]:
            assert reason[i] == "spread" and g.spread_post[i] > ref.config.max_spread_m
    # a huge model error flattens the physics: the spread gate, on either spread
    flat = ref.with_config(replace(ref.config, model_error=1e6, min_snr=0.0))
    gf = flat.gates(d[:3], np.broadcast_to(q, (3, q.size)), q, p[:3])
    assert list(gf.reason()) == ["spread"] * 3
    assert np.all(gf.failed()["spread"]) and not np.any(gf.failed()["snr"])


def test_posterior_spread_of_two_equal_candidates() -> None:
    from unitac.models.refine_floating import posterior_spread

    p = np.array([[[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [5.0, 0.0, 0.0]]])
    cost = np.array([[1.0, 1.0, np.inf], [np.inf, np.inf, np.inf]])
    out = posterior_spread(cost, p)
    assert out[0] == pytest.approx(0.1)  # two equal weights 0.2 m apart: 0.1 m about the mean
    assert np.isnan(out[1])
    # a cost 2 ln 3 higher weighs a third: mean 0.05, spread sqrt(0.75·0.05² + 0.25·0.15²)
    out = posterior_spread(np.array([[0.0, 2 * np.log(3.0), np.inf]]), p)
    assert out[0] == pytest.approx(np.sqrt(0.75 * 0.05**2 + 0.25 * 0.15**2))


def test_bundle_reads_the_spread_gate(spot_refined: tuple[Any, Any]) -> None:
    from unitac.models.bundle import Bundle
    from unitac.models.refine import bundle_refiner
    from unitac.models.schema import check_config

    b, _ = spot_refined
    assert bundle_refiner(b).spread == b.config["refine_floating"].get("spread", "physics")
    old = {
        k: v
        for k, v in b.config["refine_floating"].items()
        if k not in ("spread", "confidence_spread_m")
    }
    assert bundle_refiner(Bundle(dict(b.config, refine_floating=old), b.tensors)).spread == (
        "physics"
    )  # bundles without the key: as before
    bad = dict(old, spread="wide")
    with pytest.raises(BundleError, match="'spread' must be one of"):
        bundle_refiner(Bundle(dict(b.config, refine_floating=bad), b.tensors))
    with pytest.raises(BundleError, match="'spread' must be one of"):
        check_config(dict(b.config, refine_floating=bad), source="config.json")
    with pytest.raises(UnknownNameError, match="spread"):
        bundle_refiner(b).with_spread("wide")
    conf = dict(old, confidence_spread_m=0.1)
    got = bundle_refiner(Bundle(dict(b.config, refine_floating=conf), b.tensors))
    assert got.confidence_spread_m == 0.1
    # bundles without the key (before session 19): the posterior read wherever refined
    pre = bundle_refiner(Bundle(dict(b.config, refine_floating=old), b.tensors))
    assert pre.confidence_spread_m is None
    with pytest.raises(BundleError, match="'confidence_spread_m' must be a number"):
        bundle_refiner(
            Bundle(dict(b.config, refine_floating=dict(old, confidence_spread_m="x")), b.tensors)
        )


def test_the_point_refined_wider_than_the_physics_is_read(
    spot: RobotModel, cand: CandidateSet
) -> None:
    """confidence_spread_m: the point is refined up to max_spread_m (15 cm: planted body
    presses the model places within 3 cm are placed there), while the posterior is marked used
    for the physics confidence only where the physics' own spread is under 10 cm: exactly the
    frames the 10 cm gate refines."""
    strict = _realistic(spot, cand, "physics")
    wide = strict.with_config(replace(strict.config, max_spread_m=0.15))
    both = FloatingRefiner(
        spot,
        cand,
        kind="wrench",
        scale=1.0 / strict.weights,
        noise=1.0 / strict.noise_weights,
        config=wide.config,
        confidence_spread_m=0.1,
    )
    q, dtau, p_hat, truth = _body_presses(spot, cand, strict)
    qs = np.broadcast_to(q, (dtau.shape[0], q.size))
    out = both.refine(dtau, qs, q, p_hat, posterior=True)
    ref_wide = wide.refine(dtau, qs, q, p_hat)
    ref_strict = strict.refine(dtau, qs, q, p_hat)
    np.testing.assert_array_equal(out.used, ref_wide.used)
    np.testing.assert_array_equal(out.p_base, ref_wide.p_base)
    assert np.mean(out.used & (np.linalg.norm(out.p_base - truth, axis=1) <= 0.03)) >= 0.9
    assert out.posterior is not None
    read = np.array([p is not None and p.used for p in out.posterior])
    np.testing.assert_array_equal(read, ref_strict.used)
    assert read.sum() < out.used.sum()  # the point is refined on more frames than it is read
    with pytest.raises(ConfigError, match="confidence_spread_m"):
        FloatingRefiner(
            spot, cand, kind="wrench", scale=1.0 / strict.weights, confidence_spread_m=0.0
        )
