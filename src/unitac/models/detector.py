"""The tare-norm contact detector's formula, once: training fits it, `Bundle.predict` and the
live estimator (`unitac.runtime.press` and the kernels' numpy twin call `detector_z` from here)
apply it.

The score z (N,) of tared torques e = τ − τ_rest (N, n) [Nm], in noise units, is one of two
kinds:

- per joint (``proj`` None, the default): z = sqrt(mean_j((e_j / σ_j)²)), σ (n,) the rest
  noise [Nm];
- signal subspace (``proj`` (k, n) [1/Nm]; ``TrainOptions(detector_subspace=...)``, None: on
  fixed-base arms):
  z = sqrt(mean_r((P e)_r²)). P = V_kᵀ W: W whitens the rest noise (W Σ_rest Wᵀ = I, so W e has
  unit, uncorrelated noise at rest) and V_k holds the k leading directions of whitened touch
  torques in training. A touch is a force (3) or wrench (6), so its torque lives in a few
  directions; noise spreads over all n. Keeping the k of the touch keeps the signal and drops
  n − k noise dimensions; whitening first accounts for joint noise that is correlated (a legged
  robot's legs share the body's load).

On a robot standing on feet the subspace is taken without the torques of the stance's internal
foot forces (`stance_internal_torques`, ``TrainOptions(detector_stance=...)``): four feet on
the ground are statically indeterminate, so after a push the feet keep a changed set of forces
that pull against each other (held by friction) with no net wrench on the body. Those leg
torques persist until the next tare, grow touch after touch, and are no touch; the whitened
score, trained on short recordings that never see them, would read them as one.

Both are linear in e before the square, so the smoothed score is the score of the smoothed
torque (`unitac.runtime.press`, the C kernel's ``proj_z``: the same maths).

p = 1 / (1 + (threshold / z)^slope): the contact probability, 0.5 at z = threshold.

This module imports only numpy, so the runtime reads it where torch is not installed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BundleError, ConfigError, UniTacError
from ..types import FloatArray

DETECTOR_KINDS: tuple[str, ...] = ("tare_norm",)

#: ridge on the rest covariance, as a share of its mean diagonal (a joint with no noise, such
#: as a gripper at its stop, would make it singular)
COV_RIDGE = 1e-6


def detector_z(e: FloatArray, sigma: FloatArray, proj: FloatArray | None = None) -> FloatArray:
    """Detector score z (N,) of tared torques e (N, n) or (n,) [Nm] (see the module docstring).

    sigma: (n,) rest noise per joint [Nm], used when proj is None; proj: (k, n) [1/Nm] or None.
    """
    e2 = np.atleast_2d(e)
    if proj is None:
        out: FloatArray = np.sqrt(np.mean((e2 / sigma) ** 2, axis=1))
        return out
    w = e2 @ np.asarray(proj).T
    res: FloatArray = np.sqrt(np.mean(w**2, axis=1))
    return res


def detector_score(
    tau: FloatArray, tare: FloatArray, sigma: FloatArray, proj: FloatArray | None = None
) -> FloatArray:
    """z (N,): the tared torque in noise units, RMS over joints of (τ − τ_rest) / σ, or RMS of
    proj (τ − τ_rest) with a subspace projection proj (k, n) [1/Nm] (`detector_z`).

    tau: (N, n) or (n,) [Nm]; tare: (n,) or (N, n) rest torques [Nm]; sigma: (n,) [Nm]."""
    return detector_z(np.atleast_2d(tau) - tare, sigma, proj)


def whitener(e_rest: FloatArray) -> FloatArray:
    """W (n, n) [1/Nm] with W Σ Wᵀ = I for the covariance Σ of rest tared torques e_rest (M, n).

    Raises ConfigError when there are fewer than two rest frames."""
    if e_rest.ndim != 2 or e_rest.shape[0] < 2:
        raise ConfigError(
            f"the subspace detector needs >= 2 rest frames, got {e_rest.shape[0]}", field="contact"
        )
    cov = np.cov(e_rest.T).reshape(e_rest.shape[1], e_rest.shape[1])
    ridge = COV_RIDGE * float(np.mean(np.diag(cov))) + 1e-12
    chol = np.linalg.cholesky(np.linalg.inv(cov + ridge * np.eye(cov.shape[0])))
    w: FloatArray = chol.T  # inv(Σ) = L Lᵀ, so W = Lᵀ: W Σ Wᵀ = I
    return w


def subspace_projection(w: FloatArray, e_touch: FloatArray, rank: int) -> FloatArray:
    """P (rank, n) [1/Nm]: the `rank` leading right-singular directions of the whitened touch
    torques e_touch (M, n) [Nm], composed with the whitener w (n, n) (`whitener`)."""
    n = w.shape[0]
    if not 1 <= rank <= n:
        raise ConfigError(f"rank must be in 1..{n}, got {rank}", field="detector.rank")
    if e_touch.shape[0] < rank:
        raise ConfigError(
            f"the subspace detector of rank {rank} needs >= {rank} touch frames, "
            f"got {e_touch.shape[0]}",
            field="contact",
        )
    _, _, vt = np.linalg.svd(e_touch @ w.T, full_matrices=False)
    p: FloatArray = np.ascontiguousarray(vt[:rank] @ w)
    return p


def stance_internal_torques(robot: Any, q: FloatArray) -> FloatArray:
    """N (n, m) [-]: an orthonormal basis of the joint-torque changes of a standing robot's
    internal foot forces at posture q (n,) [rad]: leg torques Δτ whose foot-force changes
    Δf_k = −pinv(J_kᵀ) Δτ_k have zero net force and moment on the body (the null space of the
    leg-wrench map L of `unitac.models.leg_wrench.wrench_map` over the leg joints; m = 3 × feet
    − 6). Zero on the other joints; m = 0 (shape (n, 0)) for a robot without feet.

    The basis hardly depends on the stance's posture (Spot's six demo configurations: under
    0.2 % of one posture's internal torques lie outside the basis at their mean posture)."""
    from .leg_wrench import find_feet, wrench_map

    try:
        feet = find_feet(robot)
    except UniTacError:  # a fixed base, or no feet found: nothing internal
        return np.zeros((robot.n, 0))
    lmap, _ = wrench_map(robot, feet, np.asarray(q, dtype=np.float64), tilt=False)
    legs = sorted({j for leg in feet.joints for j in leg})
    _, sv, vt = np.linalg.svd(lmap[:, legs])
    m_wrench = int(np.sum(sv > 1e-9 * max(float(sv[0]), 1e-300)))
    out = np.zeros((robot.n, len(legs) - m_wrench))
    out[legs] = vt[m_wrench:].T
    return out


