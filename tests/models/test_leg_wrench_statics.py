"""The second-order statics of a standing robot's legs (`leg_wrench.StandingStatics`): at a
deflected, tilted posture whose feet carry the robot's weight, a planted touch is recovered
exactly, where the first-order map (`wrench_map`) is measurably wrong; its derivatives agree
with finite differences; the feet's sinking into a soft floor is taken out."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from unitac.errors import ConfigError
from unitac.models.leg_wrench import Feet, StandingStatics, find_feet, wrench_map
from unitac.robots import load_robot
from unitac.robots.model import RobotModel
from unitac.sources.sim.postures import BodyPose, body_pose_joints, detect_legs, leg_ik

G = 9.81


@pytest.fixture(scope="module")
def spot() -> RobotModel:
    return load_robot("spot_arm")


@dataclass(frozen=True)
class Stand:
    """A quasi-static standing state: q (n,) [rad], tau (n,) [Nm], the foot forces (k, 3) [N]
    (body frame) and the world's up in the body frame."""

    q: np.ndarray
    tau: np.ndarray
    forces: np.ndarray
    up: np.ndarray


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _stand(
    spot: RobotModel,
    feet: Feet,
    q: np.ndarray,
    r_wb: np.ndarray,
    touch: tuple[str, np.ndarray, np.ndarray] | None = None,
) -> Stand:
    """The joint torques of the robot standing still at q with its body at orientation r_wb
    (3, 3) in the world, the ground's forces acting at each foot's lowest point (the feet's
    share the least-norm one that balances the weight and the touch: link, p_link [m], f [N]
    body frame): τ = g(q) − Σ J_kᵀ f_k − J_pᵀ f, g with the base held at r_wb (MuJoCo's
    recursive Newton-Euler)."""
    m = spot.model
    d = mujoco.MjData(m)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_wb.reshape(-1))
    d.qpos[:] = spot.qpos(q, base_pose=np.r_[np.zeros(3), quat])
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_comVel(m, d)
    bias = np.zeros(m.nv)
    mujoco.mj_rne(m, d, 0, bias)
    g = bias[spot.dof_adr]
    base = spot.body_id(spot.base_link)
    com = r_wb.T @ (d.subtree_com[int(m.body_rootid[base])] - d.xpos[base])
    up = r_wb.T @ np.array([0.0, 0.0, 1.0])
    weight = -spot.total_mass * G * up
    pts = [
        spot.point_base(lk, p, q) - feet.radius * up
        for lk, p in zip(feet.links, feet.points, strict=True)
    ]
    a = np.zeros((6, 3 * len(pts)))
    for k, p in enumerate(pts):
        a[:3, 3 * k : 3 * k + 3] = np.eye(3)
        a[3:, 3 * k : 3 * k + 3] = _skew(p)
    rhs = -np.r_[weight, np.cross(com, weight)]
    tau = g.copy()
    if touch is not None:
        link, p_link, f = touch
        p = spot.point_base(link, p_link, q)
        rhs -= np.r_[f, np.cross(p, f)]
        tau -= spot.point_jacobian(link, p_link, q).T @ f
    forces = (a.T @ np.linalg.solve(a @ a.T, rhs)).reshape(-1, 3)
    for k, (lk, p) in enumerate(zip(feet.links, pts, strict=True)):
        r_bl, o_bl = spot.link_pose(lk, q)
        tau -= spot.point_jacobian(lk, r_bl.T @ (p - o_bl), q).T @ forces[k]
    return Stand(q, tau, forces, up)


def _pushed(spot: RobotModel) -> tuple[Stand, Stand, np.ndarray, np.ndarray]:
    """The rest stand at home and a pushed one: the body swayed and tilted over the feet
    (2-3 mm and 4-6 mrad, the feet where they stood), the arm deflected 5 mrad, a 20 N push on
    the body's left side. Returns rest, pushed, the touch's point (body frame) and force."""
    feet, legs = find_feet(spot), detect_legs(spot)
    q0 = spot.home.copy()
    rest = _stand(spot, feet, q0, np.eye(3))
    pose = BodyPose(dz=-0.002, roll=0.006, pitch=-0.004, yaw=0.005, dx=0.003, dy=-0.003)
    q1 = body_pose_joints(spot, legs, q0, pose)
    q1[list(legs.other_joints)] += 0.005
    p_link, f = np.array([0.1, 0.11, 0.02]), np.array([3.0, -19.0, -4.0])
    pushed = _stand(spot, feet, q1, pose.rotation(), ("body", p_link, f))
    return rest, pushed, spot.point_base("body", p_link, q1), f


