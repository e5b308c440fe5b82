"""The contact detector's score, and the fit of its signal subspace.

The score z of a tared torque e = τ − τ_rest (n,) [Nm] is one of two kinds:

- per joint (``proj`` None): z = sqrt(mean_j((e_j / σ_j)²)), σ (n,) the rest noise [Nm];
- signal subspace (``proj`` (k, n) [1/Nm]): z = sqrt(mean_r((P e)_r²)). P = V_kᵀ W: W whitens
  the rest noise (WᵀW = Σ_rest⁻¹, so W e has unit, uncorrelated noise at rest) and V_k holds the
  k leading directions of whitened touch torques in training. A touch is a force (3) or wrench
  (6), so its torque lives in a few directions; noise spreads over all n. Keeping the k of the
  touch keeps the signal and drops n − k noise dimensions; whitening first accounts for joint
  noise that is correlated (a legged robot's legs share the body's load).

Both are linear in e before the square, so the smoothed score is the score of the smoothed
torque (`unitac.runtime.press`, the C kernel's ``det_z``: the same maths).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..types import FloatArray

#: ridge on the rest covariance, as a share of its mean diagonal (a joint with no noise, such
#: as a gripper at its stop, would make it singular)
COV_RIDGE = 1e-6


def detector_z(e: FloatArray, sigma: FloatArray, proj: FloatArray | None = None) -> FloatArray:
    """Detector score z (N,) of tared torques e (N, n) [Nm] (see the module docstring).

    sigma: (n,) rest noise per joint [Nm], used when proj is None; proj: (k, n) [1/Nm] or None.
    """
    e2 = np.atleast_2d(e)
    if proj is None:
        out: FloatArray = np.sqrt(np.mean((e2 / sigma) ** 2, axis=1))
        return out
    w = e2 @ np.asarray(proj).T
    res: FloatArray = np.sqrt(np.mean(w**2, axis=1))
    return res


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
