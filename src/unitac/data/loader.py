"""Loading datasets into arrays for training, with validation that names the file.

``load_dataset(path)`` reads ``dataset.json`` and every ``episodes/*.parquet`` (in parallel
threads; pyarrow releases the GIL) and returns a `Dataset` whose `arrays()` are the frames of
all episodes concatenated in file-name order.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from numpy.typing import NDArray

from ..errors import ConfigError, DatasetError
from ..robots.markers import MarkerSet
from ..types import EpisodeArrays, FloatArray
from .format import (
    DATASET_FILE,
    EPISODE_META_KEY,
    EPISODE_SUFFIX,
    EPISODES_DIR,
    KIND_CODES,
    MANIFEST_FILE,
    XYZ,
    EpisodeInfo,
    episode_key,
    extra_columns,
    q_column,
    tau_column,
)
from .frames import LabeledFrames
from .validation import MAX_READING, check_dataset_json
from .writer import FILE_MODE, remove_stale_temporaries, temp_prefix

CACHE_DIR = "cache"
CACHE_FILE = "frames.arrow"
CACHE_META_KEY = b"unitac.cache"

IntArray = NDArray[np.int64]


#: the loader's former name of `LabeledFrames` (kept for one release; use `LabeledFrames`)
FrameArrays = LabeledFrames


@dataclass(frozen=True)
class Dataset:
    """A loaded dataset folder. `meta` is ``dataset.json``; episodes in file-name order."""

    path: Path
    meta: dict[str, Any]
    episodes: list[EpisodeInfo]
    _arrays: LabeledFrames
    _offsets: IntArray

    @property
    def robot(self) -> str:
        return str(self.meta["robot"])

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.meta["joint_names"])

    @property
    def rate_hz(self) -> float:
        return float(self.meta["rate_hz"])

    @property
    def instance(self) -> int:
        return int(self.meta["instance"])

    @property
    def markers(self) -> MarkerSet | None:
        """The marker set the collection used (None if it recorded no markers)."""
        doc = self.meta.get("markers")
        if doc is None:
            return None
        where = str(self.path / DATASET_FILE)
        try:
            return MarkerSet.from_json(doc, source=f"{where}: markers")
        except ConfigError as e:
            raise DatasetError(str(e)) from None  # the message names the file and field

    @property
    def n_frames(self) -> int:
        return len(self._arrays)

    def arrays(self) -> LabeledFrames:
        """All frames as arrays (already loaded and validated; no copy)."""
        return self._arrays

    def episode_arrays(self, index: int) -> EpisodeArrays:
        """One episode back as `EpisodeArrays` (views into `arrays()`)."""
        if not 0 <= index < len(self.episodes):
            raise DatasetError(
                f"episode index {index} out of range 0..{len(self.episodes) - 1}",
                path=str(self.path),
            )
        a, b = int(self._offsets[index]), int(self._offsets[index + 1])
        fa = self._arrays
        info = self.episodes[index]
        link = info.target["link"] if info.target else None
        return EpisodeArrays(
            t=fa.t[a:b],
            q=fa.q[a:b],
            tau=fa.tau[a:b],
            contact=fa.contact[a:b],
            p_base=fa.p_base[a:b],
            f_base=fa.f_base[a:b],
            link=link,
            extra={k: v[a:b] for k, v in fa.extra.items() if k in info.extra},
        )


def read_dataset_json(path: str | Path) -> dict[str, Any]:
    """Read and validate ``DIR/dataset.json``."""
    p = Path(path)
    f = p / DATASET_FILE if p.is_dir() or not p.name.endswith(".json") else p
    if not f.is_file():
        raise DatasetError(
            f"no {DATASET_FILE} here; is this a unitac dataset folder?", path=str(f.parent)
        )
    try:
        doc = json.loads(f.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"not valid JSON (line {e.lineno}: {e.msg})", path=str(f)) from None
    except UnicodeDecodeError as e:
        raise DatasetError(
            f"not a text file (byte {e.start} is not UTF-8); expected JSON", path=str(f)
        ) from None
    return check_dataset_json(doc, path=str(f))


def episode_files(path: str | Path) -> list[Path]:
    """Finished episode files of a dataset, sorted (temporaries are dot-prefixed and skipped)."""
    d = Path(path) / EPISODES_DIR
    if not d.is_dir():
        return []
    return sorted(
        p for p in d.iterdir() if p.name.endswith(EPISODE_SUFFIX) and not p.name.startswith(".")
    )


def _read_one(path: Path) -> pa.Table:
    try:
        # ParquetFile.read skips the dataset machinery of read_table: ~5x less per-file cost
        with pq.ParquetFile(path) as pf:
            return pf.read(use_threads=False)
    except (pa.ArrowException, OSError) as e:
        raise DatasetError(f"cannot read Parquet file ({e})", path=str(path)) from None


def _threads() -> int:
    return max(1, min(8, (os.cpu_count() or 1) * 2))


def _fingerprint(meta_path: Path, files: list[Path]) -> str:
    """Hash of dataset.json and every episode file's name, size, mtime, ctime and inode (cache
    validity)."""
    h = hashlib.sha256(meta_path.read_bytes())
    for f in files:
        st = f.stat()
        # an atomic rewrite (os.replace) always gives a new inode, even within one mtime tick;
        # an edit in place whose mtime was set back still moves ctime (no call sets ctime)
        h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}:{st.st_ino};".encode())
    return h.hexdigest()


def load_dataset(path: str | Path, *, threads: int | None = None, cache: bool = True) -> Dataset:
    """Load and validate a dataset folder.

    Raises `DatasetError` naming the file and field for: a wrong schema version or format, joint
    names or count in an episode that differ from ``dataset.json``, NaN/inf in t/q/tau,
    non-increasing time, empty episodes, missing columns, columns that are not numbers (float32
    and integers are accepted and read as float64), unreadable files, no episodes; an episode
    that ``manifest.json`` lists but that is not on disk, or that holds another frame count; a
    file name that is not the episode's key, or a key that disagrees with its configuration,
    kind and marker/point index; a rate that differs from ``dataset.json``; a marker id that
    is not in the dataset's marker set; a marker episode without contact frames; a per-frame
    ``link`` that differs from the episode's target link.

    cache: read/write ``DIR/cache/frames.arrow``, all frames in one uncompressed Arrow IPC file,
    valid while dataset.json and every episode file keep their name, size, mtime and inode
    (else it is rebuilt from the Parquet files). It is derived data: delete it freely. Opening
    thousands of small Parquet files costs milliseconds each; from the cache a million frames
    load in seconds (figures: docs/benchmarks.md).
    """
    root = Path(path)
    meta = read_dataset_json(root)
    joint_names = tuple(meta["joint_names"])
    files = episode_files(root)
    if not files:
        raise DatasetError(f"no episodes in {EPISODES_DIR}/ (*{EPISODE_SUFFIX})", path=str(root))
    fp = _fingerprint(root / DATASET_FILE, files) if cache else ""
    cache_path = root / CACHE_DIR / CACHE_FILE
    if cache and cache_path.is_file():
        got = _read_cache(cache_path, fp, root, files, joint_names)
        if got is not None:
            infos, cols = got
            check_episodes(root, meta, infos)
            return _finish(root, meta, joint_names, files, infos, cols)
    with ThreadPoolExecutor(max_workers=threads or _threads()) as pool:
        tables = list(pool.map(_read_one, files))
    infos = [_check_table(p, root, t, joint_names) for p, t in zip(files, tables, strict=True)]
    check_episodes(root, meta, infos)
    cols = _columns(tables, infos, joint_names, files)
    ds = _finish(root, meta, joint_names, files, infos, cols)
    if cache:
        _write_cache(cache_path, fp, infos, cols, joint_names)
    return ds


def _episode_info(path: Path, root: Path, table: pa.Table) -> EpisodeInfo:
    md = table.schema.metadata or {}
    raw = md.get(EPISODE_META_KEY)
    if raw is None:
        raise DatasetError(
            "Parquet metadata lacks the 'unitac.episode' entry",
            path=str(path),
            field="unitac.episode",
        )
    try:
        doc = json.loads(raw)
    except json.JSONDecodeError as e:
        raise DatasetError(
            f"episode metadata is not JSON ({e.msg})", path=str(path), field="unitac.episode"
        ) from None
    info = EpisodeInfo.from_json(doc, path=str(path))
    return replace(info, file=path.relative_to(root).as_posix())


def _check_table(
    path: Path, root: Path, table: pa.Table, joint_names: tuple[str, ...]
) -> EpisodeInfo:
    info = _episode_info(path, root, table)
    if table.num_rows == 0:
        raise DatasetError("episode has no frames (empty episode)", path=str(path), field="t")
    if info.n_frames != table.num_rows:
        raise DatasetError(
            f"metadata says {info.n_frames} frames, file holds {table.num_rows}",
            path=str(path),
            field="n_frames",
        )
    names = table.column_names
    _check_columns(path, names, joint_names)
    have = set(names)
    numeric = ["t", *[q_column(j) for j in joint_names], *[tau_column(j) for j in joint_names]]
    numeric += [f"{k}.{a}" for k in ("p_base", "f_base") for a in XYZ]
    for name, w in info.extra.items():
        for c in extra_columns(name, w, joint_names):
            if c not in have:
                raise DatasetError("extra column missing", path=str(path), field=c)
            numeric.append(c)
    for c in numeric:
        typ = table.schema.field(c).type
        if not (pa.types.is_floating(typ) or pa.types.is_integer(typ)):
            raise DatasetError(
                f"has type {typ}; expected float64 (float32 and integers are accepted)",
                path=str(path),
                field=c,
            )
    if not pa.types.is_boolean(table.schema.field("contact").type):
        raise DatasetError(
            f"has type {table.schema.field('contact').type}; expected bool",
            path=str(path),
            field="contact",
        )
    _check_labels(path, table, info)
    return info


def _check_labels(path: Path, table: pa.Table, info: EpisodeInfo) -> None:
    """The per-frame labels agree with the episode metadata: a marker episode has contact
    frames, and the ``link`` column names the target's link wherever it names one."""
    contact = table.column("contact")
    n_contact = int(pc.sum(pc.cast(contact, pa.int64())).as_py() or 0)
    if info.kind == "marker" and n_contact == 0:
        raise DatasetError(
            f"marker episode (marker {info.marker_id}) has no contact frames",
            path=str(path),
            field="contact",
        )
    if "link" not in table.column_names or n_contact == 0:
        return
    links = table.column("link")
    if pa.types.is_dictionary(links.type):
        links = links.cast(pa.string())
    if not pa.types.is_string(links.type) and not pa.types.is_large_string(links.type):
        raise DatasetError(f"has type {links.type}; expected string", path=str(path), field="link")
    named = pc.unique(pc.drop_null(pc.filter(links, contact))).to_pylist()
    want = info.target.get("link") if isinstance(info.target, dict) else None
    wrong = sorted(str(v) for v in named if v != want)
    if wrong:
        raise DatasetError(
            f"per-frame link {wrong[0]!r} differs from the episode's target link {want!r} "
            "(unitac.episode metadata)",
            path=str(path),
            field="link",
        )


