"""A Spot connection that is refused after login stops the client's background threads.

bosdyn-client starts a token-refresh thread at login and a time-sync thread at the first
time-sync call. Left running after a refusal (the tool then exits with one line), they outlive
the connection and call into gRPC while the interpreter shuts down (a candidate cause of the
test suite's teardown segfault; see tests/conftest.py)."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest

pytest.importorskip("bosdyn.client", reason="needs the spot extra")

from unitac.behaviors.spot import SpotActionError, SpotSession
from unitac.errors import SourceError
from unitac.sources.spot import login


def _client_threads() -> set[threading.Thread]:
    return {
        t
        for t in threading.enumerate()
        if t.is_alive() and (t.name == "token_manager" or "_timesync_thread" in t.name)
    }


def _left_running(before: set[threading.Thread]) -> list[str]:
    deadline = time.monotonic() + 3.0
    while _client_threads() - before and time.monotonic() < deadline:
        time.sleep(0.05)
    return sorted(t.name for t in _client_threads() - before)


def test_a_refused_session_stops_the_client_threads(
    spot_sim: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from spot_server import FakeSpot, FakeSpotServer

    before = _client_threads()
    with FakeSpotServer(FakeSpot(spot_sim, licensed={"choreography": False})) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with pytest.raises(SpotActionError, match="not licensed for Choreography"):
            SpotSession(srv.address).__enter__()
        assert _left_running(before) == []


def test_a_login_that_fails_at_time_sync_stops_the_client_threads(
    spot_sim: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from bosdyn.client.time_sync import TimeSyncError, TimeSyncThread
    from spot_server import FakeSpot, FakeSpotServer

    def no_sync(self: Any, timeout_sec: float = 3.0) -> None:
        raise TimeSyncError("no time sync (test)")

    monkeypatch.setattr(TimeSyncThread, "wait_for_sync", no_sync)
    before = _client_threads()
    with FakeSpotServer(FakeSpot(spot_sim)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        with pytest.raises(SourceError, match="cannot log in to Spot"):
            login(srv.address)
        assert _left_running(before) == []
