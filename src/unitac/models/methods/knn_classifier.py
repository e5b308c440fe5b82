"""``knn-classifier``: the majority class of the k = 3 nearest training frames (normalised
[τ, q]); the point as `paper-classification`'s, contact probability 1 − the fraction of the
neighbours without contact."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...types import FloatArray
from ._common import PAPER_FEATURES, check_output, fit_inputs, fit_projection, normalized_input
from ._knn_common import KnnConfig, knn_index
from .base import BundleParts, FitContext, Method, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ..frames import LabeledFrames


@dataclass(frozen=True)
class KnnClassifierConfig(KnnConfig):
    """The KNN classifier (see `KnnConfig`; features default [τ, q])."""


@register
class KnnClassifier(Method):
    name = "knn-classifier"
    config_type = KnnClassifierConfig
    outputs = ("knn_classes",)

    def fit(
        self, frames: LabeledFrames, config: KnnClassifierConfig, *, ctx: FitContext
    ) -> BundleParts:
        from ..train import _class_table, _knn, _marker_ids, class_labels

        parts = BundleParts()
        inp = fit_inputs(
            frames, config.features or PAPER_FEATURES, robot=ctx.robot, tare=False, parts=parts
        )
        ids = _marker_ids(frames, ctx.markers)
        labels = class_labels(frames, ids)
        keep = labels >= 0
        _class_table(frames, labels, ids, ctx.markers, ctx.robot, parts.sections, parts.tensors)
        opts = config.apply_to(ctx.options)
        x_n = inp.norm.transform(inp.x[keep])
        _knn(x_n, opts, parts.sections, parts.tensors, labels=labels[keep])
        fit_projection(config, ctx, parts)
        return parts

    def predict(
        self,
        bundle: Bundle,
        q: FloatArray,
        tau: FloatArray,
        *,
        tare: FloatArray | None = None,
        q_rest: FloatArray | None = None,
    ) -> Prediction:
        check_output(bundle, self.outputs)
        x_n = normalized_input(bundle, q, tau, tare=tare, q_rest=q_rest)
        n_classes = int(bundle.tensor("classes.positions").shape[0])
        labels = bundle.tensor("knn.labels").astype(np.int64)
        cls, frac = knn_index(bundle).classify(x_n, labels, n_classes)
        return Prediction(bundle.class_points(q, cls), 1.0 - frac[:, 0], cls)
