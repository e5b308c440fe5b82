"""Writing output folders and files safely: the one helper every writer uses.

A command that writes to a path the user names (``train --out``, ``collect --out``, ``eval
--out``, ``export --onnx``, ``demo --out``) writes only where:

- nothing exists yet, or
- an empty folder exists, or
- an earlier output of the *same kind* exists: its format marker ``.unitac-output.json``
  (``{"format": "unitac.output", "kind": ..., "files": [...]}``) names the kind, or, for folders
  from before the marker, its own format file does (``config.json`` of a bundle,
  ``dataset.json`` / ``manifest.json`` of a dataset, ``report.json`` of a report).

Anything else is refused with one line (`OutputFolderError`) naming the path and what it holds.

`replace_output_dir` writes a whole folder (a bundle) into a temporary sibling and renames it
into place, so a reader sees the old folder or the new one, never a mix. The folder it replaces
is removed only when every entry in it is one the tool wrote (listed in its marker, or a known
file of its kind); else the replace is refused, naming the entries it would have lost.
`claim_output_dir` prepares a folder that is filled file by file (a dataset, a report, a demo):
each file is then written atomically (`atomic_write_bytes`).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from ..errors import OutputFolderError
from .writer import (
    atomic_write_json,
    fsync_dir,
    owner_gone,
    remove_stale_temporaries,
    temp_owner,
    temp_prefix,
)

MARKER_FILE = ".unitac-output.json"
OUTPUT_FORMAT = "unitac.output"
OUTPUT_VERSION = 1

#: the files a folder of each kind held before markers existed (safe to replace)
LEGACY_FILES: dict[str, frozenset[str]] = {
    "bundle": frozenset({"config.json", "model.safetensors"}),
}


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _format_of(path: Path) -> str | None:
    doc = _json(path)
    return str(doc.get("format")) if isinstance(doc, dict) and "format" in doc else None


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The folder's marker document, or None when it has none (or an unreadable one)."""
    doc = _json(folder / MARKER_FILE)
    if isinstance(doc, dict) and doc.get("format") == OUTPUT_FORMAT and "kind" in doc:
        return doc
    return None


def output_kind(folder: str | Path) -> str | None:
    """What kind of unitac output `folder` holds (bundle, dataset, report, demo), or None."""
    p = Path(folder)
    if not p.is_dir():
        return None
    marker = read_marker(p)
    if marker is not None:
        return str(marker["kind"])
    if _format_of(p / "config.json") == "unitac.bundle":
        return "bundle"
    if _format_of(p / "dataset.json") == "unitac.dataset":
        return "dataset"
    if _format_of(p / "manifest.json") == "unitac.manifest":
        return "dataset"  # a collection killed before it wrote dataset.json
    if (p / ".unitac-lock").is_file():
        return "dataset"  # a dataset folder's lock (unitac.data.lock.LOCK_FILE)
    if (p / "results.json").is_file() or output_kind(p / "data_instance0") == "dataset":
        return "demo"  # a demo's robot folder holds data_instance0 (and a report, a bundle)
    subs = [e for e in p.iterdir() if not e.name.startswith(".")] if p.is_dir() else []
    if subs and all(e.is_dir() and output_kind(e) == "demo" for e in subs):
        return "demo"  # a demo's top folder: one demo folder per robot
    report = _json(p / "report.json")
    if isinstance(report, dict) and "splits" in report and "robot" in report:
        return "report"
    return None


def _describe(folder: Path) -> str:
    kind = output_kind(folder)
    if kind is not None:
        return f"it holds a unitac {kind}"
    names = sorted(e.name for e in folder.iterdir())
    shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
    return f"it is not empty and not unitac output ({len(names)} entries: {shown})"


def _check_parent(path: Path) -> None:
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                # the same line as the OSError a write under it gives (docs/reliability.md)
                raise OutputFolderError(
                    "is a file where a folder is needed (ENOTDIR)", path=str(parent)
                )
            return