def check_episodes(root: Path, meta: dict[str, Any], infos: Sequence[EpisodeInfo]) -> None:
    """Checks across the episodes and the folder: names against keys, rates, marker ids and
    the manifest (see `load_dataset`). Raises `DatasetError` naming the file and field."""
    rate = float(meta["rate_hz"])
    ids: set[int] | None = None
    markers = meta.get("markers")
    if isinstance(markers, dict) and isinstance(markers.get("markers"), list):
        ids = {int(m["id"]) for m in markers["markers"] if isinstance(m, dict) and "id" in m}
    for info in infos:
        path = str(root / info.file)
        stem = Path(info.file).name.removesuffix(EPISODE_SUFFIX)
        if info.key != stem:
            raise DatasetError(
                f"key {info.key!r} differs from the file name {stem!r}", path=path, field="key"
            )
        index = info.marker_id if info.kind == "marker" else info.point_index
        expect = episode_key(info.configuration, info.kind, index)
        if expect != info.key:
            raise DatasetError(
                f"configuration {info.configuration}, kind {info.kind!r} and index {index} make "
                f"the key {expect!r}, but the file is {stem!r}",
                path=path,
                field="configuration",
            )
        if abs(info.rate_hz - rate) > 1e-9 * max(1.0, rate):
            raise DatasetError(
                f"rate {info.rate_hz} Hz differs from dataset.json rate_hz {rate} Hz",
                path=path,
                field="rate_hz",
            )
        if ids is not None and info.marker_id is not None and info.marker_id not in ids:
            raise DatasetError(
                f"marker id {info.marker_id} is not in the dataset's marker set "
                f"(ids {min(ids)}..{max(ids)})"
                if ids
                else "the dataset's marker set is empty",
                path=path,
                field="marker_id",
            )
    _check_manifest(root, infos)


