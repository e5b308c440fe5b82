"""A ``clock`` event (the stream's stamps jumped; issue 13) is no touch: the dispatcher takes
no decision on it and the touch in progress goes on."""

from __future__ import annotations

import numpy as np
from test_dispatch import NOWHERE, Q, _dispatcher

from unitac.robots.model import RobotModel
from unitac.types import TouchEvent

NEAR = np.array([0.1, 0.0, 0.14])


def test_clock_event_takes_no_decision(two_link: RobotModel) -> None:
    d, ex = _dispatcher(two_link)
    d.handle(TouchEvent("start", 0.0, "l1", NOWHERE), Q)  # a touch outside every region
    before = list(d.decisions)
    assert d.handle(TouchEvent("clock", 0.05, None, None), Q) is None
    assert d.decisions == before and ex.started == []
    d.handle(TouchEvent("move", 0.1, "l1", NEAR), Q)  # the same touch goes on, and may act
    assert len(ex.started) <= 1
