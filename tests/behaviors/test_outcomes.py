"""The three outcomes of a touch (right, missed, wrong), counted end to end in the simulator.

A planted sensor reports, for each scripted touch, what the test chose: the true contact (right
action), nothing (missed), or a point in another region (wrong action).
"""

from __future__ import annotations

import numpy as np

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import (
    OracleSensor,
    ScenarioResult,
    TouchOutcome,
    run_scenario,
    spot_executor,
)
from unitac.behaviors.script import TouchScript, TouchStep, region_touch_points
from unitac.robots.model import RobotModel
from unitac.sources.sim.source import SimSource
from unitac.types import ContactEstimate, JointFrame


class PlantedSensor(OracleSensor):
    """The oracle, but touch k is reported as `plan[k]`: ``true``, ``none`` (never in contact)
    or a region name (the contact reported at that region's touch point, with its label)."""

    def __init__(self, sim: SimSource, robot: RobotModel, plan: list[str], points: dict) -> None:  # type: ignore[type-arg]
        super().__init__(sim, robot)
        self.plan = plan
        self.points = points
        self.k = -1
        self._was = False

    def update(self, frame: JointFrame) -> ContactEstimate | None:
        truth = self.sim.last_truth
        if truth.p_base is not None and not self._was:
            self.k += 1
        self._was = truth.p_base is not None
        what = self.plan[self.k] if 0 <= self.k < len(self.plan) and self._was else "true"
        if what == "true":
            return super().update(frame)
        if what == "none":
            self.event = self._detector.update(frame.t, 0.0, None, np.zeros(3))
            return ContactEstimate(frame.t, np.zeros(3), 0.0)
        sp = self.points[what]
        p = self.robot.point_base(sp.link, sp.p_link, frame.q)
        label = self.robot.region_of(sp.link, sp.p_link, sp.normal_link)
        self.event = self._detector.update(frame.t, 1.0, label, p)
        return ContactEstimate(frame.t, p, 1.0, sp.link, label)


def test_one_right_one_missed_one_wrong(spot: RobotModel) -> None:
    sim = SimSource(spot, seed=5)
    cls = builtin_region_map("spot_arm").bind(spot)
    points = region_touch_points(cls, sim.config.q_target, seed=5)
    ex = spot_executor(sim, spot, dry_run=True)
    disp = Dispatcher(cls, ex)
    steps = tuple(
        TouchStep(region=r, point=None, expect=r, force_n=15.0, duration_s=0.6, pause_s=0.3)
        for r in ("top_middle", "left_middle", "front_left")
    )
    sensor = PlantedSensor(sim, spot, ["true", "none", "rear_right"], points)
    res = run_scenario(sim, sensor, disp, ex, TouchScript("spot_arm", steps, 0.6), points)
    assert [o.outcome for o in res.outcomes] == ["right", "missed", "wrong"]
    assert res.outcomes[2].region == "rear_right"
    assert res.counts == {"right": 1, "missed": 1, "wrong": 1, "touches": 3, "unprompted": 0}
    assert [o.ok for o in res.outcomes] == [True, False, False]


def _o(**kw: object) -> TouchOutcome:
    base: dict[str, object] = {
        "index": 0,
        "target": "x",
        "expect": "left_lower_front",
        "t_start": 0.0,
        "t_end": 1.0,
        "label": "left",
        "region": None,
        "action": None,
        "reason": "",
        "error_m": None,
        "during_action": False,
        "expect_action": "shift_on_haunches",
        "fired": 0,
    }
    base.update(kw)
    return TouchOutcome(**base)  # type: ignore[arg-type]


def test_outcome_rules() -> None:
    shift = ActionSpec("shift_on_haunches")
    sit = ActionSpec("sit")
    assert _o().outcome == "missed"
    assert _o(region="left_lower_front", action=shift, fired=1).outcome == "right"
    # the neighbouring region runs the same action: the robot did what was asked
    assert _o(region="right_lower_front", action=shift, fired=1).outcome == "right"
    assert _o(region="top_rear_hip", action=sit, fired=1).outcome == "wrong"
    # the right action twice in one touch is one action too many
    assert _o(region="left_lower_front", action=shift, fired=2).outcome == "wrong"
    # nothing was asked for (robot moving, or an unmapped touch): none is right, any is wrong
    assert _o(moving=True).outcome == "right"
    assert _o(moving=True, region="left_lower_front", action=shift, fired=1).outcome == "wrong"
    assert _o(expect=None, expect_action=None).outcome == "right"
    assert _o(expect=None, expect_action=None, action=sit, fired=1).outcome == "wrong"
    # an action outside every touch is a wrong action nobody asked for
    from unitac.behaviors.dispatch import Decision

    extra = Decision(5.0, "dispatched", "", "start", "top_rear_hip", "top", sit)
    res = ScenarioResult((_o(),), (extra,), (extra,), 6.0)
    assert res.counts == {"right": 0, "missed": 1, "wrong": 1, "touches": 1, "unprompted": 1}
