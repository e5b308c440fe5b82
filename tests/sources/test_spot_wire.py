"""The real bosdyn-client against the local fake Spot (gRPC over TLS on 127.0.0.1): login, time
sync, the joint-state stream (order checks, fallback to polling), errors as one line."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("bosdyn.client", reason="needs the spot extra")

from unitac.errors import SourceError
from unitac.sources.spot import SpotSource, split_address
from unitac.sources.spot_stream import SpotStreamSource, open_spot_source


def _take(src: Any, n: int) -> list[Any]:
    it = src.frames()
    out = [next(it) for _ in range(n)]
    src.close()
    return out


def test_stream_gives_frames_in_model_order_on_the_robot_clock(fake_spot: Any, spot: Any) -> None:
    notes: list[str] = []
    src = open_spot_source(spot, fake_spot.address, rate_hz=60.0, echo=notes.append)
    assert isinstance(src, SpotStreamSource) and not notes
    assert src.reported == spot.joint_names
    frames = _take(src, 6)
    t = np.array([f.t for f in frames])
    # robot clock: the fake's clock runs 1000 s ahead of this one (time sync reports it)
    import time

    assert abs(t[0] - (time.time() + 1000.0)) < 30.0
    # decimated from the 300 Hz stream (sim time) to 60 Hz
    np.testing.assert_allclose(np.diff(t), 1 / 60.0, atol=1.5 / 300.0)
    assert fake_spot.spot.record.stream_messages >= 5 * 5  # five messages a kept frame
    # standing Spot: hips near 0, knees bent negative (model order, not the wire's)
    q = frames[-1].q
    knees = [spot.joint_names.index(n) for n in ("fl.kn", "fr.kn", "hl.kn", "hr.kn")]
    assert np.all(q[knees] < -0.5)
    assert src.metadata()["mode"] == "stream"


def test_stream_carries_a_scripted_touch(fake_spot: Any, spot: Any) -> None:
    from unitac.sources.sim.toucher import TouchSpec

    src = open_spot_source(spot, fake_spot.address, rate_hz=60.0)
    it = src.frames()
    rest = np.mean([next(it).tau for _ in range(10)], axis=0)
    p = spot.sample_surface(1, rng=np.random.default_rng(0), links=["arm_link_wr1"])[0]
    with fake_spot.spot.lock:
        fake_spot.spot.sim.set_script([TouchSpec("press", 2.0, target=p, force_n=30.0)])
    taus = [next(it).tau for _ in range(40)]
    src.close()
    arm = [i for i, n in enumerate(spot.joint_names) if n.startswith("arm0")]
    change = max(float(np.abs(t - rest)[arm].max()) for t in taus)
    assert change > 1.0  # a 30 N press on the wrist loads the arm joints by Nm


def test_a_stream_in_another_order_is_refused(
    spot_sim: Any, spot: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from spot_server import FakeSpot, FakeSpotServer

    names = list(spot.joint_names)
    # the legs' joints one place off (hx, hy, kn -> hy, kn, hx): a robot bug. (A left-right swap
    # of two legs is not caught: a standing Spot's legs are near mirror images.)
    swapped = [names[(i + 1) % 12] for i in range(12)] + names[12:]
    with FakeSpotServer(FakeSpot(spot_sim, stream_order=swapped)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        src = open_spot_source(spot, srv.address)
        try:
            with pytest.raises(SourceError, match="stream order does not match the robot's named"):
                _take(src, 2)
        finally:
            src.close()  # a call left open is destroyed half-way through interpreter shutdown


@pytest.mark.parametrize(
    ("knobs", "why"),
    [
        ({"stream": False}, "the directory lists no 'robot-state-streaming' service"),
        ({"licensed": {"choreography": True, "robot-state-streaming": False}}, "PERMISSION_DENIED"),
    ],
)
def test_no_stream_falls_back_to_polling(
    spot_sim: Any, spot: Any, monkeypatch: pytest.MonkeyPatch, knobs: Any, why: str
) -> None:
    from spot_server import FakeSpot, FakeSpotServer

    with FakeSpotServer(FakeSpot(spot_sim, **knobs)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        notes: list[str] = []
        src = open_spot_source(spot, srv.address, rate_hz=60.0, echo=notes.append)
        assert isinstance(src, SpotSource)
        assert len(notes) == 1 and why in notes[0] and "polling at 60 Hz" in notes[0]
        frames = _take(src, 3)
        assert frames[-1].q.shape == (19,) and srv.spot.record.state_reads >= 3
        with pytest.raises(SourceError, match="has no joint-state stream"):
            open_spot_source(spot, srv.address, stream="on")


def test_polling_when_asked(fake_spot: Any, spot: Any) -> None:
    src = open_spot_source(spot, fake_spot.address, stream="off")
    assert isinstance(src, SpotSource)
    assert _take(src, 2)[0].q.shape == (19,)
    assert fake_spot.spot.record.stream_messages == 0


def test_login_errors_are_one_line(
    fake_spot: Any, spot: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BOSDYN_CLIENT_PASSWORD", "wrong")
    with pytest.raises(SourceError) as ei:
        open_spot_source(spot, fake_spot.address)
    msg = str(ei.value)
    assert "\n" not in msg and "InvalidLoginError" in msg and "BOSDYN_CLIENT_PASSWORD" in msg
    monkeypatch.delenv("BOSDYN_CLIENT_USERNAME")
    with pytest.raises(SourceError, match="set BOSDYN_CLIENT_USERNAME and BOSDYN_CLIENT_PASSWORD"):
        open_spot_source(spot, fake_spot.address)


def test_a_robot_whose_certificate_is_not_trusted_is_refused(
    fake_spot: Any, spot: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    # without UNITAC_SPOT_ROOT_CERT the client trusts only Boston Dynamics' root
    monkeypatch.delenv("UNITAC_SPOT_ROOT_CERT")
    import bosdyn.client.robot as bot

    monkeypatch.setattr(bot.Robot, "_DEFAULT_RPC_TIMEOUT", 2.0, raising=False)
    with pytest.raises(SourceError) as ei:
        open_spot_source(spot, fake_spot.address)
    assert "\n" not in str(ei.value) and "cannot log in to Spot" in str(ei.value)


def test_split_address() -> None:
    assert split_address("192.168.80.3") == ("192.168.80.3", None)
    assert split_address("127.0.0.1:50051") == ("127.0.0.1", 50051)
    with pytest.raises(SourceError, match="port 'x' is not a number"):
        split_address("spot:x")