def _entries(folder: Path) -> list[str]:
    """Entries of a folder, ignoring temporaries of writers that are gone."""
    out = []
    for e in folder.iterdir():
        owner = temp_owner(e.name)
        if owner is not None and owner_gone(*owner):
            continue
        out.append(e.name)
    return out


def check_output_dir(path: str | Path, *, kind: str, accept: Iterable[str] = ()) -> bool:
    """Raise `OutputFolderError` unless `path` may receive output of `kind`: it is absent,
    an empty folder, or holds output of `kind` (or of a kind in `accept`). Returns whether it
    already holds such output."""
    p = Path(path)
    ok = {kind, *accept}
    _check_parent(p)
    if not p.exists() and not p.is_symlink():
        return False
    if not p.is_dir():
        raise OutputFolderError(
            f"is a file, not a folder; refusing to replace it with a {kind}", path=str(p)
        )
    if not _entries(p):
        return False
    got = output_kind(p)
    if got in ok:
        return True
    raise OutputFolderError(
        f"{_describe(p)}; refusing to write a {kind} there (choose an absent or empty folder)",
        path=str(p),
    )


def _marker_doc(kind: str, files: list[str] | None) -> dict[str, Any]:
    from .writer import provenance

    doc: dict[str, Any] = {"format": OUTPUT_FORMAT, "version": OUTPUT_VERSION, "kind": kind}
    if files is not None:
        doc["files"] = files
    doc["written"] = provenance()
    return doc


def claim_output_dir(path: str | Path, *, kind: str, accept: Iterable[str] = ()) -> Path:
    """Make `path` a folder for output of `kind` that is filled file by file: check it
    (`check_output_dir`), create it, and write its marker when it has none. Returns the path."""
    p = Path(path)
    check_output_dir(p, kind=kind, accept=accept)
    p.mkdir(parents=True, exist_ok=True)
    if read_marker(p) is None:
        atomic_write_json(p / MARKER_FILE, _marker_doc(kind, None))
    return p


def _owned_files(folder: Path, kind: str) -> frozenset[str]:
    marker = read_marker(folder)
    if marker is not None and isinstance(marker.get("files"), list):
        return frozenset(str(f) for f in marker["files"]) | {MARKER_FILE}
    return LEGACY_FILES.get(kind, frozenset()) | {MARKER_FILE}


def _tree_files(folder: Path) -> list[str]:
    return sorted(
        p.relative_to(folder).as_posix()
        for p in folder.rglob("*")
        if p.is_file() and p.name != MARKER_FILE
    )


