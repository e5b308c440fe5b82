"""``paper-classification``: the paper's UniTac-Net classification head.

Inputs [τ, q] min-max normalised to [-1, 1]; MLP 64-128-256-128, ReLU, dropout 0.3; softmax
over the markers + no contact (class 0), cross-entropy. The point: the predicted marker's
position at the frame's posture (FK of its link point, with the robot model), else the mean
contact point of its training frames; contact probability 1 − P(no contact).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...types import FloatArray
from ._common import FeatureMethod, Inputs, MlpConfig, check_output, fit_classes
from ._network import mlp_heads, network_spec, softmax
from .base import BundleParts, FitContext, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ._network import RuntimeSpec


@dataclass(frozen=True)
class PaperClassificationConfig(MlpConfig):
    """The paper's classification network (see `MlpConfig`; features default [τ, q])."""


@register
class PaperClassification(FeatureMethod):
    name = "paper-classification"
    config_type = PaperClassificationConfig
    outputs = ("classes",)
    live = True

    def fit_on(
        self, inp: Inputs, config: PaperClassificationConfig, ctx: FitContext, parts: BundleParts
    ) -> None:
        from ..train import _fit_mlp

        labels, keep, ids = fit_classes(inp.frames, ctx, parts)
        _fit_mlp(
            inp.x[keep],
            {"classes": labels[keep]},
            config.apply_to(ctx.options),
            parts.sections,
            parts.tensors,
            n_classes=len(ids) + 1,
        )
        parts.sections["output"] = "classes"

    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        logits = mlp_heads(bundle, x_n, ("classes",))["classes"]
        prob = softmax(logits)
        cls = np.argmax(logits, axis=1).astype(np.int64)
        return Prediction(bundle.class_points(q, cls), 1.0 - prob[:, 0], cls)

    def to_runtime_spec(self, bundle: Bundle) -> RuntimeSpec:
        check_output(bundle, self.outputs)
        return network_spec(bundle, use=("classes",))