def complement(basis: FloatArray) -> FloatArray:
    """C (n, n − m): an orthonormal basis of the directions orthogonal to the orthonormal
    columns of basis (n, m); the identity for m = 0."""
    n, m = basis.shape
    if m == 0:
        return np.eye(n)
    u, _, _ = np.linalg.svd(basis, full_matrices=True)
    c: FloatArray = np.ascontiguousarray(u[:, m:])
    return c


def per_joint_projection(sigma: FloatArray, ignore: FloatArray) -> FloatArray:
    """P (r, n) [1/Nm] whose score is the per-joint one of the torque without the directions
    `ignore` (n, m) (orthonormal columns, e.g. `stance_internal_torques`): with
    A = diag(1/σ) (I − N Nᵀ), sqrt(mean_r((P e)_r²)) = sqrt(|A e|² / n) for every e (n,), r = n − m.
    sigma: (n,) [Nm]."""
    n = sigma.shape[0]
    a = (np.eye(n) - ignore @ ignore.T) / sigma[:, None]
    _, sv, vt = np.linalg.svd(a)
    r = n - ignore.shape[1]
    p: FloatArray = np.ascontiguousarray(np.sqrt(r / n) * sv[:r, None] * vt[:r])
    return p


def detector_probability(z: FloatArray, threshold: float, slope: float) -> FloatArray:
    """p = 1 / (1 + (threshold / z)^slope), (N,), for scores z (N,) (z floored at 1e-12)."""
    out: FloatArray = 1.0 / (1.0 + (threshold / np.maximum(z, 1e-12)) ** slope)
    return out


@dataclass(frozen=True)
class Detector:
    """Contact probability from the tared torque alone (the ``tare_norm`` detector).

    sigma: (n,) per-joint torque noise at rest [Nm]; threshold: z of p = 0.5; slope: steepness;
    proj: (k, n) [1/Nm] signal-subspace projection, None for the per-joint score.
    """

    sigma: FloatArray
    threshold: float
    slope: float
    proj: FloatArray | None = None

    def score(self, tau: FloatArray, tare: FloatArray) -> FloatArray:
        """z (N,) for torques tau (N, n) [Nm] and the tare (n,) or (N, n) [Nm]."""
        return detector_score(tau, tare, self.sigma, self.proj)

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
        "tare_norm", "sigma": <tensor name>, "threshold": z, "slope": s, ...}``, with
        ``"proj": <tensor name>`` for the signal-subspace score."""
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
        proj = None
        pname = det.get("proj")
        if pname:
            if pname not in tensors:
                raise BundleError(
                    f"detector.proj names tensor {pname!r}, which the weights do not hold"
                )
            proj = np.asarray(tensors[pname], dtype=np.float64)
        return Detector(
            np.asarray(tensors[name], dtype=np.float64).ravel(),
            float(det["threshold"]),
            float(det["slope"]),
            proj,
        )
