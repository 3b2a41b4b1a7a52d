"""Cycles' correction of a smooth normal whose mirror direction would point into the surface.

Where a mesh is shaded smooth, the interpolated normal N can differ from the triangle's own normal Ng
by more than a grazing view's angle: the ray mirrored about N then points below the triangle. Cycles
(`ensure_valid_specular_reflection`, applied to glossy closures with Bump Map Correction, the default)
tilts N towards Ng, within their plane, just enough that the mirrored ray leaves the surface at
least as steeply as the view arrived (capped at 0.01 in cosine). The mirror's traced second hits use
the same normal (gpu_shaders/forward_self.comp.glsl), so a grazing ray escapes or hits where Cycles'
does.
"""

from __future__ import annotations

import numpy as np

from ._vec import dot


def valid_reflection_normal(ng: np.ndarray, incoming: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Rows of unit normals: ``n`` where the mirror of the unit direction to the viewer
    ``incoming`` about it clears the unit geometric normal ``ng`` (facing the viewer) by the
    threshold, else the normal in the plane of ``n`` and ``ng`` whose mirror just does."""
    ng, i, n = (np.atleast_2d(np.asarray(x, np.float64)) for x in (ng, incoming, n))
    r = 2.0 * dot(n, i)[:, None] * n - i
    iz = dot(i, ng)
    threshold = np.minimum(0.9 * iz, 0.01)
    bad = dot(ng, r) < threshold
    out = n.copy()
    if not bad.any():
        return out
    # The tilt for the rows that need it only (a few; elementwise, so each row's value is the same).
    ng, i, n, iz, threshold = ng[bad], i[bad], n[bad], iz[bad], threshold[bad]
    x = n - dot(n, ng)[:, None] * ng
    length = np.sqrt(dot(x, x))[:, None]
    x = np.where(length > 1e-12, x / np.maximum(length, 1e-300), n)
    ix = dot(i, x)
    a = ix * ix + iz * iz
    b = 2.0 * (a + iz * threshold)
    c = (threshold + iz) ** 2
    root = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        nz2 = np.where(ix < 0, 0.25 * (b + root) / a, 0.25 * (b - root) / a)
    # clip(nan_to_num(nz2, nan=1), 0, 1) in three plain ufuncs (+-inf clip to 1 and 0 either way)
    nz2 = np.minimum(np.maximum(np.where(np.isnan(nz2), 1.0, nz2), 0.0), 1.0)
    out[bad] = np.sqrt(1.0 - nz2)[:, None] * x + np.sqrt(nz2)[:, None] * ng
    return out
