"""Writing datasets: atomic files, episode tables, ``dataset.json``.

Atomic means: write a temporary file in the same folder, flush and fsync it, ``os.replace`` it
onto the final name, then fsync the folder. A crash leaves either the old file, the new file,
or a dot-prefixed temporary that the loader ignores.

Temporaries carry their writer's identity in their name, ``.tmp~<pid>~<host>~<name>.<random>``,
so a cleaner removes only the files of a writer that is gone (`remove_stale_temporaries`): a
process on this host whose pid no longer runs. Files of a live writer, or of another host, are
never touched.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .._version import __version__
from ..errors import DatasetError
from ..robots.markers import MarkerSet
from ..types import EpisodeArrays
from .format import (
    DATASET_FILE,
    DATASET_FORMAT,
    EPISODE_META_KEY,
    EPISODE_SUFFIX,
    EPISODES_DIR,
    SCHEMA_VERSION,
    UNITS,
    XYZ,
    EpisodeInfo,
    encode_episode_meta,
    extra_columns,
    q_column,
    tau_column,
)
from .validation import check_dataset_json, check_frames

#: every temporary this tool writes starts with this (the loader skips dot-files)
TMP_PREFIX = ".tmp~"
#: temporaries of versions before writer identities (cleaned once older than this [s])
LEGACY_TMP_PREFIX = ".tmp-"
LEGACY_TMP_AGE_S = 600.0
#: permissions of written files (mkstemp would leave 0600)
FILE_MODE = 0o644


def fsync_dir(path: str | Path) -> None:
    """fsync a folder so a rename inside it is durable (no-op where unsupported)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def host_name() -> str:
    """This host's name as temporaries and lock files record it (safe characters only)."""
    return "".join(c if c.isalnum() or c in ".-_" else "_" for c in socket.gethostname()) or "host"


def temp_prefix(name: str) -> str:
    """Prefix of a temporary for final file name `name`, naming this process and host."""
    return f"{TMP_PREFIX}{os.getpid()}~{host_name()}~{name}."


def temp_owner(name: str) -> tuple[int, str] | None:
    """(pid, host) of the writer of temporary `name`, or None when it is not one of ours."""
    if not name.startswith(TMP_PREFIX):
        return None
    parts = name[len(TMP_PREFIX) :].split("~", 2)
    if len(parts) < 3 or not parts[0].isdigit():
        return None
    return int(parts[0]), parts[1]


def pid_alive(pid: int) -> bool:
    """Whether process `pid` runs on this host (a pid we may not signal counts as running)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def owner_gone(pid: int, host: str) -> bool:
    """True only when the writer is known to be gone: this host, and the pid does not run."""
    return host == host_name() and not pid_alive(pid)


def _named(e: OSError, path: Path) -> OSError:
    """The same OSError, naming `path` when it names no file (a write's ENOSPC, EIO...)."""
    if e.filename is not None or e.errno is None:
        return e
    return type(e)(e.errno, e.strerror or str(e), str(path))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` atomically (tmp in the same folder, fsync, rename, fsync folder).
    An OSError (full disk, read-only folder) names `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path.name), dir=path.parent)
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise _named(e, path) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write_json(path: str | Path, doc: Any, *, indent: int | None = 1) -> None:
    """`atomic_write_bytes` of a JSON document (indent None: compact)."""
    sep = (",", ":") if indent is None else None
    atomic_write_bytes(path, (json.dumps(doc, indent=indent, separators=sep) + "\n").encode())


