"""Writing and loading datasets: values survive, the layout is plain Parquet, the cache is safe."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from datasynth import JOINTS, info_for, make_dataset, synth_episode

from unitac.data import KIND_CODES, episode_files, load_dataset, load_datasets, merge, write_episode
from unitac.errors import DatasetError
from unitac.types import EpisodeArrays


def test_roundtrip_values_and_labels(toy_dataset: tuple[Path, dict[str, EpisodeArrays]]) -> None:
    path, written = toy_dataset
    ds = load_dataset(path)
    fa = ds.arrays()
    assert ds.robot == "toy" and ds.joint_names == JOINTS and ds.rate_hz == 30.0
    assert [e.key for e in ds.episodes] == sorted(written)
    assert len(fa) == sum(len(a) for a in written.values())
    for i, info in enumerate(ds.episodes):
        src = written[info.key]
        sel = fa.episode == i
        np.testing.assert_array_equal(fa.t[sel], src.t)
        np.testing.assert_array_equal(fa.q[sel], src.q)
        np.testing.assert_array_equal(fa.tau[sel], src.tau)
        np.testing.assert_array_equal(fa.contact[sel], src.contact)
        np.testing.assert_array_equal(fa.p_base[sel], src.p_base)
        np.testing.assert_array_equal(fa.f_base[sel], src.f_base)
        np.testing.assert_array_equal(
            fa.extra["tau_ext_hat_filtered"][sel], src.extra["tau_ext_hat_filtered"]
        )
        assert (fa.configuration[sel] == info.configuration).all()
        assert (fa.kind[sel] == info.kind).all() and info.kind in KIND_CODES
        assert (fa.session[sel] == info.session).all()
        expected_marker = info.marker_id if info.kind == "marker" else -1
        assert (fa.marker[sel] == expected_marker).all()
        names = fa.link[sel]
        assert all(n == "" for n in names[~src.contact])
        assert all(n == src.link for n in names[src.contact])
        back = ds.episode_arrays(i)
        np.testing.assert_array_equal(back.q, src.q)
        assert back.link == (src.link if info.kind != "no_contact" else None)
    assert set(fa.link[fa.contact]) == {"link_a", "link_b"}
    assert fa.joint_names == JOINTS
    # no-contact episodes have no contact frames, touch episodes some
    assert not fa.contact[fa.kind == "no_contact"].any()
    assert fa.contact[fa.kind == "marker"].any()


def test_plain_pandas_reads_an_episode(toy_dataset: tuple[Path, dict[str, EpisodeArrays]]) -> None:
    path, written = toy_dataset
    f = episode_files(path)[1]
    df = pd.read_parquet(f)
    assert list(df.columns[: 1 + 2 * len(JOINTS)]) == [
        "t",
        *[f"q.{j}" for j in JOINTS],
        *[f"tau.{j}" for j in JOINTS],
    ]
    src = written[f.stem]
    np.testing.assert_array_equal(df[[f"q.{j}" for j in JOINTS]].to_numpy(), src.q)
    assert df["contact"].dtype == bool
    assert b"unitac.episode" in pq.read_schema(f).metadata


def test_cache_is_used_and_invalidated(toy_dataset: tuple[Path, dict[str, EpisodeArrays]]) -> None:
    path, _ = toy_dataset
    first = load_dataset(path).arrays()
    cache = path / "cache" / "frames.arrow"
    assert cache.is_file()
    again = load_dataset(path).arrays()
    np.testing.assert_array_equal(first.tau, again.tau)
    np.testing.assert_array_equal(first.p_base, again.p_base)
    assert again.episodes == first.episodes
    # rewrite one episode with other values: the cache must not serve the old ones
    ds = load_dataset(path)
    info = ds.episodes[0]
    new = synth_episode(np.random.default_rng(99), info.n_frames, touched=True, extra=True)
    st = os.stat(path / info.file)
    write_episode(path, new, info, JOINTS)
    # even with the old size and mtime, the rewrite (a new inode) invalidates the cache
    os.utime(path / info.file, ns=(st.st_atime_ns, st.st_mtime_ns))
    fresh = load_dataset(path).arrays()
    np.testing.assert_array_equal(fresh.q[fresh.episode == 0], new.q)
    no_cache = load_dataset(path, cache=False).arrays()
    np.testing.assert_array_equal(no_cache.q, fresh.q)


def test_corrupt_cache_is_rebuilt(toy_dataset: tuple[Path, dict[str, EpisodeArrays]]) -> None:
    path, _ = toy_dataset
    ref = load_dataset(path).arrays()
    (path / "cache" / "frames.arrow").write_bytes(b"not arrow")
    got = load_dataset(path).arrays()
    np.testing.assert_array_equal(got.q, ref.q)


def test_merge_two_instances(tmp_path: Path) -> None:
    a, b = tmp_path / "i0", tmp_path / "i1"
    make_dataset(a, instance=0, seed=1)
    make_dataset(b, instance=1, seed=2, configurations=1)
    da, db = load_dataset(a), load_dataset(b)
    fa = load_datasets([a, b])
    assert len(fa) == da.n_frames + db.n_frames
    assert set(np.unique(fa.instance)) == {0, 1}
    assert len(fa.episodes) == len(da.episodes) + len(db.episodes)
    # episode indices stay unique and point at the right EpisodeInfo
    for e in np.unique(fa.episode):
        assert (fa.instance[fa.episode == e] == fa.episodes[e].instance).all()
    ref = np.concatenate([da.arrays().link, db.arrays().link])
    assert list(fa.link) == list(ref)
    np.testing.assert_array_equal(fa.q, np.concatenate([da.arrays().q, db.arrays().q]))
    assert merge([da]) is da.arrays()


def test_merge_rejects_other_joints(tmp_path: Path) -> None:
    make_dataset(tmp_path / "a")
    make_dataset(tmp_path / "b", joints=("x1", "x2", "x3"))
    with pytest.raises(DatasetError, match="joint names") as e:
        load_datasets([tmp_path / "a", tmp_path / "b"])
    assert "b" in str(e.value)


def test_select_keeps_names(toy_dataset: tuple[Path, dict[str, EpisodeArrays]]) -> None:
    fa = load_dataset(toy_dataset[0]).arrays()
    sub = fa.select(fa.contact)
    assert len(sub) == int(fa.contact.sum()) and sub.contact.all()
    assert sub.joint_names == fa.joint_names and sub.episodes == fa.episodes
    assert set(sub.link) <= set(fa.link) and "" not in set(sub.link)
    with pytest.raises(DatasetError, match="mask has shape"):
        fa.select(np.ones(3, dtype=bool))


def test_info_for_helper_matches_writer(tmp_path: Path) -> None:
    # an episode whose metadata says another frame count is refused
    make_dataset(tmp_path / "d", configurations=1, markers=0, points=0)
    rng = np.random.default_rng(0)
    arr = synth_episode(rng, 10, touched=True)
    info = info_for(5, "marker", 0, 12)
    write_episode(tmp_path / "d", arr, info, JOINTS)
    with pytest.raises(DatasetError, match="metadata says 12 frames, file holds 10") as e:
        load_dataset(tmp_path / "d")
    assert "c0005_m000.parquet" in str(e.value)


def test_cache_with_bad_contents_is_rebuilt(
    toy_dataset: tuple[Path, dict[str, EpisodeArrays]],
) -> None:
    import json as _json

    import pyarrow as pa

    path, _ = toy_dataset
    ref = load_dataset(path).arrays()
    cache = path / "cache" / "frames.arrow"
    table = pa.ipc.open_file(pa.BufferReader(cache.read_bytes())).read_all()
    doc = _json.loads(table.schema.metadata[b"unitac.cache"])
    doc["episodes"][0] = {"no": "file"}  # valid Arrow, nonsense inside
    bad = table.replace_schema_metadata({b"unitac.cache": _json.dumps(doc).encode()})
    with pa.OSFile(str(cache), "wb") as sink, pa.ipc.new_file(sink, bad.schema) as w:
        w.write_table(bad)
    got = load_dataset(path).arrays()
    np.testing.assert_array_equal(got.q, ref.q)
    assert got.episodes == ref.episodes
