"""Colour as Blender shows it: the scene's view transform (Standard, AgX, Filmic, ...), look, exposure
and gamma as a 3-D lookup table from scene-linear RGB to display values.

Blender's Python API exposes no colour processor, but it applies the scene's display transform when it
saves an image "as render"; ``blender/view_transform.py`` saves this module's grid of linear colours
that way and reads the result back, once per set of view settings. The grid is spaced in log2 (the
transforms are smooth in stops) over [2^LOG2_MIN, 2^LOG2_MAX]; darker values use the lowest cell's
slope towards black (0 -> 0 display), brighter ones clamp at the top (AgX and Filmic are white there).
The same table colours the composite on the GPU (reflector_composite.frag.glsl) and the backdrop and
the compare's references on the CPU (``apply``), so every image is scored under one transform.
"""

from __future__ import annotations

import numpy as np

LUT_SIZE = 64  # grid points per axis: below 1/255 off the sRGB curve up to 0.9 (tests)
LOG2_MIN, LOG2_MAX = -12.0, 6.0  # stops the grid spans (linear 2.4e-4 .. 64)


def encode(linear: np.ndarray) -> np.ndarray:
    """Scene-linear values -> grid coordinates in [0, 1] (log2 spacing, clamped)."""
    x = np.maximum(np.asarray(linear, np.float64), 2.0**LOG2_MIN)
    return np.clip((np.log2(x) - LOG2_MIN) / (LOG2_MAX - LOG2_MIN), 0.0, 1.0)


def grid(size: int = LUT_SIZE) -> np.ndarray:
    """(size, size, size, 3) the linear colours at the grid points, indexed [b, g, r] (r fastest)."""
    levels = 2.0 ** np.linspace(LOG2_MIN, LOG2_MAX, size)
    b, g, r = np.meshgrid(levels, levels, levels, indexing="ij")
    return np.stack([r, g, b], axis=-1)


def as_image(size: int = LUT_SIZE) -> np.ndarray:
    """The grid as an (size, size * size, 3) image: row = g, column = b * size + r (the GPU's layout)."""
    g = grid(size)  # [b, g, r]
    return np.ascontiguousarray(g.transpose(1, 0, 2, 3).reshape(size, size * size, 3))


def from_image(image: np.ndarray, size: int = LUT_SIZE) -> np.ndarray:
    """Inverse of ``as_image`` for the display values read back: (size, size, size, 3) [b, g, r]."""
    img = np.asarray(image, np.float64)[..., :3]
    if img.shape != (size, size * size, 3):
        raise ValueError(f"a view table image must be ({size}, {size * size}, 3), got {img.shape}")
    return np.ascontiguousarray(img.reshape(size, size, size, 3).transpose(1, 0, 2, 3))


def apply(lut: np.ndarray, linear: np.ndarray) -> np.ndarray:
    """Display values of scene-linear ``linear`` (..., 3) through ``lut`` [b, g, r], trilinear; below
    the grid each channel scales towards 0 from the lowest grid value (black stays black)."""
    lut = np.asarray(lut, np.float64)
    size = lut.shape[0]
    lin = np.asarray(linear, np.float64)[..., :3]
    u = encode(lin) * (size - 1)
    i0 = np.clip(np.floor(u).astype(np.int64), 0, size - 2)
    f = u - i0
    out = np.zeros(lin.shape)
    for db in (0, 1):  # the eight corners
        for dg in (0, 1):
            for dr in (0, 1):
                w = (
                    (f[..., 2] if db else 1 - f[..., 2])
                    * (f[..., 1] if dg else 1 - f[..., 1])
                    * (f[..., 0] if dr else 1 - f[..., 0])
                )
                out += w[..., None] * lut[i0[..., 2] + db, i0[..., 1] + dg, i0[..., 0] + dr]
    # Darker than the grid: a linear ramp from black to the value at the grid's edge, per channel.
    floor = 2.0**LOG2_MIN
    return np.where(lin < floor, out * np.clip(lin / floor, 0.0, 1.0), out)
