"""Model-generated touches for a robot that stands on its feet (floating base, quasi-static).

A touch force f at a point p of the robot loads the joints of the chain from the body to p
exactly as on a fixed arm (−J_pᵀ f), and the legs carry the whole wrench to the ground. How the
four feet share it is statically indeterminate: it is set by the stance's stiffness. Here the
stance is a joint PD (Kp per joint, the simulator's and a joint-controlled robot's) on feet that
do not move, and the response is the linear quasi-static one about the rest posture:

    K δ + J_cᵀ δλ = −J_pᵀ f_w,    J_c δ = 0,    K = ∂Φ/∂δ − diag(0₆, Kp)

δ (6 + n): body twist and joint deflections; δλ (3k): change of the foot forces [N, world];
J_c (3k, 6 + n): Jacobians of the feet's ground points (a sphere foot rolls about its lowest
point, `_feet_on_ground`); Φ(δ) = −bias(q ⊕ δ) + J_c(q ⊕ δ)ᵀ λ₀ the gravity and
rest foot forces as generalised forces (their derivative is the geometric stiffness: the
weight rotating with the body as it leans). The measured torque change is Δτ = −Kp Δq and the
encoders see Δq = δ[6:]. A user's robot model and a dataset are all it needs: Kp is fitted
from the dataset's own touches (Δτ ≈ −Kp Δq at every held press, per joint), λ₀ is the
least-norm set of foot forces that carries the body (or, given the rest torques, their
least-squares fit). The check against simulator touches of the same point and force is
``tests/models/test_augment.py`` (relative torque error 0.06-0.22 per touch, mean 0.16;
docs/results.md, issue 11).

`stance_response` builds the response at one rest posture; `floating_touches` generates touches
(torque change, posture, point, force) around the training postures; `floating_augment` turns
a dataset into training features for `unitac.models.train` (``augment_floating``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..robots.model import RobotModel
from ..types import FloatArray, SurfacePoint
from .frames import LabeledFrames
from .leg_wrench import Feet, find_feet, foot_positions, up_from_feet

#: stiffness fitted for a joint whose touches barely move it [Nm/rad] (a joint held rigidly)
STIFF_KP = 1e4


@dataclass(frozen=True)
class StanceResponse:
    """Linear quasi-static response of a standing robot at rest posture `q_rest` (n,) [rad].

    r_wb (3, 3): body orientation in the world with the feet on level ground; tau_map, q_map
    (n, 6 + n): Δτ [Nm] and Δq [rad] per unit generalised force J_pᵀ f_w over the reduced
    coordinates (body twist, then the declared joints); `dofs` the MuJoCo dof of each reduced
    coordinate; `qpos` the full MuJoCo posture it was linearised at.
    """

    q_rest: FloatArray
    r_wb: FloatArray
    tau_map: FloatArray
    q_map: FloatArray
    dofs: tuple[int, ...]
    qpos: FloatArray

    def touch(
        self, robot: RobotModel, point: SurfacePoint, f_base: FloatArray, *, data: mujoco.MjData
    ) -> tuple[FloatArray, FloatArray]:
        """Δτ (n,) [Nm] and Δq (n,) [rad] for force f_base (3,) [N, body frame] at `point`.

        data: scratch MjData of ``robot.model`` whose kinematics are at `qpos` (`kinematics`)."""
        bid = robot.body_id(point.link)
        p_w = data.xmat[bid].reshape(3, 3) @ np.asarray(point.p_link, dtype=np.float64)
        p_w = p_w + data.xpos[bid]
        jacp = np.zeros((3, robot.model.nv))
        mujoco.mj_jac(robot.model, data, jacp, None, p_w, bid)
        gen = jacp[:, list(self.dofs)].T @ (self.r_wb @ np.asarray(f_base, dtype=np.float64))
        dtau: FloatArray = self.tau_map @ gen
        dq: FloatArray = self.q_map @ gen
        return dtau, dq

    def touches(
        self,
        robot: RobotModel,
        links: NDArray[np.str_],
        p_world: FloatArray,
        f_base: FloatArray,
        *,
        data: mujoco.MjData,
    ) -> tuple[FloatArray, FloatArray]:
        """`touch` for A points at once: links (A,), p_world (A, 3) [m, world, at `qpos`],
        f_base (A, 3) [N, body frame] -> Δτ (A, n) [Nm], Δq (A, n) [rad].

        One Jacobian per link: J_p = J_v − [p − x_b]× J_ω, so
        J_pᵀ f = J_vᵀ f + J_ωᵀ ((p − x_b) × f).
        """
        f_w = np.asarray(f_base, dtype=np.float64) @ self.r_wb.T
        gen = np.empty((len(links), len(self.dofs)))
        jacp = np.zeros((3, robot.model.nv))
        jacr = np.zeros((3, robot.model.nv))
        cols = list(self.dofs)
        for link in np.unique(links):
            on = links == link
            bid = robot.body_id(str(link))
            mujoco.mj_jacBody(robot.model, data, jacp, jacr, bid)
            arm = np.cross(p_world[on] - data.xpos[bid], f_w[on])
            gen[on] = f_w[on] @ jacp[:, cols] + arm @ jacr[:, cols]
        return gen @ self.tau_map.T, gen @ self.q_map.T

    def kinematics(self, robot: RobotModel, data: mujoco.MjData) -> None:
        """Put `data` (an MjData of ``robot.model``) at this response's posture."""
        data.qpos[:] = self.qpos
        data.qvel[:] = 0.0
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mj_comPos(robot.model, data)