def _check_manifest(root: Path, infos: Sequence[EpisodeInfo]) -> None:
    path = root / MANIFEST_FILE
    if not path.is_file():
        return  # a folder written by another tool has no manifest
    from .manifest import Manifest

    done = Manifest.load(path).done
    have = {i.key: i.n_frames for i in infos}
    missing = sorted(set(done) - set(have))
    if missing:
        shown = ", ".join(f"{EPISODES_DIR}/{k}{EPISODE_SUFFIX}" for k in missing[:3])
        raise DatasetError(
            f"lists {len(missing)} finished episodes that are not on disk ({shown}"
            f"{', ...' if len(missing) > 3 else ''}); run the same `unitac collect` again to "
            "record them",
            path=str(path),
            field="done",
        )
    for k, n in sorted(done.items()):
        if have[k] != n:
            raise DatasetError(
                f"lists episode {k} with {n} frames, its file holds {have[k]}",
                path=str(path),
                field="done",
            )


def _check_columns(path: Path, names: list[str], joint_names: tuple[str, ...]) -> None:
    have = set(names)
    q_have = [c[2:] for c in names if c.startswith("q.")]
    if tuple(q_have) != joint_names:
        if len(q_have) != len(joint_names):
            raise DatasetError(
                f"episode has {len(q_have)} joints, dataset.json declares {len(joint_names)}: "
                f"{list(q_have)} vs {list(joint_names)}",
                path=str(path),
                field="q",
            )
        raise DatasetError(
            f"joint names {list(q_have)} do not match dataset.json joint_names {list(joint_names)}",
            path=str(path),
            field="q",
        )
    need = [
        "t",
        "contact",
        *[tau_column(j) for j in joint_names],
        *[f"p_base.{a}" for a in XYZ],
        *[f"f_base.{a}" for a in XYZ],
    ]
    for c in need:
        if c not in have:
            raise DatasetError("column missing", path=str(path), field=c)


