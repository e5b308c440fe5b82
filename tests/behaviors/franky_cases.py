"""The real FR3 pick through franky, against fakes checked on franky's real signatures.

Runs in its own interpreter (test_franky_pick.py): franky cannot load beside pylibfranka.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import franky
import numpy as np
import pytest
from franky_fake import FakeGripper, FakeRobot, check_call

from unitac import load_robot
from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.franka import FrankaActionError, build_pick_scene, tcp_pose
from unitac.behaviors.franka_robot import (
    BlockCalibration,
    BlockPose,
    FrankyPickExecutor,
    GripperSettings,
    block_pose_at,
    load_block_calibration,
    pick_steps,
    record_blocks,
    save_block_calibration,
)
from unitac.errors import ConfigError, SourceError


def _cal(scene: Any, fr3: Any) -> BlockCalibration:
    # a red block 3 cm off the simulated table's spot, turned by 0.3 rad
    pose = BlockPose(scene.block_home("red") + np.array([0.03, -0.02, 0.0]), 0.3)
    return BlockCalibration({"red": pose}, GripperSettings(grasp_width=0.048, force=15.0))


def _run(ex: FrankyPickExecutor, limit: int = 500) -> int:
    n = 0
    while ex.busy(0.0):
        n += 1
        assert n < limit, "pick never finished"
    return n


def test_checker_refuses_wrong_franky_calls() -> None:
    motion = franky.JointWaypointMotion([franky.JointWaypoint(franky.JointState(np.zeros(7)))])
    check_call(franky.Robot.move, (motion,), {"asynchronous": True})
    with pytest.raises(AssertionError, match="matches no overload"):
        check_call(franky.Robot.move, (motion,), {"async_": True})
    with pytest.raises(AssertionError, match="missing"):
        check_call(franky.Gripper.grasp_async, (0.05, 0.05), {})
    with pytest.raises(AssertionError, match="wrong type"):
        check_call(franky.Robot.move, ("not a motion",), {})


def test_pick_runs_through_franky_async_and_the_gripper(scene: Any, fr3: Any) -> None:
    robot, grip = FakeRobot(fr3.home), FakeGripper()
    cal = _cal(scene, fr3)
    ex = FrankyPickExecutor(scene, fr3.home, robot, grip, cal, dynamics=0.2, franky=franky)
    dur = ex.start(ActionSpec("pick_block", {"colour": "red"}), 0.0)
    assert dur > 5.0
    assert ex.busy(0.0)
    _run(ex)
    kinds = [c[0] for c in grip.calls]
    assert kinds == ["move_async", "grasp_async", "move_async"]
    assert grip.calls[1][1] == (0.048, 0.05, 15.0, 0.01, 0.01)  # width, speed, force, eps
    moves = [c for c in robot.calls if c[0] == "move"]
    assert len(moves) == 3 and all(c[2] == {"asynchronous": True} for c in moves)
    # the grasp motion ends with the TCP at the calibrated block pose, hand yawed as recorded
    q_grasp = np.asarray(robot.motions[0].waypoints[-1].target.position)
    r, p = tcp_pose(scene, q_grasp)
    np.testing.assert_allclose(p, cal.blocks["red"].p_base, atol=2e-4)
    assert np.arctan2(r[1, 0], r[0, 0]) == pytest.approx(0.3, abs=2e-3)
    assert r[2, 2] == pytest.approx(-1.0, abs=1e-3)  # pointing down
    # each waypoint takes at least its planned time, at the dynamics factor asked for
    wp = robot.motions[0].waypoints
    assert [w.minimum_time.to_msec() for w in wp] == [1600, 1000]
    assert robot.motions[0].relative_dynamics_factor.velocity == pytest.approx(0.2)
    np.testing.assert_allclose(robot.q, fr3.home, atol=1e-9)  # home again
    assert not ex.busy(0.0)


def test_failed_grasp_opens_and_goes_home_without_lifting(scene: Any, fr3: Any) -> None:
    robot, grip = FakeRobot(fr3.home), FakeGripper(grasp_ok=False)
    ex = FrankyPickExecutor(scene, fr3.home, robot, grip, _cal(scene, fr3), franky=franky)
    ex.start(ActionSpec("pick_block", {"colour": "red"}), 0.0)
    _run(ex)
    assert [c[0] for c in grip.calls] == ["move_async", "grasp_async", "move_async"]
    assert len(robot.motions) == 2  # to the grasp, then home: no lift
    np.testing.assert_allclose(robot.q, fr3.home, atol=1e-9)
    assert any("grasp failed" in line for line in ex.log)


def test_a_reflex_stops_the_run_with_one_line(scene: Any, fr3: Any) -> None:
    robot, grip = FakeRobot(fr3.home, fail_on_motion=0), FakeGripper()
    ex = FrankyPickExecutor(scene, fr3.home, robot, grip, _cal(scene, fr3), franky=franky)
    ex.start(ActionSpec("pick_block", {"colour": "red"}), 0.0)
    with pytest.raises(FrankaActionError, match=r"FR3 stopped during 'arm to grasp:red'.*reflex"):
        _run(ex)
    assert not ex.busy(0.0)


def test_close_stops_a_running_motion(scene: Any, fr3: Any) -> None:
    robot, grip = FakeRobot(fr3.home, motion_polls=100), FakeGripper()
    ex = FrankyPickExecutor(scene, fr3.home, robot, grip, _cal(scene, fr3), franky=franky)
    ex.start(ActionSpec("pick_block", {"colour": "red"}), 0.0)
    for _ in range(5):
        ex.busy(0.0)
    ex.close()
    assert robot.calls[-1][0] == "stop" and not ex.busy(0.0)


def test_uncalibrated_colour_is_refused(scene: Any, fr3: Any) -> None:
    ex = FrankyPickExecutor(
        scene, fr3.home, FakeRobot(fr3.home), FakeGripper(), _cal(scene, fr3), franky=franky
    )
    with pytest.raises(FrankaActionError, match=r"no calibrated pose for the green block.*red"):
        ex.start(ActionSpec("pick_block", {"colour": "green"}), 0.0)


def test_pick_steps_split_at_the_gripper_events(scene: Any, fr3: Any) -> None:
    ex = FrankyPickExecutor(
        scene, fr3.home, FakeRobot(fr3.home), FakeGripper(), _cal(scene, fr3), franky=franky
    )
    steps = pick_steps(ex.plan(ActionSpec("pick_block", {"colour": "red"})))
    assert [s.kind for s in steps] == ["open", "arm", "grasp", "arm", "open", "arm"]
    assert [len(s.rows) for s in steps if s.kind == "arm"] == [2, 2, 2]  # holds dropped


def test_record_save_load_roundtrip(scene: Any, fr3: Any, tmp_path: Path) -> None:
    cal0 = _cal(scene, fr3)
    q_red = ex_q = (
        FrankyPickExecutor(scene, fr3.home, FakeRobot(fr3.home), FakeGripper(), cal0, franky=franky)
        .plan(ActionSpec("pick_block", {"colour": "red"}))
        .q[2]
    )
    del ex_q
    prompts: list[str] = []
    cal = record_blocks(lambda: q_red, scene, ["red"], ask=lambda s: prompts.append(s) or "")
    assert "red block" in prompts[0]
    np.testing.assert_allclose(cal.blocks["red"].p_base, cal0.blocks["red"].p_base, atol=2e-4)
    assert cal.blocks["red"].yaw == pytest.approx(0.3, abs=2e-3)
    out = tmp_path / "blocks.yaml"
    save_block_calibration(cal, out)
    back = load_block_calibration(out)
    np.testing.assert_allclose(back.blocks["red"].p_base, cal.blocks["red"].p_base, atol=1e-5)
    save_block_calibration(cal, out)  # our own file: replaced
    other = tmp_path / "notes.yaml"
    other.write_text("hello: 1\n")
    with pytest.raises(ConfigError, match="not a block calibration this tool wrote"):
        save_block_calibration(cal, other)
    assert other.read_text() == "hello: 1\n"
    assert block_pose_at(scene, q_red).yaw == pytest.approx(0.3, abs=2e-3)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("blocks: {blue: {p_base: [0.4, 0, 0.03]}}", r"blocks: unknown colours \['blue'\]"),
        ("blocks: {red: {p_base: [0.4, 0]}}", r"blocks.red: p_base must be 3 numbers"),
        ("blocks: {red: {p_base: [2.0, 0, 0.03]}}", r"blocks.red: .*out of the FR3's reach"),
        ("robot: spot_arm\nblocks: {red: {p_base: [0.4, 0, 0.03]}}", r"robot: is for robot"),
        (
            "blocks: {red: {p_base: [0.4, 0, 0.03]}}\ngripper: {force: 500}",
            r"force: must be a number in \[1.0, 70.0\]",
        ),
        ("blocks: {red: {p_base: [0.4, 0, 0.03]}}\ngripper: {grip: 1}", r"unknown keys \['grip'\]"),
        ("format: other\nblocks: {}", r"format: format is 'other'"),
    ],
)
def test_calibration_errors_name_file_and_field(tmp_path: Path, text: str, match: str) -> None:
    f = tmp_path / "b.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match) as ei:
        load_block_calibration(f)
    assert str(f) in str(ei.value)


def test_open_robot_passes_realtime_to_franky(monkeypatch: pytest.MonkeyPatch) -> None:
    from unitac.sources.franka import open_robot

    seen: list[Any] = []
    real_init = franky.Robot.__init__

    def fake_robot(host: str, **kw: Any) -> Any:
        check_call(real_init, (host,), kw)
        seen.append(kw["realtime_config"])
        if kw["realtime_config"] == franky.RealtimeConfig.Enforce:
            raise franky.RealtimeException("libfranka: Running kernel does not have realtime")
        return "handle"

    monkeypatch.setattr(franky, "Robot", fake_robot)
    assert open_robot("172.16.0.2", "franky", realtime="ignore") == ("franky", "handle")
    with pytest.raises(SourceError, match=r"without a realtime kernel.*--realtime ignore"):
        open_robot("172.16.0.2", "franky", realtime="enforce")
    assert seen == [franky.RealtimeConfig.Ignore, franky.RealtimeConfig.Enforce]


class StubSensor:
    """Touches on a schedule (frame index ranges), at a fixed base-frame point; counts re-tares.

    Stands in for the trained sensor so this test checks the wiring of the real pick: gating
    while the arm moves and the re-tare after it."""

    def __init__(self, point: np.ndarray, touches: list[tuple[int, int]]) -> None:
        self.point, self.touches = point, touches
        self.k = -1
        self.event: Any = None
        self.retares: list[int] = []
        self.taring = False

    def update(self, frame: Any) -> Any:
        from unitac.types import ContactEstimate, TouchEvent

        self.k += 1
        on = any(a <= self.k < b for a, b in self.touches)
        was = any(a <= self.k - 1 < b for a, b in self.touches)
        self.event = None
        if on and not was:
            self.event = TouchEvent("start", frame.t, "red_button", self.point)
        elif was and not on:
            self.event = TouchEvent("end", frame.t, None, None)
        return ContactEstimate(frame.t, self.point, 1.0 if on else 0.0)

    def retare(self) -> None:
        self.retares.append(self.k)


def test_live_loop_runs_the_pick_gates_touches_and_retares(scene: Any, fr3: Any) -> None:
    from unitac.behaviors.dispatch import Dispatcher
    from unitac.behaviors.regions import builtin_region_map
    from unitac.behaviors.scenario import live_loop
    from unitac.behaviors.script import region_touch_points
    from unitac.sources._polling import FakeClock
    from unitac.sources.franka import FrankaSource

    robot, grip = FakeRobot(fr3.home, motion_polls=20), FakeGripper()
    clock = FakeClock()
    # one connection: the source reads franky's Robot.state, the executor moves the same Robot
    source = FrankaSource(fr3, handle=robot, rate_hz=30.0, clock=clock)
    ex = FrankyPickExecutor(scene, fr3.home, robot, grip, _cal(scene, fr3), franky=franky)
    classifier = builtin_region_map("fr3").bind(fr3)
    sp = region_touch_points(classifier, fr3.home)["red_button"]
    p_red = fr3.point_base(sp.link, sp.p_link, fr3.home)
    # a touch on the red button (frames 10-30), another while the arm moves (60-80)
    sensor = StubSensor(p_red, [(10, 30), (60, 80)])
    dispatcher = Dispatcher(classifier, ex)
    decisions = live_loop(
        source.frames(), sensor, dispatcher, until=lambda f: sensor.k >= 400, clock=clock
    )  # the loop's stale check on the source's (fake) clock
    kinds = [(d.kind, d.reason) for d in decisions]
    assert kinds == [("dispatched", ""), ("ignored", "busy")]
    assert len(robot.motions) == 3 and not ex.busy(0.0)
    assert len(sensor.retares) == 1 and sensor.retares[0] > 80  # once, after the pick


# -- the CLI on a "real" FR3: franky's Robot and Gripper replaced by the recording fakes --------
class SimFrankyRobot(FakeRobot):
    """A FakeRobot whose ``state`` is the simulated FR3 (joint positions and measured torques),
    constructed like ``franky.Robot(fci_hostname, realtime_config=...)`` (checked)."""

    instances: list[SimFrankyRobot] = []  # noqa: RUF012 - the test reads what react built

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        check_call(REAL_ROBOT_INIT, args, kwargs)
        from unitac.sources.sim.source import SimSource

        fr3 = load_robot("fr3")
        super().__init__(fr3.home)
        self.init = (args, kwargs)
        self.sim = SimSource(fr3, seed=0)
        SimFrankyRobot.instances.append(self)

    @property
    def state(self) -> Any:
        fr = self.sim.step()
        return type("S", (), {"q": fr.q, "tau_J": fr.tau, "tau_ext_hat_filtered": np.zeros(7)})


REAL_ROBOT_INIT = franky.Robot.__init__
REAL_GRIPPER_INIT = franky.Gripper.__init__


class CheckedGripper(FakeGripper):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        check_call(REAL_GRIPPER_INIT, args, kwargs)
        super().__init__()


@pytest.fixture(scope="module")
def fr3_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny FR3 bundle (two epochs on planted contacts): for the wiring, not accuracy."""
    import importlib

    import torch

    from unitac.robots import MarkerSet

    synth = importlib.import_module("unitac.models.synthetic")
    train_mod = importlib.import_module("unitac.models.train")  # the package re-exports train()
    torch.set_num_threads(1)
    fr3 = load_robot("fr3")
    rng = np.random.default_rng(5)
    pts = [fr3.sample_surface(1, rng=rng, links=[lk])[0] for lk in ("fr3_link2", "fr3_link4")]
    markers = MarkerSet.from_points("fr3", "test", pts)
    frames = synth.synthetic_frames(fr3, pts, n_configurations=2, frames_per_episode=10, seed=5)
    opts = train_mod.TrainOptions(epochs=2, seed=0, surface_points=100, augment=500)
    b = train_mod.train("unitac", frames, robot=fr3, markers=markers, options=opts)
    # react acts only with a calibrated bundle (issue 11): its errors on touches it did not
    # train on (here: other seeded planted contacts)
    from unitac.runtime.confidence import measure_calibration

    held = synth.synthetic_frames(fr3, pts, n_configurations=1, frames_per_episode=10, seed=6)
    measure_calibration(b, held, robot=fr3, skip_s=0.0, k=4).store(b)
    out: Path = b.save(tmp_path_factory.mktemp("fr3_bundle") / "unitac")
    return out


