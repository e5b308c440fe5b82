"""Scripted touches on the simulated robots, end to end: touch -> sensor -> dispatch -> motion.

Sensing here is the simulator's ground truth (`OracleSensor`) or a plain torque-residual
detector: these tests are about region maps, dispatch and the robots' actions, not about how
well a trained network localises touches (the models' and runtime's tests do that).
"""

from __future__ import annotations

import numpy as np
import pytest

from unitac.behaviors.actions import SPOT_ACTIONS
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.franka import PickScene
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import OracleSensor, franka_executor, run_scenario, spot_executor
from unitac.behaviors.script import TouchScript, TouchStep, region_touch_points
from unitac.robots.model import RobotModel
from unitac.runtime.events import TouchEventDetector
from unitac.sources.sim.source import SimSource
from unitac.types import ContactEstimate, JointFrame, SurfacePoint, TouchEvent


def _steps(*regions: str, **kw: object) -> tuple[TouchStep, ...]:
    return tuple(TouchStep(region=r, point=None, expect=r, **kw) for r in regions)  # type: ignore[arg-type]


def test_every_spot_region_fires_its_action(spot: RobotModel) -> None:
    sim = SimSource(spot, seed=3)
    rmap = builtin_region_map("spot_arm")
    cls = rmap.bind(spot)
    points = region_touch_points(cls, sim.config.q_target, seed=3)
    assert set(points) == set(rmap.names)
    ex = spot_executor(sim, spot)
    disp = Dispatcher(cls, ex)
    script = TouchScript(
        "spot_arm", _steps(*rmap.names, force_n=15.0, duration_s=0.6, pause_s=0.3), start_s=0.6
    )
    res = run_scenario(sim, OracleSensor(sim, spot), disp, ex, script, points)
    assert [o.region for o in res.outcomes] == list(rmap.names)
    for o in res.outcomes:
        assert o.action == rmap.region(o.target).action, o
    assert {o.action.name for o in res.outcomes if o.action} == set(SPOT_ACTIONS.names)
    assert res.n_ok == len(rmap.names) and not res.unprompted
    # the robot is still standing after all of it (body origin near its standing height)
    _, pos = sim.base_pose_world()
    assert pos[2] > 0.4
    assert any("stepping is not simulated" in n for n in res.notes)


def test_fr3_buttons_pick_their_blocks_and_one_pat_fires_once(
    fr3: RobotModel, scene: PickScene
) -> None:
    sim = SimSource(scene.robot, seed=1)
    cls = builtin_region_map("fr3").bind(scene.robot)
    ex = franka_executor(sim, scene, fr3.home)
    points = region_touch_points(cls, sim.config.q_target, seed=1)
    disp = Dispatcher(cls, ex)
    steps = (
        *_steps(
            "green_button", "red_button", "yellow_button", force_n=10.0, duration_s=0.6, pause_s=0.3
        ),
        *_steps("red_button", force_n=10.0, duration_s=2.5, pause_s=0.3),  # one long pat
        *_steps("green_button", force_n=10.0, duration_s=0.5, during_action=True),  # while moving
    )
    res = run_scenario(
        sim, OracleSensor(sim, scene.robot), disp, ex, TouchScript("fr3", steps, 0.6), points
    )
    colours = [o.action.params["colour"] if o.action else None for o in res.outcomes]
    assert colours == ["green", "red", "yellow", "red", None]
    assert res.outcomes[-1].reason == "busy" and res.outcomes[-1].ok
    assert len(res.dispatched) == 4 and not res.unprompted
    # the long pat gave one decision, the action, however long it lasted
    long_pat = res.outcomes[3]
    mine = [d for d in res.decisions if long_pat.t_start <= d.t <= long_pat.t_end]
    assert [d.kind for d in mine] == ["dispatched"], [str(d) + d.event for d in mine]
    # every block was really lifted (> 15 cm) and is back on the table
    lifts = [v for name, v in ex.measured]
    assert len(lifts) == 4 and min(lifts) > 0.15
    for c in ("green", "red", "yellow"):
        assert np.linalg.norm(sim.data.xpos[scene.block_body[c]] - scene.block_home(c)) < 0.02


class ResidualSensor:
    """A crude touch detector: 'touch' whenever a joint torque changed by more than `threshold`
    [Nm] over the last `lag` frames, reported at one surface point. The robot's own motion changes
    every torque, so this sensor reports touch after touch through an action (one per moving
    phase): the dispatcher must gate them all."""

    def __init__(
        self, robot: RobotModel, point: SurfacePoint, threshold: float, lag: int = 8
    ) -> None:
        self.robot = robot
        self.sp = point
        self.label = point.link
        self.threshold = threshold
        self.past: list[np.ndarray] = []
        self.lag = lag
        self.detector = TouchEventDetector()
        self.event: TouchEvent | None = None

    def update(self, frame: JointFrame) -> ContactEstimate | None:
        self.past.append(frame.tau.copy())
        old = self.past.pop(0) if len(self.past) > self.lag else self.past[0]
        prob = 1.0 if float(np.abs(frame.tau - old).max()) > self.threshold else 0.0
        p = self.robot.point_base(self.sp.link, self.sp.p_link, frame.q)
        self.event = self.detector.update(frame.t, prob, self.label, p)
        return ContactEstimate(frame.t, p, prob, None, self.label)