def replace_output_dir(path: str | Path, *, kind: str, fill: Callable[[Path], None]) -> Path:
    """Write a whole output folder of `kind` atomically: `fill(tmp)` writes the files into a
    temporary sibling folder, which then replaces `path`.

    Refused (`OutputFolderError`, nothing changed) when `path` is not absent, empty, or an
    earlier output of `kind`, or when the earlier output holds entries this tool did not write
    (they are named). On Linux the old and new folders are swapped in one step
    (`_exchange`); elsewhere with two renames, between which `path` is briefly absent. A crash
    leaves the old folder or the new one, plus at most dot-named temporary siblings of this
    process that the next writer removes.
    """
    p = Path(path)
    if p.is_symlink() and p.is_dir():
        p = p.resolve()  # replace the folder the link points to, keep the link
    existed = check_output_dir(p, kind=kind)
    if existed:
        owned = _owned_files(p, kind)
        foreign = sorted(set(_entries(p)) - {f.split("/", 1)[0] for f in owned})
        if foreign:
            raise OutputFolderError(
                f"holds entries this tool did not write ({', '.join(foreign[:5])}); refusing to "
                f"replace the {kind} (move them away or choose another folder)",
                path=str(p),
            )
    elif p.is_dir():
        remove_stale_temporaries(p)  # an "empty" folder may hold a dead writer's temporaries
    p.parent.mkdir(parents=True, exist_ok=True)
    _remove_dead_siblings(p, kind)
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(p.name), dir=p.parent))
    try:
        os.chmod(tmp, 0o755)
        fill(tmp)
        atomic_write_json(tmp / MARKER_FILE, _marker_doc(kind, _tree_files(tmp)))
        fsync_dir(tmp)
        if existed and _exchange(tmp, p):
            _remove_owned(tmp, owned)  # tmp now holds the old folder
        elif existed:
            old = Path(tempfile.mkdtemp(prefix=temp_prefix(p.name + ".old"), dir=p.parent))
            os.replace(p, old)  # rename onto the empty placeholder folder
            os.replace(tmp, p)
            _remove_owned(old, owned)
        else:
            os.replace(tmp, p)  # also onto an empty folder
        fsync_dir(p.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return p


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders in one step (Linux ``renameat2(RENAME_EXCHANGE)``), so that a reader of
    `b` sees the old folder or the new one and never none. False where unsupported (then the
    caller renames twice)."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove_owned(folder: Path, owned: frozenset[str]) -> None:
    """Remove the files this tool wrote from `folder`, then the folder if that emptied it."""
    for name in owned:
        f = folder / name
        if f.is_file() or f.is_symlink():
            f.unlink(missing_ok=True)
    for d in [*sorted((q for q in folder.rglob("*") if q.is_dir()), reverse=True), folder]:
        with contextlib.suppress(OSError):  # something we did not write appeared: leave it
            d.rmdir()


def _remove_dead_siblings(p: Path, kind: str) -> None:
    """Remove temporary siblings (``.tmp~pid~host~NAME.*``) that a killed writer left: a new
    folder being filled (all of it ours), or an old one set aside (only the files it lists as
    ours: anything else in it stays)."""
    for q in p.parent.iterdir():
        owner = temp_owner(q.name)
        if owner is None or not owner_gone(*owner) or not q.is_dir() or q.is_symlink():
            continue
        rest = q.name.split("~", 3)[-1]
        if rest.startswith(p.name + ".old."):
            _remove_owned(q, _owned_files(q, kind))
        elif rest.startswith(p.name + "."):
            shutil.rmtree(q, ignore_errors=True)


def replace_output_file(
    path: str | Path,
    *,
    kind: str,
    is_ours: Callable[[Path], bool],
    write: Callable[[Path], None],
) -> Path:
    """Write one output file atomically: `write(tmp)` writes a temporary in the same folder,
    renamed onto `path`. Refused unless `path` is absent or `is_ours(path)` (an earlier output
    of `kind`, e.g. an ONNX file whose metadata names unitac)."""
    p = check_output_file(path, kind=kind, is_ours=is_ours)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=temp_prefix(p.name), dir=p.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
        fsync_dir(p.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def check_output_file(path: str | Path, *, kind: str, is_ours: Callable[[Path], bool]) -> Path:
    """Raise `OutputFolderError` unless one output file of `kind` may be written at `path`: it
    is absent, or `is_ours(path)` (an earlier output of `kind`). Call it before long work, so
    that a refusal comes before the work, not after."""
    p = Path(path)
    _check_parent(p)
    if p.exists() or p.is_symlink():
        if p.is_dir():
            raise OutputFolderError(f"is a folder; {kind} is one file", path=str(p))
        if not is_ours(p):
            raise OutputFolderError(
                f"exists and is not {kind} this tool wrote; refusing to replace it "
                "(remove it yourself or choose another path)",
                path=str(p),
            )
    return p


def json_has_keys(*keys: str, fmt: str | None = None) -> Callable[[Path], bool]:
    """An `is_ours` test for a JSON output: a JSON object holding `keys` (and, if `fmt` is
    given, ``"format": fmt``)."""

    def is_ours(path: Path) -> bool:
        doc = _json(path)
        if not isinstance(doc, dict) or any(k not in doc for k in keys):
            return False
        return fmt is None or doc.get("format") == fmt

    return is_ours


def write_output_text(
    path: str | Path, text: str, *, kind: str, is_ours: Callable[[Path], bool]
) -> Path:
    """Write a text output file atomically, replacing only an earlier output of `kind`."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())

    return replace_output_file(path, kind=kind, is_ours=is_ours, write=write)
