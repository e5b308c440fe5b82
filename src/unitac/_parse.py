"""Small parsers of configuration values, shared by every layer that reads a file (a leaf:
it imports only `unitac.errors` and `unitac.types`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import ConfigError
from .types import FloatArray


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