def remove_stale_temporaries(folder: str | Path) -> int:
    """Delete the temporaries that writers which are gone left in `folder`; returns how many.

    A temporary is removed only when its writer (pid, host in its name) is a process of this
    host that no longer runs; those of running writers and of other hosts are kept. A
    temporary of an older unitac (``.tmp-*``, no identity) is removed once it is older than
    `LEGACY_TMP_AGE_S`. Only files are removed (a temporary folder is left alone).
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    n = 0
    now = time.time()
    for p in folder.iterdir():
        owner = temp_owner(p.name)
        if owner is not None:
            stale = owner_gone(*owner)
        elif p.name.startswith(LEGACY_TMP_PREFIX):
            try:
                stale = now - p.stat().st_mtime > LEGACY_TMP_AGE_S
            except OSError:
                continue
        else:
            continue
        if stale and p.is_file() and not p.is_symlink():
            p.unlink(missing_ok=True)
            n += 1
    return n


def episode_table(arrays: EpisodeArrays, info: EpisodeInfo, joint_names: Sequence[str]) -> pa.Table:
    """The Parquet table of one episode (columns as in `unitac.data.format`)."""
    names = tuple(joint_names)
    n = len(names)
    t = np.asarray(arrays.t, dtype=np.float64)
    q = np.asarray(arrays.q, dtype=np.float64)
    tau = np.asarray(arrays.tau, dtype=np.float64)
    contact = np.asarray(arrays.contact, dtype=bool)
    p_base = np.asarray(arrays.p_base, dtype=np.float64)
    f_base = np.asarray(arrays.f_base, dtype=np.float64)
    check_frames(path=info.file, t=t, q=q, tau=tau, n_joints=n, contact=contact, p_base=p_base)
    if f_base.shape != (len(t), 3):
        raise DatasetError(
            f"shape {f_base.shape}, expected ({len(t)}, 3)", path=info.file, field="f_base"
        )
    cols: dict[str, pa.Array] = {"t": pa.array(t)}
    for k, j in enumerate(names):
        cols[q_column(j)] = pa.array(q[:, k])
    for k, j in enumerate(names):
        cols[tau_column(j)] = pa.array(tau[:, k])
    cols["contact"] = pa.array(contact)
    for k, ax in enumerate(XYZ):
        cols[f"p_base.{ax}"] = pa.array(p_base[:, k])
    for k, ax in enumerate(XYZ):
        cols[f"f_base.{ax}"] = pa.array(f_base[:, k])
    link = arrays.link
    link_col = pa.array([link if c else None for c in contact.tolist()], type=pa.string())
    cols["link"] = link_col.dictionary_encode()
    widths: dict[str, int] = {}
    for name, val in arrays.extra.items():
        v = np.asarray(val)
        if v.ndim not in (1, 2) or v.shape[0] != len(t):
            raise DatasetError(
                f"has shape {v.shape}, expected ({len(t)},) or ({len(t)}, k)",
                path=info.file,
                field=name,
            )
        widths[name] = 1 if v.ndim == 1 else int(v.shape[1])
    if widths != dict(info.extra):
        raise DatasetError(
            f"episode metadata declares extra signals {dict(info.extra)}, arrays hold {widths}",
            path=info.file,
            field="extra",
        )
    for name, val in sorted(arrays.extra.items()):
        v = np.asarray(val, dtype=np.float64)
        if v.ndim == 1:
            v = v[:, None]
        for k, col in enumerate(extra_columns(name, v.shape[1], names)):
            cols[col] = pa.array(v[:, k])
    table = pa.table(cols)
    return table.replace_schema_metadata({EPISODE_META_KEY: encode_episode_meta(info)})


def write_episode(
    dataset_dir: str | Path, arrays: EpisodeArrays, info: EpisodeInfo, joint_names: Sequence[str]
) -> Path:
    """Write one episode atomically to ``DIR/<info.file>``; returns its path."""
    dataset_dir = Path(dataset_dir)
    path = dataset_dir / info.file
    table = episode_table(arrays, info, joint_names)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path.name), dir=path.parent)
    os.fchmod(fd, FILE_MODE)
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="snappy")
        fd2 = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd2)
        finally:
            os.close(fd2)
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise _named(e, path) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path


def provenance() -> dict[str, Any]:
    return {
        "unitac_version": __version__,
        "command": " ".join(sys.argv),
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "host": socket.gethostname(),
        "python": sys.version.split()[0],
    }


def dataset_json(
    *,
    robot: str,
    joint_names: Sequence[str],
    rate_hz: float,
    instance: int,
    markers: MarkerSet | None,
    source: Mapping[str, Any],
    seeds: Mapping[str, int],
    collection: Mapping[str, Any],
    extra_signals: Mapping[str, int] | None = None,
    robot_profile: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``dataset.json`` document (see docs/dataset.md).

    robot_profile: the robot's profile as JSON (`unitac.robots.RobotProfile.to_json`: where
    the description was, package paths, xacro args, content hash, sensor choice), so that
    commands reading the dataset rebuild the robot without being told it again.
    """
    doc = {
        "format": DATASET_FORMAT,
        "schema_version": SCHEMA_VERSION,
        "robot": robot,
        "joint_names": list(joint_names),
        "n_joints": len(joint_names),
        "rate_hz": float(rate_hz),
        "units": dict(UNITS),
        "instance": int(instance),
        "episodes_dir": EPISODES_DIR,
        "episode_suffix": EPISODE_SUFFIX,
        "markers": markers.to_json() if markers is not None else None,
        "source": dict(source),
        "seeds": {k: int(v) for k, v in seeds.items()},
        "collection": dict(collection),
        "extra_signals": dict(extra_signals or {}),
        "provenance": provenance(),
    }
    if robot_profile is not None:
        doc["robot_profile"] = dict(robot_profile)
    return doc


def write_dataset_json(dataset_dir: str | Path, doc: Mapping[str, Any]) -> Path:
    """Validate and write ``dataset.json`` atomically."""
    path = Path(dataset_dir) / DATASET_FILE
    check_dataset_json(dict(doc), path=str(path))
    atomic_write_json(path, dict(doc))
    return path
