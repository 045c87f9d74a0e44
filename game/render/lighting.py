"""Colour helpers that mirror the shaders (shaders/lighting.glsl), for values computed on the CPU."""
from __future__ import annotations

import numpy as np


def srgb_to_linear(c) -> tuple[float, ...]:
    """The shaders' gamma-2 approximation of sRGB (square in, square root out)."""
    return tuple(float(v) ** 2 for v in c)


def tone_map(linear_rgb) -> np.ndarray:
    """The shaders' tone curve (shaders/lighting.glsl ``tone_map``); (..., 3) in, the same shape out."""
    e = np.asarray(linear_rgb, dtype=np.float64) * 1.5
    return e * (1.0 + e * 0.16) / (1.0 + e)
