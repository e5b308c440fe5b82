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

This is the first order at the tare posture. `StandingStatics` is the measurement exact to
second order on a robot whose feet carry its weight (the feet's forces at the deflected posture,
their lever, the limbs' gravity and the tilt, the centre of mass, the feet sinking into the
floor), against the tare's posture and torques. With a `BodyMotion` it adds what the statics
leave out while the body still moves, the whole body's rate of momentum (f = m a_c − Σ f_k − W)
and the legs' inertial torques; `base_track` / `motion_from_joints` give the motion from the
joints alone (the feet planted).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray

GRAVITY = 9.81


@dataclass(frozen=True)
class Feet:
    """Foot links, foot-centre points in their link frames (k, 3) [m], the indices of each
    leg's joints (into the robot's declared joints) and the foot radius [m] (the ground
    contact is that far below the centre, along the world's down)."""

    links: tuple[str, ...]
    points: tuple[FloatArray, ...]
    joints: tuple[tuple[int, ...], ...]
    radius: float = 0.0


def find_feet(robot: RobotModel) -> Feet:
    """The feet of a legged robot (see `unitac.sources.sim.postures.detect_legs`)."""
    if not robot.floating_base:
        raise ConfigError(f"robot {robot.name!r} has a fixed base: no legs", field="robot")
    from ..sources.sim.postures import detect_legs

    legs = detect_legs(robot)
    return Feet(legs.links, legs.points, legs.joints, float(legs.radius))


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


@dataclass(frozen=True)
class BodyMotion:
    """What the statics leave out: the robot's motion at one frame, in an inertial frame
    (the planted feet's), all expressed in the body frame. a (3,) [m/s²]: the body origin's
    acceleration (gravity not included); alpha (3,) [rad/s²]: the body's angular acceleration;
    qdd (n,) [rad/s²]: the joints' accelerations; v (3,) [m/s], w (3,) [rad/s], qd (n,)
    [rad/s]: the velocities (None: zero; their terms are second order in the motion)."""

    a: FloatArray
    alpha: FloatArray
    qdd: FloatArray
    v: FloatArray | None = None
    w: FloatArray | None = None
    qd: FloatArray | None = None


#: fixed-point iterations of the feet's sinking (`StandingStatics`, ground_stiffness)
SINK_ITERATIONS = 2

#: the torque step of the central differences of L where the feet sink [Nm]
DTAU_NM = 1e-3