def _level_quat(robot: RobotModel, feet: Feet, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Body orientation (quaternion w, x, y, z; rotation (3, 3)) with the feet plane level."""
    up = up_from_feet(foot_positions(robot, feet, q))
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    s, c = float(np.linalg.norm(axis)), float(up @ z)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if s > 1e-12:
        half = 0.5 * np.arctan2(s, c)
        quat = np.concatenate([[np.cos(half)], np.sin(half) * axis / s])
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    return quat, rot.reshape(3, 3)


def _foot_jacobians(
    robot: RobotModel, feet: Feet, data: mujoco.MjData, dofs: Sequence[int]
) -> FloatArray:
    """(3k, len(dofs)) world Jacobians of the foot centres at `data`'s kinematics."""
    m = robot.model
    rows = []
    for lk, p in zip(feet.links, feet.points, strict=True):
        bid = robot.body_id(lk)
        p_w = data.xmat[bid].reshape(3, 3) @ p + data.xpos[bid]
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, data, jacp, None, p_w, bid)
        rows.append(jacp[:, list(dofs)])
    return np.concatenate(rows)


def _generalised(
    robot: RobotModel, feet: Feet, data: mujoco.MjData, qpos: FloatArray, dofs: Sequence[int]
) -> tuple[FloatArray, FloatArray]:
    """Gravity bias (len(dofs),) [N, Nm] and foot Jacobians (3k, len(dofs)) at `qpos`."""
    m = robot.model
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_kinematics(m, data)
    mujoco.mj_comPos(m, data)
    mujoco.mj_comVel(m, data)
    bias = np.zeros(m.nv)
    mujoco.mj_rne(m, data, 0, bias)
    return bias[list(dofs)], _foot_jacobians(robot, feet, data, dofs)


