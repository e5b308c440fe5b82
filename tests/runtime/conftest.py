"""Fixtures of the runtime tests (helpers live in runtime_helpers.py)."""

from __future__ import annotations

import pytest

from unitac.sources._polling import FakeClock


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()
