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
from ._common import (
    PAPER_FEATURES,
    MlpConfig,
    check_output,
    fit_inputs,
    fit_projection,
    normalized_input,
)
from ._network import mlp_heads, network_spec, softmax
from .base import BundleParts, FitContext, Method, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ..frames import LabeledFrames
    from ._network import RuntimeSpec


@dataclass(frozen=True)
class PaperClassificationConfig(MlpConfig):
    """The paper's classification network (see `MlpConfig`; features default [τ, q])."""


@register
class PaperClassification(Method):
    name = "paper-classification"
    config_type = PaperClassificationConfig
    outputs = ("classes",)
    live = True

    def fit(
        self, frames: LabeledFrames, config: PaperClassificationConfig, *, ctx: FitContext
    ) -> BundleParts:
        from ..train import _class_table, _fit_mlp, _marker_ids, class_labels

        parts = BundleParts()
        inp = fit_inputs(
            frames, config.features or PAPER_FEATURES, robot=ctx.robot, tare=False, parts=parts
        )
        ids = _marker_ids(frames, ctx.markers)
        labels = class_labels(frames, ids)
        keep = labels >= 0
        _class_table(frames, labels, ids, ctx.markers, ctx.robot, parts.sections, parts.tensors)
        opts = config.apply_to(ctx.options)
        _fit_mlp(
            inp.x[keep],
            {"classes": labels[keep]},
            opts,
            parts.sections,
            parts.tensors,
            n_classes=len(ids) + 1,
        )
        parts.sections["output"] = "classes"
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
        logits = mlp_heads(bundle, x_n, ("classes",))["classes"]
        prob = softmax(logits)
        cls = np.argmax(logits, axis=1).astype(np.int64)
        return Prediction(bundle.class_points(q, cls), 1.0 - prob[:, 0], cls)

    def to_runtime_spec(self, bundle: Bundle) -> RuntimeSpec:
        check_output(bundle, self.outputs)
        return network_spec(bundle, use=("classes",))
