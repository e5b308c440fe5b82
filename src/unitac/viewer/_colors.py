"""Colour ramps of the viewer (RGB, 0..255)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

RGB = tuple[int, int, int]

#: house colours
ROBOT_RGB: RGB = (236, 186, 40)  # Spot-like yellow for primitives that carry no colour
MARKER_RGB: RGB = (40, 110, 230)  # markers: blue dots
TARGET_RGB: RGB = (230, 20, 20)  # current collection target: red
DONE_RGB: RGB = (20, 210, 60)  # markers already recorded: green
REGION_RGB: RGB = (0, 200, 220)  # touched region highlight: cyan
EST_LOW_RGB: RGB = (150, 150, 160)  # estimate at contact probability 0: grey
EST_HIGH_RGB: RGB = (230, 0, 200)  # estimate at contact probability 1: magenta
FORCE_RGB: RGB = (255, 110, 0)  # estimated force on the robot at the contact: orange arrow
BACKGROUND_RGB: RGB = (255, 255, 255)

# perceptually ordered heat ramp (low error → high error): dark blue, teal, yellow, red
_HEAT = np.array([[40, 60, 170], [30, 160, 160], [250, 210, 40], [220, 30, 30]], dtype=np.float64)


def lerp_rgb(a: RGB, b: RGB, t: float) -> RGB:
    """Linear blend of two colours, t clipped to [0, 1]."""
    u = min(max(float(t), 0.0), 1.0)
    return (
        round(a[0] + (b[0] - a[0]) * u),
        round(a[1] + (b[1] - a[1]) * u),
        round(a[2] + (b[2] - a[2]) * u),
    )


def probability_rgb(p: float) -> RGB:
    """Colour of the contact estimate for contact probability p in [0, 1] (grey → magenta)."""
    return lerp_rgb(EST_LOW_RGB, EST_HIGH_RGB, p)


def heat_rgb(values: NDArray[np.float64], *, vmin: float, vmax: float) -> NDArray[np.uint8]:
    """Heat colours (N, 3) uint8 for values (N,), vmin → blue, vmax → red; NaN → grey."""
    v = np.asarray(values, dtype=np.float64)
    span = max(vmax - vmin, 1e-12)
    u = np.clip((v - vmin) / span, 0.0, 1.0) * (len(_HEAT) - 1)
    u = np.where(np.isfinite(u), u, 0.0)
    k = np.minimum(u.astype(np.int64), len(_HEAT) - 2)
    frac = (u - k)[:, None]
    rgb = _HEAT[k] * (1 - frac) + _HEAT[k + 1] * frac
    rgb[~np.isfinite(v)] = (160, 160, 160)
    out: NDArray[np.uint8] = np.round(rgb).astype(np.uint8)
    return out


def hex_rgb(c: RGB) -> str:
    return f"#{c[0]:02x}{c[1]:02x}{c[2]:02x}"
