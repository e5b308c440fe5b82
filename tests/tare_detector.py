"""A touch sensor with the bundle's tare-norm detector alone, for tests of the tare."""

from __future__ import annotations

import numpy as np

from unitac.runtime.estimator import TouchSensor
from unitac.runtime.network import Detector, Head, NetworkSpec


def detector_sensor(n: int, sigma: np.ndarray, **kw: object) -> TouchSensor:
    """The bundle's tare-norm detector alone, on n joints with rest noise sigma (n,) [Nm]
    (the point head outputs the origin); kw: `TouchSensor` options."""
    spec = NetworkSpec(
        n_joints=n,
        features=("tau_minus_tare",),
        in_scale=np.ones(n),
        in_offset=np.zeros(n),
        trunk=(),
        heads=(Head("point", np.zeros((3, n), np.float32), np.zeros(3, np.float32)),),
        detector=Detector(sigma=sigma, threshold=1.55, slope=6.0),  # as fitted on the demo
    )
    return TouchSensor(spec, joint_names=[f"j{i}" for i in range(n)], **kw)  # type: ignore[arg-type]