def test_react_runs_fr3_without_dry_run(
    fr3_bundle: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, scene: Any, fr3: Any
) -> None:
    from unitac.cli import main

    monkeypatch.setattr(franky, "Robot", SimFrankyRobot)
    monkeypatch.setattr(franky, "Gripper", CheckedGripper)
    blocks = tmp_path / "blocks.yaml"
    save_block_calibration(_cal(scene, fr3), blocks)
    argv = ["react", "--robot", "fr3", "--source", "franka", "--host", "172.16.0.2"]
    argv += ["--bundle", str(fr3_bundle), "--blocks", str(blocks), "--duration", "0.5"]
    SimFrankyRobot.instances.clear()
    assert main(argv) == 0
    (bot,) = SimFrankyRobot.instances  # one connection: the source and the pick share it
    assert bot.init == (("172.16.0.2",), {"realtime_config": franky.RealtimeConfig.Enforce})
    assert not bot.motions  # untouched: nothing moved
    assert main([*argv, "--realtime", "ignore"]) == 0
    assert SimFrankyRobot.instances[-1].init[1] == {"realtime_config": franky.RealtimeConfig.Ignore}
    with pytest.raises(SystemExit):
        main(["react", "--robot", "fr3", "--source", "franka", "--realtime", "soft"])