def _col(table: pa.Table, name: str) -> FloatArray:
    out: FloatArray = table.column(name).to_numpy().astype(np.float64, copy=False)
    return out


Columns = dict[str, Any]


def _columns(
    tables: list[pa.Table],
    infos: list[EpisodeInfo],
    joint_names: tuple[str, ...],
    files: list[Path],
) -> Columns:
    """Concatenate the per-episode tables into (N, ...) arrays."""
    lengths = np.array([t.num_rows for t in tables], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    n_total = int(offsets[-1])
    n = len(joint_names)
    t = np.empty(n_total)
    q = np.empty((n_total, n))
    tau = np.empty((n_total, n))
    contact = np.empty(n_total, dtype=bool)
    p_base = np.empty((n_total, 3))
    f_base = np.empty((n_total, 3))
    extra_w: dict[str, int] = {}
    for info in infos:
        for ename, w in info.extra.items():
            extra_w.setdefault(ename, w)
    extra = {ename: np.full((n_total, w), np.nan) for ename, w in extra_w.items()}
    q_cols = [q_column(j) for j in joint_names]
    tau_cols = [tau_column(j) for j in joint_names]
    pf_cols = [f"p_base.{a}" for a in XYZ] + [f"f_base.{a}" for a in XYZ]
    core = ["t", *q_cols, *tau_cols, "contact", *pf_cols]
    # One concatenation of the (validated) core columns, then one conversion per column:
    # per-table conversions would cost ~10 us each, x columns x thousands of episodes.
    target = pa.schema([(c, pa.bool_() if c == "contact" else pa.float64()) for c in core])

    def core_of(tb: pa.Table) -> pa.Table:
        sel = tb.select(core).replace_schema_metadata(None)
        return sel if sel.schema.equals(target) else sel.cast(target)  # float32, ints

    big = pa.concat_tables([core_of(tb) for tb in tables])

    def column(name: str) -> Any:
        return big.column(name).to_numpy()

    t[:] = column("t")
    for k, c in enumerate(q_cols):
        q[:, k] = column(c)
    for k, c in enumerate(tau_cols):
        tau[:, k] = column(c)
    contact[:] = column("contact")
    for k, ax in enumerate(XYZ):
        p_base[:, k] = column(f"p_base.{ax}")
        f_base[:, k] = column(f"f_base.{ax}")
    for i, table in enumerate(tables):
        a, b = offsets[i], offsets[i + 1]
        for name, w in infos[i].extra.items():
            for k, c in enumerate(extra_columns(name, w, joint_names)):
                extra[name][a:b, k] = _col(table, c)
    return {
        "lengths": lengths,
        "t": t,
        "q": q,
        "tau": tau,
        "contact": contact,
        "p_base": p_base,
        "f_base": f_base,
        "extra": extra,
    }


def _write_cache(
    path: Path, fp: str, infos: list[EpisodeInfo], cols: Columns, joint_names: tuple[str, ...]
) -> None:
    """Best effort: a read-only dataset simply loads from Parquet every time."""
    n = len(joint_names)
    arrays: dict[str, pa.Array] = {"t": pa.array(cols["t"])}
    arrays["q"] = pa.FixedSizeListArray.from_arrays(pa.array(cols["q"].ravel()), n)
    arrays["tau"] = pa.FixedSizeListArray.from_arrays(pa.array(cols["tau"].ravel()), n)
    arrays["contact"] = pa.array(cols["contact"])
    for key in ("p_base", "f_base"):
        arrays[key] = pa.FixedSizeListArray.from_arrays(pa.array(cols[key].ravel()), 3)
    for name, v in cols["extra"].items():
        arrays[f"extra.{name}"] = pa.FixedSizeListArray.from_arrays(pa.array(v.ravel()), v.shape[1])
    doc = {
        "fingerprint": fp,
        "lengths": cols["lengths"].tolist(),
        "episodes": [i.to_json() for i in infos],
        "extra": {k: int(v.shape[1]) for k, v in cols["extra"].items()},
    }
    table = pa.table(arrays).replace_schema_metadata({CACHE_META_KEY: json.dumps(doc).encode()})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path.parent)  # what a killed cache write left behind
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path.name), dir=path.parent)
        os.fchmod(fd, FILE_MODE)
        os.close(fd)
        try:
            with pa.OSFile(tmp, "wb") as sink, pa.ipc.new_file(sink, table.schema) as w:
                w.write_table(table)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        return


