"""The shared parser of 3-vectors (`unitac._parse.vec3`): values and the one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unitac._parse import read_json, vec3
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


def test_read_json_names_the_file_when_missing_or_broken(tmp_path: Path) -> None:
    good = tmp_path / "m.json"
    good.write_text('{"a": [1, 2]}')
    assert read_json(good, missing="marker file not found") == {"a": [1, 2]}
    with pytest.raises(ConfigError, match="marker file not found") as e:
        read_json(tmp_path / "none.json", missing="marker file not found")
    assert "none.json" in str(e.value)
    bad = tmp_path / "bad.json"
    bad.write_text('{"a":\n  [1, 2')
    with pytest.raises(ConfigError, match=r"bad.json: not valid JSON \(line 2"):
        read_json(bad, missing="marker file not found")