def test_react_fr3_needs_the_block_calibration(fr3_bundle: Path, capsys: Any) -> None:
    from unitac.cli import main

    argv = ["react", "--robot", "fr3", "--source", "franka", "--host", "172.16.0.2"]
    assert main([*argv, "--bundle", str(fr3_bundle)]) == 2
    err = capsys.readouterr().err
    assert "need --blocks YAML" in err and "unitac blocks" in err


def test_franka_blocks_records_by_guiding(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    from unitac.cli import main

    monkeypatch.setattr(franky, "Robot", SimFrankyRobot)
    monkeypatch.setattr("builtins.input", lambda prompt="": "")
    out = tmp_path / "blocks.yaml"
    argv = ["blocks", "--host", "172.16.0.2", "--out", str(out), "--backend", "franky"]
    assert main([*argv, "--colours", "red,green"]) == 0
    cal = load_block_calibration(out)
    assert sorted(cal.blocks) == ["green", "red"]
    # the simulated arm stood at home: both poses are the TCP at home
    _, p_home = tcp_pose(build_pick_scene(load_robot("fr3")), load_robot("fr3").home)
    np.testing.assert_allclose(cal.blocks["red"].p_base, p_home, atol=5e-3)
    assert SimFrankyRobot.instances[-1].init[1] == {"realtime_config": franky.RealtimeConfig.Ignore}
    assert "2 block poses written" in capsys.readouterr().out


def test_a_pick_only_starts_from_home(scene: Any, fr3: Any) -> None:
    away = fr3.home.copy()
    away[3] += 0.2
    ex = FrankyPickExecutor(
        scene, fr3.home, FakeRobot(away), FakeGripper(), _cal(scene, fr3), franky=franky
    )
    with pytest.raises(FrankaActionError, match=r"not at its home posture \(joint 4 is 0.20 rad"):
        ex.check_at_home()
    FrankyPickExecutor(
        scene, fr3.home, FakeRobot(fr3.home), FakeGripper(), _cal(scene, fr3), franky=franky
    ).check_at_home()
