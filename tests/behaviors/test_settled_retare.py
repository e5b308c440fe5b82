"""The re-tare after an action waits for the stance to settle (`TouchSensor.retare_settled`, a
1 s steady window): after a body motion over planted feet the simulated Spot sways for ~2 s
and then creeps, slower with time, so a tare taken as soon as a 0.5 s window looks steady is
off by more than the noise a few seconds later."""

from __future__ import annotations

import numpy as np
import pytest

from tare_detector import detector_sensor as _detector_sensor
from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.dispatch import Dispatcher
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.scenario import Retare, settled_retare, spot_executor
from unitac.robots.model import RobotModel
from unitac.sources.sim.source import SimSource
from unitac.types import JointFrame

#: the demo bundle's rest noise [Nm] (12 leg joints, 7 arm joints)
SIGMA = np.array(
    [0.36, 0.41, 0.46, 0.35, 0.40, 0.48, 0.28, 0.26, 0.45, 0.28, 0.26, 0.44] + [0.15] * 7
)


@pytest.mark.parametrize(
    ("action", "seed", "instance"),
    [("sidepass", 3, 0), ("turn_on_forehand", 4, 1), ("play_bow", 4, 1), ("wiggle", 4, 1)],
)
def test_the_settled_retare_is_within_the_noise_later_and_the_immediate_one_is_not(
    spot: RobotModel, action: str, seed: int, instance: int
) -> None:
    sim = SimSource(spot, seed=seed, instance=instance)
    n = spot.n
    ex = spot_executor(sim, spot)
    immediate, settled = _detector_sensor(n, SIGMA), _detector_sensor(n, SIGMA)
    frames: list[JointFrame] = []

    def run(seconds: float) -> None:
        t_end = sim.data.time + seconds
        while sim.data.time < t_end:
            ex.update(sim.data.time)
            f = sim.step()
            frames.append(f)
            immediate.update(f)
            settled.update(f)

    run(2.0)
    ex.start(ActionSpec(action), sim.data.time)
    while ex.busy(sim.data.time):
        run(0.05)
    run(0.6)  # `Retare`'s delay after the action
    t_retare = sim.data.time
    immediate.retare()  # main's: a 0.5 s window, kept once its halves agree
    settled.retare_settled()
    run(7.0)
    t = np.array([f.t for f in frames])
    tau = np.array([f.tau for f in frames])
    assert immediate.tare is not None and settled.tare is not None
    # the rest torques when the next touches come: 5-6 s after the re-tare began (the settled
    # tare is in 2.0-3.1 s after it, the immediate one 0.5-1.9 s)
    later = tau[(t >= t_retare + 5.0) & (t < t_retare + 6.0)].mean(axis=0)
    off_immediate = float(np.max(np.abs(immediate.tare - later)[:12]))
    off_settled = float(np.max(np.abs(settled.tare - later)[:12]))
    # noise of the comparison: two means of >= 60 frames, max over 12 joints: ~0.2 Nm
    assert off_settled < 0.3
    assert off_immediate > 0.3
    assert settled.tare_slides >= 1  # it waited for a steady window


def test_a_press_while_the_stance_settles_gets_no_estimate_and_stays_out_of_the_tare() -> None:
    """No estimates until the settled tare is in (a touch then is missed, never decided on the
    stale tare), and the press's torques never enter it (a short press makes its window
    unsteady; one held steady through a whole window would be taken in, as by any tare)."""
    n = 4
    sigma = np.full(n, 0.3)
    s = _detector_sensor(n, sigma)
    rng = np.random.default_rng(3)
    rest = np.array([5.0, -2.0, 1.0, 0.5])
    q = np.zeros(n)
    t = np.arange(0.0, 12.0, 1 / 60)
    press = ((t > 1.1) & (t < 1.6))[:, None] * np.array([3.0, -3.0, 2.0, 0.0])
    tau = rest + press + rng.normal(0.0, 0.3, (t.size, n))
    for k in range(60):  # the first tare
        s.update(JointFrame(float(t[k]), q, tau[k]))
    assert s.tare is not None
    s.retare_settled()
    first = None
    for k in range(60, t.size):
        est = s.update(JointFrame(float(t[k]), q, tau[k]))
        assert s.event is None  # no touch of the press is ever reported
        if est is not None and first is None:
            first = float(t[k])
    assert first is not None and first > 1.6 + 1.0  # one clean 1 s window after the press
    assert s.tare is not None and np.allclose(s.tare, rest, atol=0.2)


def test_the_scenario_re_tares_a_sensor_the_settled_way(spot: RobotModel) -> None:
    class Plain:
        """A user's sensor with only ``retare``."""

        def __init__(self) -> None:
            self.calls = 0
            self.event = None

        def retare(self) -> None:
            self.calls += 1

        def update(self, frame: JointFrame) -> None:
            return None

    s = _detector_sensor(spot.n, SIGMA)
    assert settled_retare(s) == s.retare_settled
    plain = Plain()
    assert settled_retare(plain) == plain.retare
    assert settled_retare(object()) is None
    sim = SimSource(spot, seed=0)
    ex = spot_executor(sim, spot)
    retare = Retare(plain, Dispatcher(builtin_region_map("spot_arm").bind(spot), ex))
    ex.start(ActionSpec("wiggle"), 0.0)
    for k in range(int(6.0 * 60)):
        retare.tick(k / 60, np.zeros(spot.n))
    assert plain.calls == 1 and retare.count == 1
