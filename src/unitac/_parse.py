"""Small readers and parsers of configuration files and values, shared by every layer that
reads a file (a leaf: it imports only `unitac.errors` and `unitac.types`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError
from .types import FloatArray


def read_text(path: str | Path, *, missing: str) -> str:
    """The text (UTF-8) of the file at `path`.

    Raises `ConfigError` naming the file: `missing` (e.g. "touch script not found") when there
    is none, and one line when it is a folder or not text (a binary file).
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(missing, path=str(p)) from None
    except IsADirectoryError:
        raise ConfigError("is a folder, not a file", path=str(p)) from None
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"not a text file (byte {e.start} is not UTF-8); expected YAML or JSON text",
            path=str(p),
        ) from None


def read_json(path: str | Path, *, missing: str) -> Any:
    """The JSON document in the file at `path`.

    Raises `ConfigError` naming the file: `missing` (e.g. "marker file not found") when there
    is none, "not valid JSON (line L: why)" when it does not parse.
    """
    p = Path(path)
    text = read_text(p, missing=missing)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"not valid JSON (line {e.lineno}: {e.msg})", path=str(p)) from None


def vec3(value: Any, *, source: str, field: str) -> FloatArray:
    """`value` (a list of 3 numbers from a JSON/YAML file) as a (3,) float64 array.

    Raises `ConfigError` naming `source` (the file) and `field` when it is not 3 finite numbers.
    """
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"must be 3 numbers, got {value!r}", path=source, field=field) from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"must be 3 finite numbers, got {value!r}", path=source, field=field)
    return a
