"""``paper-regression``: the paper's UniTac-Net regression head.

Inputs [τ, q] min-max normalised to [-1, 1]; MLP 64-128-256-128, ReLU, dropout 0.3; a point
head trained with MSE on the contact point, (0, 0, 0) for no contact; contact iff
‖p̂‖ > ``contact_radius`` (half the 1 % quantile of the training contact points' norms) [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ...types import FloatArray
from ._common import FeatureMethod, Inputs, MlpConfig, check_output, point_target, radius_contact
from ._network import mlp_heads, network_spec
from .base import BundleParts, FitContext, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ._network import RuntimeSpec


@dataclass(frozen=True)
class PaperRegressionConfig(MlpConfig):
    """The paper's regression network (see `MlpConfig`; features default [τ, q])."""


@register
class PaperRegression(FeatureMethod):
    name = "paper-regression"
    config_type = PaperRegressionConfig
    outputs = ("point_zero",)
    live = True

    def fit_on(
        self, inp: Inputs, config: PaperRegressionConfig, ctx: FitContext, parts: BundleParts
    ) -> None:
        from ..train import _contact_radius, _fit_mlp

        parts.sections["contact_radius"] = _contact_radius(inp.frames)
        target = {"point": point_target(inp.frames)}
        _fit_mlp(inp.x, target, config.apply_to(ctx.options), parts.sections, parts.tensors)
        parts.sections["output"] = "point_zero"

    def predict_on(self, bundle: Bundle, q: FloatArray, x_n: FloatArray, output: str) -> Prediction:
        p = mlp_heads(bundle, x_n, ("point",))["point"]
        return Prediction(p, radius_contact(bundle, p))

    def to_runtime_spec(self, bundle: Bundle) -> RuntimeSpec:
        check_output(bundle, self.outputs)
        r = float(bundle.config.get("contact_radius", 0.05))
        return network_spec(bundle, use=("point",), radius=(r, r))