def _read_cache(
    path: Path, fp: str, root: Path, files: list[Path], joint_names: tuple[str, ...]
) -> tuple[list[EpisodeInfo], Columns] | None:
    """The cached frames, or None when the cache is stale or unreadable (then rebuilt)."""
    try:
        with pa.memory_map(str(path), "r") as src:
            table = pa.ipc.open_file(src).read_all()
        doc = json.loads((table.schema.metadata or {})[CACHE_META_KEY])
    except (pa.ArrowException, OSError, KeyError, json.JSONDecodeError):
        return None
    try:
        return _parse_cache(table, doc, fp, root, files, joint_names)
    except (pa.ArrowException, KeyError, TypeError, ValueError, DatasetError):
        return None  # a damaged cache is rebuilt, never trusted


def _parse_cache(
    table: pa.Table,
    doc: Any,
    fp: str,
    root: Path,
    files: list[Path],
    joint_names: tuple[str, ...],
) -> tuple[list[EpisodeInfo], Columns] | None:
    if doc.get("fingerprint") != fp or len(doc.get("episodes", [])) != len(files):
        return None
    infos = [EpisodeInfo.from_json(e, path=str(root / e["file"])) for e in doc["episodes"]]
    if [root / i.file for i in infos] != files:
        return None
    n = len(joint_names)

    def fsl(name: str, width: int) -> FloatArray:
        arr = table.column(name).combine_chunks()
        out: FloatArray = np.array(arr.values.to_numpy(), dtype=np.float64).reshape(-1, width)
        return out

    cols: Columns = {
        "lengths": np.asarray(doc["lengths"], dtype=np.int64),
        "t": np.array(table.column("t").to_numpy(), dtype=np.float64),
        "q": fsl("q", n),
        "tau": fsl("tau", n),
        "contact": np.array(table.column("contact").to_numpy(zero_copy_only=False), dtype=bool),
        "p_base": fsl("p_base", 3),
        "f_base": fsl("f_base", 3),
        "extra": {k: fsl(f"extra.{k}", int(w)) for k, w in doc.get("extra", {}).items()},
    }
    return infos, cols


