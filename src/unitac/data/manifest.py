"""The session manifest: which recordings of a collection are finished (for resume).

``DIR/manifest.json``::

    {"format": "unitac.manifest", "version": 1,
     "fingerprint": {...collection parameters...},
     "done": {"c0000_none": 78, "c0000_m000": 78, ...},     # key -> frames in the file
     "runs": [{"started": "...", "command": "..."}]}

Compact on purpose: it is rewritten after every recording (5,250 times for Spot's paper
protocol), so each entry is a few bytes.

Written atomically after each episode file is in place, so the manifest never lists an episode
that is not on disk. A file on disk that the manifest does not list (killed between the two
renames) is simply recorded again on resume.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DatasetError
from .format import EPISODE_SUFFIX, EPISODES_DIR, MANIFEST_FILE
from .writer import atomic_write_json

MANIFEST_FORMAT = "unitac.manifest"
MANIFEST_VERSION = 1


def _short(value: Any, *, limit: int = 60) -> str:
    """`repr` of a fingerprint value, cut to `limit` characters (a marker set runs to pages)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + " ..."


@dataclass
class Manifest:
    """Mutable record of a collection's progress; every change is saved atomically."""

    path: Path
    fingerprint: dict[str, Any]
    done: dict[str, int] = field(default_factory=dict)
    runs: list[dict[str, Any]] = field(default_factory=list)

    @staticmethod
    def open(dataset_dir: str | Path, fingerprint: Mapping[str, Any]) -> Manifest:
        """Open the folder's manifest, or start one. Raises `ConfigError` if the folder holds a
        collection with different parameters (names the differing fields)."""
        path = Path(dataset_dir) / MANIFEST_FILE
        fp = json.loads(json.dumps(dict(fingerprint)))  # normalise (tuples -> lists)
        if not path.exists():
            m = Manifest(path=path, fingerprint=fp)
            m.save()
            return m
        return Manifest.check(dataset_dir, fp)

    @staticmethod
    def check(dataset_dir: str | Path, fingerprint: Mapping[str, Any]) -> Manifest:
        """Read the folder's existing manifest (writes nothing) and raise `ConfigError` unless
        it was recorded with `fingerprint` (another robot is named first, as such)."""
        path = Path(dataset_dir) / MANIFEST_FILE
        fp = json.loads(json.dumps(dict(fingerprint)))
        m = Manifest.load(path)
        if m.fingerprint == fp:
            return m
        was_robot, now_robot = m.fingerprint.get("robot"), fp.get("robot")
        if was_robot != now_robot:
            raise ConfigError(
                f"this folder holds a dataset of robot {was_robot!r}, not {now_robot!r}; "
                "choose another --out (or --robot "
                f"{was_robot}" + " to resume it)",
                path=str(path),
                field="fingerprint.robot",
            )
        keys = sorted(set(m.fingerprint) | set(fp))
        diff = [k for k in keys if m.fingerprint.get(k) != fp.get(k)]
        detail = "; ".join(
            f"{k}: was {_short(m.fingerprint.get(k))}, now {_short(fp.get(k))}" for k in diff
        )
        raise ConfigError(
            f"this folder holds a collection with other parameters ({detail}); "
            "re-run with the same options to resume, or choose another --out",
            path=str(path),
        )

    @staticmethod
    def load(path: str | Path) -> Manifest:
        p = Path(path)
        try:
            doc = json.loads(p.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(f"not valid JSON (line {e.lineno}: {e.msg})", path=str(p)) from None
        except UnicodeDecodeError as e:
            raise DatasetError(
                f"not a text file (byte {e.start} is not UTF-8); expected JSON", path=str(p)
            ) from None
        if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
            raise DatasetError(
                f"not a unitac manifest (format must be {MANIFEST_FORMAT!r})",
                path=str(p),
                field="format",
            )
        if doc.get("version") != MANIFEST_VERSION:
            raise DatasetError(
                f"manifest version {doc.get('version')!r} is not supported "
                f"(valid: {MANIFEST_VERSION})",
                path=str(p),
                field="version",
            )
        return Manifest(
            path=p,
            fingerprint=dict(doc.get("fingerprint") or {}),
            done={str(k): int(v) for k, v in dict(doc.get("done") or {}).items()},
            runs=list(doc.get("runs") or []),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "fingerprint": self.fingerprint,
            "done": self.done,
            "runs": self.runs,
        }

    def save(self) -> None:
        atomic_write_json(self.path, self.to_json(), indent=None)

    def is_done(self, key: str) -> bool:
        return key in self.done

    def mark_done(self, key: str, *, n_frames: int) -> None:
        """Record that episode `key` (file ``episodes/<key>.parquet``) is on disk."""
        self.done[key] = int(n_frames)
        self.save()

    def forget(self, keys: Iterable[str]) -> list[str]:
        """Mark recordings pending again (``--redo``); returns the keys that were done."""
        out = [k for k in keys if k in self.done]
        for k in out:
            del self.done[k]
        if out:
            self.save()
        return out

    def missing_files(self, dataset_dir: str | Path) -> list[str]:
        """Keys the manifest lists as done whose episode file is not on disk (sorted)."""
        d = Path(dataset_dir) / EPISODES_DIR
        return sorted(k for k in self.done if not (d / f"{k}{EPISODE_SUFFIX}").is_file())

    def reconcile(self, dataset_dir: str | Path) -> list[str]:
        """Mark pending again every done recording whose file is gone (resume re-records
        them); returns their keys."""
        return self.forget(self.missing_files(dataset_dir))

    def add_run(self, info: Mapping[str, Any]) -> None:
        self.runs.append(dict(info))
        self.save()
