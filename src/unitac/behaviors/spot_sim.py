"""Spot actions in the simulator: joint-target trajectories for the standing controller.

Posture-type moves (sit, lie down, wiggle, play bow, weight shifts, leg lift) are body poses
reached with the feet kept where they stand (leg inverse kinematics, `unitac.sources.sim.
postures`), played as keyframes by the simulator's standing PD controller. Stepping moves
(turns, sidepass) need a walking controller the simulator does not have: they are shown as a
body yaw / lateral shift with the feet planted, and the trajectory's ``note`` says so.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import SourceError, UniTacError
from ..robots.model import RobotModel
from ..sources.sim.postures import BodyPose, Legs, body_pose_joints, detect_legs, feet_base, leg_ik
from ..types import FloatArray
from .actions import SPOT_ACTIONS, ActionSpec
from .trajectory import JointTrajectory, Keyframe, trajectory

STEPPING_NOTE = (
    "stepping is not simulated (no walking controller): "
    "shown as a body {what} with the feet planted"
)
_LEG_INDEX = {"fl": 0, "fr": 1, "hl": 2, "hr": 3}


def _pose(robot: RobotModel, legs: Legs, q_stand: FloatArray, **kw: float) -> FloatArray:
    return body_pose_joints(robot, legs, q_stand, BodyPose(**kw))


#: keyframes and note of one action: (robot, legs, stand q0 (n,) [rad], validated spec)
_Builder = Callable[[RobotModel, Legs, FloatArray, ActionSpec], tuple[list[Keyframe], str]]


def _direction_sign(spec: ActionSpec) -> float:
    """+1 for ``direction`` left (the default), -1 for right."""
    return 1.0 if spec.get_str("direction", "left") == "left" else -1.0


def _weight_shift(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """shift_on_forehand / shift_on_haunches: the body forward / back by ``distance`` [m]."""
    sgn = 1.0 if spec.name == "shift_on_forehand" else -1.0
    dx = spec.get_float("distance", 0.08) * sgn
    q = _pose(robot, legs, q0, dx=dx)
    return [Keyframe(q, 0.6), Keyframe(q, 1.2), Keyframe(q0, 0.6)], ""


def _sit(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """Sit (dog): hips lowered and back, nose up."""
    q = _pose(robot, legs, q0, dx=-0.05, dz=-0.1, pitch=-0.3)
    return [Keyframe(q, 0.9), Keyframe(q, 1.2), Keyframe(q0, 0.9)], ""


def _lie_down(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """The body lowered by 0.22 m."""
    q = _pose(robot, legs, q0, dz=-0.22)
    return [Keyframe(q, 1.5), Keyframe(q, 1.5), Keyframe(q0, 1.5)], ""


def _wiggle(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """``cycles`` side-to-side sways (lateral shift and roll)."""
    # slow enough for the standing controller: 0.5 s out, 1 s across, 0.5 s back
    cycles = round(spec.get_float("cycles", 2.0))
    left = _pose(robot, legs, q0, dy=0.03, roll=0.06)
    right = _pose(robot, legs, q0, dy=-0.03, roll=-0.06)
    kf = [Keyframe(left, 0.5)]
    for k in range(cycles):
        kf.append(Keyframe(right, 1.0))
        if k < cycles - 1:
            kf.append(Keyframe(left, 1.0))
    kf.append(Keyframe(q0, 0.5))
    return kf, ""


def _play_bow(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """A bow (nose down), the gripper opened, a sway left and right, back up."""
    # every pose is relative to the stand q0 (not to the bow)
    bow_pose = {"dx": -0.03, "dz": -0.05, "pitch": 0.25}
    bow = _pose(robot, legs, q0, **bow_pose)
    g = robot.spec.extra.get("gripper_joint")
    gi = robot.joint_index(g) if isinstance(g, str) else None
    poses = [bow]
    for dy in (0.025, -0.025):
        poses.append(_pose(robot, legs, q0, dy=dy, **bow_pose))
    opened = [p.copy() for p in poses]
    if gi is not None:
        for p in opened:
            p[gi] = -1.0  # f1x opens towards -1.57 rad
    kf = [
        Keyframe(bow, 0.8),
        Keyframe(opened[0], 0.6),
        Keyframe(opened[1], 0.5),
        Keyframe(opened[2], 1.0),
        Keyframe(opened[0], 0.5),
        Keyframe(bow, 0.5),
        Keyframe(q0, 0.9),
    ]
    return kf, ""


def _lift_leg(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """Lean away from ``leg``, lift its foot by ``height`` [m], put it down, stand."""
    leg = spec.get_str("leg", "fl")
    h = spec.get_float("height", 0.12)
    lean = _pose(
        robot,
        legs,
        q0,
        dx=-0.06 if leg[0] == "f" else 0.06,
        dy=-0.05 if leg[1] == "l" else 0.05,
    )
    feet = feet_base(robot, legs, lean)
    feet[_LEG_INDEX[leg]] += np.array([0.0, 0.0, h])
    lifted = leg_ik(robot, legs, lean, feet)
    kf = [
        Keyframe(lean, 0.6),
        Keyframe(lifted, 0.5),
        Keyframe(lifted, 0.8),
        Keyframe(lean, 0.5),
        Keyframe(q0, 0.6),
    ]
    return kf, ""


def _turn(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """turn_on_forehand / turn_on_haunches: a body yaw (at most 0.2 rad), feet planted."""
    yaw = min(spec.get_float("yaw", 0.35), 0.2) * _direction_sign(spec)
    # turning on the forehand swings the front: a yaw about a point behind the centre
    dy = 0.3 * yaw * (1.0 if spec.name == "turn_on_forehand" else -1.0)
    q = _pose(robot, legs, q0, yaw=yaw, dy=dy)
    kf = [Keyframe(q, 0.8), Keyframe(q, 0.8), Keyframe(q0, 0.8)]
    return kf, STEPPING_NOTE.format(what="yaw")


def _sidepass(
    robot: RobotModel, legs: Legs, q0: FloatArray, spec: ActionSpec
) -> tuple[list[Keyframe], str]:
    """A 0.06 m lateral body shift towards ``direction``, feet planted."""
    q = _pose(robot, legs, q0, dy=0.06 * _direction_sign(spec))
    kf = [Keyframe(q, 0.6), Keyframe(q, 0.6), Keyframe(q0, 0.6)]
    return kf, STEPPING_NOTE.format(what="lateral shift")


_BUILDERS: dict[str, _Builder] = {
    "shift_on_forehand": _weight_shift,
    "shift_on_haunches": _weight_shift,
    "sit": _sit,
    "lie_down": _lie_down,
    "wiggle": _wiggle,
    "play_bow": _play_bow,
    "lift_leg": _lift_leg,
    "turn_on_forehand": _turn,
    "turn_on_haunches": _turn,
    "sidepass": _sidepass,
}


def spot_trajectory(
    robot: RobotModel, action: ActionSpec, q_stand: FloatArray, *, legs: Legs | None = None
) -> JointTrajectory:
    """Joint targets over time for a Spot action, from and back to the stand `q_stand` (n,).

    Body poses are relative to the stand, in the body frame (x forward, y left, z up) [m, rad];
    pitch > 0 is nose down.
    """
    spec = SPOT_ACTIONS.validate(action)
    legs = legs if legs is not None else detect_legs(robot)
    q0 = np.asarray(q_stand, dtype=np.float64)
    build = _BUILDERS.get(spec.name)
    if build is None:  # pragma: no cover - validate() refuses unknown names
        raise UniTacError(f"no simulated motion for action {spec.name!r}")
    try:
        kf, note = build(robot, legs, q0, spec)
    except SourceError as e:
        raise UniTacError(f"Spot action {spec}: {e}") from e
    return trajectory(q0, kf, note=note)
