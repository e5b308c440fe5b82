"""The loader checks what the format promises (issue 13, items 6-7): per-frame labels against
the episode metadata, names against file names, configuration against file name, marker ids
against the marker set, rates, dtypes, n_joints; and the frame cache is never stale or littered."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from datasynth import make_dataset

from unitac.data import load_dataset
from unitac.data.format import EPISODE_META_KEY
from unitac.data.writer import host_name
from unitac.errors import DatasetError
from unitac.robots.markers import MarkerSet
from unitac.types import SurfacePoint

EP = "episodes/c0000_m000.parquet"


@pytest.fixture
def ds(tmp_path: Path) -> Path:
    d = tmp_path / "ds"
    make_dataset(d)
    return d


def _edit(
    path: Path,
    *,
    meta: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    table: Callable[[pa.Table], pa.Table] | None = None,
    rename: str | None = None,
) -> Path:
    """Rewrite one episode file as another tool might have written it."""
    t = pq.read_table(path)
    doc = json.loads(t.schema.metadata[EPISODE_META_KEY])
    if table is not None:
        t = table(t)
    if meta is not None:
        doc = meta(doc)
    t = t.replace_schema_metadata({EPISODE_META_KEY: json.dumps(doc).encode()})
    out = path.with_name(rename) if rename else path
    pq.write_table(t, out)
    if rename:
        path.unlink()
    return out


def _set_column(name: str, values: pa.Array) -> Callable[[pa.Table], pa.Table]:
    return lambda t: t.set_column(t.schema.get_field_index(name), name, values)


def test_link_column_must_agree_with_the_metadata(ds: Path) -> None:
    t = pq.read_table(ds / EP)
    link = pa.array(
        ["fr3_link9" if c else None for c in t.column("contact").to_pylist()], pa.string()
    )
    _edit(ds / EP, table=_set_column("link", link))
    with pytest.raises(
        DatasetError,
        match=r"c0000_m000.parquet: field 'link': per-frame link "
        r"'fr3_link9' differs from the episode's target link 'link_a'",
    ):
        load_dataset(ds, cache=False)


def test_configuration_and_key_must_agree_with_the_file_name(ds: Path) -> None:
    _edit(ds / EP, meta=lambda d: {**d, "configuration": 1})
    with pytest.raises(DatasetError, match=r"field 'configuration': configuration 1.*'c0001_m000'"):
        load_dataset(ds, cache=False)
    _edit(ds / EP, meta=lambda d: {**d, "configuration": 0, "key": "c0000_m001"})
    with pytest.raises(DatasetError, match=r"field 'key': key 'c0000_m001' differs from the file"):
        load_dataset(ds, cache=False)


def test_marker_id_must_be_in_the_marker_set(ds: Path) -> None:
    doc = json.loads((ds / "dataset.json").read_text())
    pts = [SurfacePoint("link_a", np.zeros(3), np.array([0.0, 0, 1]), "top")] * 2
    doc["markers"] = MarkerSet.from_points("toy", "test", pts).to_json()
    (ds / "dataset.json").write_text(json.dumps(doc))
    assert len(load_dataset(ds, cache=False).episodes) == 8  # ids 0 and 1 are known
    _edit(
        ds / EP,
        meta=lambda d: {**d, "marker_id": 7, "key": "c0000_m007"},
        rename="c0000_m007.parquet",
    )
    with pytest.raises(
        DatasetError,
        match=r"c0000_m007.parquet: field 'marker_id': marker id 7 "
        r"is not in the dataset's marker set \(ids 0..1\)",
    ):
        load_dataset(ds, cache=False)


def test_marker_episode_needs_contact_frames(ds: Path) -> None:
    n = pq.read_table(ds / EP).num_rows
    _edit(ds / EP, table=_set_column("contact", pa.array(np.zeros(n, dtype=bool))))
    with pytest.raises(DatasetError, match=r"field 'contact': marker episode \(marker 0\) has no"):
        load_dataset(ds, cache=False)


def test_rate_must_agree_with_dataset_json(ds: Path) -> None:
    _edit(ds / EP, meta=lambda d: {**d, "rate_hz": 60.0})
    with pytest.raises(DatasetError, match=r"field 'rate_hz': rate 60.0 Hz differs from dataset"):
        load_dataset(ds, cache=False)


def test_float32_columns_load(ds: Path) -> None:
    ref = load_dataset(ds, cache=False)

    def to32(t: pa.Table) -> pa.Table:
        for name in t.column_names:
            if name.startswith(("q.", "tau.", "p_base.")) or name == "t":
                i = t.schema.get_field_index(name)
                t = t.set_column(i, name, pc.cast(t.column(name), pa.float32()))
        return t

    _edit(ds / EP, table=to32)
    got = load_dataset(ds, cache=False)
    np.testing.assert_allclose(got.arrays().tau, ref.arrays().tau, rtol=1e-6)
    assert got.arrays().tau.dtype == np.float64


def test_strings_in_a_number_column_are_one_line(ds: Path) -> None:
    t = pq.read_table(ds / EP)
    _edit(ds / EP, table=_set_column("tau.j1", pc.cast(t.column("tau.j1"), pa.string())))
    with pytest.raises(DatasetError) as e:
        load_dataset(ds, cache=False)
    assert str(e.value).endswith(
        "c0000_m000.parquet: field 'tau.j1': has type string; expected float64 (float32 and "
        "integers are accepted)"
    )


def test_n_joints_must_match_the_joint_names(ds: Path) -> None:
    doc = json.loads((ds / "dataset.json").read_text())
    (ds / "dataset.json").write_text(json.dumps({**doc, "n_joints": 7}))
    with pytest.raises(DatasetError, match=r"field 'n_joints': is 7, but joint_names lists 3"):
        load_dataset(ds)


def test_edit_in_place_with_mtime_restored_is_not_served_from_the_cache(ds: Path) -> None:
    first = load_dataset(ds)  # builds the cache
    path = ds / EP
    st = path.stat()
    t = pq.read_table(path)
    q = t.column("q.j1").to_numpy().copy()
    q[3] = 0.123456789
    new = t.set_column(t.schema.get_field_index("q.j1"), "q.j1", pa.array(q))
    buf = pa.BufferOutputStream()
    pq.write_table(new, buf, compression="snappy")
    data = buf.getvalue().to_pybytes()
    assert len(data) == st.st_size  # same size: only a changed value, as an editor would leave it
    with open(path, "r+b") as fh:  # same inode
        fh.write(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_mtime_ns == st.st_mtime_ns and path.stat().st_ino == st.st_ino
    i = [e.key for e in first.episodes].index("c0000_m000")
    again = load_dataset(ds)
    assert again.episode_arrays(i).q[3, 0] == 0.123456789


def test_a_killed_cache_write_leaves_nothing_behind(ds: Path) -> None:
    load_dataset(ds)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    left = ds / "cache" / f".tmp~{int(dead.stdout)}~{host_name()}~frames.arrow.abc"
    left.write_bytes(b"ARROW1 half")
    (ds / "dataset.json").write_text((ds / "dataset.json").read_text() + " ")  # cache stale
    load_dataset(ds)  # rebuilds the cache, and removes the dead writer's temporary
    assert sorted(p.name for p in (ds / "cache").iterdir()) == ["frames.arrow"]
