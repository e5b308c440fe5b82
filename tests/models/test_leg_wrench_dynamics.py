"""The legs' touch wrench while the body moves (`leg_wrench.StandingStatics` with a
`BodyMotion`): on a synthetic standing robot whose body accelerates with known accelerations,
the dynamic measurement recovers the touch exactly where the statics are off by the body's
inertia; the motion term is linear (`motion_map`) and is the whole body's rate of momentum;
the joints-only motion estimate (`base_track`, `endpoint_derivatives`) is exact on a
quadratic trajectory and causal."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.leg_wrench import (
    BodyMotion,
    StandingStatics,
    base_track,
    endpoint_derivatives,
    find_feet,
    motion_from_joints,
)
from unitac.robots import load_robot
from unitac.robots.model import RobotModel
from unitac.sources.sim.postures import BodyPose, body_pose_joints, detect_legs


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


def _moving_stand(
    spot: RobotModel,
    q: np.ndarray,
    r_wb: np.ndarray,
    motion: BodyMotion,
    touch: tuple[str, np.ndarray, np.ndarray],
) -> np.ndarray:
    """The joint torques (n,) [Nm] of the robot at q, its body at orientation r_wb (3, 3),
    moving with `motion` (velocities zero), touched by (link, p_link [m], f [N] body frame),
    the feet's ground forces (at each foot's lowest point) the least-norm ones that give the
    whole body's rate of momentum: MuJoCo's inverse dynamics M q̈ + b = [0; τ] + Σ Jᵀ F."""
    m = spot.model
    d = mujoco.MjData(m)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_wb.reshape(-1))
    d.qpos[:] = spot.qpos(q, base_pose=np.r_[np.zeros(3), quat])
    d.qvel[:] = 0.0
    d.qacc[:] = 0.0
    d.qacc[0:3] = r_wb @ motion.a
    d.qacc[3:6] = motion.alpha
    d.qacc[spot.dof_adr] = motion.qdd
    mujoco.mj_forward(m, d)
    d.qacc[:] = 0.0
    d.qacc[0:3] = r_wb @ motion.a
    d.qacc[3:6] = motion.alpha
    d.qacc[spot.dof_adr] = motion.qdd
    need = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 1, need)
    feet = find_feet(spot)
    up_w = np.array([0.0, 0.0, 1.0])
    jac = np.zeros((3, m.nv))
    link, p_link, f_b = touch
    bid = spot.body_id(link)
    p_w = d.xmat[bid].reshape(3, 3) @ p_link + d.xpos[bid]
    mujoco.mj_jac(m, d, jac, None, p_w, bid)
    need -= jac.T @ (r_wb @ f_b)
    jf = []
    for lk, pt in zip(feet.links, feet.points, strict=True):
        b = spot.body_id(lk)
        pc = d.xmat[b].reshape(3, 3) @ pt + d.xpos[b] - feet.radius * up_w
        mujoco.mj_jac(m, d, jac, None, pc, b)
        jf.append(jac.copy())
    a = np.concatenate([j[:, :6].T for j in jf], axis=1)  # (6, 3k)
    forces = a.T @ np.linalg.solve(a @ a.T, need[:6])
    tau = need.copy()
    for k, j in enumerate(jf):
        tau -= j.T @ forces[3 * k : 3 * k + 3]
    assert np.allclose(tau[:6], 0.0, atol=1e-8)
    out: np.ndarray = tau[spot.dof_adr]
    return out


def test_an_accelerating_body_is_recovered_exactly(spot: RobotModel) -> None:
    """A touch on a swayed, tilted body accelerating at 0.15 m/s² (and 0.4 rad/s², the arm's
    joints 2 rad/s²): the dynamic measurement recovers it to 1e-6; the statics are off by
    about M a (several newtons, > 25 % of the 20 N touch); the motion term is linear in the
    accelerations (`motion_map`) and, for a pure linear acceleration, is M a at the centre of
    mass."""
    feet, legs = find_feet(spot), detect_legs(spot)
    q0 = spot.home.copy()
    pose = BodyPose(dz=-0.002, roll=0.006, pitch=-0.004, yaw=0.005, dx=0.003, dy=-0.003)
    q1 = body_pose_joints(spot, legs, q0, pose)
    rng = np.random.default_rng(3)
    qdd = np.zeros(spot.n)
    qdd[list(legs.other_joints)] = rng.uniform(-2.0, 2.0, len(legs.other_joints))
    mo = BodyMotion(a=np.array([0.15, -0.1, 0.05]), alpha=np.array([0.1, -0.4, 0.3]), qdd=qdd)
    p_link, f = np.array([0.1, 0.11, 0.02]), np.array([3.0, -19.0, -4.0])
    tau = _moving_stand(spot, q1, pose.rotation(), mo, ("body", p_link, f))
    p = spot.point_base("body", p_link, q1)
    st = StandingStatics(spot, feet)
    true = np.r_[f, np.cross(p, f)]
    rest = st.measure(q0, _moving_stand(spot, q0, np.eye(3), _still(spot), ("body", p_link, 0 * f)))
    dyn = st.measure(q1, tau, motion=mo) - rest
    np.testing.assert_allclose(dyn[:6], true, atol=1e-6)
    stat = st.measure(q1, tau) - rest
    assert np.linalg.norm(stat[:3] - f) > 0.25 * np.linalg.norm(f)
    # linear in the accelerations: the map at the posture gives the same correction
    dmap = st.motion_map(q1, tau)
    np.testing.assert_allclose(
        stat + dmap @ np.r_[mo.a, mo.alpha, mo.qdd], dyn + rest, rtol=0, atol=1e-6
    )
    # a pure linear acceleration: the rate of momentum M a at the centre of mass
    a = np.array([0.3, -0.2, 0.1])
    extra, base = st.inertial(q1, st.terms(q1)[2], BodyMotion(a, np.zeros(3), np.zeros(spot.n)))
    com = st.terms(q1)[4]
    np.testing.assert_allclose(
        base, np.r_[spot.total_mass * a, np.cross(com, spot.total_mass * a)], atol=1e-9
    )
    assert extra.shape == (spot.n,)


def _still(spot: RobotModel) -> BodyMotion:
    return BodyMotion(np.zeros(3), np.zeros(3), np.zeros(spot.n))


def test_motion_from_joints_on_a_quadratic_trajectory(spot: RobotModel) -> None:
    """The body follows a quadratic trajectory over planted feet (the joints from the legs'
    inverse kinematics): the joints-only estimate gives its pose and its acceleration (body
    frame) to 1 %."""
    legs, feet = detect_legs(spot), find_feet(spot)
    q0 = spot.home.copy()
    rate = 60.0
    t = np.arange(12) / rate
    a_w = np.array([0.2, -0.3, 0.1])  # [m/s²], the feet's frame (= the body's at rest)
    qs = []
    for ti in t:
        x = 0.5 * a_w * ti**2 + np.array([0.001, 0.0, 0.0]) * ti
        qs.append(body_pose_joints(spot, legs, q0, BodyPose(dx=x[0], dy=x[1], dz=x[2])))
    qa = np.array(qs)
    pose, _ = base_track(spot, feet, qa, q0)
    # the base moved by x over the planted feet: its pose in the feet's frame
    np.testing.assert_allclose(
        pose[-1, :3], 0.5 * a_w * t[-1] ** 2 + np.array([0.001, 0.0, 0.0]) * t[-1], atol=2e-6
    )
    mo = motion_from_joints(spot, feet, qa[-9:], q0, rate_hz=rate)
    np.testing.assert_allclose(mo.a, a_w, rtol=0.01, atol=2e-3)
    assert np.linalg.norm(mo.alpha) < 0.01


def test_endpoint_derivatives_exact_and_causal() -> None:
    """The end-point fit is exact for a quadratic and uses only the window's samples."""
    rate = 50.0
    t = np.arange(10) / rate
    x = np.stack([1.0 + 2.0 * t - 3.0 * t**2, 0.5 * t], axis=1)
    v, a = endpoint_derivatives(x, rate_hz=rate)
    np.testing.assert_allclose(v, [2.0 - 6.0 * t[-1], 0.5], atol=1e-9)
    np.testing.assert_allclose(a, [-6.0, 0.0], atol=1e-7)
    with pytest.raises(ConfigError, match="3 samples"):
        endpoint_derivatives(x[:2], rate_hz=rate)
