"""The robots' own posture controllers, written into the MuJoCo model so that MuJoCo integrates
them (no Python per physics step).

Both are joint PD laws on the declared joints, tau = Kp (q_d - q) - Kd qd + tau_ff:

- fixed base (FR3): joint impedance with gravity compensation, tau_ff = g_nominal(q_d), the
  gravity torque of the *nominal* model (as the robot's firmware computes it), so a robot
  instance whose masses differ sags a little, as a real one does.
- floating legged base (Spot): stiff joint PD that holds a standing posture on four feet;
  tau_ff is found while the robot settles (the settled PD torque is moved into tau_ff until the
  posture reaches its target), i.e. it carries the robot's weight as distributed over the feet.

Kp is a MuJoCo joint spring (``jnt_stiffness`` about ``qpos_spring``), Kd a joint damper
(integrated implicitly by the Euler integrator, so large gains stay stable at 2-3 ms steps),
tau_ff an applied generalised force (``qfrc_applied``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ...errors import ConfigError, UniTacError
from ...robots.model import RobotModel
from ...types import FloatArray

#: libfranka example joint-impedance gains (examples/joint_impedance_control.cpp)
FR3_KP = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
FR3_KD = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)

#: Spot SDK joint-control example gains (python/examples/joint_control/constants.py):
#: kp as published; kd of the legs raised (with the example's 5.2/5.2/2.04 the body's modes on
#: four legs ring with damping ratios near 0.05; Spot's balance controller damps them well; with
#: 30/40/15 the fore-aft mode, ~2.5 Hz, has a damping ratio of about 0.3).
SPOT_GAINS: dict[str, tuple[float, float]] = {
    "hx": (624.0, 30.0),
    "hy": (936.0, 40.0),
    "kn": (286.0, 15.0),
    "sh0": (1020.0, 10.2),
    "sh1": (255.0, 15.3),
    "el0": (204.0, 10.2),
    "el1": (102.0, 2.04),
    "wr0": (102.0, 2.04),
    "wr1": (102.0, 2.04),
    "f1x": (16.0, 0.32),
}


@dataclass(frozen=True)
class JointGains:
    """Joint PD gains: kp (n,) [Nm/rad], kd (n,) [Nm s/rad]; `source` says where they are from."""

    kp: FloatArray
    kd: FloatArray
    source: str

    def __post_init__(self) -> None:
        if self.kp.shape != self.kd.shape or self.kp.ndim != 1:
            raise ConfigError(f"gains: kp {self.kp.shape} and kd {self.kd.shape} must both be (n,)")
        if np.any(self.kp <= 0) or np.any(self.kd < 0):
            raise ConfigError("gains: kp must be > 0 and kd >= 0 for every joint")

    def to_json(self) -> dict[str, Any]:
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist(), "source": self.source}


def default_gains(robot: RobotModel) -> JointGains:
    """FR3 and Spot gains by SDK joint name; otherwise gains from the joint-space inertia at home
    (4 Hz, critically damped per joint)."""
    names = robot.joint_names
    if names == tuple(f"fr3_joint{i}" for i in range(1, 8)):
        return JointGains(
            np.array(FR3_KP), np.array(FR3_KD), "libfranka joint_impedance_control example"
        )
    suffixes = [nm.split(".")[-1] for nm in names]
    if all(s in SPOT_GAINS for s in suffixes) and any("." in nm for nm in names):
        kp = np.array([SPOT_GAINS[s][0] for s in suffixes])
        kd = np.array([SPOT_GAINS[s][1] for s in suffixes])
        return JointGains(kp, kd, "Spot SDK joint_control example kp; leg kd raised for damping")
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[:] = robot.qpos(robot.home)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    inertia = np.maximum(np.diag(full)[robot.dof_adr], 1e-4)
    w = 2.0 * math.pi * 4.0
    kp = np.maximum(inertia * w * w, 5.0)
    kd = 2.0 * np.sqrt(kp * inertia)
    return JointGains(kp, kd, "generic: 4 Hz critically damped from the home joint inertia")


def configure_model(
    m: mujoco.MjModel,
    robot: RobotModel,
    gains: JointGains,
    *,
    timestep: float,
    ground_bodies: Sequence[int] | None = None,
) -> None:
    """Write the controller and simulation options into `m` (a model copy the simulator owns).

    The model's own actuators are disabled, declared joints get the PD gains as springs/dampers,
    undeclared hinge/slide joints (e.g. finger joints a description keeps) are held stiffly at
    their reference position, gravity compensation attributes are cleared. Robot-robot contacts
    are switched off (the built-ins' primitive shapes overlap at the joints); contacts between the
    robot and world geoms (the floor) stay, for the geoms of `ground_bodies` (default: all);
    with ground bodies, friction uses elliptic cones and impratio 100 (feet that barely creep).
    """
    if gains.kp.shape != (robot.n,):
        raise ConfigError(
            f"gains have {gains.kp.shape[0]} joints, robot {robot.name!r} has {robot.n}"
        )
    m.opt.timestep = timestep
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
    # Constraint solver tolerance 1e-6 (MuJoCo's default 1e-8): ~15 % less time a Spot step; the
    # touch responses change by < 1 % (measured against 1e-8 on 8 recordings, docs/sim.md).
    m.opt.tolerance = 1e-6
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    m.body_gravcomp[:] = 0.0
    declared = set(int(j) for j in robot._jnt_ids)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in hinge_slide or j in declared:
            continue
        dof = int(m.jnt_dofadr[j])
        inertia = max(float(full[dof, dof]), 1e-5)
        w = 2.0 * math.pi * 10.0
        m.jnt_stiffness[j] = inertia * w * w
        m.dof_damping[dof] = 2.0 * math.sqrt(m.jnt_stiffness[j] * inertia)
        m.qpos_spring[m.jnt_qposadr[j]] = m.qpos0[m.jnt_qposadr[j]]
    m.jnt_stiffness[robot._jnt_ids] = gains.kp
    m.dof_damping[robot.dof_adr] = gains.kd
    # Contact filter: robot geoms type 2 / affinity 1, world geoms type 1 / affinity 2, so only
    # robot-world pairs pass ((2 & 2) != 0), robot-robot ((2 & 1) == 0) never. Only the geoms
    # of `ground_bodies` (feet, lower legs, body) may touch the floor: the others would cost
    # broad-phase time (~10 us a step for Spot) for contacts that the postures never make.
    ground = None if ground_bodies is None else set(ground_bodies)
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
            continue
        body = int(m.geom_bodyid[g])
        if body == 0:
            m.geom_contype[g], m.geom_conaffinity[g] = 1, 2
        elif ground is not None and body not in ground:
            m.geom_contype[g], m.geom_conaffinity[g] = 0, 0
        else:
            m.geom_contype[g], m.geom_conaffinity[g] = 2, 1
    if ground is not None:
        # Standing on friction: MuJoCo's soft friction lets a foot under a steady sideways load
        # creep (~8 mm/s for Spot under a 20 N push with the defaults); elliptic cones with a
        # high friction-to-normal impedance ratio hold the feet (< 1 mm). A twisted stance (body
        # yaw against the feet) still creeps by ~6 mrad of yaw a minute; MuJoCo's no-slip
        # iterations would stop it but upset the contact forces (GRF off by 2 N).
        m.opt.cone = int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        m.opt.impratio = 100.0


def gravity_torques(
    m: mujoco.MjModel, d: mujoco.MjData, robot: RobotModel, q: FloatArray
) -> FloatArray:
    """Gravity torques of the declared joints at q, base held still, (n,) [Nm]: the robot model's
    RNE (`RobotModel.gravity_torques`) on scratch data `d` (overwritten) of its model `m`.

    Unlike mj_inverse this ignores springs and contacts. `m` must be the robot's own (nominal)
    model: the controller compensates the gravity the firmware believes in."""
    if m is not robot.model:
        raise UniTacError(
            f"robot {robot.name!r}: gravity compensation runs on the robot's own model, "
            "not another one"
        )
    return robot.gravity_torques(q, data=d)
