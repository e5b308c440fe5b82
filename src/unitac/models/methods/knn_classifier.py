"""``knn-classifier``: the majority class of the k = 3 nearest training frames (normalised
[τ, q]); the point as `paper-classification`'s, contact probability 1 − the fraction of the
neighbours without contact."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...types import FloatArray
from ._common import FeatureMethod, Inputs, fit_classes
from ._knn_common import KnnConfig, knn_index
from .base import BundleParts, FitContext, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle


@dataclass(frozen=True)
class KnnClassifierConfig(KnnConfig):
    """The KNN classifier (see `KnnConfig`; features default [τ, q])."""


@register
class KnnClassifier(FeatureMethod):
    name = "knn-classifier"
    config_type = KnnClassifierConfig
    outputs = ("knn_classes",)

    def fit_on(
        self, inp: Inputs, config: KnnClassifierConfig, ctx: FitContext, parts: BundleParts
    ) -> None:
        from ..train import _knn

        labels, keep, _ = fit_classes(inp.frames, ctx, parts)
        x_n = inp.norm.transform(inp.x[keep])
        opts = config.apply_to(ctx.options)
        _knn(x_n, opts, parts.sections, parts.tensors, labels=labels[keep])

    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        n_classes = int(bundle.tensor("classes.positions").shape[0])
        labels = bundle.tensor("knn.labels").astype(np.int64)
        cls, frac = knn_index(bundle).classify(x_n, labels, n_classes)
        return Prediction(bundle.class_points(q, cls), 1.0 - frac[:, 0], cls)
