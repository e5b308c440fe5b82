"""A sensor-model figure far beyond any joint sensor is one line, not an overflow inside the
simulator (QA pass: ``tau_noise: 1e300`` was an 'unexpected' OverflowError)."""

from __future__ import annotations

import dataclasses
import re

import pytest

from unitac.errors import ConfigError
from unitac.sources.sim.sensors import SensorModel


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("tau_noise", 1e300, "tau_noise must be <= 1000 Nm, got 1e+300"),
        ("tau_gain_instance", 2.0, "tau_gain_instance must be <= 1 (fraction), got 2"),
        ("latency_s", 100.0, "latency_s must be <= 1 s, got 100"),
        ("q_noise", 5.0, "q_noise must be <= 1 rad, got 5"),
    ],
)
def test_implausible_figures_are_refused(field: str, value: float, words: str) -> None:
    base = SensorModel.franka()
    with pytest.raises(ConfigError, match=re.escape(words)):
        dataclasses.replace(base, **{field: value})


def test_the_presets_are_within_the_bounds() -> None:
    for model in (SensorModel.franka(), SensorModel.spot(), SensorModel.franka().ideal()):
        assert dataclasses.replace(model) == model
