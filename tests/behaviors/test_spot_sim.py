"""Spot actions as joint-target trajectories for the simulator's standing controller."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.behaviors.actions import SPOT_ACTIONS, ActionSpec
from unitac.behaviors.spot_sim import spot_trajectory
from unitac.behaviors.trajectory import Keyframe, trajectory
from unitac.errors import UniTacError
from unitac.robots.model import RobotModel
from unitac.sources.sim.postures import detect_legs, feet_base


@pytest.mark.parametrize("name", SPOT_ACTIONS.names)
def test_each_action_starts_and_ends_standing(spot: RobotModel, name: str) -> None:
    tr = spot_trajectory(spot, ActionSpec(name), spot.home)
    assert np.allclose(tr.q[0], spot.home) and np.allclose(tr.q[-1], spot.home)
    assert np.allclose(tr.at(-1.0), spot.home) and np.allclose(
        tr.at(tr.duration_s + 1.0), spot.home
    )
    assert 1.0 < tr.duration_s < 6.0
    assert np.abs(tr.q - spot.home).max() > 0.05  # it does move
    lim = spot.joint_limits
    assert np.all(tr.q >= lim[:, 0] - 1e-9) and np.all(tr.q <= lim[:, 1] + 1e-9)
    stepping = name in ("turn_on_forehand", "turn_on_haunches", "sidepass")
    assert ("stepping is not simulated" in tr.note) == stepping


def test_postures_move_the_body_the_right_way(spot: RobotModel) -> None:
    legs = detect_legs(spot)
    home_feet = feet_base(spot, legs, spot.home)
    # lie down: every foot comes closer to the body (the body lowers by 0.22 m)
    lie = spot_trajectory(spot, ActionSpec("lie_down"), spot.home).q[1]
    assert np.allclose(feet_base(spot, legs, lie)[:, 2] - home_feet[:, 2], 0.22, atol=5e-3)
    # sit (dog): the hind feet come up towards the body more than the front feet (hips lower)
    sit = feet_base(spot, legs, spot_trajectory(spot, ActionSpec("sit"), spot.home).q[1])
    rise = sit[:, 2] - home_feet[:, 2]
    front = [i for i, lk in enumerate(legs.links) if lk.startswith("front")]
    hind = [i for i, lk in enumerate(legs.links) if lk.startswith("rear")]
    assert rise[hind].min() > rise[front].max() + 0.1
    # weight shift onto the forehand: the feet move back relative to the body (body goes forward)
    fwd = feet_base(
        spot, legs, spot_trajectory(spot, ActionSpec("shift_on_forehand"), spot.home).q[1]
    )
    assert np.allclose(fwd[:, 0] - home_feet[:, 0], -0.08, atol=5e-3)
    # lift_leg hr: that foot goes up by the height relative to the lean pose, the others stay
    tr = spot_trajectory(spot, ActionSpec("lift_leg", {"leg": "hr", "height": 0.1}), spot.home)
    lean, lifted = feet_base(spot, legs, tr.q[1]), feet_base(spot, legs, tr.q[2])
    k = next(i for i, lk in enumerate(legs.links) if lk.startswith("rear_right"))
    assert lifted[k, 2] - lean[k, 2] == pytest.approx(0.1, abs=5e-3)
    others = [i for i in range(4) if i != k]
    assert np.allclose(lifted[others], lean[others], atol=5e-3)
    # play bow opens the gripper
    bow = spot_trajectory(spot, ActionSpec("play_bow"), spot.home)
    assert bow.q[:, spot.joint_index("arm0.f1x")].min() == pytest.approx(-1.0)


def test_trajectory_blend_and_errors() -> None:
    tr = trajectory(np.zeros(2), [Keyframe(np.ones(2), 1.0, event="a"), Keyframe(np.zeros(2), 2.0)])
    assert tr.duration_s == 3.0 and tr.events == ((1.0, "a"),)
    assert np.allclose(tr.at(0.5), 0.5)  # minimum-jerk blend is symmetric about the middle
    assert tr.at(0.1)[0] < 0.1  # and starts slowly
    assert np.allclose(tr.at(1.0), 1.0)
    with pytest.raises(UniTacError, match=r"keyframe 0: q has shape \(3,\), expected \(2,\)"):
        trajectory(np.zeros(2), [Keyframe(np.zeros(3), 1.0)])
    with pytest.raises(UniTacError, match=r"keyframe 0: duration_s must be > 0 s, got 0.0"):
        trajectory(np.zeros(2), [Keyframe(np.zeros(2), 0.0)])
    with pytest.raises(UniTacError, match=r"keyframe 0: q is not finite"):
        trajectory(np.zeros(2), [Keyframe(np.array([np.nan, 0.0]), 1.0)])
