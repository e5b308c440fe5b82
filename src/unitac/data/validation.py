"""Checks that a dataset's metadata and episodes are what the format promises.

Every failure raises `DatasetError` naming the file and the field.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DatasetError
from .format import DATASET_FORMAT, SCHEMA_VERSION

#: the largest |q| [rad or m] and |tau| [Nm or N] a recording may hold: far beyond any joint,
#: low enough that squares and distances stay finite (q = 1e300 made the KNN index out of range)
MAX_READING = 1e6


def check_dataset_json(doc: Any, *, path: str) -> dict[str, Any]:
    """Validate the top level of ``dataset.json``; returns it."""
    if not isinstance(doc, dict):
        raise DatasetError("expected a JSON object", path=path)
    if doc.get("format") != DATASET_FORMAT:
        raise DatasetError(
            f"format is {doc.get('format')!r}, expected {DATASET_FORMAT!r}",
            path=path,
            field="format",
        )
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DatasetError(
            f"schema version {version!r} is not supported by this unitac (valid: {SCHEMA_VERSION})",
            path=path,
            field="schema_version",
        )
    for key, typ, want in (
        ("robot", str, "a robot name (string)"),
        ("joint_names", list, "a list of joint names"),
        ("rate_hz", (int, float), "a number [Hz]"),
        ("instance", int, "an integer >= 0"),
    ):
        if key not in doc:
            raise DatasetError(f"missing {key!r}", path=path, field=key)
        if not isinstance(doc[key], typ) or isinstance(doc[key], bool):
            raise DatasetError(
                f"has type {type(doc[key]).__name__}; expected {want}", path=path, field=key
            )
    names = doc["joint_names"]
    if not names or not all(isinstance(j, str) for j in names):
        raise DatasetError(
            "must be a non-empty list of joint names", path=path, field="joint_names"
        )
    if len(set(names)) != len(names):
        raise DatasetError(f"has duplicate joint names: {names}", path=path, field="joint_names")
    n_joints = doc.get("n_joints", len(names))
    if isinstance(n_joints, bool) or n_joints != len(names):
        raise DatasetError(
            f"is {n_joints!r}, but joint_names lists {len(names)} joints",
            path=path,
            field="n_joints",
        )
    if not 0 < float(doc["rate_hz"]) < float("inf"):
        raise DatasetError(
            f"must be a finite number > 0 [Hz], got {doc['rate_hz']}", path=path, field="rate_hz"
        )
    if doc["instance"] < 0:
        raise DatasetError(f"must be >= 0, got {doc['instance']}", path=path, field="instance")
    return doc


def check_frames(
    *,
    path: str,
    t: NDArray[np.float64],
    q: NDArray[np.float64],
    tau: NDArray[np.float64],
    n_joints: int,
    contact: NDArray[np.bool_] | None = None,
    p_base: NDArray[np.float64] | None = None,
) -> None:
    """Per-frame checks: non-empty, shapes, finite t/q/tau, strictly increasing t, and a
    finite contact point wherever contact is flagged."""
    n = int(t.shape[0])
    if n == 0:
        raise DatasetError("episode has no frames (empty episode)", path=path, field="t")
    if q.shape != (n, n_joints):
        raise DatasetError(f"shape {q.shape}, expected ({n}, {n_joints})", path=path, field="q")
    if tau.shape != (n, n_joints):
        raise DatasetError(f"shape {tau.shape}, expected ({n}, {n_joints})", path=path, field="tau")
    for name, arr in (("t", t), ("q", q), ("tau", tau)):
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise DatasetError(f"NaN or inf at frame {row}", path=path, field=name)
    for name, arr in (("q", q), ("tau", tau)):
        big = np.abs(arr) > MAX_READING
        if big.any():
            row = int(np.argwhere(big)[0][0])
            raise DatasetError(
                f"|{name}| = {np.abs(arr[row]).max():g} at frame {row} is not a joint reading "
                f"(valid: |{name}| <= {MAX_READING:g})",
                path=path,
                field=name,
            )
    if n > 1:
        dt = np.diff(t)
        if not (dt > 0).all():
            row = int(np.argmax(dt <= 0)) + 1
            raise DatasetError(
                f"time is not strictly increasing at frame {row} "
                f"({t[row - 1]:.6f} -> {t[row]:.6f} s)",
                path=path,
                field="t",
            )
    if contact is not None and p_base is not None:
        if contact.shape != (n,) or p_base.shape != (n, 3):
            raise DatasetError(
                f"contact {contact.shape} / p_base {p_base.shape} do not match {n} frames",
                path=path,
            )
        missing = contact & ~np.isfinite(p_base).all(axis=1)
        if missing.any():
            row = int(np.argmax(missing))
            raise DatasetError(
                f"contact is flagged at frame {row} but p_base is not finite",
                path=path,
                field="p_base",
            )
