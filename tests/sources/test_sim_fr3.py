"""SimSource on the built-in FR3: statics, determinism, instances, sensors, toucher, postures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from unitac.errors import ConfigError, UnknownNameError
from unitac.robots import RobotModel
from unitac.sources.sim import SensorModel, SimSource, TouchSpec
from unitac.sources.sim.postures import end_effector
from unitac.types import SurfacePoint


@pytest.fixture(scope="module")
def points(fr3: RobotModel) -> list[SurfacePoint]:
    rng = np.random.default_rng(7)
    return [
        fr3.sample_surface(1, rng=rng, links=[lk])[0]
        for lk in ("fr3_link2", "fr3_link4", "fr3_link6", "fr3_hand")
    ]


def _static_prediction(
    sim: SimSource, pt: SurfacePoint, f: np.ndarray, q: np.ndarray
) -> np.ndarray:
    ir = sim.instance_robot
    out: np.ndarray = ir.gravity_torques(q) - ir.point_jacobian(pt.link, pt.p_link, q).T @ f
    return out


@pytest.mark.parametrize("instance", [0, 1])
def test_static_torque_equals_gravity_minus_jacobian_transpose_force(
    fr3: RobotModel, points: list[SurfacePoint], instance: int
) -> None:
    sim = SimSource(fr3, noise=False, instance=instance)
    sim.set_configuration(2)
    f = np.array([4.0, -9.0, 6.0])
    for pt in points:
        sim.apply_force(pt, f)
        frame = sim.step(90)
        pred = _static_prediction(sim, pt, f, frame.q)
        rel = np.linalg.norm(frame.tau - pred) / np.linalg.norm(pred)
        assert rel < 1e-3, (pt.link, frame.tau, pred)
        # and the force really changed the torques (the check is not trivially gravity only)
        g = sim.instance_robot.gravity_torques(frame.q)
        assert np.linalg.norm(frame.tau - g) > 0.5
        assert sim.last_truth.in_contact and sim.last_truth.link == pt.link
        assert np.allclose(sim.last_truth.f_base, f)


def test_static_torque_with_noise_within_sensor_error(
    fr3: RobotModel, points: list[SurfacePoint]
) -> None:
    sim = SimSource(fr3, noise=True, instance=1, seed=3)
    sm = sim.sensor_model
    pt = points[1]
    f = np.array([0.0, 8.0, -5.0])
    sim.apply_force(pt, f)
    sim.step(90)
    taus = np.array([sim.step(1).tau for _ in range(60)])
    pred = _static_prediction(sim, pt, f, sim.data.qpos[sim.robot.qpos_adr])
    err = taus.mean(axis=0) - pred
    bound = 4.0 * sm.noise_level(np.abs(pred)) + 2.0 * sm.tau_gain_instance * np.abs(pred) + 1e-9
    assert np.all(np.abs(err) <= bound), (err, bound)
    # the sensor is not ideal: frames differ and values sit on the 0.02 Nm grid
    assert np.any(taus.std(axis=0) > 0)
    grid = taus / sm.tau_resolution
    assert np.allclose(grid, np.round(grid), atol=1e-6)


def test_same_seed_same_recording_whatever_ran_before(
    fr3: RobotModel, points: list[SurfacePoint]
) -> None:
    a = SimSource(fr3, seed=5, instance=1)
    a.set_configuration(3)
    ep1 = a.record(1.5, target=points[0], episode_seed=9)
    a.record(1.0, target=points[2], episode_seed=1)  # something else in between
    a.set_configuration(4)
    a.record(0.5, target=None, episode_seed=2)
    a.set_configuration(3)
    ep2 = a.record(1.5, target=points[0], episode_seed=9)
    b = SimSource(fr3, seed=5, instance=1)
    b.set_configuration(3)
    ep3 = b.record(1.5, target=points[0], episode_seed=9)
    for other in (ep2, ep3):
        for name in ("t", "q", "tau", "contact", "p_base", "f_base"):
            np.testing.assert_array_equal(getattr(ep1, name), getattr(other, name))
    ep4 = b.record(1.5, target=points[0], episode_seed=10)
    assert not np.array_equal(ep1.tau, ep4.tau)


def test_instances_differ_measurably(fr3: RobotModel) -> None:
    eps = []
    for inst in (0, 1):
        sim = SimSource(fr3, noise=False, instance=inst)
        eps.append(sim.record(1.0, target=None, episode_seed=0))
        assert not eps[-1].contact.any()
    diff = np.abs(eps[0].tau.mean(axis=0) - eps[1].tau.mean(axis=0))
    assert diff.max() > 0.2  # Nm: a few % of the gravity load on the shoulder/elbow
    m0 = SimSource(fr3, instance=0).model.body_mass
    m1 = SimSource(fr3, instance=1).model.body_mass
    assert np.abs(m0 - m1).max() > 0.01


def test_no_contact_recording_is_still(fr3: RobotModel) -> None:
    sim = SimSource(fr3, noise=False, seed=1)
    sim.set_configuration(1)
    ep = sim.record(3.0, target=None, episode_seed=0)
    assert len(ep) == 90 and np.allclose(np.diff(ep.t), 1 / 30)
    # settled: only the slow creep of MuJoCo's soft joint friction remains (< 0.2 mrad)
    assert np.abs(ep.q - ep.q[0]).max() < 2e-4
    assert np.abs(ep.tau - ep.tau[0]).max() < 0.05
    assert ep.link is None and np.isnan(ep.p_base).all() and np.isnan(ep.f_base).all()


def test_touch_recording_force_profile(fr3: RobotModel, points: list[SurfacePoint]) -> None:
    sim = SimSource(fr3, noise=False, seed=2)
    pt = points[1]
    ep = sim.record(8.0, target=pt, episode_seed=4)
    c = ep.contact
    assert 0.4 < c.mean() < 0.98 and not c[0]
    assert ep.link == pt.link
    mag = np.linalg.norm(ep.f_base[c], axis=1)
    tm = sim.toucher_model
    assert mag.max() <= tm.force_n[1] * (1 + tm.wobble[1]) + 1e-9
    # ramps: the force starts small after each onset
    onsets = np.flatnonzero(c[1:] & ~c[:-1]) + 1
    assert onsets.size >= 1 and np.all(
        mag[np.searchsorted(np.flatnonzero(c), onsets)] < 0.6 * mag.max()
    )
    # direction within the cone around the inward normal, point within the slip radius
    q = sim.config.q_target
    n_in = -fr3.normal_base(pt.link, pt.normal_link, q)
    cosang = (ep.f_base[c] @ n_in) / mag
    assert np.all(cosang >= np.cos(np.radians(tm.cone_deg)) - 0.02)
    slip = np.linalg.norm(ep.p_base[c] - ep.extra["p_target_base"][c], axis=1)
    assert slip.max() <= tm.slip_m + 1e-6
    p_nom = fr3.point_base(pt.link, pt.p_link, q)
    assert np.linalg.norm(ep.extra["p_target_base"][c] - p_nom, axis=1).max() < 0.01
    # the touch moves the torques
    assert np.abs(ep.tau[c] - ep.tau[0]).max() > 0.2


def test_postures_keep_end_effector_near_home(fr3: RobotModel) -> None:
    sim = SimSource(fr3, seed=0)
    ee = end_effector(fr3)
    p_home = fr3.point_base(ee, np.zeros(3), fr3.home)
    qs = []
    for k in range(6):
        q, pose = sim.posture(k)
        assert pose is None
        lim = fr3.joint_limits
        assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
        assert (
            np.linalg.norm(fr3.point_base(ee, np.zeros(3), q) - p_home)
            < sim.posture_model.ee_radius + 0.01
        )
        qs.append(q)
    spread = np.std(np.array(qs), axis=0)
    assert spread.max() > 0.1
    np.testing.assert_array_equal(sim.posture(3)[0], SimSource(fr3, seed=0).posture(3)[0])
    assert not np.array_equal(sim.posture(3)[0], SimSource(fr3, seed=1).posture(3)[0])


def test_latency_delays_the_torque_response(fr3: RobotModel, points: list[SurfacePoint]) -> None:
    period = 1 / 30
    sensor = SensorModel.franka().ideal()
    import dataclasses

    late = dataclasses.replace(sensor, latency_s=3 * period)
    sims = [SimSource(fr3, sensor=s) for s in (sensor, late)]
    eps = [s.record(2.0, target=points[1], episode_seed=1) for s in sims]
    dev = [np.abs(e.tau - e.tau[0]).max(axis=1) for e in eps]
    first = [int(np.argmax(d > 0.05)) for d in dev]
    assert first[1] - first[0] == 3
    np.testing.assert_array_equal(eps[0].contact, eps[1].contact)


def test_sensor_noise_level_matches_model(fr3: RobotModel) -> None:
    import dataclasses

    sm = dataclasses.replace(SensorModel.franka(), tau_noise=0.1, tau_resolution=0.0, tau_drift=0.0)
    sim = SimSource(fr3, sensor=sm, seed=4)
    ep = sim.record(20.0, target=None, episode_seed=0)
    std = ep.tau.std(axis=0)
    assert np.all(np.abs(std - 0.1) < 0.02)
    sim2 = SimSource(fr3, sensor=sm, seed=5)
    ep2 = sim2.record(20.0, target=None, episode_seed=0)
    # per-session offsets differ between seeds, by about the repeatability figure
    d = np.abs(ep.tau.mean(axis=0) - ep2.tau.mean(axis=0))
    assert d.max() > 0.005 and d.max() < 6 * sm.tau_offset_session + 0.1


def test_live_frames_follow_script(fr3: RobotModel, points: list[SurfacePoint]) -> None:
    sim = SimSource(fr3, noise=False, rate_hz=50.0)
    sim.set_script(
        [
            TouchSpec("none", 0.4),
            TouchSpec("press", 1.0, target=points[1], force_n=15.0),
            TouchSpec("slide", 1.0, path=(points[1], points[2]), force_n=10.0),
        ]
    )
    ts, contact, links = [], [], []
    for k, fr in enumerate(sim.frames()):
        ts.append(fr.t)
        contact.append(sim.last_truth.in_contact)
        links.append(sim.last_truth.link)
        if k == 149:
            sim.close()
    assert len(ts) == 150 and np.allclose(np.diff(ts), 0.02)
    c = np.array(contact)
    assert not c[:15].any() and c[25:45].all() and not c[-10:].any()
    assert {points[1].link, points[2].link} <= set(links)


def test_set_targets_moves_the_arm(fr3: RobotModel) -> None:
    sim = SimSource(fr3, noise=False)
    goal = fr3.home.copy()
    goal[0] += 0.3
    sim.set_targets(q_target={"fr3_joint1": float(goal[0])}, duration_s=0.5)
    fr = sim.step(60)
    assert abs(fr.q[0] - goal[0]) < 5e-3
    np.testing.assert_allclose(sim.targets, goal)
    with pytest.raises(ConfigError, match="body_pose_target needs a legged robot"):
        from unitac.sources.sim import BodyPose

        sim.set_targets(body_pose_target=BodyPose(dz=-0.05))


def test_metadata_is_json_and_names_parameters(fr3: RobotModel) -> None:
    sim = SimSource(fr3, seed=2, instance=1)
    meta = json.loads(json.dumps(sim.metadata()))
    assert meta["kind"] == "sim" and meta["seed"] == 2 and meta["instance"] == 1
    assert meta["rate_hz"] == 30.0
    assert meta["sensor"]["tau_resolution"] == 0.02 and meta["sensor"]["tau_noise"] == 0.005
    assert "fr3_link4" in meta["instance_params"]["mass_scale"]
    assert len(meta["instance_params"]["sensors"]["tau_gain"]) == 7


def test_errors_name_the_problem(fr3: RobotModel, points: list[SurfacePoint]) -> None:
    with pytest.raises(ConfigError, match=r"rate_hz must be in \(0, 1000\]"):
        SimSource(fr3, rate_hz=2000.0)
    with pytest.raises(ConfigError, match="timestep_max"):
        SimSource(fr3, timestep_max=0.5)
    sim = SimSource(fr3)
    with pytest.raises(ConfigError, match="configuration index must be >= -1"):
        sim.set_configuration(-2)
    with pytest.raises(ConfigError, match="duration_s must be > 0"):
        sim.record(0.0, target=None, episode_seed=0)
    bad = SurfacePoint("nope", np.zeros(3), np.array([0.0, 0.0, 1.0]), "x")
    with pytest.raises(UnknownNameError, match="available link names"):
        sim.record(1.0, target=bad, episode_seed=0)
    with pytest.raises(UnknownNameError, match="unknown link 'nope'"):
        sim.set_script([TouchSpec("press", 1.0, target=bad)])
    with pytest.raises(ConfigError, match="touch kind must be one of"):
        TouchSpec("poke", 1.0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="'press' needs a target"):
        TouchSpec("press", 1.0)
    with pytest.raises(ConfigError, match="path of >= 2 points"):
        TouchSpec("slide", 1.0, path=(points[0],))
    with pytest.raises(ConfigError, match="force_n must be in"):
        TouchSpec("press", 1.0, target=points[0], force_n=-1.0)
    with pytest.raises(ConfigError, match="apply_force needs f_base"):
        sim.apply_force(points[0])
    with pytest.raises(ConfigError, match="step needs n >= 1"):
        sim.step(0)
    with pytest.raises(ConfigError, match="tau_noise must be a finite value >= 0"):
        import dataclasses

        dataclasses.replace(SensorModel.franka(), tau_noise=-1.0)
    with pytest.raises(ConfigError, match="torque_site must be one of"):
        import dataclasses

        dataclasses.replace(SensorModel.franka(), torque_site="elbow")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="unknown joint"):
        sim.set_targets(q_target={"elbow": 0.1})
    with pytest.raises(ConfigError, match="robot instance must be >= 0"):
        SimSource(fr3, instance=-1)