def test_self_motion_during_an_action_fires_nothing(fr3: RobotModel, scene: PickScene) -> None:
    sim = SimSource(scene.robot, seed=2)
    cls = builtin_region_map("fr3").bind(scene.robot)
    ex = franka_executor(sim, scene, fr3.home)
    q = sim.config.q_target
    points = region_touch_points(cls, q, seed=2)
    sensor = ResidualSensor(scene.robot, points["red_button"], threshold=1.0)
    disp = Dispatcher(cls, ex)
    res = run_scenario(
        sim, sensor, disp, ex, TouchScript("fr3", _steps("red_button", force_n=15.0), 0.6), points
    )
    assert len(res.dispatched) == 1 and res.outcomes[0].action is not None
    # the arm's own motion made the crude sensor report touches, and every one was gated
    gated = [d for d in res.decisions if d.kind == "ignored" and d.reason in ("busy", "bounce")]
    assert len(gated) >= 2
    assert all(
        d.region == "red_button" for d in gated
    )  # they would have fired, were it not for the gate
    assert not res.unprompted


@pytest.mark.parametrize("name", SPOT_ACTIONS.names)
def test_spot_actions_play_on_the_standing_controller(spot: RobotModel, name: str) -> None:
    from unitac.behaviors.actions import ActionSpec

    sim = SimSource(spot, seed=3)
    ex = spot_executor(sim, spot)
    _, p0 = sim.base_pose_world()
    foot = sim.model.site("front_left_foot_center").id
    foot_z0 = float(sim.data.site_xpos[foot][2])
    ex.start(ActionSpec(name, {"leg": "fl"} if name == "lift_leg" else {}), sim.data.time)
    z_min, tilt_max, foot_max, moved = 9.0, 0.0, 0.0, 0.0
    while ex.busy(sim.data.time):
        ex.update(sim.data.time)
        sim.step()
        r, p = sim.base_pose_world()
        z_min = min(z_min, float(p[2]))
        tilt_max = max(tilt_max, float(np.degrees(np.arccos(min(1.0, r[2, 2])))))
        foot_max = max(foot_max, float(sim.data.site_xpos[foot][2]) - foot_z0)
        moved = max(moved, float(np.linalg.norm(p - p0)), float(np.linalg.norm(r - np.eye(3))))
    sim.step(60)
    r, p = sim.base_pose_world()
    assert p[2] > p0[2] - 0.02 and r[2, 2] > np.cos(np.radians(5.0))  # standing again
    assert moved > 0.02  # the body did move
    if name == "lift_leg":
        assert foot_max > 0.1  # the front-left foot left the ground by more than 10 cm
    else:
        assert foot_max < 0.02  # feet stay planted
    if name == "lie_down":
        assert z_min < p0[2] - 0.15
    if name in ("sit", "play_bow"):
        assert tilt_max > 10.0


def test_live_loop_sends_choreography_for_sensed_touches(spot: RobotModel) -> None:
    """The real-robot path: frames -> sensor -> dispatcher -> Choreography executor (dry run).
    Simulated frames stand in for the robot's stream; the executor's clock is the stream time."""
    pytest.importorskip("bosdyn.api.spot.choreography_sequence_pb2", reason="needs the spot extra")
    from unitac.behaviors.scenario import live_loop
    from unitac.behaviors.spot import SpotChoreographyExecutor
    from unitac.sources.sim.toucher import TouchSpec

    sim = SimSource(spot, seed=4)
    cls = builtin_region_map("spot_arm").bind(spot)
    points = region_touch_points(cls, sim.config.q_target, seed=4)
    ex = SpotChoreographyExecutor(dry_run=True, clock=lambda: float(sim.data.time))
    disp = Dispatcher(cls, ex)
    sim.set_script(
        [
            TouchSpec("none", 0.6),
            TouchSpec("press", 0.8, target=points["top_rear_hip"], force_n=15.0),
            TouchSpec("none", 0.4),
            TouchSpec("press", 0.8, target=points["arm"], force_n=10.0),  # the sit still runs
            TouchSpec("none", 3.5),
            TouchSpec("press", 0.8, target=points["front_right"], force_n=15.0),
        ]
    )
    decisions = live_loop(
        sim.frames(),
        OracleSensor(sim, spot),
        disp,
        until=lambda f: f.t > 9.0,
        clock=lambda: float(sim.data.time),  # frames arrive on the simulator's clock
    )
    assert [s.name for s in ex.sent] == ["unitac_sit", "unitac_lift_leg"]
    assert [d.reason for d in decisions if d.kind == "ignored"] == ["busy"]
    lift = ex.sent[1]
    assert any(m.type == "step" and m.step_params.foot == 2 for m in lift.moves)  # LEG_FRONT_RIGHT
