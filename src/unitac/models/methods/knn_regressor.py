"""``knn-regressor``: the mean contact point of the k = 3 nearest training frames (normalised
[τ, q]; (0, 0, 0) for no contact), contact iff ‖p̂‖ > ``contact_radius`` [m]."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...types import FloatArray
from ._common import (
    PAPER_FEATURES,
    check_output,
    fit_inputs,
    fit_projection,
    normalized_input,
    point_target,
    radius_contact,
)
from ._knn_common import KnnConfig, knn_index
from .base import BundleParts, FitContext, Method, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ..frames import LabeledFrames


@dataclass(frozen=True)
class KnnRegressorConfig(KnnConfig):
    """The KNN regressor (see `KnnConfig`; features default [τ, q])."""


@register
class KnnRegressor(Method):
    name = "knn-regressor"
    config_type = KnnRegressorConfig
    outputs = ("knn_point",)

    def fit(
        self, frames: LabeledFrames, config: KnnRegressorConfig, *, ctx: FitContext
    ) -> BundleParts:
        from ..train import _contact_radius, _knn

        parts = BundleParts()
        inp = fit_inputs(
            frames, config.features or PAPER_FEATURES, robot=ctx.robot, tare=False, parts=parts
        )
        parts.sections["contact_radius"] = _contact_radius(frames)
        opts = config.apply_to(ctx.options)
        x_n = inp.norm.transform(inp.x)
        _knn(x_n, opts, parts.sections, parts.tensors, target=point_target(frames))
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
        p = knn_index(bundle).regress(x_n, bundle.tensor("knn.y").astype(np.float64))
        return Prediction(p, radius_contact(bundle, p))
