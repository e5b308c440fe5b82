"""Every way a dataset can be wrong gives an error that names the file and the field."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from datasynth import JOINTS, info_for, make_dataset, synth_episode

from unitac.data import EpisodeInfo, episode_files, load_dataset, write_episode
from unitac.data.format import EPISODE_META_KEY, encode_episode_meta
from unitac.data.writer import atomic_write_bytes, episode_table, remove_stale_temporaries
from unitac.errors import DatasetError


@pytest.fixture
def small(tmp_path: Path) -> Path:
    d = tmp_path / "ds"
    make_dataset(d, configurations=1, markers=1, points=0)
    return d


def _edit_table(path: Path, fn) -> None:  # type: ignore[no-untyped-def]
    """Rewrite an episode file with a column changed by fn(table) (bypassing the writer)."""
    table = pq.read_table(path)
    md = table.schema.metadata
    table = fn(table).replace_schema_metadata(md)
    pq.write_table(table, path)


def _set_column(table: pa.Table, name: str, values: np.ndarray) -> pa.Table:
    i = table.column_names.index(name)
    return table.set_column(i, name, pa.array(values))


def test_wrong_schema_version(small: Path) -> None:
    doc = json.loads((small / "dataset.json").read_text())
    doc["schema_version"] = 99
    (small / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match="schema version 99 is not supported") as e:
        load_dataset(small)
    assert "dataset.json" in str(e.value) and "schema_version" in str(e.value)


def test_wrong_format_and_bad_json(small: Path) -> None:
    doc = json.loads((small / "dataset.json").read_text())
    doc["format"] = "other"
    (small / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match="format is 'other'"):
        load_dataset(small)
    (small / "dataset.json").write_text("{nope")
    with pytest.raises(DatasetError, match="not valid JSON") as e:
        load_dataset(small)
    assert "dataset.json" in str(e.value)


def test_missing_dataset_json(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"no dataset\.json here"):
        load_dataset(tmp_path)


def test_no_episodes(small: Path) -> None:
    for f in episode_files(small):
        f.unlink()
    with pytest.raises(DatasetError, match="no episodes in episodes/"):
        load_dataset(small)


def test_joint_names_mismatch(small: Path) -> None:
    doc = json.loads((small / "dataset.json").read_text())
    doc["joint_names"] = ["j1", "j2", "jX"]
    (small / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=r"joint names \['j1', 'j2', 'j3'\] do not match") as e:
        load_dataset(small)
    assert ".parquet" in str(e.value) and "'q'" in str(e.value)


def test_joint_count_mismatch(small: Path) -> None:
    doc = json.loads((small / "dataset.json").read_text())
    doc["joint_names"] = ["j1", "j2"]
    doc.pop("n_joints")  # (with it, dataset.json itself is refused: see test_loader_checks)
    (small / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=r"episode has 3 joints, dataset\.json declares 2"):
        load_dataset(small)


@pytest.mark.parametrize("column,field", [("q.j2", "q"), ("tau.j3", "tau"), ("t", "t")])
def test_nan_or_inf(small: Path, column: str, field: str) -> None:
    f = episode_files(small)[0]

    def poison(table: pa.Table) -> pa.Table:
        v = table.column(column).to_numpy().copy()
        v[3] = np.inf if field == "tau" else np.nan
        return _set_column(table, column, v)

    _edit_table(f, poison)
    with pytest.raises(DatasetError, match="NaN or inf at frame 3") as e:
        load_dataset(small, cache=False)
    assert f.name in str(e.value) and f"'{field}'" in str(e.value)


def test_non_increasing_time(small: Path) -> None:
    f = episode_files(small)[1]

    def back_in_time(table: pa.Table) -> pa.Table:
        v = table.column("t").to_numpy().copy()
        v[5] = v[4]
        return _set_column(table, "t", v)

    _edit_table(f, back_in_time)
    with pytest.raises(DatasetError, match="time is not strictly increasing at frame 5") as e:
        load_dataset(small)
    assert f.name in str(e.value)


def test_time_may_restart_between_episodes(small: Path) -> None:
    fa = load_dataset(small).arrays()
    assert fa.t[fa.episode == 1][0] < fa.t[fa.episode == 0][-1]


def test_empty_episode(small: Path) -> None:
    f = episode_files(small)[0]
    _edit_table(f, lambda t: t.slice(0, 0))
    with pytest.raises(DatasetError, match="empty episode") as e:
        load_dataset(small)
    assert f.name in str(e.value)


def test_missing_column(small: Path) -> None:
    f = episode_files(small)[0]
    _edit_table(f, lambda t: t.drop_columns(["f_base.y"]))
    with pytest.raises(DatasetError, match="column missing") as e:
        load_dataset(small)
    assert "f_base.y" in str(e.value) and f.name in str(e.value)


def test_contact_without_point(small: Path) -> None:
    f = next(p for p in episode_files(small) if "_m" in p.name)

    def drop_point(table: pa.Table) -> pa.Table:
        return _set_column(table, "p_base.x", np.full(table.num_rows, np.nan))

    _edit_table(f, drop_point)
    with pytest.raises(
        DatasetError, match=r"contact is flagged at frame .* but p_base is not finite"
    ):
        load_dataset(small)


def test_missing_or_bad_episode_metadata(small: Path) -> None:
    f = episode_files(small)[0]
    pq.write_table(pq.read_table(f).replace_schema_metadata({}), f)
    with pytest.raises(DatasetError, match=r"lacks the .unitac\.episode. entry") as e:
        load_dataset(small)
    assert f.name in str(e.value)
    table = pq.read_table(f).replace_schema_metadata({EPISODE_META_KEY: b'{"key": "x"}'})
    pq.write_table(table, f)
    with pytest.raises(DatasetError, match="episode metadata lacks 'session'"):
        load_dataset(small)


def test_bad_kind_and_marker(small: Path) -> None:
    bad = {
        "key": "k",
        "session": "s",
        "configuration": 0,
        "kind": "poke",
        "marker_id": None,
        "instance": 0,
        "n_frames": 1,
        "rate_hz": 30.0,
    }
    with pytest.raises(DatasetError, match="kind 'poke' is not one of no_contact, marker, point"):
        EpisodeInfo.from_json(bad, path="f.parquet")
    with pytest.raises(DatasetError, match="needs an integer marker_id"):
        EpisodeInfo.from_json(bad | {"kind": "marker"}, path="f.parquet")
    with pytest.raises(DatasetError, match="must have marker_id null"):
        EpisodeInfo.from_json(bad | {"kind": "point", "marker_id": 3}, path="f.parquet")


def test_truncated_file_is_refused(small: Path) -> None:
    f = episode_files(small)[0]
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="cannot read Parquet file") as e:
        load_dataset(small)
    assert f.name in str(e.value)


def test_writer_refuses_bad_arrays(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    arr = synth_episode(rng, 10, touched=True)
    arr.q[2, 1] = np.nan
    with pytest.raises(DatasetError, match="NaN or inf at frame 2"):
        write_episode(tmp_path, arr, info_for(0, "marker", 0, 10), JOINTS)
    assert not (tmp_path / "episodes").exists() or not list((tmp_path / "episodes").iterdir())
    arr2 = synth_episode(rng, 10, touched=True, extra=True)
    with pytest.raises(DatasetError, match="declares extra signals"):
        episode_table(arr2, info_for(0, "marker", 0, 10), JOINTS)
    arr3 = synth_episode(rng, 10, touched=True)
    with pytest.raises(DatasetError, match=r"shape \(10, 3\), expected \(10, 2\)"):
        episode_table(arr3, info_for(0, "marker", 0, 10), JOINTS[:2])


def test_temporaries_are_ignored_and_cleaned(small: Path) -> None:
    n = len(load_dataset(small).episodes)
    ep = small / "episodes"
    # what a writer of an older unitac, killed before its rename, left behind long ago
    old = ep / ".tmp-c0000_m005.parquet.abc"
    old.write_bytes(b"PAR1 partial")
    assert len(load_dataset(small).episodes) == n
    assert remove_stale_temporaries(ep) == 0  # recent: its writer may still run
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    assert remove_stale_temporaries(ep) == 1
    assert not list(ep.glob(".tmp-*"))


def test_atomic_write_replaces_whole_file(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    atomic_write_bytes(p, b"one")
    atomic_write_bytes(p, b"two")
    assert p.read_bytes() == b"two"
    assert [x.name for x in tmp_path.iterdir()] == ["a.json"]
    assert p.stat().st_mode & 0o777 == 0o644


def test_episode_meta_roundtrip() -> None:
    info = info_for(3, "point", 2, 11, extra=True)
    back = EpisodeInfo.from_json(json.loads(encode_episode_meta(info)), path=info.file)
    assert back == info


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("rate_hz", "fast", r"field 'rate_hz': has type str; expected a number \[Hz\]"),
        ("rate_hz", True, r"field 'rate_hz': has type bool; expected a number"),
        ("rate_hz", float("inf"), r"field 'rate_hz': must be a finite number > 0 \[Hz\], got inf"),
        ("joint_names", 5, r"field 'joint_names': has type int; expected a list of joint names"),
        ("instance", -2, r"field 'instance': must be >= 0, got -2"),
        ("robot", 3, r"field 'robot': has type int; expected a robot name"),
    ],
)
def test_dataset_json_field_types_name_what_is_expected(
    small: Path, key: str, value: object, pattern: str
) -> None:
    p = small / "dataset.json"
    doc = json.loads(p.read_text())
    doc[key] = value
    p.write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=r"dataset\.json: " + pattern):
        load_dataset(small)


def test_a_bad_marker_in_dataset_json_names_the_file_once(small: Path) -> None:
    p = small / "dataset.json"
    doc = json.loads(p.read_text())
    doc["markers"] = {
        "format": "unitac.markers",
        "version": 1,
        "robot": doc["robot"],
        "layout": "random",
        "markers": [
            {
                "id": 0,
                "link": "l1",
                "region": "l1",
                "point": [float("nan"), 0, 0],
                "normal": [1, 0, 0],
            }
        ],
    }
    p.write_text(json.dumps(doc))
    with pytest.raises(DatasetError) as e:
        _ = load_dataset(small).markers
    msg = str(e.value)
    assert msg.count("dataset.json") == 1
    assert "dataset.json: markers: markers[0].point: must be 3 finite numbers" in msg


def test_binary_dataset_json_and_manifest_are_one_line(small: Path) -> None:
    from unitac.data.manifest import Manifest

    (small / "dataset.json").write_bytes(b"\xff\xfe" + bytes(range(100)))
    with pytest.raises(DatasetError, match=r"dataset\.json: not a text file \(byte 0"):
        load_dataset(small)
    (small / "manifest.json").write_bytes(b"\x80" * 50)
    with pytest.raises(DatasetError, match=r"manifest\.json: not a text file \(byte 0"):
        Manifest.load(small / "manifest.json")