class StandingStatics:
    """The quasi-static measurement of a standing robot, exact to second order (version 2 of
    the legs' wrench; `wrench_map` is version 1, its first-order part at the tare posture).

    s(τ, q) = [f; m; τ_o − g_o]: the touch's wrench on the robot (body frame, moment about the
    body origin) from the whole robot's equilibrium, f = −Σ f_k − W, m = −Σ p_k × f_k − c × W,
    and the torques of the joints off the legs (an arm's) less their gravity, with

    - f_k = −pinv(J_k(q)ᵀ) (τ_k − g_k(q)): each foot's ground force from its leg's torques,
      J_k (3, m_k) the Jacobian of the foot's ground contact (the foot centre `radius` below,
      along the world's down) at the leg's joints, base held; g the robot's gravity torques,
      base held, with the world's up from the feet plane (`up_from_feet`: the body's tilt);
    - W = −M g up the weight, at the centre of mass c(q) (body frame).

    What the first-order map misses, each of the order of a touch on a robot whose feet carry
    its weight (f_k ~ M g / k): the legs' geometric stiffness (J_k(q) at the deflected posture,
    −δJ_kᵀ f_k), the feet's lever change (δp_k × f_k as the body sways over the feet), the
    limbs' own gravity torques changing with the posture and the tilt, and the centre of mass
    moving. Measured against a tare, z = s(τ, q) − s(τ_rest, q_rest) (constant sensor offsets
    cancel to first order); `maps` linearises it around the tare: z ≈ L Δτ + B Δq.
    """

    def __init__(
        self, robot: RobotModel, feet: Feet, *, ground_stiffness: float | None = None
    ) -> None:
        if not robot.floating_base:
            raise ConfigError(f"robot {robot.name!r} has a fixed base: no legs", field="robot")
        if ground_stiffness is not None and not (
            np.isfinite(ground_stiffness) and ground_stiffness > 0
        ):
            raise ConfigError(
                f"ground_stiffness must be > 0 N/m or None (rigid), got {ground_stiffness}",
                field="ground_stiffness",
            )
        self.robot, self.feet = robot, feet
        self.ground_stiffness = None if ground_stiffness is None else float(ground_stiffness)
        self.legs = np.array(sorted({j for leg in feet.joints for j in leg}), np.int64)
        self.off_legs = np.setdiff1d(np.arange(robot.n), self.legs)
        self._data = mujoco.MjData(robot.model)
        self._bias = np.zeros(robot.model.nv)
        self._jac = np.zeros((3, robot.model.nv))
        self._base = robot.body_id(robot.base_link)
        self._root = int(robot.model.body_rootid[self._base])
        self._feet = [robot.body_id(lk) for lk in feet.links]
        free = [j for j in range(robot.model.njnt) if robot.model.jnt_type[j] == 0]
        self._free = int(robot.model.jnt_dofadr[free[0]])

    @property
    def nz(self) -> int:
        """The measurement's size: 6 + the joints off the legs."""
        return 6 + int(self.off_legs.size)

    def _pose(self, q: FloatArray, quat: FloatArray) -> mujoco.MjData:
        d = self._data
        d.qpos[:] = self.robot.qpos(q, base_pose=np.concatenate([np.zeros(3), quat]))
        d.qvel[:] = 0.0
        mujoco.mj_kinematics(self.robot.model, d)
        mujoco.mj_comPos(self.robot.model, d)  # cdof: the Jacobians need it
        return d

    def terms(
        self, q: FloatArray, *, up: FloatArray | None = None
    ) -> tuple[FloatArray, tuple[FloatArray, ...], FloatArray, FloatArray, FloatArray]:
        """At posture q (n,) [rad]: the feet's ground contacts p (k, 3) [m], their Jacobians
        J_k (3, m_k) [m/rad], the world's up (3,) (from the feet plane; or given: a robot's
        attitude estimate), the gravity torques g (n,) [Nm] at that tilt (base held) and the
        centre of mass c (3,) [m], all in the body frame."""
        robot, m = self.robot, self.robot.model
        q = np.asarray(q, dtype=np.float64)
        d = self._pose(q, np.array([1.0, 0.0, 0.0, 0.0]))  # body frame = world frame
        x0 = d.xpos[self._base].copy()
        centres = np.array(
            [
                d.xmat[b].reshape(3, 3) @ p + d.xpos[b]
                for b, p in zip(self._feet, self.feet.points, strict=True)
            ]
        )
        if up is None:
            up = up_from_feet(centres - x0)
        else:
            up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        p_contact = centres - self.feet.radius * up
        jacs = []
        for b, pc, jix in zip(self._feet, p_contact, self.feet.joints, strict=True):
            mujoco.mj_jac(m, d, self._jac, None, pc, b)
            jacs.append(self._jac[:, robot.dof_adr[list(jix)]].copy())
        # the tilt: a base orientation whose world z is `up` in the body frame (yaw free)
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, up)  # rotates z to up: R_wbᵀ
        quat[1:] = -quat[1:]
        d = self._pose(q, quat)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, self._bias)
        r_wb = d.xmat[self._base].reshape(3, 3)
        com = r_wb.T @ (d.subtree_com[self._root] - d.xpos[self._base])
        g: FloatArray = self._bias[robot.dof_adr].copy()
        return p_contact - x0, tuple(jacs), up, g, com

    def inertial(
        self, q: FloatArray, up: FloatArray, motion: BodyMotion
    ) -> tuple[FloatArray, FloatArray]:
        """The inverse dynamics' part beyond gravity at posture q (n,) [rad], tilt up (3,)
        (body frame) and `motion`: the joints' torques M q̈ + C (n,) [Nm] (base accelerating
        with them) and the whole robot's rate of momentum (6,): [Σ m_i a_i [N]; the rate of
        angular momentum about the body origin (moving with it) + c × M a_c [Nm]], body frame:
        the net external wrench the motion needs beyond the weight's."""
        robot, m = self.robot, self.robot.model
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, np.asarray(up, np.float64) / np.linalg.norm(up))
        quat[1:] = -quat[1:]
        d = self._pose(np.asarray(q, dtype=np.float64), quat)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, self._bias)
        static = self._bias.copy()
        r_wb = d.xmat[self._base].reshape(3, 3)
        fb = self._free
        zero3 = np.zeros(3)
        d.qvel[fb : fb + 3] = r_wb @ (zero3 if motion.v is None else motion.v)
        d.qvel[fb + 3 : fb + 6] = zero3 if motion.w is None else motion.w
        d.qvel[robot.dof_adr] = 0.0 if motion.qd is None else motion.qd
        d.qacc[:] = 0.0
        d.qacc[fb : fb + 3] = r_wb @ motion.a
        d.qacc[fb + 3 : fb + 6] = motion.alpha
        d.qacc[robot.dof_adr] = motion.qdd
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 1, self._bias)
        extra = self._bias - static
        base = np.concatenate([r_wb.T @ extra[fb : fb + 3], extra[fb + 3 : fb + 6]])
        out: FloatArray = extra[robot.dof_adr].copy()
        return out, base

    def measure(
        self,
        q: FloatArray,
        tau: FloatArray,
        *,
        up: FloatArray | None = None,
        motion: BodyMotion | None = None,
    ) -> FloatArray:
        """s(τ, q) (nz,) of one frame: q (n,) [rad], tau (n,) [Nm] the measured torques: the
        touch's force [N] and moment about the body origin [Nm] (body frame), then the off-leg
        joints' torques less gravity [Nm]. At rest it is zero up to sensor offsets. up: the
        world's up in the body frame (None: from the feet plane). motion: the robot's motion
        (`BodyMotion`; None: static): the joints' inertial torques are taken out of τ before
        the feet's forces, and the rate of momentum is added, f = m a_c − Σ f_k − W (the
        moment likewise, `inertial`)."""
        tau = np.asarray(tau, dtype=np.float64)
        p, jacs, up_b, g, com = self.terms(q, up=up)
        f_feet = self._forces(jacs, tau - g)
        k_g = self.ground_stiffness
        if up is None and k_g is not None:
            # the feet sink into the ground by their normal force / k_g: the ground is that
            # far above each foot's lowest point (a loaded foot's centre is lower)
            for _ in range(SINK_ITERATIONS):
                centres = p + self.feet.radius * up_b
                sink = (f_feet @ up_b) / k_g
                up_b = up_from_feet(centres + sink[:, None] * up_b)
                p, jacs, up_b, g, com = self.terms(q, up=up_b)
                f_feet = self._forces(jacs, tau - g)
        base = np.zeros(6)
        if motion is not None:
            extra, base = self.inertial(q, up_b, motion)
            g = g + extra
            f_feet = self._forces(jacs, tau - g)
        r = tau - g
        up = up_b
        weight = -self.robot.total_mass * GRAVITY * up
        force = -f_feet.sum(axis=0) - weight + base[:3]
        moment = -np.cross(p, f_feet).sum(axis=0) - np.cross(com, weight) + base[3:]
        return np.concatenate([force, moment, r[self.off_legs]])

    def _forces(self, jacs: tuple[FloatArray, ...], r: FloatArray) -> FloatArray:
        """f_k (k, 3) [N]: the feet's ground forces from the torques less gravity r (n,)."""
        return np.array(
            [
                -np.linalg.lstsq(jac.T, r[list(jix)], rcond=None)[0]
                for jac, jix in zip(jacs, self.feet.joints, strict=True)
            ]
        )

    def torque_map(self, q: FloatArray) -> FloatArray:
        """L = ∂s/∂τ (nz, n) at posture q (n,) [rad]: per leg pinv(J_kᵀ) (force rows) and
        [p_k]× pinv(J_kᵀ) (moment rows), the identity on the off-leg joints."""
        p, jacs, _, _, _ = self.terms(np.asarray(q, dtype=np.float64))
        lmap = np.zeros((self.nz, self.robot.n))
        for k, (jac, jix) in enumerate(zip(jacs, self.feet.joints, strict=True)):
            cols = list(jix)
            pinv = np.linalg.pinv(jac.T)  # (3, m_k): Δf_k = -pinv Δτ_k
            lmap[:3, cols] += pinv
            lmap[3:6, cols] += _skew(p[k]) @ pinv
        lmap[6 + np.arange(self.off_legs.size), self.off_legs] = 1.0
        return lmap

    def motion_map(self, q_rest: FloatArray, tau_rest: FloatArray) -> FloatArray:
        """D = ∂s/∂[a; α; q̈] (nz, 6 + n) at the tare (q_rest (n,) [rad], tau_rest (n,) [Nm]),
        velocities zero: the measurement's part that is linear in the motion (`BodyMotion`'s
        accelerations: the base's a [m/s²] and α [rad/s²], body frame, then the joints' q̈
        [rad/s²]), exact since the inverse dynamics are linear in the accelerations."""
        q0 = np.asarray(q_rest, dtype=np.float64)
        t0 = np.asarray(tau_rest, dtype=np.float64)
        n = self.robot.n
        s0 = self.measure(q0, t0)
        out = np.zeros((self.nz, 6 + n))
        for j in range(6 + n):
            e = np.zeros(6 + n)
            e[j] = 1.0
            mo = BodyMotion(a=e[:3], alpha=e[3:6], qdd=e[6:])
            out[:, j] = self.measure(q0, t0, motion=mo) - s0
        return out

    def maps(
        self, q_rest: FloatArray, tau_rest: FloatArray, *, dq: float = 1e-6
    ) -> tuple[FloatArray, FloatArray]:
        """The linearisation around the tare (q_rest (n,) [rad], tau_rest (n,) [Nm]):
        s(τ, q) − s(τ_rest, q_rest) ≈ L Δτ + B Δq, L = ∂s/∂τ (nz, n) (per leg pinv(J_kᵀ)
        and [p_k]× pinv(J_kᵀ); the off-leg joints' identity), B = ∂s/∂q (nz, n) (central
        differences of step dq [rad]): geometric stiffness, lever, gravity and tilt terms."""
        q0 = np.asarray(q_rest, dtype=np.float64)
        t0 = np.asarray(tau_rest, dtype=np.float64)
        n = self.robot.n
        if self.ground_stiffness is None:
            lmap = self.torque_map(q0)
        else:  # the tilt depends on the torques too (the feet's sinking)
            lmap = np.zeros((self.nz, n))
            for j in range(n):
                tp, tm = t0.copy(), t0.copy()
                tp[j] += DTAU_NM
                tm[j] -= DTAU_NM
                lmap[:, j] = (self.measure(q0, tp) - self.measure(q0, tm)) / (2 * DTAU_NM)
        bmap = np.zeros((self.nz, n))
        for j in range(n):
            qp, qm = q0.copy(), q0.copy()
            qp[j] += dq
            qm[j] -= dq
            bmap[:, j] = (self.measure(qp, t0) - self.measure(qm, t0)) / (2 * dq)
        return lmap, bmap


