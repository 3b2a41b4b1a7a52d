"""Sun shadows on the reflected points: which sun casts them and the shadow map's projection.

One sun, the brightest, casts shadows through a depth map of every occluder (the diffuse objects and
the reflectors, as in Cycles) rendered along its direction; the other lamps light without shadows.
The projection is orthographic and fits the scene's bounds, so a camera move never changes it.
"""

from __future__ import annotations

import numpy as np

from .lights import Light

SHADOW_MAP_PX = 2048  # texels along each side of the shadow map
SHADOW_MARGIN = 0.02  # of the scene's extent around its bounds (no caster on the map's edge)
PCF_RADIUS = 1  # texels: a (2 r + 1)^2 filter softens the map's stair steps


def shadow_sun(lights: list[Light]) -> int:
    """The index in ``lights`` of the sun that casts shadows (the brightest), or -1 without a sun."""
    best, index = -1.0, -1
    for i, light in enumerate(lights):  # a handful of lamps
        strength = float(np.max(light.color))
        if light.kind == "SUN" and strength > best:
            best, index = strength, i
    return index


def sun_projection(direction: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(4, 4) orthographic world-to-clip matrix looking along the sun's ``direction`` (where it shines)
    that holds ``points`` (K, 3), with the world size of one texel and the depth range's length.

    Clip z grows along the light, so a larger depth is farther from the sun.
    """
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, d)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    basis = np.stack([u, v, d])  # rows: light x, y, depth
    p = np.asarray(points, np.float64) @ basis.T
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = SHADOW_MARGIN * max(float(np.max(hi - lo)), 1e-9)
    lo, hi = lo - pad, hi + pad
    side = float(max(hi[0] - lo[0], hi[1] - lo[1]))  # square texels
    centre = 0.5 * (lo + hi)
    scale = np.array([2.0 / side, 2.0 / side, 2.0 / (hi[2] - lo[2])])
    m = np.eye(4)
    m[:3, :3] = basis * scale[:, None]
    m[:3, 3] = -centre * scale
    return m, side / SHADOW_MAP_PX, float(hi[2] - lo[2])
