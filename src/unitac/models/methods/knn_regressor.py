"""``knn-regressor``: the mean contact point of the k = 3 nearest training frames (normalised
[τ, q]; (0, 0, 0) for no contact), contact iff ‖p̂‖ > ``contact_radius`` [m]."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...types import FloatArray
from ._common import FeatureMethod, Inputs, point_target, radius_contact
from ._knn_common import KnnConfig, knn_index
from .base import BundleParts, FitContext, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle


@dataclass(frozen=True)
class KnnRegressorConfig(KnnConfig):
    """The KNN regressor (see `KnnConfig`; features default [τ, q])."""


@register
class KnnRegressor(FeatureMethod):
    name = "knn-regressor"
    config_type = KnnRegressorConfig
    outputs = ("knn_point",)

    def fit_on(
        self, inp: Inputs, config: KnnRegressorConfig, ctx: FitContext, parts: BundleParts
    ) -> None:
        from ..train import _contact_radius, _knn

        parts.sections["contact_radius"] = _contact_radius(inp.frames)
        x_n = inp.norm.transform(inp.x)
        opts = config.apply_to(ctx.options)
        _knn(x_n, opts, parts.sections, parts.tensors, target=point_target(inp.frames))

    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        p = knn_index(bundle).regress(x_n, bundle.tensor("knn.y").astype(np.float64))
        return Prediction(p, radius_contact(bundle, p))
