"""``model-based``: the friction-cone localiser (fixed-base arms; `unitac.models.model_based`).

τ_ext = τ − g(q) − bias, with bias the mean over the no-contact frames; contact iff
‖τ_ext‖ > its 99th percentile there; the point: the surface candidate whose Jacobian explains
τ_ext best with a force in the friction cone (mu, n_edges), among `candidates` samples."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ...errors import ConfigError
from ...types import FloatArray
from ._common import check_output
from .base import BundleParts, FitContext, Method, MethodConfig, Prediction, register

if TYPE_CHECKING:
    from ..bundle import Bundle
    from ..frames import LabeledFrames


@dataclass(frozen=True)
class ModelBasedConfig(MethodConfig):
    """candidates: surface samples searched; mu: friction coefficient of the cone; n_edges:
    edges of its polyhedral approximation; seed: of the surface samples."""

    candidates: int = 800
    mu: float = 0.5
    n_edges: int = 4
    seed: int = 0

    def __post_init__(self) -> None:
        if self.candidates < 1:
            raise ConfigError(f"must be >= 1, got {self.candidates}", field="candidates")


@register
class ModelBased(Method):
    name = "model-based"
    config_type = ModelBasedConfig
    outputs = ("model_based",)

    def fit(
        self, frames: LabeledFrames, config: ModelBasedConfig, *, ctx: FitContext
    ) -> BundleParts:
        from ..train import _train_model_based

        parts = BundleParts()
        opts = config.apply_to(ctx.options)
        _train_model_based(
            frames, ctx.robot, opts, parts.sections, parts.tensors, surface=ctx.surface
        )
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
        from ..model_based import ModelBasedLocalizer

        check_output(bundle, self.outputs)
        loc = bundle._cache.get("model_based")
        if loc is None:
            mb = bundle.config["model_based"]
            loc = ModelBasedLocalizer(
                bundle.robot_model(),
                bundle._surface(),
                mu=float(mb["mu"]),
                n_edges=int(mb["n_edges"]),
                bias=bundle.tensor("mb.bias").astype(np.float64),
                threshold=float(mb["threshold"]),
            )
            bundle._cache["model_based"] = loc
        p, contact = loc.predict(q, tau)
        return Prediction(p, contact)
