"""The contact detector's score and the fit of its signal subspace, for the runtime.

The maths lives once in `unitac.models.detector` (the per-joint and the signal-subspace score,
the whitener and the subspace fit; numpy only); this module re-exports it so the press state
(`unitac.runtime.press`) and the kernels' numpy twin (`unitac.runtime._fastmlp`) read it from
the runtime package.
"""

from __future__ import annotations

from ..models.detector import COV_RIDGE as COV_RIDGE
from ..models.detector import detector_z as detector_z
from ..models.detector import subspace_projection as subspace_projection
from ..models.detector import whitener as whitener

__all__ = ["COV_RIDGE", "detector_z", "subspace_projection", "whitener"]
