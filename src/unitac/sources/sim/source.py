"""`SimSource`: a robot in MuJoCo, held by its own controller, touched by a virtual person, read
through a model of its joint sensors.

Time stepping: each sensor frame (period 1/rate_hz) is ``n_sub`` physics steps of
``dt = period / n_sub <= timestep_max``, run by MuJoCo in C (``mj_step(..., nstep)``); Python
runs only at frame boundaries, at the toucher updates (every ~12 ms while a touch is on) and at
the sensor sample. The controllers live in the model (see `controllers`).

A frame stamped t reports q and tau sampled at t - latency (latency >= one physics step) and
the ground truth (touch point, force) applied at t.
"""

from __future__ import annotations

import copy
import math
import zlib
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ...errors import ConfigError, SourceError
from ...robots.model import RobotModel
from ...types import EpisodeArrays, FloatArray, GroundTruth, JointFrame, SurfacePoint
from ..base import Source
from .base_kind import BaseKind
from .controllers import JointGains, configure_model, default_gains
from .fixed_base import FixedBase
from .instances import InstanceModel, RobotInstance, draw_instance
from .legged_base import LeggedBase
from .postures import BodyPose, Legs, PostureModel, detect_legs
from .sensors import SensorModel, SensorState
from .toucher import (
    ConstantForce,
    ToucherModel,
    TouchPlan,
    TouchSpec,
    cross3,
    random_plan,
    script_plan,
)

_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


def default_rate(robot: RobotModel) -> float:
    """Sensor rate used when none is given: the robot profile's (FR3 30 Hz, Spot 60 Hz, as the
    paper's libfranka and Spot API streams; 30 Hz for a robot without a profile) [Hz]."""
    return float(robot.profile.rate_hz)


@dataclass(frozen=True)
class Configuration:
    """The posture a recording starts from: index (-1: home / explicit), joint targets (n,)
    [rad], body pose target (floating base) and the key that seeds its drift state."""

    index: int
    q_target: FloatArray
    body_pose: BodyPose | None
    key: int

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "q_target": self.q_target.tolist(),
            "body_pose": None if self.body_pose is None else self.body_pose.to_json(),
        }


@dataclass
class _Truth:
    p_base: FloatArray
    f_base: FloatArray
    p_target_base: FloatArray
    link: str


def _model_with_floor(robot: RobotModel) -> mujoco.MjModel:
    """The robot's MuJoCo model, with a ground plane at z = 0 added for floating-base robots
    that have none (MJCF of a built-in, or the description file it was loaded from)."""
    m = robot.model
    if not robot.floating_base:
        return m
    if any(int(m.geom_type[g]) == _PLANE and int(m.geom_bodyid[g]) == 0 for g in range(m.ngeom)):
        return m
    spec: mujoco.MjSpec | None = None
    src = robot.spec.extra.get("source")
    if robot.mjcf is not None:
        spec = mujoco.MjSpec.from_string(robot.mjcf)
    elif isinstance(src, str) and src.endswith(".xml"):
        spec = mujoco.MjSpec.from_file(src)
    if spec is None:
        raise SourceError(
            f"robot {robot.name!r} has a floating base but no ground plane; add "
            "<geom type='plane' size='0 0 0.05'/> to its MJCF worldbody"
        )
    spec.worldbody.add_geom(
        name="unitac_floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        friction=[1.0, 0.005, 0.0001],
    )
    out = spec.compile()
    if out.nbody != m.nbody or out.njnt != m.njnt or out.nv != m.nv:
        raise SourceError(f"robot {robot.name!r}: its MJCF does not match the loaded model")
    # Keep the loaded model's inertial data (a description may have been edited after loading).
    out.body_mass[:] = m.body_mass
    out.body_inertia[:] = m.body_inertia
    out.body_ipos[:] = m.body_ipos
    return out


def base_kind_for(robot: RobotModel) -> BaseKind:
    """The base kind of a robot: legged when it has a floating base, else fixed."""
    if robot.floating_base:
        return LeggedBase(robot, detect_legs(robot), robot.home.copy())
    return FixedBase(robot)


