"""``collect``, ``live`` and ``react`` with ``--source spot --host 127.0.0.1:PORT``: the real
bosdyn-client end to end against the fake Spot (tests/sources/spot_server), and Choreography
(licence, lease, upload, execute on the robot's clock) over the wire."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("bosdyn.client", reason="needs the spot extra")

from bosdyn.api.spot import choreography_sequence_pb2 as cs

from unitac.behaviors.actions import ActionSpec
from unitac.behaviors.spot import (
    START_DELAY_S,
    SpotActionError,
    SpotChoreographyExecutor,
    SpotSession,
)
from unitac.cli import main
from unitac.models import TrainOptions, train
from unitac.models.synthetic import synthetic_frames
from unitac.robots import MarkerSet


@pytest.fixture(scope="module")
def spot_bundle(spot: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny bundle for spot_arm (two epochs on planted contacts): wiring, not accuracy."""
    torch = pytest.importorskip("torch", reason="training needs the train extra")

    torch.set_num_threads(1)
    rng = np.random.default_rng(3)
    pts = [spot.sample_surface(1, rng=rng, links=[lk])[0] for lk in ("body", "arm_link_wr1")]
    markers = MarkerSet.from_points("spot_arm", "test", pts)
    frames = synthetic_frames(spot, pts, n_configurations=2, frames_per_episode=10, seed=3)
    opts = TrainOptions(epochs=2, seed=0, surface_points=100)
    b = train("unitac", frames, robot=spot, markers=markers, options=opts)
    # react acts only with a calibrated bundle (issue 11): errors on other planted touches
    from unitac.runtime.confidence import measure_calibration

    held = synthetic_frames(spot, pts, n_configurations=1, frames_per_episode=10, seed=4)
    measure_calibration(b, held, robot=spot, skip_s=0.0, k=4).store(b)
    out: Path = b.save(tmp_path_factory.mktemp("spot_bundle") / "unitac")
    return out


def test_collect_records_from_the_fake_spot(
    fake_spot: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("\n" * 20))  # Enter at every prompt
    out = tmp_path / "ds"
    argv = ["collect", "--robot", "spot_arm", "--source", "spot", "--host", fake_spot.address]
    argv += ["--protocol", "quick", "--configurations", "1", "--only-markers", "1"]
    argv += ["--duration", "0.3", "--out", str(out), "--no-progress", "--quiet"]
    assert main(argv) == 0
    meta = json.loads((out / "dataset.json").read_text())
    assert "spot" in json.dumps(meta)
    import pyarrow.parquet as pq

    eps = sorted((out / "episodes").glob("*.parquet"))
    assert len(eps) == 2  # no-contact + marker 1
    table = pq.read_table(eps[0])
    assert table.num_rows >= 10
    assert fake_spot.spot.record.stream_messages > 0  # it streamed, not polled


