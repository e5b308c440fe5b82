"""The force at the contact: the physics at the estimated point, with the network's force as
its prior.

At a contact point p the external torque is linear in the force: τ_ext = −J_p(q)ᵀ f = A f
(A (n, 3); on a floating base the refiner's measurement per unit force, same form). The
cone NNLS of `unitac.models.model_based` fits f to τ_ext alone; where a direction of f barely
loads the joints (links near the base, a force along a joint axis) or the point is a little
off, that fit is far off. Here the network's force f₀ (the force head) is a Gaussian prior:

    f̂ = argmin ‖W(τ_ext − A f)‖² / v + ‖f − f₀‖² / s²,
    v = 1 + (γ ‖W τ_ext‖)²,   s = ρ · max(‖f₀‖, 1 N),

W the whitening by the sensor's rest noise σ (noise units), v the residual's variance (sensor
noise plus a model error γ relative to the torque, as the refiner's cost), ρ the relative σ of
the network's force. The directions the torques see come from the physics, the others from
the network. Closed form: (AᵀWᵀWA / v + I / s²) f̂ = AᵀWᵀWτ_ext / v + f₀ / s².

ρ = `FORCE_PRIOR` was chosen on FR3's held-out calibration recordings (docs/results.md,
"Session 15 (H3): force").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..types import FloatArray

#: ρ, the relative σ of the network's force as the physics' prior (new fixed-base bundles;
#: 0 in a bundle: the cone NNLS force alone, as before)
FORCE_PRIOR = 0.2


def edge_map(a: FloatArray, e_base: FloatArray) -> FloatArray:
    """The torque per unit force A (B, n, 3) [Nm/N] of B candidate points from their cone
    geometry: a (B, K, n) the torques of a unit force along each of the K edges, e_base
    (B, K, 3) the edges (base frame), spanning 3-D (a = E Aᵀ, so Aᵀ = E⁺ a)."""
    a = np.asarray(a, dtype=np.float64)
    e = np.asarray(e_base, dtype=np.float64)
    if a.ndim != 3 or e.shape != (*a.shape[:2], 3):
        raise ConfigError(
            f"a {a.shape} must be (B, K, n) and e_base {e.shape} (B, K, 3)", field="a"
        )
    et = np.swapaxes(e, 1, 2)  # (B, 3, K); E⁺ = (EᵀE)⁻¹Eᵀ (the edges span 3-D)
    out: FloatArray = np.swapaxes(np.linalg.solve(et @ e, et @ a), 1, 2)
    return out


def fuse_force(
    a_map: FloatArray,
    tau_ext: FloatArray,
    f_prior: FloatArray,
    *,
    weights: FloatArray,
    prior_rel: float,
    model_error: float,
) -> FloatArray:
    """The force (B, 3) [N] of B frames at their points (see the module docstring).

    a_map: (B, n, 3) [Nm/N] τ_ext = A f at each frame's point (`edge_map`); tau_ext (B, n)
    [Nm]; f_prior (B, 3) [N] the network's force (rows with a non-finite prior come back
    NaN); weights (n,) [1/Nm] the whitening 1/σ; prior_rel ρ > 0; model_error γ >= 0."""
    if not prior_rel > 0 or model_error < 0:
        raise ConfigError(
            f"prior_rel must be > 0 and model_error >= 0, got {prior_rel}, {model_error}",
            field="force_prior",
        )
    w = np.asarray(weights, dtype=np.float64)
    a = np.asarray(a_map, dtype=np.float64) * w[:, None]
    e = np.atleast_2d(np.asarray(tau_ext, dtype=np.float64)) * w
    f0 = np.atleast_2d(np.asarray(f_prior, dtype=np.float64))
    ok: NDArray[np.bool_] = np.all(np.isfinite(f0), axis=1)
    f0 = np.where(ok[:, None], f0, 0.0)
    # scaled by s² (the prior's variance): (s²/v AᵀA + I) f = s²/v Aᵀe + f₀
    v = 1.0 + model_error**2 * np.einsum("bn,bn->b", e, e)  # (B,)
    s2 = prior_rel**2 * np.maximum(np.einsum("bx,bx->b", f0, f0), 1.0)  # (B,)
    at = np.swapaxes(a, 1, 2)  # (B, 3, n)
    c = (s2 / v)[:, None]
    p = (at @ a) * c[:, :, None] + np.eye(3)
    rhs = np.einsum("bxn,bn->bx", at, e) * c + f0
    out: FloatArray = np.linalg.solve(p, rhs[..., None])[..., 0]
    out[~ok] = np.nan
    return out
