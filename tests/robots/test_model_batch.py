"""The one batch forward kinematics and the one gravity RNE of `RobotModel`.

`link_poses` (N postures at once) against MuJoCo's own per-posture kinematics, against the
point Jacobian by finite differences, and its users (projection, viewer) against it;
`gravity_batch` against MuJoCo's bias force at zero velocity and against the simulator's
gravity compensation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unitac.errors import UniTacError
from unitac.robots import RobotModel


def _postures(robot: RobotModel, n: int, seed: int) -> np.ndarray:
    lim = robot.joint_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, robot.n))


def _mujoco_pose(robot: RobotModel, link: str, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The link's pose in the base frame straight from mj_forward's world poses."""
    d = mujoco.MjData(robot.model)
    d.qpos[:] = robot.qpos(q)
    mujoco.mj_forward(robot.model, d)
    b, base = robot.body_id(link), robot.body_id(robot.base_link)
    r_wb = d.xmat[base].reshape(3, 3)
    return r_wb.T @ d.xmat[b].reshape(3, 3), r_wb.T @ (d.xpos[b] - d.xpos[base])


@pytest.mark.parametrize("name", ["fr3", "spot"])
def test_batch_poses_match_mujoco_row_by_row(name: str, request: pytest.FixtureRequest) -> None:
    robot: RobotModel = request.getfixturevalue(name)
    q = _postures(robot, 12, seed=3)
    links = robot.links
    rot, org = robot.link_poses(links, q)
    assert rot.shape == (12, len(links), 3, 3) and org.shape == (12, len(links), 3)
    for i in range(q.shape[0]):
        for j, link in enumerate(links):
            r_ref, p_ref = _mujoco_pose(robot, link, q[i])
            np.testing.assert_allclose(rot[i, j], r_ref, atol=1e-12)
            np.testing.assert_allclose(org[i, j], p_ref, atol=1e-12)
    # rotations are rotations
    eye = np.einsum("nlji,nljk->nlik", rot, rot)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    # one posture: the same as a batch of one, and as link_pose
    r1, p1 = robot.link_poses(links, q[5])
    assert np.array_equal(r1[0], rot[5]) and np.array_equal(p1[0], org[5])
    r_one, p_one = robot.link_pose(links[-1], q[5])
    assert np.array_equal(r_one, rot[5, -1]) and np.array_equal(p_one, org[5, -1])


def test_batch_poses_move_as_the_point_jacobian_says(fr3: RobotModel) -> None:
    """d p_base / d q of a point fixed in a link, by central differences of the batch FK."""
    q0 = _postures(fr3, 1, seed=5)[0]
    p_link = np.array([0.02, -0.01, 0.05])
    h = 1e-6
    steps = h * np.eye(fr3.n)
    for link in ("fr3_link3", "fr3_link7"):
        rot, org = fr3.link_poses((link,), np.vstack([q0 + steps, q0 - steps]))
        p = rot[:, 0] @ p_link + org[:, 0]
        fd = (p[: fr3.n] - p[fr3.n :]).T / (2 * h)
        np.testing.assert_allclose(fd, fr3.point_jacobian(link, p_link, q0), atol=1e-7)


def test_batch_poses_refuse_bad_shapes_and_links(fr3: RobotModel) -> None:
    with pytest.raises(UniTacError, match=r"q has shape \(3, 2\), expected \(N, 7\)"):
        fr3.link_poses(("fr3_link1",), np.zeros((3, 2)))
    with pytest.raises(UniTacError, match="fr3_link7"):
        fr3.link_poses(("no_such_link",), np.zeros(7))


@pytest.mark.parametrize("name", ["fr3", "spot"])
def test_gravity_is_mujocos_bias_force_at_rest(name: str, request: pytest.FixtureRequest) -> None:
    """τ_g(q) = qfrc_bias at q̇ = 0 (Coriolis terms vanish), on the declared joints."""
    robot: RobotModel = request.getfixturevalue(name)
    q = _postures(robot, 8, seed=11)
    g = robot.gravity_batch(q)
    d = mujoco.MjData(robot.model)
    for i in range(q.shape[0]):
        d.qpos[:] = robot.qpos(q[i])
        d.qvel[:] = 0.0
        mujoco.mj_forward(robot.model, d)
        np.testing.assert_allclose(g[i], d.qfrc_bias[robot.dof_adr], rtol=1e-10, atol=1e-10)
        assert np.array_equal(robot.gravity_torques(q[i]), g[i])
    assert np.abs(g).max() > 1.0  # a real load, not zeros
    with pytest.raises(UniTacError, match="expected"):
        robot.gravity_batch(q[0])


def test_simulator_and_features_use_the_same_gravity(fr3: RobotModel) -> None:
    from unitac.models.features import gravity_batch
    from unitac.sources.sim.controllers import gravity_torques

    q = _postures(fr3, 4, seed=2)
    g = fr3.gravity_batch(q)
    assert np.array_equal(gravity_batch(fr3, q), g)
    d = mujoco.MjData(fr3.model)
    for i in range(q.shape[0]):
        assert np.array_equal(gravity_torques(fr3.model, d, fr3, q[i]), g[i])
    other = mujoco.MjModel.from_xml_string("<mujoco/>")
    with pytest.raises(UniTacError, match="the robot's own model"):
        gravity_torques(other, mujoco.MjData(other), fr3, q[0])


def test_projection_and_viewer_poses_are_the_batch_fk(fr3: RobotModel) -> None:
    from unitac.models.projection import link_poses
    from unitac.viewer._geometry import LinkPoses, quat_to_mat

    q = _postures(fr3, 3, seed=8)
    links = ("fr3_link2", "fr3_link6")
    rot, org = fr3.link_poses(links, q)
    r2, o2 = link_poses(fr3, links, q)
    assert np.array_equal(r2, rot) and np.array_equal(o2, org)
    wxyz, pos = LinkPoses(fr3, links).poses(q[1])
    assert np.array_equal(pos, org[1])
    for k in range(len(links)):
        np.testing.assert_allclose(quat_to_mat(wxyz[k]), rot[1, k], atol=1e-12)
