"""The shared parser of 3-vectors (`unitac._parse.vec3`): values and the one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from unitac._parse import vec3
from unitac.errors import ConfigError


def test_three_numbers_become_a_float_vector() -> None:
    v = vec3([1, 2.5, -3], source="m.yaml", field="markers[0].point")
    assert v.dtype == np.float64
    assert v.tolist() == [1.0, 2.5, -3.0]


@pytest.mark.parametrize(
    ("value", "says"),
    [
        ([1, 2], "3 finite numbers"),
        ([1, 2, float("nan")], "3 finite numbers"),
        ([[1, 2, 3]], "3 finite numbers"),
        (["a", 2, 3], "3 numbers"),
        ({"x": 1}, "3 "),
    ],
)
def test_anything_else_is_refused_naming_file_and_field(value: object, says: str) -> None:
    with pytest.raises(ConfigError, match=says) as e:
        vec3(value, source="m.yaml", field="markers[0].point")
    assert "m.yaml" in str(e.value) and "markers[0].point" in str(e.value)
