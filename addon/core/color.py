"""Colour transfer: linear scene values to display sRGB (Blender's 'Standard' view transform).

The composite shader applies the same curve in GLSL (reflector_composite.frag.glsl).
"""

from __future__ import annotations

import numpy as np


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer of linear values clipped to [0, 1] (values above 1 clip, as 'Standard' does)."""
    c = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    return np.where(c > 0.0031308, 1.055 * c ** (1 / 2.4) - 0.055, 12.92 * c)