def _finish(
    root: Path,
    meta: dict[str, Any],
    joint_names: tuple[str, ...],
    files: list[Path],
    infos: list[EpisodeInfo],
    cols: Columns,
) -> Dataset:
    lengths = cols["lengths"]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    t, q, tau, contact, p_base = cols["t"], cols["q"], cols["tau"], cols["contact"], cols["p_base"]
    _validate_all(files, offsets, t, q, tau, contact, p_base)
    ep_index = np.repeat(np.arange(len(infos), dtype=np.int64), lengths)
    link_names = tuple(sorted({str(i.target["link"]) for i in infos if i.target}))

    def per_episode(values: list[Any], dtype: Any = np.int64) -> Any:
        return np.asarray(values, dtype=dtype)[ep_index]

    ep_link = np.array(
        [link_names.index(str(i.target["link"])) if i.target else -1 for i in infos], dtype=np.int64
    )
    columns = {
        "t": t,
        "q": q,
        "tau": tau,
        "contact": contact,
        "p_base": p_base,
        "f_base": cols["f_base"],
        "marker": per_episode([i.marker_id if i.marker_id is not None else -1 for i in infos]),
        "configuration": per_episode([i.configuration for i in infos]),
        "episode": ep_index,
        "instance": per_episode([i.instance for i in infos]),
        "kind": per_episode([KIND_CODES[i.kind] for i in infos], np.int8),
        "link": np.where(contact, ep_link[ep_index], -1).astype(np.int64),
        "link_names": link_names,
        "session": per_episode([i.session for i in infos], str),
    }
    fa = LabeledFrames.from_arrays(
        columns, joint_names=joint_names, episodes=infos, extra=cols["extra"]
    )
    return Dataset(path=root, meta=meta, episodes=infos, _arrays=fa, _offsets=offsets)


def _validate_all(
    files: list[Path],
    offsets: IntArray,
    t: FloatArray,
    q: FloatArray,
    tau: FloatArray,
    contact: NDArray[np.bool_],
    p_base: FloatArray,
) -> None:
    """Vectorised checks over all frames; the message names the episode file and frame."""

    def where(row: int) -> tuple[str, int]:
        i = int(np.searchsorted(offsets, row, side="right") - 1)
        return str(files[i]), row - int(offsets[i])

    for name, arr in (("t", t), ("q", q), ("tau", tau)):
        fin = np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)
        bad = np.logical_not(fin)
        if bad.any():
            f, r = where(int(np.argmax(bad)))
            raise DatasetError(f"NaN or inf at frame {r}", path=f, field=name)
    for name, arr in (("q", q), ("tau", tau)):
        big = (np.abs(arr) > MAX_READING).reshape(arr.shape[0], -1).any(axis=1)
        if big.any():
            f, r = where(int(np.argmax(big)))
            raise DatasetError(
                f"|{name}| = {np.abs(arr[int(np.argmax(big))]).max():g} at frame {r} is not a "
                f"joint reading (valid: |{name}| <= {MAX_READING:g})",
                path=f,
                field=name,
            )
    if len(t) > 1:
        ok = np.diff(t) > 0
        ok[offsets[1:-1] - 1] = True  # episode boundaries: time restarts
        if not ok.all():
            f, r = where(int(np.argmax(~ok)) + 1)
            raise DatasetError(f"time is not strictly increasing at frame {r}", path=f, field="t")
    missing = contact & ~np.isfinite(p_base).all(axis=1)
    if missing.any():
        f, r = where(int(np.argmax(missing)))
        raise DatasetError(
            f"contact is flagged at frame {r} but p_base is not finite", path=f, field="p_base"
        )


def merge(items: Sequence[Dataset | LabeledFrames]) -> LabeledFrames:
    """Concatenate the frames of several datasets of the same robot (e.g. instance 0 and 1).

    Episode indices are offset so they stay unique (``episodes`` is the concatenation); see
    `LabeledFrames.concat`. Raises `DatasetError` if joint names differ.
    """
    parts = [it.arrays() if isinstance(it, Dataset) else it for it in items]
    if not parts:
        raise DatasetError("merge needs at least one dataset")
    names = parts[0].joint_names
    for k, p in enumerate(parts[1:], start=1):
        if p.joint_names != names:
            where = str(items[k].path) if isinstance(items[k], Dataset) else f"item {k}"  # type: ignore[union-attr]
            raise DatasetError(
                f"joint names {list(p.joint_names)} differ from the first dataset's {list(names)}",
                path=where,
                field="joint_names",
            )
    if len(parts) == 1:
        return parts[0]
    return LabeledFrames.concat(parts)


def load_datasets(paths: Sequence[str | Path]) -> LabeledFrames:
    """Load several dataset folders and merge their frames (see `merge`)."""
    return merge([load_dataset(p) for p in paths])
