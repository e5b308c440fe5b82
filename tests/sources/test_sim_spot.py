"""SimSource on the built-in Spot: standing on four feet, statics of the legs, pushes, drift."""

from __future__ import annotations

import mujoco
import numpy as np

from unitac.robots import RobotModel
from unitac.sources.sim import BodyPose, SimSource
from unitac.sources.sim.legged_base import LeggedBase
from unitac.sources.sim.postures import feet_base
from unitac.types import SurfacePoint


def _top_point(spot: RobotModel) -> SurfacePoint:
    half = np.array(spot.spec.extra["body_box"]["half_extents"])  # type: ignore[index]
    c = np.array(spot.spec.extra["body_box"]["center"])  # type: ignore[index]
    return SurfacePoint("body", c + np.array([0.0, 0.0, half[2]]), np.array([0.0, 0.0, 1.0]), "top")


def _foot_wrenches(sim: SimSource) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(body, contact point world, 6D wrench on the robot in world frame) of each ground contact."""
    m, d = sim.model, sim.data
    out = []
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        frame = np.asarray(c.frame).reshape(3, 3)
        w = np.concatenate([frame.T @ f6[:3], frame.T @ f6[3:]])
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        body = b1 if b2 == 0 else b2
        if b2 == 0:
            w = -w
        out.append((body, np.asarray(c.pos).copy(), w))
    return out


def _gravity_now(sim: SimSource) -> np.ndarray:
    """Gravity torques of the declared joints in the current state (true base orientation)."""
    m = sim.instance_robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.data.qpos
    mujoco.mj_forward(m, d)
    out = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, out)
    g: np.ndarray = out[sim.robot.dof_adr]
    return g


def test_ground_reaction_balances_gravity_and_push(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False, instance=1)
    sim.step(30)
    weight = sim.instance_robot.total_mass * 9.81
    np.testing.assert_allclose(sim.contact_forces_world(), [0.0, 0.0, weight], atol=0.5)
    f = np.array([5.0, -3.0, -40.0])
    sim.apply_force(_top_point(spot), f)
    sim.step(120)
    r_wb, _ = sim.base_pose_world()
    np.testing.assert_allclose(
        sim.contact_forces_world(), np.array([0.0, 0.0, weight]) - r_wb @ f, atol=0.5
    )
    assert len({b for b, _, _ in _foot_wrenches(sim)}) == 4


def test_leg_torques_are_statics_of_the_foot_forces(spot: RobotModel) -> None:
    """load == g(q) - J_c^T F - J_r^T M per leg, with the contact wrenches from the solver."""
    sim = SimSource(spot, noise=False, instance=1)
    sim.set_configuration(2)
    sim.apply_force(_top_point(spot), np.array([0.0, 6.0, -25.0]))
    sim.step(90)
    sim.step(1)
    tau = sim._read_torque()  # the true load of the last step, same state as below
    m = sim.instance_robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.data.qpos
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    pred = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, pred)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for body, pos, w in _foot_wrenches(sim):
        mujoco.mj_jac(m, d, jp, jr, pos, body)
        pred -= jp.T @ w[:3] + jr.T @ w[3:]
    legs = sim.legs
    assert legs is not None
    idx = legs.leg_joint_indices
    got, want = tau[idx], pred[spot.dof_adr][idx]
    assert np.linalg.norm(got - want) / np.linalg.norm(want) < 0.01, (got, want)


def test_push_on_body_changes_leg_torques_as_quasi_static_predicts(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False)
    tau0 = sim.step(30).tau
    g0 = _gravity_now(sim)
    pt = _top_point(spot)
    f = np.array([0.0, 0.0, -40.0])
    sim.apply_force(pt, f)
    fr = sim.step(120)
    dtau = fr.tau - tau0
    # quasi-static: the push is carried by the feet, minimum-norm split (force + moment balance)
    ir, legs = sim.instance_robot, sim.legs
    assert legs is not None
    feet = feet_base(ir, legs, fr.q)
    p = ir.point_base("body", pt.p_link, fr.q)
    a = np.zeros((6, 12))
    for i in range(4):
        r = feet[i] - p
        a[:3, 3 * i : 3 * i + 3] = np.eye(3)
        a[3:, 3 * i : 3 * i + 3] = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    forces = a.T @ np.linalg.solve(a @ a.T, np.concatenate([-f, np.zeros(3)]))
    pred = _gravity_now(sim) - g0
    for i in range(4):
        pred -= ir.point_jacobian(legs.links[i], legs.points[i], fr.q).T @ forces[3 * i : 3 * i + 3]
    knees = [spot.joint_index(f"{leg}.kn") for leg in ("fl", "fr", "hl", "hr")]
    hxs = [spot.joint_index(f"{leg}.hx") for leg in ("fl", "fr", "hl", "hr")]
    # sign: every knee carries more load; left and right hip-x change oppositely, as predicted
    assert np.all(np.sign(dtau[knees]) == np.sign(pred[knees])) and np.all(
        np.abs(dtau[knees]) > 1.0
    )
    assert np.all(np.sign(dtau[hxs]) == np.sign(pred[hxs]))
    # size: the knees together carry the push within 25 % of the prediction (the split among four
    # feet is statically indeterminate; the leg stiffnesses decide it)
    assert abs(dtau[knees].sum() / pred[knees].sum() - 1.0) < 0.25
    # the arm (an open chain on the body) does not feel a push on the body
    arm = [spot.joint_index(j) for j in ("arm0.sh0", "arm0.el1", "arm0.wr0")]
    assert np.abs(dtau[arm]).max() < 0.1


def test_push_on_gripper_arm_torques_equal_minus_jacobian_transpose(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False)
    sim.set_posture(np.array(spot.spec.extra["postures"]["arm_out"]))  # type: ignore[index]
    tau0 = sim.step(30).tau
    g0 = _gravity_now(sim)
    pt = SurfacePoint("arm_link_wr1", np.zeros(3), np.array([1.0, 0.0, 0.0]), "gripper")
    f = np.array([0.0, 8.0, -10.0])
    sim.apply_force(pt, f)
    fr = sim.step(120)
    ir = sim.instance_robot
    pred = -ir.point_jacobian(pt.link, pt.p_link, fr.q).T @ f + _gravity_now(sim) - g0
    arm = [
        spot.joint_index(j) for j in ("arm0.sh0", "arm0.sh1", "arm0.el0", "arm0.el1", "arm0.wr0")
    ]
    d, p = (fr.tau - tau0)[arm], pred[arm]
    assert np.linalg.norm(d - p) / np.linalg.norm(p) < 0.05, (d, p)


def test_stands_still_for_a_minute(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False, seed=3)
    sim.set_configuration(1)
    r0, x0 = sim.base_pose_world()
    ep = sim.record(60.0, target=None, episode_seed=0)
    r1, x1 = sim.base_pose_world()
    assert np.linalg.norm(x1 - x0) < 0.01  # m over 60 s
    angle = np.arccos(np.clip((np.trace(r0.T @ r1) - 1) / 2, -1, 1))
    assert angle < 0.01  # rad; a twisted stance creeps ~6 mrad of yaw a minute (docs/sim.md)
    # torques: the feet of a twisted stance creep slowly (docs/sim.md); within one paper-length
    # recording (1.7 s) the change stays below Spot's torque noise (0.15 Nm)
    window = round(1.7 * sim.rate_hz)
    assert np.abs(ep.tau[window:] - ep.tau[:-window]).max() < 0.1
    assert np.abs(ep.tau - ep.tau[0]).max() < 2.0
    assert x1[2] > 0.3  # still standing


def test_configurations_vary_body_pose_and_arm(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False, seed=0)
    assert isinstance(sim.base_kind, LeggedBase)
    stand_height = sim.base_kind.stand_height
    heights, pitches, arms = [], [], []
    for k in range(4):
        sim.set_configuration(k)
        r, x = sim.base_pose_world()
        heights.append(x[2])
        pitches.append(np.arcsin(-r[2, 0]))
        arms.append(sim.config.q_target[12:18])
        pose = sim.config.body_pose
        assert pose is not None
        assert abs(x[2] - (stand_height + pose.dz)) < 0.01
        assert abs(pitches[-1] - pose.pitch) < 0.01
    assert np.ptp(heights) > 0.02 and np.ptp(pitches) > 0.02
    assert np.ptp(np.array(arms), axis=0).max() > 0.1


def test_spot_determinism_and_instances(spot: RobotModel) -> None:
    pt = _top_point(spot)
    a = SimSource(spot, seed=1, instance=0)
    ep1 = a.record(1.0, target=pt, episode_seed=3)
    a.record(0.5, target=None, episode_seed=4)
    ep2 = a.record(1.0, target=pt, episode_seed=3)
    np.testing.assert_array_equal(ep1.tau, ep2.tau)
    np.testing.assert_array_equal(ep1.q, ep2.q)
    b = SimSource(spot, seed=1, instance=1, noise=False)
    c = SimSource(spot, seed=1, instance=0, noise=False)
    d = np.abs(
        b.record(0.5, target=None, episode_seed=0).tau.mean(0)
        - c.record(0.5, target=None, episode_seed=0).tau.mean(0)
    )
    assert d.max() > 0.3
    assert a.rate_hz == 60.0 and a.sensor_model.torque_site == "motor"


def test_body_pose_target_lowers_the_body(spot: RobotModel) -> None:
    sim = SimSource(spot, noise=False)
    _, x0 = sim.base_pose_world()
    sim.set_targets(body_pose_target=BodyPose(dz=-0.08, pitch=0.1), duration_s=1.0)
    sim.step(150)
    r, x = sim.base_pose_world()
    assert abs((x[2] - x0[2]) + 0.08) < 0.015
    assert abs(np.arcsin(-r[2, 0]) - 0.1) < 0.02
    np.testing.assert_allclose(
        sim.contact_forces_world()[2], sim.instance_robot.total_mass * 9.81, rtol=0.01
    )
