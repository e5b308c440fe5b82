"""RobotModel maths on a small inline arm: Jacobians, gravity, surface, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from inline_robot import inline_robot
from unitac.errors import UniTacError, UnknownNameError
from unitac.robots.model import RobotModel, RobotSpec
from unitac.robots.surface import signed_distance

ARM = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.3" euler="0 0 30">
      <geom type="box" size=".1 .1 .05" mass="3"/>
      <body name="l1" pos="0 0 .1">
        <joint name="j1" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0 0 .3" size=".04" mass="1"/>
        <body name="l2" pos="0 0 .3">
          <joint name="j2" axis="0 1 0"/>
          <geom type="cylinder" fromto="0 0 0 .3 0 0" size=".03" mass="1"/>
          <body name="l3" pos=".3 0 0">
            <joint name="j3" axis="0 1 0"/>
            <geom type="box" pos=".1 0 0" size=".1 .02 .02" mass=".5"/>
            <geom type="sphere" pos=".2 0 0" size=".03" mass=".2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def arm() -> RobotModel:
    return inline_robot(
        ARM,
        name="arm",
        joints=("a1", "a2", "a3"),
        mj_joints=("j1", "j2", "j3"),
        home=(0.0, 0.4, -0.3),
        links=("l1", "l2", "l3"),
    )


def test_point_jacobian_matches_finite_differences(
    arm: RobotModel, rng: np.random.Generator
) -> None:
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, size=3)
        p_link = rng.normal(scale=0.1, size=3)
        jac = arm.point_jacobian("l3", p_link, q)
        eps = 1e-6
        num = np.stack(
            [
                (
                    arm.point_base("l3", p_link, q + eps * e)
                    - arm.point_base("l3", p_link, q - eps * e)
                )
                / (2 * eps)
                for e in np.eye(3)
            ],
            axis=1,
        )
        np.testing.assert_allclose(jac, num, atol=1e-8)


def test_gravity_torques_are_gradient_of_potential_energy(
    arm: RobotModel, rng: np.random.Generator
) -> None:
    """g(q) = dV/dq with V = -sum m_i g . c_i (world frame): equilibrium from first principles."""
    m = arm.model
    d = mujoco.MjData(m)
    gvec = m.opt.gravity.copy()

    def potential(q: np.ndarray) -> float:
        d.qpos[:] = arm.qpos(q)
        mujoco.mj_kinematics(m, d)
        return float(-np.sum(m.body_mass[:, None] * d.xipos * gvec))

    q = rng.uniform(-1, 1, size=3)
    eps = 1e-6
    grad = np.array(
        [(potential(q + eps * e) - potential(q - eps * e)) / (2 * eps) for e in np.eye(3)]
    )
    np.testing.assert_allclose(arm.gravity_torques(q), grad, atol=1e-6)


def test_external_force_static_torque_is_jacobian_transpose(arm: RobotModel) -> None:
    """A force f at p needs joint torques -J^T f to be held: checked against MuJoCo's xfrc path."""
    m = arm.model
    d = mujoco.MjData(m)
    q = np.array([0.3, 0.5, -0.4])
    p_link = np.array([0.15, 0.0, 0.02])
    f_base = np.array([1.0, -2.0, 3.0])
    d.qpos[:] = arm.qpos(q)
    mujoco.mj_forward(m, d)
    bid = arm.body_id("l3")
    r_wb = d.xmat[arm.body_id("base")].reshape(3, 3)
    p_world = d.xmat[bid].reshape(3, 3) @ p_link + d.xpos[bid]
    qfrc = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, r_wb @ f_base, np.zeros(3), p_world, bid, qfrc)
    np.testing.assert_allclose(
        qfrc[arm.dof_adr], arm.point_jacobian("l3", p_link, q).T @ f_base, atol=1e-10
    )


def test_inverse_dynamics_reduces_to_gravity_at_rest(arm: RobotModel) -> None:
    q = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(
        arm.inverse_dynamics(q, np.zeros(3), np.zeros(3)), arm.gravity_torques(q)
    )
    tau = arm.inverse_dynamics(q, np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert not np.allclose(tau, arm.gravity_torques(q))


def test_surface_points_lie_on_the_surface_and_outside_other_geoms(
    arm: RobotModel, rng: np.random.Generator
) -> None:
    m = arm.model
    pts = arm.sample_surface(200, rng=rng)
    for sp in pts:
        dists = []
        for g in arm.surface_geoms(sp.link):
            r = np.zeros(9)
            mujoco.mju_quat2Mat(r, m.geom_quat[g])
            x = r.reshape(3, 3).T @ (sp.p_link - m.geom_pos[g])
            dists.append(signed_distance(m, g, x))
        assert min(abs(v) for v in dists) < 1e-9
        assert np.isclose(np.linalg.norm(sp.normal_link), 1.0)
    assert {sp.link for sp in pts} == {"l1", "l2", "l3"}


def test_surface_sampling_is_area_uniform(rng: np.random.Generator) -> None:
    """On a 2:1:1 box, the +x face (area 1) and the +y face (area 2) get hits in that ratio."""
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="b"><geom type="box" size=".05 .1 .05"/>'
        "</body></worldbody></mujoco>"
    )
    r = RobotModel(m, RobotSpec("box", (), (), "b", ("b",), ("b",), ()))
    pts = r.sample_surface(6000, rng=rng)
    normals = np.array([p.normal_link for p in pts])
    share_x = np.mean(np.abs(normals[:, 0]) > 0.5)
    share_y = np.mean(np.abs(normals[:, 1]) > 0.5)
    # face areas: x faces 2*(0.2*0.1), y faces 2*(0.1*0.1), z faces 2*(0.1*0.2)  -> 0.4, 0.2, 0.4
    assert share_x == pytest.approx(0.4, abs=0.03)
    assert share_y == pytest.approx(0.2, abs=0.03)


def test_errors_name_the_valid_choices(arm: RobotModel, rng: np.random.Generator) -> None:
    with pytest.raises(UnknownNameError, match=r"unknown link 'nope'.*l1"):
        arm.link_pose("nope", arm.home)
    with pytest.raises(UnknownNameError, match=r"unknown joint 'x'.*a1, a2, a3"):
        arm.joint_index("x")
    with pytest.raises(UnknownNameError, match=r"unknown region 'top'"):
        arm.sample_surface(3, rng=rng, regions=["top"])
    with pytest.raises(UniTacError, match=r"q has shape \(2,\), expected \(3,\)"):
        arm.point_base("l1", np.zeros(3), np.zeros(2))


def test_joint_limits_and_mass(arm: RobotModel) -> None:
    lim = arm.joint_limits
    assert lim[0].tolist() == [-2.0, 2.0]
    assert np.isinf(lim[1]).all()
    assert arm.total_mass == pytest.approx(3 + 1 + 1 + 0.5 + 0.2)


def test_gravity_torques_ignore_joint_limits(arm: RobotModel) -> None:
    """Beyond a joint limit MuJoCo adds a constraint force; g(q) must not contain it."""
    inside = arm.gravity_torques(np.array([0.0, 0.4, 0.2]))
    beyond = arm.gravity_torques(np.array([2.5, 0.4, 0.2]))  # j1 limit is ±2 rad, vertical axis
    assert abs(beyond[0]) < 1e-9
    np.testing.assert_allclose(inside[1:], beyond[1:], atol=1e-9)
