"""Spot at rest after an action and its re-tare reads as untouched (the simulated stance takes
~1.5 s to settle after a motion; a tare taken before that reads as a touch for good), and one
press gives one start and one end."""

from __future__ import annotations

import numpy as np

from tare_detector import detector_sensor as _detector_sensor
from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import Retare, spot_executor
from unitac.behaviors.script import region_touch_points
from unitac.robots.model import RobotModel
from unitac.sources.sim.source import SimSource
from unitac.sources.sim.toucher import TouchSpec


def test_spot_at_rest_after_an_action_and_its_retare_reports_no_contact(spot: RobotModel) -> None:
    sim = SimSource(spot, seed=0)
    n = len(spot.joint_names)
    sigma = np.array(
        [0.36, 0.41, 0.46, 0.35, 0.40, 0.48, 0.28, 0.26, 0.45, 0.28, 0.26, 0.44] + [0.15] * 7
    )  # the demo bundle's rest noise [Nm]
    sensor = _detector_sensor(n, sigma)
    ex = spot_executor(sim, spot)
    dispatcher = Dispatcher(builtin_region_map("spot_arm").bind(spot), ex)
    retare = Retare(sensor, dispatcher)

    def run(seconds: float) -> list[float]:
        probs = []
        t_end = sim.data.time + seconds
        while sim.data.time < t_end:
            ex.update(sim.data.time)
            frame = sim.step()
            est = sensor.update(frame)
            if est is not None:
                probs.append(est.in_contact)
            retare.tick(frame.t, frame.q)
        return probs

    before = run(1.5)
    assert np.percentile(before, 95) < 0.2  # the still robot, first tare
    ex.start(ActionSpec("sidepass", {"direction": "right", "distance": 0.2}), sim.data.time)
    run(1.0)
    t0 = sim.data.time
    while ex.busy(sim.data.time) or retare.pending:
        run(0.05)
        assert sim.data.time - t0 < 8.0
    assert retare.count == 1
    run(0.5)  # the filter runs out the action's probability (Retare leaves it to)
    after = run(1.0)
    assert np.percentile(after, 95) < 0.3 and not sensor.touching
    # one press, one start and one end
    p = region_touch_points(dispatcher.classifier, sim.config.q_target, seed=0)["left_middle"]
    sim.set_script([TouchSpec("press", 0.8, target=p, force_n=15.0)])
    kinds = []
    t_end = sim.data.time + 2.5
    while sim.data.time < t_end:
        sensor.update(sim.step())
        if sensor.event is not None:
            kinds.append(sensor.event.kind)
    assert [k for k in kinds if k != "move"] == ["start", "end"]
