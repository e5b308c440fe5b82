"""Fixtures for the source tests: the fake Spot over the wire (tests/sources/spot_server)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture
def spot_sim(spot: Any) -> Any:
    from unitac.sources.sim.source import SimSource

    return SimSource(spot, seed=0, rate_hz=300.0)


@pytest.fixture
def fake_spot(spot_sim: Any, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """A started fake Spot (licensed for Choreography, streaming) with the client's environment
    set: ``fake_spot.address``, ``fake_spot.spot`` (knobs and the record of calls)."""
    pytest.importorskip("bosdyn.client", reason="needs the spot extra")
    from spot_server import FakeSpot, FakeSpotServer

    # the stream runs ahead of the wall clock (the simulated robot has no need to wait)
    with FakeSpotServer(FakeSpot(spot_sim, stream_rate_hz=3000.0)) as srv:
        for k, v in srv.env.items():
            monkeypatch.setenv(k, v)
        yield srv
