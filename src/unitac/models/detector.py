"""The tare-norm contact detector's formula, once: training fits it, `Bundle.predict` and the
live estimator (`unitac.runtime`) apply it.

z = sqrt(mean_j(((τ_j − τ_rest,j) / σ_j)²)): the tared torque in noise units, (N,);
p = 1 / (1 + (threshold / z)^slope): the contact probability, 0.5 at z = threshold.

This module imports only numpy, so the runtime reads it where torch is not installed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError
from ..types import FloatArray

DETECTOR_KINDS: tuple[str, ...] = ("tare_norm",)


def detector_score(tau: FloatArray, tare: FloatArray, sigma: FloatArray) -> FloatArray:
    """z = RMS over joints of (τ − τ_rest) / σ, (N,): the tared torque in noise units.

    tau: (N, n) or (n,) [Nm]; tare: (n,) or (N, n) rest torques [Nm]; sigma: (n,) [Nm]."""
    out: FloatArray = np.sqrt(np.mean(((np.atleast_2d(tau) - tare) / sigma) ** 2, axis=1))
    return out


def detector_probability(z: FloatArray, threshold: float, slope: float) -> FloatArray:
    """p = 1 / (1 + (threshold / z)^slope), (N,), for scores z (N,) (z floored at 1e-12)."""
    out: FloatArray = 1.0 / (1.0 + (threshold / np.maximum(z, 1e-12)) ** slope)
    return out


@dataclass(frozen=True)
class Detector:
    """Contact probability from the tared torque alone (the ``tare_norm`` detector).

    sigma: (n,) per-joint torque noise at rest [Nm]; threshold: z of p = 0.5; slope: steepness.
    """

    sigma: FloatArray
    threshold: float
    slope: float

    def score(self, tau: FloatArray, tare: FloatArray) -> FloatArray:
        """z (N,) for torques tau (N, n) [Nm] and the tare (n,) or (N, n) [Nm]."""
        return detector_score(tau, tare, self.sigma)

    def probability_of_score(self, z: FloatArray) -> FloatArray:
        """p (N,) for scores z (N,) (e.g. the press's smoothed score)."""
        return detector_probability(z, self.threshold, self.slope)

    def probability(self, tau: FloatArray, tare: FloatArray) -> FloatArray:
        """p (N,) for torques tau (N, n) [Nm] and the tare (n,) or (N, n) [Nm]."""
        return self.probability_of_score(self.score(tau, tare))

    @staticmethod
    def from_config(
        config: Mapping[str, Any], tensors: Mapping[str, NDArray[Any]]
    ) -> Detector | None:
        """The bundle config's ``detector`` section (None when it has none): ``{"kind":
        "tare_norm", "sigma": <tensor name>, "threshold": z, "slope": s, ...}``."""
        det = config.get("detector")
        if det is None:
            return None
        kind = det.get("kind", "tare_norm")
        if kind not in DETECTOR_KINDS:
            raise BundleError(f"unknown detector kind {kind!r}; valid: {list(DETECTOR_KINDS)}")
        name = det.get("sigma")
        if name not in tensors:
            raise BundleError(
                f"detector.sigma names tensor {name!r}, which the weights do not hold"
            )
        return Detector(
            np.asarray(tensors[name], dtype=np.float64).ravel(),
            float(det["threshold"]),
            float(det["slope"]),
        )
