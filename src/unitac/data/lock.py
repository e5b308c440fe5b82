"""An exclusive lock per dataset folder, so two collectors never write one folder at once.

``DIR/.unitac-lock`` is locked with ``flock(LOCK_EX | LOCK_NB)`` and holds its holder as JSON::

    {"pid": 4242, "host": "lab-pc", "token": "9f0c...", "started": "2026-...Z",
     "command": "unitac collect ..."}

- A second process that tries to lock the folder is refused at once with one line naming the
  holder (`DatasetLockedError`).
- The kernel releases an flock when its holder dies (SIGKILL, crash), so a lock left by a dead
  process is taken over: the file still names the old holder, and `DatasetLock.acquire` returns
  a message saying whose lock it took over.
- On release the file is emptied, never unlinked: unlinking a lock file while another process
  waits on it would give two holders on two inodes.

Worker processes (a parallel collection): the *parent* holds the lock on behalf of its workers
for the whole run and hands them `DatasetLock.token`. Workers never lock; before writing they
call `verify_lock(folder, token)`, which fails unless the lock file still names that token (the
parent is alive and holds the folder). Each worker's temporaries carry the worker's own pid
(`unitac.data.writer.temp_prefix`), so when a worker dies its files are removed by the next
cleaner (`remove_stale_temporaries`), while a live worker's files are never touched.

flock is advisory and local: folders on network file systems are not protected across hosts.
"""

from __future__ import annotations

import fcntl
import json
import os
import secrets
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from ..errors import DatasetLockedError
from .writer import host_name, pid_alive

LOCK_FILE = ".unitac-lock"


def _holder_text(doc: dict[str, Any]) -> str:
    cmd = str(doc.get("command") or "?")
    if len(cmd) > 80:
        cmd = cmd[:77] + "..."
    return (
        f"pid {doc.get('pid', '?')} on host {doc.get('host', '?')} "
        f"(since {doc.get('started', '?')}: {cmd})"
    )


def read_holder(folder: str | Path) -> dict[str, Any] | None:
    """The holder the lock file names (None when empty, absent or unreadable)."""
    try:
        text = (Path(folder) / LOCK_FILE).read_text()
    except OSError:
        return None
    try:
        doc = json.loads(text) if text.strip() else None
    except ValueError:
        return None
    return doc if isinstance(doc, dict) else None


class DatasetLock:
    """The exclusive lock of one dataset folder (a context manager; see the module docstring).

    folder: the dataset folder (created if absent); command: what the holder runs (shown to a
    refused process; default the command line).
    """

    def __init__(self, folder: str | Path, *, command: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self.command = command if command is not None else " ".join(sys.argv)
        self.token = secrets.token_hex(8)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> list[str]:
        """Take the lock; returns messages (a dead holder's lock taken over). Raises
        `DatasetLockedError` naming the holder when another live process holds it."""
        if self._fd is not None:
            return []
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            holder = read_holder(self.folder) or {}
            raise DatasetLockedError(
                f"another process is writing this dataset: {_holder_text(holder)}; wait for it "
                "to finish, or collect into another --out",
                path=str(self.folder),
                holder=holder,
            ) from None
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        messages: list[str] = []
        prev = read_holder(self.folder)
        if prev is not None and prev.get("token") != self.token:
            gone = prev.get("host") != host_name() or not pid_alive(int(prev.get("pid", -1)))
            why = "that process is gone" if gone else "it no longer holds the lock"
            messages.append(
                f"{self.folder}: took over the lock left by {_holder_text(prev)}: {why}"
            )
        doc = {
            "pid": os.getpid(),
            "host": host_name(),
            "token": self.token,
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "command": self.command,
        }
        data = json.dumps(doc).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
        os.fsync(fd)
        return messages

    def release(self) -> None:
        """Empty the lock file and unlock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self) -> DatasetLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def verify_lock(folder: str | Path, token: str) -> None:
    """For a worker writing on behalf of the lock's holder: raise `DatasetLockedError` unless
    the folder's lock file names `token` (the parent still holds the folder)."""
    holder = read_holder(folder) or {}
    if holder.get("token") != token:
        raise DatasetLockedError(
            "this worker's parent no longer holds the dataset lock"
            + (f" (now: {_holder_text(holder)})" if holder else ""),
            path=str(folder),
            holder=holder,
        )
