"""A simulated Spot that falls over is stood up again, and the scenario says so.

Why: the simulator's stance controller has no balance control; in react runs a leg lift on a
robot still rocking from a turn tipped it over, and lying on its body it sensed no body touch
for the rest of the run (every later touch missed, whatever the sensor)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import OracleSensor, run_scenario, spot_executor
from unitac.behaviors.script import TouchScript, TouchStep, region_touch_points
from unitac.robots.model import RobotModel
from unitac.sources.sim.source import SimSource
from unitac.types import ContactEstimate, JointFrame, TouchEvent


def _tip_over(sim: SimSource) -> None:
    """Lay the base on its side (roll 90 degrees) and lower it to the floor."""
    q = sim.data.qpos
    q[2] = 0.15
    q[3:7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
    mujoco.mj_forward(sim.model, sim.data)


def test_fallen_and_stand_up_keep_the_clock(spot: RobotModel) -> None:
    sim = SimSource(spot, seed=0, noise=False)
    for _ in range(10):
        sim.step()
    _, p0 = sim.base_pose_world()
    assert not sim.fallen()
    _tip_over(sim)
    t = float(sim.data.time)
    assert sim.fallen()
    sim.stand_up()
    assert not sim.fallen()
    assert float(sim.data.time) == t  # the clock goes on
    frame = sim.step()
    assert frame.t > t
    _, p = sim.base_pose_world()
    assert abs(p[2] - p0[2]) < 0.01


def test_a_scenario_stands_a_fallen_robot_up_and_senses_the_next_touch(
    spot: RobotModel,
) -> None:
    sim = SimSource(spot, seed=1)
    cls = builtin_region_map("spot_arm").bind(spot)
    points = region_touch_points(cls, sim.config.q_target, seed=1)
    ex = spot_executor(sim, spot, dry_run=True)
    disp = Dispatcher(cls, ex)
    steps = tuple(
        TouchStep(region="left_middle", point=None, expect="left_middle", force_n=15.0)
        for _ in range(2)
    )
    tipped: list[float] = []
    z: list[float] = []

    def observe(frame: JointFrame, est: ContactEstimate | None, ev: TouchEvent | None) -> None:
        z.append(float(sim.base_pose_world()[1][2]))
        if not tipped and frame.t > 0.5:  # before the first touch
            tipped.append(frame.t)
            _tip_over(sim)

    script = TouchScript("spot_arm", steps, start_s=1.0)
    res = run_scenario(sim, OracleSensor(sim, spot), disp, ex, script, points, observer=observe)
    assert tipped
    assert sum("fell over" in n for n in res.notes) == 1
    assert np.min(z[-30:]) > 0.4  # standing at the end
    assert [o.outcome for o in res.outcomes] == ["right", "right"]