class SimSource(Source):
    """A simulated robot as a joint-data source (FR3: 30 Hz, Spot: 60 Hz by default).

    robot: the nominal robot (its masses are what the robot's firmware believes).
    rate_hz: sensor rate (<= 1000 Hz); seed: session seed (sensor offsets, noise, postures);
    instance: which robot of this type (masses, CoMs, sensor gains/offsets; seeded by robot name
    and instance only); sensor: sensor model (default: the robot profile's); noise: False makes
    the sensors ideal (no noise, quantisation, offsets, gain error or drift; latency kept).
    gains: controller gains (default by robot); timestep_max: largest physics step [s].

    Recording: `set_configuration` / `set_posture`, then `record`. Live: `set_script`,
    `apply_force`, `set_targets`, then `frames` / `step`.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        rate_hz: float | None = None,
        seed: int = 0,
        instance: int = 0,
        sensor: SensorModel | None = None,
        noise: bool = True,
        gains: JointGains | None = None,
        timestep_max: float = 0.0025,
        instance_model: InstanceModel | None = None,
        posture_model: PostureModel | None = None,
        toucher: ToucherModel | None = None,
    ) -> None:
        rate = float(rate_hz) if rate_hz is not None else default_rate(robot)
        if not (0.0 < rate <= 1000.0):
            raise ConfigError(f"rate_hz must be in (0, 1000] Hz, got {rate}")
        if not (1e-4 <= timestep_max <= 0.01):
            raise ConfigError(f"timestep_max must be in [0.0001, 0.01] s, got {timestep_max}")
        self.robot = robot
        self.joint_names = robot.joint_names
        self.rate_hz = rate
        # what a worker process needs to build this same source (`unitac.collect.parallel`,
        # as JSON); None when a model object was passed in: those do not travel
        models = (sensor, gains, instance_model, posture_model, toucher)
        self.build_args: dict[str, Any] | None = (
            None
            if any(m is not None for m in models)
            else {
                "rate_hz": rate,
                "seed": int(seed),
                "instance": int(instance),
                "noise": bool(noise),
                "timestep_max": float(timestep_max),
            }
        )
        self.period = 1.0 / rate
        self.seed = int(seed)
        self.noise = bool(noise)
        base_sensor = sensor or SensorModel.for_profile(robot.profile)
        self.sensor_model = base_sensor if noise else base_sensor.ideal()
        self.n_sub = max(1, math.ceil(self.period / timestep_max - 1e-9))
        self.dt = self.period / self.n_sub
        self.latency_steps = max(1, round(self.sensor_model.latency_s / self.dt))
        # frame k's sample is taken in chunk k - _lag at step offset _sample_offset (see module doc)
        self._lag = math.ceil(self.latency_steps / self.n_sub) - 1
        self._sample_offset = (self._lag + 1) * self.n_sub - self.latency_steps
        self._touch_every = max(1, round(0.012 / self.dt))
        self.toucher_model = toucher or ToucherModel()
        self.posture_model = posture_model or PostureModel()
        self.instance_model = instance_model or InstanceModel()

        self._build_physics(robot, instance, base_sensor, gains)
        self.sensors = SensorState(
            self.sensor_model,
            self.instance.sensors,
            session_rng=np.random.default_rng([self.seed, instance, 11]),
        )
        self._dofs = robot.dof_adr
        self._qadr = robot.qpos_adr
        self._armature = self.model.dof_armature[self._dofs].astype(np.float64).copy()
        self._base_id = robot.body_id(robot.base_link)
        self._bid: dict[str, int] = {}
        self._touched = -1
        self._kp = self.gains.kp
        self._kd = self.gains.kd
        self._home = robot.home.copy()
        self._state_size = mujoco.mj_stateSize(self.model, _STATE)
        # live state
        self._live_plan = TouchPlan()
        self._live_rng = np.random.default_rng([self.seed, instance, 23])
        self._live_drift = self.sensors.initial_drift(self._live_rng)
        self._live_buf: deque[tuple[FloatArray, FloatArray]] = deque(maxlen=self._lag + 1)
        self._ramp: tuple[FloatArray, FloatArray, int, int] | None = None
        self._closed = False
        self.last_truth = GroundTruth()
        self.last_frame: JointFrame | None = None
        self.set_configuration(-1)

    def _build_physics(
        self,
        robot: RobotModel,
        instance: int,
        base_sensor: SensorModel,
        gains: JointGains | None,
    ) -> None:
        """Nominal model (+ floor) -> this instance's true model -> the simulated model, with
        the base kind that decides the ground contacts and the controller's feed-forward."""
        base_model = _model_with_floor(robot)
        self.instance: RobotInstance = draw_instance(
            robot,
            instance,
            sensor=base_sensor if self.noise else self.sensor_model,
            model=self.instance_model,
        )
        true_model = self.instance.apply(base_model)
        check_model = copy.copy(true_model)
        check_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        #: the robot as this instance really is (true masses); for physics checks
        self.instance_robot = RobotModel(check_model, robot.spec)
        self.gains = gains or default_gains(robot)
        self.model = copy.copy(true_model)
        #: what the base changes (fixed or legged), chosen once here
        self.base_kind: BaseKind = base_kind_for(robot)
        #: the feet of a legged robot, None for a fixed base
        self.legs: Legs | None = self.base_kind.legs
        ground = self.base_kind.ground_bodies(true_model)
        configure_model(self.model, robot, self.gains, timestep=self.dt, ground_bodies=ground)
        self.data = mujoco.MjData(self.model)

    # -- configurations ----------------------------------------------------------------------
    def posture(self, index: int) -> tuple[FloatArray, BodyPose | None]:
        """The deterministic posture of configuration `index` (-1: home) for this seed and
        instance: joint targets (n,) [rad] and, for a floating base, the body pose target."""
        if index < -1:
            raise ConfigError(f"configuration index must be >= -1 (-1 = home), got {index}")
        if index == -1:
            return self._home.copy(), self.base_kind.home_pose()
        rng = np.random.default_rng([self.seed, self.instance.index, 31, index])
        return self.base_kind.random_posture(self._home, rng, self.posture_model)

    def set_configuration(self, index: int) -> None:
        """Move to configuration `index` (deterministic per seed/instance/index; -1 = home) and
        let the robot settle there. Recordings start from this settled state."""
        q, pose = self.posture(index)
        key = index + 1
        self._settle(Configuration(index, q, pose, key))

    def set_posture(
        self, q: Sequence[float] | FloatArray, *, body_pose: BodyPose | None = None
    ) -> None:
        """Settle at an explicit posture: joint targets q (n,) [rad]; for a floating base the
        leg joints are recomputed from `body_pose` (default: the nominal stand) with the feet
        where q's stand puts them."""
        qv, pose = self.base_kind.explicit_posture(self.robot._check_q(q).copy(), body_pose)
        key = 1_000_000 + (zlib.crc32(qv.tobytes()) & 0x7FFFFFFF)
        self._settle(Configuration(-1, qv, pose, key))

    def _set_target(self, q_target: FloatArray, ff: FloatArray) -> None:
        self.model.qpos_spring[self._qadr] = q_target
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self._dofs] = ff
        self._q_target = q_target.copy()

    def _ctrl_torque(self) -> FloatArray:
        d = self.data
        q = d.qpos[self._qadr]
        qd = d.qvel[self._dofs]
        out: FloatArray = (
            self._kp * (self._q_target - q) - self._kd * qd + d.qfrc_applied[self._dofs]
        )
        return out

    def _settle(self, cfg: Configuration) -> None:
        m, d, robot = self.model, self.data, self.robot
        mujoco.mj_resetData(m, d)
        qpos, ff = self.base_kind.initial_state(cfg.q_target, cfg.body_pose)
        d.qpos[:] = qpos
        self._set_target(cfg.q_target, ff)
        self.base_kind.settle(m, d, round(2.0 / self.dt))
        if not np.all(np.isfinite(d.qpos)):
            raise SourceError(
                f"robot {robot.name!r}: simulation diverged while settling "
                f"configuration {cfg.index}"
            )
        speed = float(np.abs(d.qvel).max())
        if speed > 0.05:
            raise SourceError(
                f"robot {robot.name!r}: configuration {cfg.index} did not settle "
                f"(joint speed {speed:.3f} rad/s)"
            )
        d.time = 0.0
        d.xfrc_applied[:] = 0.0
        self._touched = -1
        self.config = cfg
        self._snapshot = np.empty(self._state_size)
        mujoco.mj_getState(m, d, self._snapshot, _STATE)
        self._stand_height = float(d.xpos[self._base_id][2])
        self._live_buf.clear()
        self._ramp = None

    def _restore(self) -> None:
        mujoco.mj_setState(self.model, self.data, self._snapshot, _STATE)
        self.model.qpos_spring[self._qadr] = self.config.q_target
        self._q_target = self.config.q_target.copy()
        self.data.xfrc_applied[:] = 0.0
        self._touched = -1
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    # -- one frame ---------------------------------------------------------------------------
    def _body(self, link: str) -> int:
        bid = self._bid.get(link)
        if bid is None:
            bid = self.robot.body_id(link)
            self._bid[link] = bid
        return bid

    def _touch(self, t: float, plan: TouchPlan, *, truth: bool = True) -> _Truth | None:
        """Apply the plan's force at time t (as xfrc_applied at the touched body's CoM); returns
        the ground truth in the base frame (None without contact, or when truth is False)."""
        d = self.data
        s = plan.sample(t)
        if s is None:
            if self._touched >= 0:
                d.xfrc_applied[self._touched] = 0.0
                self._touched = -1
            return None
        bid = self._body(s.link)
        if self._touched >= 0 and self._touched != bid:
            d.xfrc_applied[self._touched] = 0.0
        r = d.xmat[bid].reshape(3, 3)
        p_w = r @ s.p_link + d.xpos[bid]
        r_b = d.xmat[self._base_id].reshape(3, 3)
        f_w = r @ s.force if s.frame == "link" else r_b @ s.force
        d.xfrc_applied[bid, :3] = f_w
        d.xfrc_applied[bid, 3:] = cross3(p_w - d.xipos[bid], f_w)
        self._touched = bid
        if not truth:
            return None
        x_b = d.xpos[self._base_id]
        p_t = r @ s.p_target_link + d.xpos[bid]
        return _Truth(r_b.T @ (p_w - x_b), r_b.T @ f_w, r_b.T @ (p_t - x_b), s.link)

    def _read_torque(self) -> FloatArray:
        """True sensed torque from the last step's forward pass, (n,) [Nm]."""
        d = self.data
        dofs = self._dofs
        tau: FloatArray = d.qfrc_spring[dofs] + d.qfrc_damper[dofs] + d.qfrc_applied[dofs]
        if self.sensor_model.torque_site == "link":
            # link side: the joint friction and the rotor inertia are on the motor side
            tau = tau - self._armature * d.qacc[dofs]
            nefc = d.nefc
            if nefc:
                typ = d.efc_type[:nefc]
                rows = np.flatnonzero(typ == _FRICTION_DOF)
                if rows.size:
                    fr = np.zeros(self.model.nv)
                    np.add.at(fr, d.efc_id[rows], d.efc_force[rows])
                    tau = tau + fr[dofs]
        return tau

    def _chunk(self, t0: float, plan: TouchPlan) -> tuple[FloatArray, FloatArray, _Truth | None]:
        """One frame period of physics from time t0: the toucher update at t0 (its truth is
        returned), updates every ~12 ms while touching, and the sensor sample."""
        m, d = self.model, self.data
        n, o, k = self.n_sub, self._sample_offset, self._touch_every
        truth = (
            self._touch(t0, plan)
            if (self._touched >= 0 or plan.active(t0, t0 + self.period))
            else None
        )
        touching = self._touched >= 0 or plan.active(t0, t0 + self.period)
        cuts = {o, o + 1, n}
        if touching:
            cuts.update(range(k, n, k))
        b = 0
        q_s: FloatArray | None = None
        tau_s: FloatArray | None = None
        for c in sorted(x for x in cuts if x > 0):
            if b == o:
                q_s = d.qpos[self._qadr].copy()
            if touching and b > 0 and b % k == 0:
                self._touch(t0 + b * self.dt, plan, truth=False)
            mujoco.mj_step(m, d, nstep=c - b)
            if c == o + 1:
                tau_s = self._read_torque()
            b = c
        if q_s is None or tau_s is None:  # pragma: no cover  (schedule always contains o, o+1)
            raise SourceError("internal: sensor sample missing in frame schedule")
        return q_s, tau_s, truth

    # -- recording ---------------------------------------------------------------------------
    def record(
        self,
        duration_s: float,
        *,
        target: SurfacePoint | None,
        episode_seed: int,
    ) -> EpisodeArrays:
        """One recording of `duration_s` from the settled state of the current configuration.

        target None: the robot stands still, no contact; else the virtual toucher touches
        `target` (ramp-in, hold with wobble, release, repeated). The same (seed, instance,
        configuration, episode_seed) gives identical arrays whatever ran before.
        extra: ``p_target_base`` (T, 3) the point aimed at (before slip), NaN without contact.
        """
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ConfigError(f"duration_s must be > 0 s, got {duration_s}")
        if target is not None and target.link not in self.robot.links:
            from ...errors import UnknownNameError

            raise UnknownNameError("link", target.link, self.robot.links)
        n_frames = max(1, round(duration_s * self.rate_hz))
        ss = np.random.SeedSequence(
            [self.seed, self.instance.index, self.config.key, int(episode_seed), 41]
        )
        plan_seed, noise_seed, drift_seed = ss.spawn(3)
        plan = (
            random_plan(target, duration_s, np.random.default_rng(plan_seed), self.toucher_model)
            if target is not None
            else TouchPlan()
        )
        self._restore()
        n = self.robot.n
        q_true = np.empty((n_frames, n))
        tau_true = np.empty((n_frames, n))
        p_base = np.full((n_frames, 3), np.nan)
        f_base = np.full((n_frames, 3), np.nan)
        p_tgt = np.full((n_frames, 3), np.nan)
        period = self.period
        lag = self._lag
        truth: _Truth | None = None
        for j in range(-lag, n_frames):
            t0 = (j - 1) * period
            q_s, tau_s, truth = self._chunk(t0, plan)
            if j - 1 >= 0 and truth is not None:
                p_base[j - 1], f_base[j - 1], p_tgt[j - 1] = (
                    truth.p_base,
                    truth.f_base,
                    truth.p_target_base,
                )
            k = j + lag
            if 0 <= k < n_frames:
                q_true[k], tau_true[k] = q_s, tau_s
        last = self._touch((n_frames - 1) * period, plan)
        if last is not None:
            p_base[-1], f_base[-1], p_tgt[-1] = last.p_base, last.f_base, last.p_target_base
        if not (np.all(np.isfinite(q_true)) and np.all(np.isfinite(tau_true))):
            raise SourceError(f"robot {self.robot.name!r}: simulation diverged during a recording")
        t: FloatArray = np.arange(n_frames, dtype=np.float64) * period
        drift0 = self.sensors.initial_drift(
            np.random.default_rng([self.seed, self.instance.index, self.config.key, 53])
        )
        drift = self.sensors.drift_path(drift0, t, np.random.default_rng(drift_seed))
        q, tau = self.sensors.measure(q_true, tau_true, drift, np.random.default_rng(noise_seed))
        contact = ~np.isnan(p_base[:, 0])
        return EpisodeArrays(
            t=t,
            q=q,
            tau=tau,
            contact=contact,
            p_base=p_base,
            f_base=f_base,
            link=target.link if target is not None else None,
            extra={"p_target_base": p_tgt},
        )

    # -- live ----------------------------------------------------------------------------------
    def set_script(self, script: Sequence[TouchSpec]) -> None:
        """Touches for the live stream, from the next frame on (replaces any script or force)."""
        for spec in script:
            for sp in ((spec.target,) if spec.target is not None else ()) + tuple(spec.path):
                if sp.link not in self.robot.links:
                    from ...errors import UnknownNameError

                    raise UnknownNameError("link", sp.link, self.robot.links)
        self._live_plan = script_plan(script, t_start=self.data.time)

    def apply_force(self, point: SurfacePoint | None, f_base: FloatArray | None = None) -> None:
        """A constant force f_base (3,) [N, robot base frame] on `point` from the next frame on
        (None: remove it). Replaces any script."""
        if point is None:
            self._live_plan = TouchPlan()
            return
        if f_base is None or np.asarray(f_base).shape != (3,):
            raise ConfigError("apply_force needs f_base, a (3,) force in the base frame [N]")
        if point.link not in self.robot.links:
            from ...errors import UnknownNameError

            raise UnknownNameError("link", point.link, self.robot.links)
        self._live_plan = TouchPlan(
            constant=ConstantForce(
                point.link,
                np.asarray(point.p_link, dtype=np.float64),
                np.asarray(f_base, dtype=np.float64),
            )
        )

    @property
    def targets(self) -> FloatArray:
        """Current joint targets of the controller, (n,) [rad]."""
        return self._q_target.copy()

    def set_targets(
        self,
        *,
        q_target: Sequence[float] | FloatArray | Mapping[str, float] | None = None,
        body_pose_target: BodyPose | None = None,
        duration_s: float = 0.5,
    ) -> None:
        """Move the controller's targets (live; for behaviours) over `duration_s` [s] (smooth).

        q_target: all joints (n,) [rad] or a mapping {joint name: angle}; for a floating base,
        body_pose_target (relative to the nominal stand) recomputes the leg joints with the feet
        where the home stand puts them. During the move the feed-forward follows the targets
        (FR3: nominal gravity; Spot: quasi-static foot forces on the feet that touch the ground).
        """
        goal = self._q_target.copy()
        if isinstance(q_target, Mapping):
            for name, val in q_target.items():
                goal[self.robot.joint_index(name)] = float(val)
        elif q_target is not None:
            goal = self.robot._check_q(q_target).copy()
        if body_pose_target is not None:
            goal = self.base_kind.body_pose_goal(goal, self._home, body_pose_target)
        if duration_s < 0 or not math.isfinite(duration_s):
            raise ConfigError(f"duration_s must be >= 0 s, got {duration_s}")
        frames = max(1, round(duration_s * self.rate_hz))
        self._ramp = (self._q_target.copy(), goal, 0, frames)

    def _live_control(self) -> None:
        if self._ramp is not None:
            start, goal, k, total = self._ramp
            k += 1
            x = min(k / total, 1.0)
            s = x * x * (3.0 - 2.0 * x)
            q_t = start + s * (goal - start)
            self.model.qpos_spring[self._qadr] = q_t
            self._q_target = q_t
            ff = self.base_kind.live_feedforward(q_t, self.model, self.data)
            self.data.qfrc_applied[self._dofs] = ff
            self._ramp = None if k >= total else (start, goal, k, total)

    def step(self, n: int = 1) -> JointFrame:
        """Advance the live simulation by n sensor frames; returns the last frame (measured)."""
        if n < 1:
            raise ConfigError(f"step needs n >= 1 frames, got {n}")
        frame = self._step_one()
        for _ in range(n - 1):
            frame = self._step_one()
        self.last_frame = frame
        return frame

    def _step_one(self) -> JointFrame:
        t0 = self.data.time
        self._live_control()
        q_s, tau_s, _ = self._chunk(t0, self._live_plan)
        self._live_buf.append((q_s, tau_s))
        truth = self._touch(self.data.time, self._live_plan)
        self.last_truth = (
            GroundTruth()
            if truth is None
            else GroundTruth(p_base=truth.p_base, f_base=truth.f_base, link=truth.link)
        )
        q_old, tau_old = self._live_buf[0]
        sm = self.sensor_model
        a = math.exp(-self.period / sm.tau_drift_time)
        noise = self._live_rng.normal(size=self.robot.n)
        self._live_drift = a * self._live_drift + sm.tau_drift * math.sqrt(1 - a * a) * noise
        q_m, tau_m = self.sensors.measure(q_old, tau_old, self._live_drift, self._live_rng)
        return JointFrame(t=float(self.data.time), q=q_m, tau=tau_m)

    def frames(self) -> Iterator[JointFrame]:
        """Live frames following the script (see `set_script`) until `close`; `last_truth` holds
        the ground truth of the frame last yielded."""
        while not self._closed:
            yield self.step(1)

    def close(self) -> None:
        self._closed = True

    def fallen(self, *, min_height: float = 0.5, max_tilt: float = 0.8) -> bool:
        """Whether a floating base has fallen over: its height [m] below `min_height` times the
        settled stand's, or its tilt (angle of its z axis from the vertical) above `max_tilt`
        [rad]. Always False for a fixed base."""
        if self.legs is None:
            return False
        r = self.data.xmat[self._base_id]
        z = float(self.data.xpos[self._base_id][2])
        return z < min_height * self._stand_height or float(r[8]) < math.cos(max_tilt)

    def stand_up(self) -> None:
        """Put the robot back into the settled state of its configuration, on the same clock
        (time goes on; joint targets, applied forces and actions are reset). For a simulated
        floating base that fell over: the simulator's stance controller cannot get up again."""
        t = float(self.data.time)
        self._restore()
        self.data.time = t
        self._ramp = None

    # -- inspection ----------------------------------------------------------------------------
    def contact_forces_world(self) -> FloatArray:
        """Sum of the current ground contact forces on the robot, world frame (3,) [N]."""
        m, d = self.model, self.data
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            mujoco.mj_contactForce(m, d, i, f6)
            frame = np.asarray(c.frame).reshape(3, 3)
            f_w = frame.T @ f6[:3]
            # the force acts on geom2's body from geom1; make it "on the robot"
            if int(m.geom_bodyid[c.geom2]) == 0:
                f_w = -f_w
            total += f_w
        return total

    def base_pose_world(self) -> tuple[FloatArray, FloatArray]:
        """Rotation (3, 3) and position (3,) [m] of the robot base in the world."""
        d = self.data
        return d.xmat[self._base_id].reshape(3, 3).copy(), d.xpos[self._base_id].copy()

    def metadata(self) -> dict[str, Any]:
        """Everything a dataset should record about this source (JSON-serialisable)."""
        return {
            "kind": "sim",
            "robot": self.robot.name,
            "rate_hz": self.rate_hz,
            "seed": self.seed,
            "instance": self.instance.index,
            "noise": self.noise,
            "physics": {
                "engine": f"mujoco {mujoco.__version__}",
                "timestep_s": self.dt,
                "substeps_per_frame": self.n_sub,
                "integrator": "Euler (implicit joint damping)",
                "latency_steps": self.latency_steps,
                "toucher_update_steps": self._touch_every,
            },
            "sensor": self.sensor_model.to_json(),
            "instance_params": {
                **self.instance.to_json(self.robot.model),
                "model": {
                    "mass_rel": self.instance_model.mass_rel,
                    "com_shift_m": self.instance_model.com_shift_m,
                },
            },
            "session_tau_offset": self.sensors.session_offset.tolist(),
            "controller": {
                "kind": self.base_kind.controller_kind,
                **self.gains.to_json(),
            },
            "toucher": {k: v for k, v in vars(self.toucher_model).items()},
            "postures": {k: v for k, v in vars(self.posture_model).items()},
            "configuration": self.config.to_json(),
        }