def _skew(v: FloatArray) -> FloatArray:
    """[v]× (3, 3): [v]× x = v × x."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _kabsch(p: FloatArray, p_ref: FloatArray) -> tuple[FloatArray, FloatArray]:
    """R (3, 3), x (3,) with R p_k + x ≈ p_ref_k in the least squares (p, p_ref: (k, 3))."""
    cp, cr = p.mean(axis=0), p_ref.mean(axis=0)
    h = (p - cp).T @ (p_ref - cr)
    u, _, vt = np.linalg.svd(h)
    s = np.eye(3)
    s[2, 2] = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ s @ u.T
    return r, cr - r @ cp


def _rotvec(r: FloatArray) -> FloatArray:
    """The rotation vector (3,) [rad] of R (3, 3) (angle below π)."""
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    ang = float(np.arccos(c))
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    if ang < 1e-9:
        return v
    out: FloatArray = v * ang / np.sin(ang)
    return out


def endpoint_derivatives(x: FloatArray, *, rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """The first and second time derivatives at the LAST of W equally spaced samples x (W, d)
    (causal Savitzky-Golay end-point fit of a quadratic over the window; W >= 3): (d,) per
    second and (d,) per second². A sample's derivatives depend on it and the W − 1 before it
    only."""
    x = np.asarray(x, dtype=np.float64)
    w = x.shape[0]
    if w < 3:
        raise ConfigError(f"endpoint_derivatives needs >= 3 samples, got {w}", field="window")
    t = (np.arange(w) - (w - 1)) / float(rate_hz)
    basis = np.stack([np.ones(w), t, t * t], axis=1)
    coef = np.linalg.lstsq(basis, x.reshape(w, -1), rcond=None)[0]
    return coef[1].reshape(x.shape[1:]), 2.0 * coef[2].reshape(x.shape[1:])


def base_track(
    robot: RobotModel, feet: Feet, q: FloatArray, q_rest: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The base's pose per frame from the joints alone, the feet planted where they are at the
    posture q_rest (n,) [rad] (that frame's body frame is the inertial frame): q (N, n) [rad]
    → positions and rotation vectors [x, θ] (N, 6) [m, rad] and the rotations R (N, 3, 3)
    (body to the feet's frame), from `_kabsch` of the feet's forward kinematics. Each frame's
    pose depends on its own q only."""
    qq = np.atleast_2d(np.asarray(q, dtype=np.float64))
    m = robot.model
    d = mujoco.MjData(m)
    base = robot.body_id(robot.base_link)
    bodies = [robot.body_id(lk) for lk in feet.links]
    pts = np.array(feet.points, dtype=np.float64)

    def feet_at(qi: FloatArray) -> FloatArray:
        d.qpos[:] = robot.qpos(qi)
        mujoco.mj_kinematics(m, d)
        r_b = d.xmat[base].reshape(3, 3)
        w = np.einsum("kij,kj->ki", d.xmat[bodies].reshape(-1, 3, 3), pts) + d.xpos[bodies]
        out_k: FloatArray = (w - d.xpos[base]) @ r_b
        return out_k

    p_ref = feet_at(np.asarray(q_rest, dtype=np.float64))
    out = np.empty((qq.shape[0], 6))
    rots = np.empty((qq.shape[0], 3, 3))
    for i, qi in enumerate(qq):
        r, x = _kabsch(feet_at(qi), p_ref)
        out[i, :3], out[i, 3:] = x, _rotvec(r)
        rots[i] = r
    return out, rots


def motion_from_joints(
    robot: RobotModel, feet: Feet, q_window: FloatArray, q_rest: FloatArray, *, rate_hz: float
) -> BodyMotion:
    """The robot's motion (`BodyMotion`, at the last frame) from its joint positions alone, the
    feet planted: q_window (W, n) [rad] the last W frames at rate_hz [Hz] (W >= 3, the current
    one last), q_rest (n,) [rad] a posture whose feet define the inertial frame. The base's
    pose per frame (`base_track`), then causal end-point derivatives (`endpoint_derivatives`)
    of its position and rotation vector and of the joints, turned into the body frame of the
    last frame."""
    qw = np.asarray(q_window, dtype=np.float64)
    pose, rots = base_track(robot, feet, qw, q_rest)
    vel, acc = endpoint_derivatives(np.concatenate([pose, qw], axis=1), rate_hz=rate_hz)
    rt = rots[-1].T
    return BodyMotion(
        a=rt @ acc[:3],
        alpha=rt @ acc[3:6],
        qdd=acc[6:],
        v=rt @ vel[:3],
        w=rt @ vel[3:6],
        qd=vel[6:],
    )