def test_live_runs_on_the_fake_spot(
    fake_spot: Any, spot_bundle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["live", "--robot", "spot_arm", "--source", "spot", "--host", fake_spot.address]
    argv += ["--bundle", str(spot_bundle), "--seconds", "1.0", "--tare", "0.3"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "unitac live: spot_arm" in text
    assert fake_spot.spot.record.stream_messages > 50


def test_react_runs_choreography_on_the_fake_spot(
    fake_spot: Any, spot_bundle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["react", "--robot", "spot_arm", "--source", "spot", "--host", fake_spot.address]
    argv += ["--bundle", str(spot_bundle), "--duration", "1.5"]
    code = main(argv)
    text = capsys.readouterr()
    assert code == 0, text.err
    rec = fake_spot.spot.record
    assert ["choreography"] in rec.feature_queries  # the licence was checked
    assert rec.leases[0] == "acquire" and rec.leases[-1] == "return"  # lease handed back
    assert "unitac react: spot_arm at 127.0.0.1" in text.out


def test_executor_over_the_wire_dances_on_the_robot_clock(fake_spot: Any) -> None:
    with SpotSession(fake_spot.address) as (robot, client):
        ex = SpotChoreographyExecutor(robot, client)
        t_local = time.time()
        d = ex.start(ActionSpec("turn_on_forehand", {"direction": "right"}), t=0.0)
        assert ex.busy(0.0)
    rec = fake_spot.spot.record
    (seq,) = rec.uploaded
    assert [m.type for m in seq.moves] == ["turn_2step"]
    (req,) = rec.executed
    assert req.choreography_sequence_name == "unitac_turn_on_forehand"
    start = req.start_time.seconds + req.start_time.nanos * 1e-9
    # local now + the SDK example's margin, converted to the robot's clock (1000 s ahead)
    assert start == pytest.approx(t_local + START_DELAY_S + 1000.0, abs=1.0)
    assert d == pytest.approx(START_DELAY_S + 8 * 60 / 400)
    assert rec.leases[0] == "acquire" and rec.leases[-1] == "return"


@pytest.mark.parametrize(
    ("knobs", "message"),
    [
        ({"licensed": {"choreography": False}}, r"not licensed for Choreography"),
        ({"estopped": True}, r"is e-stopped"),
    ],
)
def test_session_refusals_are_one_line(
    spot_sim: Any, monkeypatch: pytest.MonkeyPatch, knobs: Any, message: str
) -> None:
    from spot_server import FakeSpot, FakeSpotServer

    with FakeSpotServer(FakeSpot(spot_sim, **knobs)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with pytest.raises(SpotActionError, match=message) as ei, SpotSession(srv.address):
            pass
        assert "\n" not in str(ei.value)
        assert srv.spot.record.executed == []


def test_a_refused_execute_is_one_line(spot_sim: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from spot_server import FakeSpot, FakeSpotServer

    spot = FakeSpot(
        spot_sim, refuse_execute=cs.ExecuteChoreographyResponse.STATUS_ROBOT_COMMAND_ISSUES
    )
    with FakeSpotServer(spot) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with SpotSession(srv.address) as (robot, client):
            ex = SpotChoreographyExecutor(robot, client)
            with pytest.raises(SpotActionError) as ei:
                ex.start(ActionSpec("sit"), t=0.0)
    msg = str(ei.value)
    assert (
        msg.startswith("Spot did not run 'unitac_sit': RobotCommandIssuesError") and "\n" not in msg
    )
    assert spot.record.leases[-1] == "return"


def test_a_robot_without_a_move_the_actions_use_is_refused(
    spot_sim: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import spot_server
    from spot_server import FakeSpot, FakeSpotServer

    monkeypatch.setattr(
        spot_server, "MOVES", {k: v for k, v in spot_server.MOVES.items() if k != "turn_2step"}
    )
    with FakeSpotServer(FakeSpot(spot_sim)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with (
            pytest.raises(SpotActionError, match=r"does not know the moves \['turn_2step'\]"),
            SpotSession(srv.address),
        ):
            pass


def test_power_on_over_the_wire(spot_sim: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from bosdyn.api import power_pb2
    from spot_server import FakeSpot, FakeSpotServer

    spot = FakeSpot(spot_sim, powered=False)
    with FakeSpotServer(spot) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with SpotSession(srv.address) as (robot, client):
            ex = SpotChoreographyExecutor(robot, client)
            with pytest.raises(SpotActionError, match="motors are off: power on"):
                ex.check_ready()
            robot.power_on(timeout_sec=5)  # PowerClient over the wire, with our lease
            ex.check_ready()
    assert spot.record.power == [power_pb2.PowerCommandRequest.REQUEST_ON_MOTORS]


def test_a_touch_on_the_streamed_spot_makes_it_dance(fake_spot: Any, spot: Any) -> None:
    """The whole real-robot path over the wire: the simulated Spot is touched on the top, the
    stream carries it, the dispatcher maps it to its region, and the action's sequence is
    uploaded and executed on the fake robot. The sensor is the simulator's ground truth (the
    oracle), so this checks the wiring, not the learned sensor."""
    from unitac.behaviors.dispatch import Dispatcher
    from unitac.behaviors.regions import builtin_region_map
    from unitac.behaviors.scenario import OracleSensor, live_loop
    from unitac.behaviors.script import region_touch_points
    from unitac.sources.sim.toucher import TouchSpec
    from unitac.sources.spot_stream import SpotStreamSource, open_spot_source

    sim = fake_spot.spot.sim
    classifier = builtin_region_map("spot_arm").bind(spot)
    point = region_touch_points(classifier, sim.config.q_target)["top_middle"]
    with SpotSession(fake_spot.address) as (robot, client):
        executor = SpotChoreographyExecutor(robot, client)
        source = open_spot_source(spot, fake_spot.address, rate_hz=60.0)
        assert isinstance(source, SpotStreamSource)
        with fake_spot.spot.lock:
            sim.set_script(
                [TouchSpec("none", 0.3), TouchSpec("press", 1.5, target=point, force_n=25.0)]
            )
        dispatcher = Dispatcher(classifier, executor)
        n = [0]

        def until(_frame: Any) -> bool:
            n[0] += 1
            return bool(executor.sent) or n[0] > 400

        decisions = live_loop(source.frames(), OracleSensor(sim, spot), dispatcher, until=until)
        source.close()
    assert [(d.kind, d.region) for d in decisions if d.kind == "dispatched"] == [
        ("dispatched", "top_middle")
    ]
    rec = fake_spot.spot.record
    assert [s.name for s in rec.uploaded] == ["unitac_lie_down"]
    assert [r.choreography_sequence_name for r in rec.executed] == ["unitac_lie_down"]
