"""Scripted touch scenarios in the simulator: touches in, estimated regions and actions out.

`run_scenario` plays a `TouchScript` on a `SimSource`: each touch starts once the robot is still
(after its ``pause_s``), or while the previous action runs for ``during_action`` touches. Every
frame goes through the touch sensor in the one per-frame loop (`unitac.runtime.TouchLoop`); its
estimates and touch events go to the `Dispatcher` (`Dispatching` subscribes it to the loop, as
on a real robot: `live_loop`); dispatched actions run in the same simulation
(`SimActionExecutor` streams the action's joint targets to the simulator's controller), so the
robot's own motion reaches the sensor exactly as on a robot.

Two sensors: a trained bundle (`unitac.runtime.TouchSensor`) or `OracleSensor`, which reads the
simulator's ground truth and is only for checking dispatch, never for judging sensing.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from ..errors import UniTacError
from ..robots.model import RobotModel
from ..runtime.estimator import SensorStats
from ..runtime.events import EventConfig, TouchEventDetector
from ..runtime.loop import LoopSensor, TouchLoop
from ..sources.base import Source
from ..sources.sim.source import SimSource
from ..sources.sim.toucher import TouchSpec
from ..types import ContactEstimate, FloatArray, JointFrame, SurfacePoint, TouchEvent
from .actions import ActionSpec
from .dispatch import Decision, Dispatcher
from .franka import PickScene, free_the_blocks, pick_trajectory, set_grasp
from .script import TouchScript, TouchStep
from .spot_sim import spot_trajectory
from .trajectory import JointTrajectory

if TYPE_CHECKING:
    from ..runtime import TouchSensor
    from ..runtime.sensor_options import SensorOptions


class Sensor(Protocol):
    """What the scenario needs of a touch sensor (`TouchSensor` has it; for the loop's stale
    and clock handling also ``taring``, ``reset`` and ``close_touch``: see `loop_sensor`)."""

    event: TouchEvent | None

    def update(self, frame: JointFrame) -> ContactEstimate | None: ...


#: per-frame callback: the frame, its estimate and its touch event (e.g. the web viewer)
Observer = Callable[[JointFrame, ContactEstimate | None, TouchEvent | None], None]


class Retare:
    """After each action, re-tare the touch sensor: once the robot has been still for
    `delay_s` [s], capture new rest torques (the filter and any touch in progress are left to
    run out: clearing the filter restarts it on one unfiltered frame).

    Why: after a motion a standing robot's load spreads differently over its feet (the stance
    is statically indeterminate) and an arm's friction settles elsewhere, so the rest torques
    the sensor subtracts (``tau_minus_tare``) are stale and it would report a touch for good.
    The sensor keeps only a steady tare window (`TouchSensor` ``tare_steady``): the simulated
    stance takes ~1.5 s to settle after a motion, longer than ``delay_s`` + one window, and a
    tare taken during the sway is 3-5 Nm off on the legs, a touch for good; after it the stance
    creeps, slower with time, so the re-tare is `TouchSensor.retare_settled` (a 1 s steady
    window, in 2.1-3.7 s after the motion on the simulated Spot). `pending` is True
    until the new tare is in; the scenario waits for it before the next touch. Sensors without
    ``retare`` (the oracle) are left alone."""

    def __init__(self, sensor: Sensor, dispatcher: Dispatcher, *, delay_s: float = 0.6) -> None:
        self.sensor = sensor
        self.dispatcher = dispatcher
        self.delay_s = delay_s
        self._was_busy = False
        self._idle_since: float | None = None
        self.count = 0

    @property
    def pending(self) -> bool:
        """True from the end of an action until the sensor has its new tare (touch it then and
        the tare is wrong)."""
        return self._was_busy or bool(getattr(self.sensor, "taring", False))

    def tick(self, t: float, q: FloatArray) -> None:
        """Call once per frame, after the frame was processed; t [s], q (n,) [rad]."""
        busy = self.dispatcher.executor.busy(t)
        if busy:
            self._was_busy = True
            self._idle_since = None
            return
        if not self._was_busy:
            return
        if self._idle_since is None:
            self._idle_since = t
        if t - self._idle_since < self.delay_s:
            return
        self._was_busy = False
        self._idle_since = None
        del q
        self._retare()

    def _retare(self) -> None:
        retare = settled_retare(self.sensor)
        if retare is not None:
            retare()
            self.count += 1


def settled_retare(sensor: object) -> Callable[[], None] | None:
    """The sensor's re-tare after a motion: ``retare_settled`` (`TouchSensor`: a longer
    steady window, the stance settles for seconds after a body motion), else ``retare``,
    else None (the oracle needs none)."""
    retare: Callable[[], None] | None = getattr(sensor, "retare_settled", None)
    if retare is None:
        retare = getattr(sensor, "retare", None)
    return retare


class OracleSensor:
    """Touch estimates from the simulator's ground truth: the true contact point, its region
    label (from the touched link and the force direction), probability 1 while the applied
    force exceeds `threshold_n` [N]. For dispatch tests and demos without a bundle only."""

    def __init__(
        self,
        sim: SimSource,
        robot: RobotModel,
        *,
        threshold_n: float = 2.0,
        events: EventConfig | None = None,
    ) -> None:
        self.sim = sim
        self.robot = robot
        self.threshold_n = threshold_n
        self._detector = TouchEventDetector(events)
        self.event: TouchEvent | None = None
        self.taring = False  # the truth needs no tare
        self._frames = 0

    @property
    def stats(self) -> SensorStats:
        """Frames offered (each gives an estimate)."""
        return SensorStats(self._frames, self._frames, 0, 0, 0, 0, 0)

    def reset(self) -> None:
        """Forget the touch (the stream went stale)."""
        self._detector.reset()

    def close_touch(self, t: float) -> TouchEvent | None:
        """End a touch in progress at t [s] (stale stream); None when not touching."""
        return self._detector.close(t)

    def update(self, frame: JointFrame) -> ContactEstimate | None:
        self._frames += 1
        truth = self.sim.last_truth
        label: str | None = None
        p = np.zeros(3)
        prob = 0.0
        if truth.p_base is not None and truth.f_base is not None and truth.link is not None:
            f = float(np.linalg.norm(truth.f_base))
            if f >= self.threshold_n:
                prob = 1.0
                p = truth.p_base.copy()
                rot, pos = self.robot.link_pose(truth.link, frame.q)
                p_link = rot.T @ (p - pos)
                n_link = rot.T @ (
                    -truth.f_base / f
                )  # the scripted force is along the inward normal
                label = self.robot.region_of(truth.link, p_link, n_link)
        self.event = self._detector.update(frame.t, prob, label, p)
        return ContactEstimate(frame.t, p, prob, truth.link, label)


class SimActionExecutor:
    """Runs actions in a `SimSource`: the planner turns an action into a joint trajectory, which
    `update` streams to the controller frame by frame; trajectory events (``grasp:<colour>``,
    ``release:<colour>``) go to `on_event`. Implements the dispatcher's `Executor`.

    dry_run: only report the actions (through `echo`); the robot does not move. planner None
    means dry-run (a robot with no simulated actions)."""

    def __init__(
        self,
        sim: SimSource,
        planner: Callable[[ActionSpec], JointTrajectory] | None,
        *,
        on_event: Callable[[str], None] | None = None,
        on_frame: Callable[[ActionSpec], None] | None = None,
        dry_run: bool = False,
        echo: Callable[[str], None] | None = None,
    ) -> None:
        self.sim = sim
        self.planner = planner
        self.dry_run = dry_run or planner is None
        self.echo = echo
        self.on_event = on_event
        self.on_frame = on_frame
        self.action: ActionSpec | None = None
        #: per-action figures the backend measures (e.g. how high a block was lifted [m])
        self.measured: list[tuple[str, float]] = []
        self.traj: JointTrajectory | None = None
        self.notes: list[str] = []
        self._t0 = -np.inf
        self._events: list[tuple[float, str]] = []

    def start(self, action: ActionSpec, t: float) -> float:
        if self.dry_run or self.planner is None:
            if self.echo is not None:
                self.echo(f"[dry-run] would run {action} at t={t:.2f} s")
            return 0.0
        traj = self.planner(action)
        self.traj = traj
        self.action = action
        self._t0 = t
        self._events = list(traj.events)
        if traj.note and traj.note not in self.notes:
            self.notes.append(traj.note)
        return traj.duration_s

    def busy(self, t: float) -> bool:
        return self.traj is not None and t < self._t0 + self.traj.duration_s

    def update(self, t: float) -> None:
        """Before each simulator frame at time t [s]: send the joint targets of the action."""
        if self.traj is None:
            return
        rel = t - self._t0
        self.sim.set_targets(q_target=self.traj.at(rel), duration_s=0.0)
        while self._events and rel >= self._events[0][0]:
            name = self._events.pop(0)[1]
            if self.on_event is not None:
                self.on_event(name)
        if self.on_frame is not None and self.action is not None:
            self.on_frame(self.action)
        if rel > self.traj.duration_s:
            self.traj = None


def spot_executor(
    sim: SimSource,
    robot: RobotModel,
    *,
    dry_run: bool = False,
    echo: Callable[[str], None] | None = None,
) -> SimActionExecutor:
    """Spot's posture moves on the simulator's standing controller (from its current stand)."""
    stand = sim.config.q_target.copy()
    return SimActionExecutor(
        sim, lambda a: spot_trajectory(robot, a, stand), dry_run=dry_run, echo=echo
    )


def franka_executor(
    sim: SimSource,
    scene: PickScene,
    q_home: FloatArray,
    *,
    dry_run: bool = False,
    echo: Callable[[str], None] | None = None,
) -> SimActionExecutor:
    """FR3 picks in the pick scene; the grasp weld switches on the simulator's model/data.

    `sim` must simulate ``scene.robot``; its hold on the blocks' joints is removed here and the
    robot re-settles at home."""
    if sim.model.nq != scene.model.nq:
        raise UniTacError(
            "the simulator does not run the pick scene: build it with SimSource(scene.robot)"
        )
    free_the_blocks(scene, sim.model)
    sim.set_configuration(-1)
    cache: dict[str, JointTrajectory] = {}

    def plan(a: ActionSpec) -> JointTrajectory:
        colour = a.get_str("colour", "green")
        if colour not in cache:
            cache[colour] = pick_trajectory(scene, colour, q_home)
        return cache[colour]

    top: dict[str, float] = {}

    def on_event(name: str) -> None:
        kind, colour = name.split(":", 1)
        set_grasp(scene, sim.model, sim.data, colour, kind == "grasp")
        if kind == "release":
            lift = top.pop(colour, 0.0) - float(scene.block_home(colour)[2])
            ex.measured.append((f"{colour} block lifted [m]", lift))

    def on_frame(a: ActionSpec) -> None:
        colour = a.get_str("colour", "green")
        z = float(sim.data.xpos[scene.block_body[colour]][2])
        top[colour] = max(top.get(colour, z), z)

    ex = SimActionExecutor(
        sim, plan, on_event=on_event, on_frame=on_frame, dry_run=dry_run, echo=echo
    )
    return ex


#: what one touch came to: the right action (or rightly none), no action where one was asked
#: for, or a wrong action (another region's, or one where none was asked for)
Outcome = Literal["right", "missed", "wrong"]
OUTCOMES: tuple[Outcome, ...] = ("right", "missed", "wrong")


@dataclass(frozen=True)
class TouchOutcome:
    """What happened to one scripted touch.

    label: the sensor's region label at the decision; region: the mapped region;
    action: the dispatched action (None: nothing fired; reason says why); error_m: distance
    between the estimated and the true contact point at the decision [m] (None: no event);
    expect_action: the action of the expected region (None: no action expected); fired: how
    many actions were dispatched during the touch (more than one is a wrong action too);
    confidence: the region probability the decision was taken on (None: not known).
    """

    index: int
    target: str
    expect: str | None
    t_start: float
    t_end: float
    label: str | None
    region: str | None
    action: ActionSpec | None
    reason: str
    error_m: float | None
    during_action: bool
    moving: bool = False
    expect_action: str | None = None
    fired: int = 0
    confidence: float | None = None

    @property
    def expects_action(self) -> bool:
        """Whether an action was asked for: a touch on a mapped region of the robot at rest."""
        return not self.moving and self.expect is not None

    @property
    def outcome(self) -> Outcome:
        """``right``: the expected region's action fired once (or nothing fired where nothing
        was asked for: a touch while the robot moved or settled, or an unmapped one);
        ``missed``: an action was asked for and nothing fired; ``wrong``: any other action, or
        more than one. The same action from a neighbouring region (both lower fronts shift
        onto the haunches) is the right action."""
        if self.fired > 1:
            return "wrong"
        if not self.expects_action:
            return "right" if self.action is None else "wrong"
        if self.action is None:
            return "missed"
        if self.region == self.expect or (
            self.expect_action is not None and str(self.action) == self.expect_action
        ):
            return "right"
        return "wrong"

    @property
    def ok(self) -> bool:
        """The touch went as asked (`outcome` is ``right``)."""
        return self.outcome == "right"

    def line(self, total: int) -> str:
        est = (
            f"{self.label or '-'} ({self.region or 'unmapped'})"
            if self.reason != "no touch event"
            else "no touch event"
        )
        act = str(self.action) if self.action is not None else f"nothing ({self.reason})"
        err = f"{self.error_m * 100:5.1f} cm" if self.error_m is not None else "   -   "
        conf = f"p {self.confidence:4.2f}" if self.confidence is not None else "p   - "
        flag = {"right": "right ", "missed": "MISSED", "wrong": "WRONG "}[self.outcome]
        head = f"{flag} touch {self.index + 1:2d}/{total}  {self.target:<22}"
        return f"{head} est {est:<30} err {err}  {conf}  -> {act}"


@dataclass(frozen=True)
class ScenarioResult:
    """All touches of one scenario; unprompted: actions dispatched outside every touch (each
    one a wrong action nobody asked for)."""

    outcomes: tuple[TouchOutcome, ...]
    decisions: tuple[Decision, ...]
    unprompted: tuple[Decision, ...]
    sim_time_s: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_ok(self) -> int:
        return sum(o.ok for o in self.outcomes)

    @property
    def counts(self) -> dict[str, int]:
        """``right``, ``missed``, ``wrong`` touches (unprompted actions counted as wrong), plus
        ``touches`` and ``unprompted``."""
        out: dict[str, int] = {k: sum(o.outcome == k for o in self.outcomes) for k in OUTCOMES}
        out["wrong"] += len(self.unprompted)
        out["touches"] = len(self.outcomes)
        out["unprompted"] = len(self.unprompted)
        return out

    @property
    def dispatched(self) -> tuple[Decision, ...]:
        return tuple(d for d in self.decisions if d.kind == "dispatched")


class Dispatching:
    """Subscribes a `Dispatcher` to a `TouchLoop`: each frame's estimate and touch event go to
    the dispatcher (`feed`), and so do the loop's own events (``stale``, the ``end`` of a touch
    a stale stream cut, ``clock``); after each action the sensor is re-tared (`Retare`).

    observer: called each frame after the dispatcher with the frame, the estimate (with its
    region probabilities when computed) and the event (with its force and confidence);
    echo: gets each decision as a line. `decisions`: the decisions taken, in order."""

    def __init__(
        self,
        sensor: Sensor,
        dispatcher: Dispatcher,
        *,
        observer: Observer | None = None,
        echo: Callable[[str], None] | None = None,
    ) -> None:
        self.dispatcher = dispatcher
        self.retare = Retare(sensor, dispatcher)
        self.observer = observer
        self.echo = echo
        self.decisions: list[Decision] = []
        self._q: FloatArray | None = None  # joint positions of the last frame [rad]

    def on_frame(
        self, frame: JointFrame, est: ContactEstimate | None, event: TouchEvent | None
    ) -> None:
        est, event, d = feed(self.dispatcher, frame, est, event)
        self._q = frame.q
        if d is not None:
            self._decided(d)
        if self.observer is not None:
            self.observer(frame, est, event)
        self.retare.tick(frame.t, frame.q)

    def on_stream_event(self, event: TouchEvent) -> None:
        if self._q is None:
            return  # no frame yet: no touch to end
        d = self.dispatcher.handle(event, self._q)
        if d is not None:
            self._decided(d)

    def _decided(self, d: Decision) -> None:
        self.decisions.append(d)
        if self.echo is not None:
            self.echo(str(d))


class _SensorAdapter:
    """A `Sensor` with only ``update`` and ``event`` (a test stub, a user's own) as the loop's
    `LoopSensor`: whatever it lacks of taring, reset and close_touch does nothing."""

    def __init__(self, sensor: Sensor) -> None:
        self._s = sensor
        self._frames = 0

    @property
    def event(self) -> TouchEvent | None:
        return self._s.event

    @property
    def taring(self) -> bool:
        return bool(getattr(self._s, "taring", False))

    @property
    def stats(self) -> SensorStats:
        return SensorStats(self._frames, self._frames, 0, 0, 0, 0, 0)

    def update(self, frame: JointFrame) -> ContactEstimate | None:
        self._frames += 1
        return self._s.update(frame)

    def reset(self) -> None:
        reset = getattr(self._s, "reset", None)
        if reset is not None:
            reset()

    def close_touch(self, t: float) -> TouchEvent | None:
        close = getattr(self._s, "close_touch", None)
        return close(t) if close is not None else None


def loop_sensor(sensor: Sensor) -> LoopSensor:
    """`sensor` itself when it has what the loop needs, else an adapter."""
    if all(hasattr(sensor, a) for a in ("taring", "stats", "reset", "close_touch")):
        return sensor  # type: ignore[return-value]
    return _SensorAdapter(sensor)


class _ScenarioRun:
    """The simulation of one scenario: the executor's targets, then a frame, into the loop."""

    def __init__(
        self,
        sim: SimSource,
        sensor: Sensor,
        dispatcher: Dispatcher,
        executor: SimActionExecutor,
        observer: Observer | None,
        clock: Callable[[], float] | None,
        sleep: Callable[[float], None] | None,
    ) -> None:
        self.sim = sim
        self.dispatcher = dispatcher
        self.executor = executor
        self.t = float(sim.data.time)
        #: the true contact point [m] at each decision (by its index), when touched
        self.truth_at: dict[int, FloatArray] = {}
        self._observer = observer
        self._clock = clock
        self._sleep = sleep
        self._wall0 = clock() if clock is not None else 0.0
        self._sim0 = self.t
        self._n0 = 0
        #: one line per fall of the simulated robot (see `_stand_up`)
        self.falls: list[str] = []
        self.sub = Dispatching(sensor, dispatcher, observer=self._observe)
        # the frames arrive on the simulator's clock (stale and clock checks see sim time)
        self.loop = TouchLoop(loop_sensor(sensor), clock=lambda: float(sim.data.time))
        self.loop.subscribe(self.sub)

    def _observe(
        self, frame: JointFrame, est: ContactEstimate | None, ev: TouchEvent | None
    ) -> None:
        if self._observer is not None:
            self._observer(frame, est, ev)
        if self._clock is not None and self._sleep is not None:
            ahead = (frame.t - self._sim0) - (self._clock() - self._wall0)
            if ahead > 0:
                self._sleep(ahead)
        n = len(self.dispatcher.decisions)
        if n > self._n0 and self.sim.last_truth.p_base is not None:
            self.truth_at[n - 1] = self.sim.last_truth.p_base.copy()

    def step(self) -> None:
        self.executor.update(self.t)
        frame = self.sim.step()
        self.t = frame.t
        self._n0 = len(self.dispatcher.decisions)
        self.loop.feed(frame)
        if self.sim.fallen():
            self._stand_up()

    def _stand_up(self) -> None:
        """The simulated robot fell over (its stance controller has no balance control: a leg
        lift on a robot still rocking from a turn tips it over). Lying on its body it senses no
        body touch at all, so every later touch would be missed: note the fall, stand it up
        again, stop the action and re-tare the sensor."""
        action = self.executor.action
        self.falls.append(
            f"the simulated robot fell over at t={self.t:.1f} s"
            + (f" (last action: {action})" if action is not None else "")
            + "; stood up again"
        )
        self.executor.traj = None
        self.sim.stand_up()
        retare = settled_retare(self.sub.retare.sensor)
        if retare is not None:
            retare()

    def run_until(self, cond: Callable[[], bool], limit_s: float) -> None:
        t_stop = self.t + limit_s
        while not cond() and self.t < t_stop:
            self.step()

    def still(self) -> bool:
        t = self.t
        return (
            not self.executor.busy(t)
            and not self.dispatcher.gated(t)
            and not self.sub.retare.pending
        )

    def wait(self, s: float) -> None:
        self.run_until(lambda: False, s)


def run_scenario(
    sim: SimSource,
    sensor: Sensor,
    dispatcher: Dispatcher,
    executor: SimActionExecutor,
    script: TouchScript,
    points: dict[str, SurfacePoint],
    *,
    echo: Callable[[str], None] | None = None,
    observer: Observer | None = None,
    clock: Callable[[], float] | None = None,
    sleep: Callable[[float], None] | None = None,
    tail_s: float = 0.4,
    max_wait_s: float = 30.0,
) -> ScenarioResult:
    """Play `script` (touch targets from `points`, region name -> surface point); see module doc.

    observer: called each frame with the frame, the estimate and the touch event (e.g. the web
    viewer); clock + sleep: pace the simulation to wall time (both given) instead of running
    as fast as it can."""
    run = _ScenarioRun(sim, sensor, dispatcher, executor, observer, clock, sleep)
    windows: list[tuple[float, float]] = []
    moving: list[bool] = []
    run.wait(script.start_s)
    for k, st in enumerate(script.steps):
        if st.during_action:
            run.wait(0.3)
        else:
            run.run_until(run.still, max_wait_s)
            run.wait(st.pause_s)
        target = _target(k, st, points, sim.robot)
        if st.slide_to is not None:
            spec = TouchSpec("slide", st.duration_s, path=(target, st.slide_to), force_n=st.force_n)
        else:
            spec = TouchSpec("press", st.duration_s, target=target, force_n=st.force_n)
        sim.set_script([spec])
        t0 = run.t
        moving.append(executor.busy(t0) or dispatcher.gated(t0))
        run.wait(st.duration_s + tail_s)
        windows.append((t0, run.t))
    run.run_until(run.still, max_wait_s)
    run.wait(0.5)
    decisions = tuple(dispatcher.decisions)
    outcomes, used = _outcomes(script, windows, moving, dispatcher, run.truth_at)
    if echo is not None:
        for o in outcomes:
            echo(o.line(len(script.steps)))
    unprompted = tuple(
        d for i, d in enumerate(decisions) if i not in used and d.kind == "dispatched"
    )
    notes = tuple(executor.notes) + tuple(run.falls)
    return ScenarioResult(tuple(outcomes), decisions, unprompted, run.t, notes)


def _target(
    k: int, st: TouchStep, points: dict[str, SurfacePoint], robot: RobotModel
) -> SurfacePoint:
    """The surface point touch k aims at (its own point, or its region's touch point)."""
    if st.point is not None:
        target = st.point
    else:
        if st.region is None or st.region not in points:
            raise UniTacError(
                f"touch {k + 1}: region {st.region!r} has no touch point; "
                f"regions: [{', '.join(sorted(points))}]"
            )
        target = points[st.region]
    if target.link not in robot.links:
        raise UniTacError(
            f"touch {k + 1}: link {target.link!r} is not touchable; "
            f"links: [{', '.join(robot.links)}]"
        )
    return target


def _outcomes(
    script: TouchScript,
    windows: list[tuple[float, float]],
    moving: list[bool],
    dispatcher: Dispatcher,
    truth_at: dict[int, FloatArray],
) -> tuple[list[TouchOutcome], set[int]]:
    """Each touch's outcome from the decisions taken in its window [t0, t1 + 0.2 s] (by the
    touch's start time), and the indices of the decisions so claimed."""
    decisions = tuple(dispatcher.decisions)
    outcomes: list[TouchOutcome] = []
    used: set[int] = set()
    for k, (st, (t0, t1)) in enumerate(zip(script.steps, windows, strict=True)):
        mine = [
            i
            for i, d in enumerate(decisions)
            if t0 <= (d.t if d.t_touch is None else d.t_touch) <= t1 + 0.2 and i not in used
        ]
        used.update(mine)
        fired = [i for i in mine if decisions[i].kind == "dispatched"]
        first = fired[0] if fired else (mine[0] if mine else None)
        d = decisions[first] if first is not None else None
        err = None
        if first is not None and d is not None and d.point is not None and first in truth_at:
            err = float(np.linalg.norm(d.point - truth_at[first]))
        outcomes.append(
            TouchOutcome(
                index=k,
                target=st.target_name,
                expect=st.expect,
                t_start=t0,
                t_end=t1,
                label=d.label if d else None,
                region=d.region if d else None,
                action=d.action if d and d.kind == "dispatched" else None,
                reason=""
                if d and d.kind == "dispatched"
                else (d.reason if d else "no touch event"),
                error_m=err,
                during_action=st.during_action,
                moving=moving[k],
                expect_action=_expected_action(dispatcher, st.expect),
                fired=len(fired),
                confidence=d.confidence if d else None,
            )
        )
    return outcomes, used


def feed(
    dispatcher: Dispatcher,
    frame: JointFrame,
    est: ContactEstimate | None,
    ev: TouchEvent | None,
) -> tuple[ContactEstimate | None, TouchEvent | None, Decision | None]:
    """One frame's estimate and touch event into the dispatcher.

    Region probabilities are computed only while the dispatcher is deciding a touch (a start
    event, or frames with contact probability >= 0.5 of an undecided touch): idle frames cost
    nothing. Returns the estimate with its ``region_probs`` (when computed), the event with its
    ``force`` (the estimate's) and ``confidence`` (the most probable region's probability),
    and the decision taken (or None)."""
    d: Decision | None = None
    probs = None
    if ev is not None:
        dispatcher.last_probs = None
        d = dispatcher.handle(ev, frame.q)
        probs = dispatcher.last_probs
        force = ev.force if ev.force is not None else (est.force if est is not None else None)
        conf = max(probs.values(), default=0.0) if probs is not None else None
        if force is not None or conf is not None:
            ev = replace(ev, force=force, confidence=conf)
    elif est is not None and est.in_contact >= 0.5 and dispatcher.deciding:
        point = est.decision_point  # the refiner's mode where p_contact is its mean
        probs = dispatcher.confidence.region_probs(point, frame.q, est.region)
        d = dispatcher.observe(
            frame.t, point, est.region, frame.q, probs=probs, contact=est.in_contact
        )
    if probs is not None and est is not None:
        est = replace(est, region_probs=probs)
    return est, ev, d


def _expected_action(dispatcher: Dispatcher, expect: str | None) -> str | None:
    if expect is None or expect not in dispatcher.classifier.map.names:
        return None
    return str(dispatcher.classifier.map.region(expect).action)


def live_loop(
    frames: Iterable[JointFrame] | Source,
    sensor: Sensor,
    dispatcher: Dispatcher,
    *,
    until: Callable[[JointFrame], bool] | None = None,
    duration_s: float | None = None,
    echo: Callable[[str], None] | None = None,
    stale_after: float = 0.5,
    clock: Callable[[], float] = time.perf_counter,
    threaded: bool | None = None,
) -> list[Decision]:
    """The real-robot loop: the frames through the sensor in a `TouchLoop` (so a stalled stream
    gives ``stale`` and a jumping clock ``clock``, as in ``unitac live``), its estimates and
    events to the dispatcher (which runs the actions through its executor), until
    `until(frame)`, `duration_s` [s] of `clock`, or the frames end. Returns the decisions.

    frames: a `Source` (read on a thread unless threaded=False) or frames (read here);
    stale_after: silence [s] that makes the stream stale."""
    loop = TouchLoop(loop_sensor(sensor), clock=clock, stale_after=stale_after)
    sub = loop.subscribe(Dispatching(sensor, dispatcher, echo=echo))
    source = frames if isinstance(frames, Source) else _FrameList(frames)
    loop.run(
        source,
        duration_s=duration_s,
        until=until,
        threaded=isinstance(frames, Source) if threaded is None else threaded,
    )
    return sub.decisions


class _FrameList(Source):
    """Frames already in hand (an iterator or list) as a `Source` of unknown rate."""

    joint_names: tuple[str, ...] = ()
    rate_hz = 0.0

    def __init__(self, frames: Iterable[JointFrame]) -> None:
        self._frames = frames

    def frames(self) -> Iterator[JointFrame]:
        yield from self._frames


#: `SensorOptions.tare_refresh_s` [s] of `calibrated_sensor` (``unitac react``; its
#: ``--tare-refresh S`` sets it): off. A stance keeps creeping at 0.02-0.1 Nm/s for a minute
#: after a body motion, and the refresh (`unitac.runtime.tare.TareRefresh`) takes the tare
#: again from still, untouched windows; but on the tuning seeds it changed 16 of 246 Spot
#: touches with no net gain, three of them to "no touch event", and it follows touches the
#: detector misses (docs/behaviors.md, session 17 H2 and final). The settled re-tare after
#: each action (`settled_retare`) is on.
REACT_REFRESH_S: float | None = None


def calibrated_sensor(
    bundle: str | Path,
    robot: RobotModel,
    frames: Iterator[JointFrame],
    *,
    quiet_s: float = 1.0,
    margin: float = 0.1,
    options: SensorOptions | None = None,
) -> tuple[TouchSensor, EventConfig, float]:
    """A bundle's `TouchSensor` with touch-event thresholds above its own output at rest.

    Reads `quiet_s` [s] of frames of the untouched robot through a first sensor (its tare and
    its contact probability at rest), then returns a sensor with that tare and
    off = max(0.4, rest + margin), on = max(0.6, off + 0.15) (capped below 1), and the
    rest probability (95th percentile). Why: a bundle whose probability at rest sits inside the
    default hysteresis band (0.4..0.6) never ends a touch. options: the sensors' other options
    (default `SensorOptions(tare_refresh_s=REACT_REFRESH_S)`; its ``events`` are replaced by
    the calibrated ones).
    """
    from ..runtime import TouchSensor
    from ..runtime.sensor_options import SensorOptions

    opts = options if options is not None else SensorOptions(tare_refresh_s=REACT_REFRESH_S)
    first = TouchSensor.from_bundle(bundle, robot=robot, options=opts)
    probs: list[float] = []
    t0: float | None = None
    for frame in frames:
        t0 = frame.t if t0 is None else t0
        est = first.update(frame)
        if est is not None:
            probs.append(est.in_contact)
        if frame.t - t0 >= first.tare_s + quiet_s and probs:
            break
    if not probs:
        raise UniTacError(
            f"no estimate in {quiet_s} s of frames: cannot calibrate the touch sensor"
        )
    rest = float(np.percentile(probs, 95))
    off = min(max(0.4, rest + margin), 0.8)
    on = min(max(0.6, off + 0.15), 0.95)
    events = EventConfig(on=on, off=off)
    sensor = TouchSensor.from_bundle(
        bundle, robot=robot, tare=first.tare, options=replace(opts, events=events)
    )
    return sensor, events, rest
