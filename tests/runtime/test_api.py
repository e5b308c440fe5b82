"""unitac.runtime exports exactly its documented names; TouchSensor is exported at the top level."""

from __future__ import annotations

import unitac
import unitac.runtime as rt
from public_api import check_public_api

PUBLIC = {
    "BatchEstimator", "EmaReset", "EmaWindow", "EventConfig", "LoopSensor", "LoopStats",
    "NetworkSpec", "NoFilter", "OneEuro", "SensorOptions", "SensorStats", "Subscriber",
    "SurfaceTable", "Tare", "TouchEventDetector", "TouchLoop", "TouchSensor", "parse_filter",
    "spec_from_bundle",
}  # fmt: skip


def test_runtime_public_names() -> None:
    check_public_api(rt, PUBLIC)
    assert unitac.TouchSensor is rt.TouchSensor
    assert unitac.TouchLoop is rt.TouchLoop
