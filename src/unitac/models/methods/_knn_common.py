"""The KNN baselines' shared config and their index (built once per bundle)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import ConfigError
from ._common import FeatureConfig

if TYPE_CHECKING:
    from ..bundle import Bundle


@dataclass(frozen=True)
class KnnConfig(FeatureConfig):
    """A KNN baseline: k nearest neighbours (euclidean, on the normalised features)."""

    k: int = 3

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.k, bool) or not isinstance(self.k, int) or self.k < 1:
            raise ConfigError(f"must be an integer >= 1, got {self.k!r}", field="k")


def knn_index(bundle: Bundle) -> Any:
    """The bundle's `KNN` over ``knn.x`` (cached on the bundle)."""
    from ..knn import KNN

    knn = bundle._cache.get("knn")
    if knn is None:
        knn = KNN(bundle.tensor("knn.x").astype(np.float64), k=int(bundle.config["knn"]["k"]))
        bundle._cache["knn"] = knn
    return knn