def test_planted_touch_at_a_deflected_posture(spot: RobotModel) -> None:
    """The statics recover the touch's wrench exactly (and the arm's joints see nothing);
    the linearisation around the tare to second order; the first-order map is off by more
    than 10 % of the force."""
    rest, pushed, p, f = _pushed(spot)
    feet = find_feet(spot)
    st = StandingStatics(spot, feet)
    true = np.r_[f, np.cross(p, f), np.zeros(st.off_legs.size)]
    exact = st.measure(pushed.q, pushed.tau) - st.measure(rest.q, rest.tau)
    np.testing.assert_allclose(exact, true, atol=1e-6)
    dq, dtau = pushed.q - rest.q, pushed.tau - rest.tau
    lmap, bmap = st.maps(rest.q, rest.tau)
    lin = lmap @ dtau + bmap @ dq
    assert np.linalg.norm(lin[:3] - f) < 0.01 * np.linalg.norm(f)
    assert np.linalg.norm(lin[3:6] - true[3:6]) < 0.01 * np.linalg.norm(f) * 0.3
    lw, bw = wrench_map(spot, feet, rest.q)
    v1 = lw @ dtau + bw @ dq
    assert np.linalg.norm(v1[:3] - f) > 0.1 * np.linalg.norm(f)
    # the rest state itself: zero wrench up to the weight's balance
    np.testing.assert_allclose(st.measure(rest.q, rest.tau)[:6], 0.0, atol=1e-6)
    np.testing.assert_allclose(st.terms(pushed.q)[2], pushed.up, atol=1e-9)


def test_derivatives_match_finite_differences(spot: RobotModel) -> None:
    """L is ∂s/∂τ (central differences of `measure`); s − s0 − (L Δτ + B Δq) shrinks with the
    square of the step (B is ∂s/∂q): halving the step quarters the remainder."""
    rest, pushed, _, _ = _pushed(spot)
    st = StandingStatics(spot, find_feet(spot))
    lmap, bmap = st.maps(rest.q, rest.tau)
    h = 1e-3
    for j in (0, 4, 8, 13):
        e = np.zeros(spot.n)
        e[j] = h
        fd = (st.measure(rest.q, rest.tau + e) - st.measure(rest.q, rest.tau - e)) / (2 * h)
        np.testing.assert_allclose(fd, lmap[:, j], atol=1e-6)
    s0 = st.measure(rest.q, rest.tau)
    rem = []
    for scale in (1.0, 0.5):
        dq, dtau = scale * (pushed.q - rest.q), scale * (pushed.tau - rest.tau)
        s = st.measure(rest.q + dq, rest.tau + dtau)
        rem.append(np.linalg.norm(s - s0 - lmap @ dtau - bmap @ dq))
    assert rem[0] > 1e-4  # a real second-order term, not rounding
    assert rem[1] == pytest.approx(rem[0] / 4, rel=0.1)


def test_feet_sinking_into_a_soft_floor(spot: RobotModel) -> None:
    """The feet sink into the floor by load / k: the body stays level but the plane of the
    feet's centres tilts; with ground_stiffness k the touch is recovered exactly, rigid it is
    off; L (here by differences) and B linearise it to second order."""
    feet, legs = find_feet(spot), detect_legs(spot)
    k = 3e4
    q0 = spot.home.copy()
    centres0 = np.array(
        [spot.point_base(lk, p, q0) for lk, p in zip(feet.links, feet.points, strict=True)]
    )

    def sunk(touch: tuple[str, np.ndarray, np.ndarray] | None) -> Stand:
        q = q0.copy()
        for _ in range(6):  # the feet's loads depend on the posture: a fixed point
            s = _stand(spot, feet, q, np.eye(3), touch)
            targets = centres0 - (s.forces[:, 2] / k)[:, None] * np.array([0.0, 0.0, 1.0])
            q = leg_ik(spot, legs, q0, targets)
        return _stand(spot, feet, q, np.eye(3), touch)

    f = np.array([2.0, -18.0, -3.0])
    rest, pushed = sunk(None), sunk(("body", np.array([0.1, 0.11, 0.02]), f))
    p = spot.point_base("body", np.array([0.1, 0.11, 0.02]), pushed.q)
    true = np.r_[f, np.cross(p, f)]
    soft, rigid = StandingStatics(spot, feet, ground_stiffness=k), StandingStatics(spot, feet)
    got = soft.measure(pushed.q, pushed.tau) - soft.measure(rest.q, rest.tau)
    np.testing.assert_allclose(got[:6], true, atol=2e-3)
    off = rigid.measure(pushed.q, pushed.tau) - rigid.measure(rest.q, rest.tau)
    assert np.linalg.norm(off[:3] - f) > 0.05 * np.linalg.norm(f)
    lmap, bmap = soft.maps(rest.q, rest.tau)
    lin = lmap @ (pushed.tau - rest.tau) + bmap @ (pushed.q - rest.q)
    assert np.linalg.norm(lin[:3] - f) < 0.01 * np.linalg.norm(f)


def test_bad_arguments(spot: RobotModel) -> None:
    with pytest.raises(ConfigError, match="ground_stiffness"):
        StandingStatics(spot, find_feet(spot), ground_stiffness=-1.0)
    with pytest.raises(ConfigError, match="fixed base"):
        StandingStatics(load_robot("fr3"), find_feet(spot))
