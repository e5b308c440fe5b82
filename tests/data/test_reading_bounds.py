"""A recording whose q or tau is finite but absurd (1e300) is refused on load, naming the file,
field and frame (QA pass: it trained, then `unitac eval` failed with an 'unexpected' IndexError
inside the KNN, whose distances overflowed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from datasynth import make_dataset

from unitac.data import load_dataset
from unitac.data.format import EPISODE_META_KEY
from unitac.data.validation import MAX_READING
from unitac.errors import DatasetError

EP = "episodes/c0000_m000.parquet"


def _set(path: Path, column: str, row: int, value: float) -> None:
    t = pq.read_table(path)
    meta = t.schema.metadata[EPISODE_META_KEY]
    col = t.column(column).to_numpy().copy()
    col[row] = value
    t = t.set_column(t.schema.get_field_index(column), column, pa.array(col))
    pq.write_table(t.replace_schema_metadata({EPISODE_META_KEY: meta}), path)


@pytest.mark.parametrize(("column", "field"), [("q.j2", "q"), ("tau.j1", "tau")])
def test_absurd_readings_are_refused(tmp_path: Path, column: str, field: str) -> None:
    d = tmp_path / "ds"
    make_dataset(d)
    _set(d / EP, column, 4, 1e300)
    with pytest.raises(DatasetError) as e:
        load_dataset(d, cache=False)
    assert str(e.value).endswith(
        f"c0000_m000.parquet: field '{field}': |{field}| = 1e+300 at frame 4 is not a joint "
        f"reading (valid: |{field}| <= 1e+06)"
    )


def test_large_but_possible_readings_load(tmp_path: Path) -> None:
    d = tmp_path / "ds"
    make_dataset(d)
    _set(d / EP, "tau.j1", 4, 0.5 * MAX_READING)  # e.g. a wheel's many turns, a big actuator
    ds = load_dataset(d, cache=False)
    assert np.abs(ds.arrays().tau).max() == 0.5 * MAX_READING