def stance_response(
    robot: RobotModel,
    q_rest: FloatArray,
    kp: FloatArray,
    *,
    tau_rest: FloatArray | None = None,
    feet: Feet | None = None,
    eps: float = 1e-5,
    foot_compliance: tuple[float, float] = (0.0, 0.0),
) -> StanceResponse:
    """The linear touch response of `robot` standing at q_rest (n,) [rad] on joint stiffness
    kp (n,) [Nm/rad] (see the module doc).

    tau_rest: the rest torques (n,) [Nm] (the tare), which give the rest foot forces λ₀ by least
    squares with the body's balance; without it λ₀ is the least-norm force that balances the
    body alone. eps: the finite-difference step of the geometric stiffness [rad, m].
    foot_compliance: (tangential, normal) give of the feet [m/N] (J_c δ = −C δλ); measured
    against the simulator it does not pay (mean error 0.158 → 0.145 at best), so 0 by default.
    """
    if not robot.floating_base:
        raise ConfigError(f"robot {robot.name!r} has a fixed base: use −J_pᵀ f", field="robot")
    feet = feet or find_feet(robot)
    m = robot.model
    q_rest = np.asarray(q_rest, dtype=np.float64)
    free = int(np.flatnonzero(m.jnt_type == int(mujoco.mjtJoint.mjJNT_FREE))[0])
    d0 = int(m.jnt_dofadr[free])
    dofs = tuple([*range(d0, d0 + 6), *(int(i) for i in robot.dof_adr)])
    quat, r_wb = _level_quat(robot, feet, q_rest)
    qpos0 = robot.qpos(q_rest, np.concatenate([[0.0, 0.0, 0.0], quat]))
    data = mujoco.MjData(m)
    bias0, jc0 = _generalised(robot, feet, data, qpos0, dofs)
    # rest foot forces: the body's balance (6 rows) and, with a tare, the joints' (n rows)
    if tau_rest is not None:
        rhs = bias0 - np.concatenate([np.zeros(6), np.asarray(tau_rest, dtype=np.float64)])
        lam0 = np.linalg.lstsq(jc0.T, rhs, rcond=None)[0]
    else:
        lam0 = np.linalg.lstsq(jc0[:, :6].T, bias0[:6], rcond=None)[0]
    nr = len(dofs)
    h = np.zeros((nr, nr))
    vel = np.zeros(m.nv)
    for i, dof in enumerate(dofs):
        cols = []
        for sgn in (1.0, -1.0):
            qp = qpos0.copy()
            vel[:] = 0.0
            vel[dof] = sgn * eps
            mujoco.mj_integratePos(m, qp, vel, 1.0)
            b, jc = _generalised(robot, feet, data, qp, dofs)
            cols.append(-b + jc.T @ lam0)
        h[:, i] = (cols[0] - cols[1]) / (2 * eps)
    kp = np.asarray(kp, dtype=np.float64)
    k = h - np.diag(np.concatenate([np.zeros(6), kp]))
    nc = jc0.shape[0]
    # feet that give under load: J_c δ = −C δλ, C [m/N] diagonal, (tangential, normal) per foot
    comp = np.tile([foot_compliance[0], foot_compliance[0], foot_compliance[1]], nc // 3)
    kkt = np.block([[k, jc0.T], [jc0, np.diag(comp)]])
    # δ = −S J_pᵀ f_w: S the top-left block of the KKT inverse
    s = np.linalg.pinv(kkt)[:nr, :nr]
    q_map = -s[6:, :]
    tau_map = -kp[:, None] * q_map
    return StanceResponse(q_rest, r_wb, tau_map, q_map, dofs, qpos0)


def fit_joint_stiffness(
    dq: FloatArray, dtau: FloatArray, *, q_noise: FloatArray | None = None, min_snr: float = 2.0
) -> FloatArray:
    """Per-joint stance stiffness Kp (n,) [Nm/rad] from held touches: Δτ ≈ −Kp Δq.

    dq, dtau: (N, n) posture and torque changes against the rest [rad], [Nm] over touch frames;
    q_noise: the encoders' white noise (n,) [rad] RMS, taken out of Σ Δq² (noise in Δq alone
    would bias Kp low). Least squares through the origin. A joint whose touches move it by less
    than min_snr × q_noise RMS, or whose fit is not positive, is taken as rigid (STIFF_KP):
    the arm's torques are set by its statics, not by its stiffness.
    """
    dq = np.asarray(dq, dtype=np.float64)
    dtau = np.asarray(dtau, dtype=np.float64)
    n_rows = max(len(dq), 1)
    sigma2 = np.zeros(dq.shape[1]) if q_noise is None else np.asarray(q_noise) ** 2
    den = (dq * dq).sum(axis=0) - n_rows * sigma2
    kp = -(dq * dtau).sum(axis=0) / np.maximum(den, 1e-30)
    signal = np.sqrt(np.maximum(den, 0.0) / n_rows)
    floor = np.maximum(min_snr * np.sqrt(sigma2), 1e-6)
    out: FloatArray = np.where((signal >= floor) & (kp > 0), kp, STIFF_KP)
    return out


@dataclass(frozen=True)
class GeneratedTouches:
    """Model-generated touch frames of a standing robot, A of them, body frame.

    dtau (A, n) [Nm]: torque change against the rest (the tared torque, noise included);
    q (A, n) [rad]: measured posture; q_rest (A, n) [rad]: the rest posture it is tared against;
    p_base (A, 3) [m]: the touched point; f_base (A, 3) [N]: the force on the robot;
    kp (n,) [Nm/rad]: the stance stiffness used; postures: how many rest postures were made.
    """

    dtau: FloatArray
    q: FloatArray
    q_rest: FloatArray
    p_base: FloatArray
    f_base: FloatArray
    kp: FloatArray
    postures: int


def _feet_on_ground(robot: RobotModel, feet: Feet, q: FloatArray) -> Feet:
    """The feet's ground-contact points: foot centres moved down by ``spec.extra['foot_radius']``
    (a sphere foot rolls about its lowest point; 0 or absent: the centres)."""
    radius = float(robot.spec.extra.get("foot_radius", 0.0) or 0.0)  # type: ignore[arg-type]
    if radius <= 0:
        return feet
    _, r_wb = _level_quat(robot, feet, q)
    down_b = -(r_wb.T @ np.array([0.0, 0.0, 1.0]))
    pts = []
    for lk, p in zip(feet.links, feet.points, strict=True):
        r_bl, _ = robot.link_pose(lk, q)
        pts.append(np.asarray(p, dtype=np.float64) + r_bl.T @ (radius * down_b))
    return Feet(feet.links, tuple(pts), feet.joints)


def _virtual_postures(
    robot: RobotModel,
    feet: Feet,
    q_rests: FloatArray,
    count: int,
    spread_rad: float,
    rng: np.random.Generator,
) -> FloatArray:
    """`count` rest postures (count, n): a blend of two training rest postures, the joints off
    the legs moved by ± spread_rad, the legs' by a third of it (they must keep the feet down)."""
    lim = robot.joint_limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    leg = np.zeros(robot.n, dtype=bool)
    leg[[j for joints in feet.joints for j in joints]] = True
    a = q_rests[rng.integers(0, len(q_rests), size=count)]
    b = q_rests[rng.integers(0, len(q_rests), size=count)]
    q = a + rng.uniform(0.0, 1.0, size=(count, 1)) * (b - a)
    step = np.where(leg, spread_rad / 3.0, spread_rad)
    out: FloatArray = np.clip(q + rng.uniform(-1.0, 1.0, size=q.shape) * step, lo, hi)
    return out


def _cone_forces(
    rng: np.random.Generator, inward: FloatArray, force_n: tuple[float, float]
) -> FloatArray:
    """Forces (A, 3) [N]: magnitude uniform in force_n, direction uniform in a cone of
    half-angle atan(0.5) around each inward normal (A, 3) (as `unitac.models.train._augment`)."""
    helper = np.where(np.abs(inward[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(inward, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(inward, t1)
    r = 0.5 * np.sqrt(rng.uniform(size=(len(inward), 1)))
    th = rng.uniform(0, 2 * np.pi, size=(len(inward), 1))
    d = inward + r * (np.cos(th) * t1 + np.sin(th) * t2)
    mag = rng.uniform(*force_n, size=(len(inward), 1))
    out: FloatArray = mag * d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


def floating_touches(
    robot: RobotModel,
    q_rests: FloatArray,
    kp: FloatArray,
    *,
    n: int,
    seed: int,
    points: Sequence[SurfacePoint],
    spread_rad: float = 0.15,
    force_n: tuple[float, float] = (3.0, 30.0),
    tau_noise: FloatArray | None = None,
    q_noise: FloatArray | None = None,
    press: bool = False,
    per_posture: int = 200,
) -> GeneratedTouches:
    """`n` touches generated on the robot's model around the rest postures q_rests (P, n) [rad].

    Postures: ``ceil(n / per_posture)`` blends of the training rest postures (`_virtual_postures`);
    points: drawn from `points` (surface samples); forces: `_cone_forces`; response:
    `stance_response` with stiffness kp (n,) [Nm/rad]. Noise: white, tau_noise / q_noise (n,)
    [Nm], [rad] RMS per joint (the rest noise of the data); with `press` the torque noise is
    divided by √c, c uniform in 1..30 (a mean over c frames of a press; the posture is a single
    frame's, as the features take it).
    """
    if not points:
        raise ConfigError("floating_touches needs surface points", field="points")
    rng = np.random.default_rng(seed)
    feet = find_feet(robot)
    nr = robot.n
    count = max(1, -(-n // per_posture))
    postures = _virtual_postures(robot, feet, np.atleast_2d(q_rests), count, spread_rad, rng)
    which = np.sort(rng.integers(0, count, size=n))
    pick = rng.integers(0, len(points), size=n)
    dtau = np.empty((n, nr))
    dq = np.empty((n, nr))
    p = np.empty((n, 3))
    forces = np.empty((n, 3))
    data = mujoco.MjData(robot.model)
    base = robot.body_id(robot.base_link)
    for c in range(count):
        sel = np.flatnonzero(which == c)
        if not sel.size:
            continue
        qc = postures[c]
        resp = stance_response(robot, qc, kp, feet=_feet_on_ground(robot, feet, qc))
        resp.kinematics(robot, data)
        r_b, x_b = data.xmat[base].reshape(3, 3), data.xpos[base]
        links = np.array([points[j].link for j in pick[sel]])
        p_l = np.array([points[j].p_link for j in pick[sel]], dtype=np.float64)
        n_l = np.array([points[j].normal_link for j in pick[sel]], dtype=np.float64)
        p_w = np.empty((sel.size, 3))
        inward = np.empty((sel.size, 3))
        for link in np.unique(links):
            on = links == link
            bid = robot.body_id(str(link))
            r_l = data.xmat[bid].reshape(3, 3)
            p_w[on] = p_l[on] @ r_l.T + data.xpos[bid]
            inward[on] = -(n_l[on] @ r_l.T @ r_b)
        p[sel] = (p_w - x_b) @ r_b
        forces[sel] = _cone_forces(rng, inward, force_n)
        dtau[sel], dq[sel] = resp.touches(robot, links, p_w, forces[sel], data=data)
    shrink = 1.0 / np.sqrt(rng.integers(1, 31, size=(n, 1))) if press else np.ones((n, 1))
    if tau_noise is not None:
        dtau += rng.normal(size=(n, nr)) * np.asarray(tau_noise) * shrink
    q_rest = postures[which]
    q = q_rest + dq
    if q_noise is not None:
        q = q + rng.normal(size=(n, nr)) * np.asarray(q_noise)
    return GeneratedTouches(dtau, q, q_rest, p, forces, np.asarray(kp, dtype=np.float64), count)


#: feature kinds a generated floating-base touch can feed (it knows the tared torque and the
#: posture, not the absolute torque)
FLOATING_FEATURES: tuple[str, ...] = (
    "q",
    "tau_minus_tare",
    "tau_minus_tare_norm",
    "tau_minus_tare_unit",
    "leg_wrench",
)


@dataclass(frozen=True)
class FloatingAugment:
    """What `floating_augment` made: features x (A, d), points (A, 3) [m], forces (A, 3) [N],
    body frame, and a JSON summary for the bundle config (``config["augment"]``)."""

    x: FloatArray
    p_base: FloatArray
    f_base: FloatArray
    summary: dict[str, object]


def floating_augment(
    robot: RobotModel,
    frames: LabeledFrames,
    specs: Sequence[dict[str, str]],
    *,
    n: int,
    seed: int,
    spread_rad: float,
    force_n: tuple[float, float],
    points: Sequence[SurfacePoint] | None = None,
    press: bool = False,
) -> FloatingAugment | None:
    """Training frames for a floating-base robot, generated on its model from the dataset alone.

    Stance stiffness: `fit_joint_stiffness` on the dataset's contact frames; noise: the rest
    frames' torque and posture noise per joint; postures: blends of the dataset's rest postures
    (`floating_touches`). None when a feature needs the absolute torque (``tau``,
    ``tau_minus_gravity``), which a generated touch does not have.
    """
    from .features import compute_features, leg_wrench_batch, needs_legs
    from .frames import rest_postures, rest_torques

    if any(s["kind"] not in FLOATING_FEATURES for s in specs):
        return None
    tare = rest_torques(frames)
    q_rest = rest_postures(frames)
    rest = frames.kind == "no_contact"
    if not np.any(rest):
        rest = ~frames.contact
    tau_noise = np.maximum((frames.tau[rest] - tare[rest]).std(axis=0), 1e-3)
    q_noise = (frames.q[rest] - q_rest[rest]).std(axis=0)
    c = frames.contact
    kp = fit_joint_stiffness(frames.q[c] - q_rest[c], frames.tau[c] - tare[c], q_noise=q_noise)
    rng = np.random.default_rng(seed)
    pts = list(points) if points else robot.sample_surface(min(n, 1500), rng=rng)
    gen = floating_touches(
        robot,
        np.unique(q_rest, axis=0),
        kp,
        n=n,
        seed=seed,
        points=pts,
        spread_rad=spread_rad,
        force_n=force_n,
        tau_noise=tau_noise,
        q_noise=q_noise,
        press=press,
    )
    zero = np.zeros(robot.n)
    lw = leg_wrench_batch(robot, gen.q, gen.dtau, zero, gen.q_rest) if needs_legs(specs) else None
    x = compute_features(specs, gen.q, gen.dtau, tare=zero, robot=robot, leg_wrench=lw)
    summary: dict[str, object] = {
        "frames": n,
        "kind": "floating: quasi-static stance response (models/augment.py)",
        "spread_rad": spread_rad,
        "postures": gen.postures,
        "kp_fitted": [round(float(k), 1) for k in kp],
    }
    return FloatingAugment(x, gen.p_base, gen.f_base, summary)
