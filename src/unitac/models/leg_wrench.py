"""A standing legged robot's legs as a six-axis force sensor (floating base, quasi-static).

Each leg's joint torques give the change of its foot force: Δτ_k = −J_kᵀ Δf_k (J_k: (3, m_k)
Jacobian of the foot centre w.r.t. the leg's joints, base held, body frame), so
Δf_k = −pinv(J_kᵀ) Δτ_k. The feet carry the touch: the touch wrench on the body is
f = −Σ Δf_k, m = −Σ p_k × Δf_k (moments about the base origin, body frame), and its line of
action, p(λ) = (f × m) / |f|² + λ f / |f|, meets the body where it is touched.

The weight rotates in the body frame as the body leans under a push; on flat ground the feet
span the ground plane, so the plane of the four feet (forward kinematics only) gives the world
up direction in the body frame. With ``tilt``, the weight's change, ΔW = −M g (up − up_rest)
acting at the centre of mass, is taken out: f = −Σ Δf_k − ΔW, m = −Σ p_k × Δf_k − c × ΔW.
Foot friction carries part of the yaw moment unseen by the joints; that part is not recovered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray

GRAVITY = 9.81


@dataclass(frozen=True)
class Feet:
    """Foot links, foot-centre points in their link frames (k, 3) [m] and the indices of each
    leg's joints (into the robot's declared joints)."""

    links: tuple[str, ...]
    points: tuple[FloatArray, ...]
    joints: tuple[tuple[int, ...], ...]


def find_feet(robot: RobotModel) -> Feet:
    """The feet of a legged robot (see `unitac.sources.sim.postures.detect_legs`)."""
    if not robot.floating_base:
        raise ConfigError(f"robot {robot.name!r} has a fixed base: no legs", field="robot")
    from ..sources.sim.postures import detect_legs

    legs = detect_legs(robot)
    return Feet(legs.links, legs.points, legs.joints)


def foot_positions(robot: RobotModel, feet: Feet, q: FloatArray) -> FloatArray:
    """Foot centres in the body frame (k, 3) [m] at posture q (n,) [rad]."""
    return np.array(
        [robot.point_base(lk, p, q) for lk, p in zip(feet.links, feet.points, strict=True)]
    )


def up_from_feet(p_feet: FloatArray) -> FloatArray:
    """World up in the body frame from the foot centres (k >= 3, on flat ground): the unit
    normal of their least-squares plane, pointing from the feet to the body (+z side)."""
    c = p_feet - p_feet.mean(axis=0)
    _, _, vt = np.linalg.svd(c)
    n = vt[-1]
    if n @ (-p_feet.mean(axis=0)) < 0:
        n = -n
    out: FloatArray = n / np.linalg.norm(n)
    return out


def foot_force_changes(
    robot: RobotModel, feet: Feet, q: FloatArray, dtau: FloatArray
) -> FloatArray:
    """Δf_k (k, 3) [N], body frame: the change of each foot's ground force from the change of
    its leg's joint torques dtau (n,) [Nm] (least squares: −pinv(J_kᵀ) Δτ_k)."""
    out = np.empty((len(feet.links), 3))
    for k, (lk, p, jix) in enumerate(zip(feet.links, feet.points, feet.joints, strict=True)):
        jac = robot.point_jacobian(lk, p, q)[:, list(jix)]  # (3, m_k)
        out[k] = -np.linalg.lstsq(jac.T, dtau[list(jix)], rcond=None)[0]
    return out


@dataclass(frozen=True)
class TouchWrench:
    """The touch's wrench on the body, body frame: force (3,) [N], moment about the base origin
    (3,) [Nm]; `point_on_line` (3,) [m]: the point of its line of action nearest the origin."""

    force: FloatArray
    moment: FloatArray

    @property
    def point_on_line(self) -> FloatArray:
        f2 = float(self.force @ self.force)
        if f2 < 1e-12:
            return np.zeros(3)
        out: FloatArray = np.cross(self.force, self.moment) / f2
        return out


def touch_wrench(
    robot: RobotModel,
    feet: Feet,
    q: FloatArray,
    tau: FloatArray,
    *,
    q_rest: FloatArray,
    tau_rest: FloatArray,
    tilt: bool = True,
    com: FloatArray | None = None,
) -> TouchWrench:
    """The touch wrench from one frame (q, tau (n,)) against the rest frame (q_rest, tau_rest).

    tilt: take out the weight's rotation in the body frame (feet plane); com: centre of mass in
    the body frame [m] (default: the origin, where the moment of ΔW is then not corrected).
    """
    dtau = np.asarray(tau, dtype=np.float64) - np.asarray(tau_rest, dtype=np.float64)
    df = foot_force_changes(robot, feet, q, dtau)
    p = foot_positions(robot, feet, q)
    force = -df.sum(axis=0)
    moment = -np.cross(p, df).sum(axis=0)
    if tilt:
        up = up_from_feet(p)
        up0 = up_from_feet(foot_positions(robot, feet, q_rest))
        dw = -robot.total_mass * GRAVITY * (up - up0)
        force = force - dw
        if com is not None:
            moment = moment - np.cross(com, dw)
    return TouchWrench(force, moment)


def wrench_map(
    robot: RobotModel, feet: Feet, q_ref: FloatArray, *, tilt: bool = True, dq: float = 1e-5
) -> tuple[FloatArray, FloatArray]:
    """The touch wrench as a linear map around the rest posture q_ref (n,) [rad]:

    [f; m] ≈ L (τ − τ_rest) + B (q − q_ref), L, B: (6, n); f [N], m [Nm] body frame, moment
    about the base origin. L holds pinv(J_kᵀ) and [p_k]× pinv(J_kᵀ) at q_ref per leg; B the
    tilt term M g ∂up/∂q (central differences of the feet-plane normal; zero without `tilt`).
    `touch_wrench` is the same computation at the frame's own posture.
    """
    n = robot.n
    lmap = np.zeros((6, n))
    p = foot_positions(robot, feet, q_ref)
    for k, (lk, pt, jix) in enumerate(zip(feet.links, feet.points, feet.joints, strict=True)):
        cols = list(jix)
        jac = robot.point_jacobian(lk, pt, q_ref)[:, cols]
        pinv = np.linalg.pinv(jac.T)  # (3, m_k): Δf_k = -pinv Δτ_k
        px, py, pz = p[k]
        cross = np.array([[0.0, -pz, py], [pz, 0.0, -px], [-py, px, 0.0]])
        lmap[:3, cols] += pinv
        lmap[3:, cols] += cross @ pinv
    bmap = np.zeros((6, n))
    if tilt:
        scale = robot.total_mass * GRAVITY
        for j in sorted({i for leg in feet.joints for i in leg}):
            qp, qm = q_ref.copy(), q_ref.copy()
            qp[j] += dq
            qm[j] -= dq
            d_up = up_from_feet(foot_positions(robot, feet, qp)) - up_from_feet(
                foot_positions(robot, feet, qm)
            )
            bmap[:3, j] = scale * d_up / (2 * dq)
    return lmap, bmap
