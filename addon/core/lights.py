"""Blender's lamps as Cycles lights a diffuse surface (no shadows), and the table the shaders read.

Units follow Cycles, checked against Cycles renders of a white diffuse plane (``tests/test_lights.py``):
a diffuse surface of albedo ``a`` reflects radiance ``a E / pi`` under irradiance ``E``, and

* sun of strength ``S`` (W/m^2): ``E = S cos``;
* point of power ``P`` (W) and radius ``r`` at distance ``d``: intensity ``P / (4 pi)``,
  ``E = P / (4 pi) cos / (d^2 + r^2)`` (Cycles' soft falloff of a sphere light);
* spot: the point's ``E`` times ``smoothstep(0, 1, (cos_a - cos_half) / ((1 - cos_half) blend))``,
  ``cos_a`` the angle from the spot's axis, ``cos_half`` the cosine of half its size;
* area of power ``P`` and area ``A``: a one-sided Lambertian emitter of radiance ``P / (pi A)``; ``E``
  by Lambert's polygon formula (exact for a rectangle wholly above the surface; disks and ellipses as
  the rectangle of the same area).

A lamp is also what a mirror shows along a reflected ray (``highlight``): the sun as a disc of its
angular diameter, a point or spot as a sphere of its radius, an area lamp as its polygon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Light", "KINDS", "pack_lights", "diffuse_irradiance", "TEXELS_PER_LIGHT", "MAX_LIGHTS"]

KINDS = {"SUN": 0, "POINT": 1, "SPOT": 2, "AREA": 3}
TEXELS_PER_LIGHT = 4
MAX_LIGHTS = 64  # lamps beyond this many (the brightest first) are left out, counted in the stats


@dataclass(frozen=True)
class Light:
    """One lamp in world space (Blender's units: W for point, spot and area lamps, W/m^2 for suns).

    ``direction`` is where it shines (its local -Z), ``axis_u``/``axis_v`` its local X/Y (area lamps'
    edges); ``size`` (x, y) an area lamp's extent; ``angle`` a sun's angular diameter (radians).
    """

    kind: str
    color: tuple[float, float, float]  # colour x power (or x strength for a sun)
    position: np.ndarray
    direction: np.ndarray
    radius: float = 0.0
    spot_size: float = np.pi  # full cone angle, radians
    spot_blend: float = 0.0
    axis_u: np.ndarray | None = None
    axis_v: np.ndarray | None = None
    size: tuple[float, float] = (0.0, 0.0)
    disk: bool = False
    angle: float = 0.00918  # Blender's default sun angle
    shadow: bool = True  # casts shadows (Blender's per-lamp Shadow switch)

    def half_sizes(self) -> tuple[float, float]:
        """An area lamp's half extents along its X and Y; a disk or ellipse as the rectangle of its area."""
        k = 0.5 * np.sqrt(np.pi) / 2 if self.disk else 0.5
        return k * self.size[0], k * self.size[1]

    def corners(self) -> np.ndarray:
        """(4, 3) an area lamp's outline, corner after corner (the polygon formula takes |sum|)."""
        u = np.asarray(self.axis_u, np.float64)
        v = np.asarray(self.axis_v, np.float64)
        hx, hy = self.half_sizes()
        pts = np.array([(-hx, hy), (hx, hy), (hx, -hy), (-hx, -hy)])
        return np.asarray(self.position, np.float64) + pts[:, :1] * u + pts[:, 1:] * v

    @property
    def area(self) -> float:
        hx, hy = self.half_sizes()
        return float(4 * hx * hy)


def diffuse_irradiance(lights: list[Light], points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(K, 3) irradiance (colour-weighted) at points (K, 3) with unit normals (K, 3), no shadows."""
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    out = np.zeros((len(p), 3))
    for light in lights:  # a handful of lamps
        col = np.asarray(light.color, np.float64)
        if light.kind == "SUN":
            out += col * np.maximum(n @ -np.asarray(light.direction, np.float64), 0.0)[:, None]
            continue
        if light.kind == "AREA":
            out += col / (np.pi * max(light.area, 1e-30)) * _polygon_irradiance(light, p, n)[:, None]
            continue
        to = np.asarray(light.position, np.float64) - p
        d2 = np.einsum("kj,kj->k", to, to)
        w = to / np.sqrt(np.maximum(d2, 1e-300))[:, None]
        e = np.maximum(np.einsum("kj,kj->k", w, n), 0.0) / (4 * np.pi) / (d2 + light.radius**2)
        if light.kind == "SPOT":
            e *= spot_mask(light, -w)
        out += col * e[:, None]
    return out


def spot_mask(light: Light, ray: np.ndarray) -> np.ndarray:
    """(K,) a spot lamp's cone falloff for unit directions ``ray`` (K, 3) from the lamp."""
    cos_a = ray @ np.asarray(light.direction, np.float64)
    cos_half = np.cos(0.5 * light.spot_size)
    width = (1.0 - cos_half) * light.spot_blend
    if width <= 0:
        return (cos_a > cos_half).astype(np.float64)
    x = np.clip((cos_a - cos_half) / width, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _polygon_irradiance(light: Light, p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(K,) Lambert's formula: sum over edges of the angle they subtend times n . (edge plane normal) / 2."""
    corners = light.corners()
    facing = (p - np.asarray(light.position)) @ np.asarray(light.direction, np.float64) > 0  # in front
    v = corners[None] - p[:, None]  # (K, k, 3)
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    w = np.roll(v, -1, axis=1)
    cr = np.cross(v, w)
    ang = np.arccos(np.clip(np.einsum("kij,kij->ki", v, w), -1.0, 1.0))
    nrm = cr / np.maximum(np.linalg.norm(cr, axis=2, keepdims=True), 1e-300)
    e = 0.5 * np.sum(ang * np.einsum("kij,kj->ki", nrm, n), axis=1)
    # The sign follows the outline's winding as seen from p; the lamp is in front, so its magnitude.
    return np.where(facing, np.abs(e), 0.0)


def pack_lights(lights: list[Light]) -> np.ndarray:
    """(n, 4, 4) float32 rows of the shaders' light table (read by ``c3rc_shading.glsl``).

    Texel 0: position, kind; 1: direction (where it shines), cos(half spot size) (-2 for others);
    2: colour x power, spot blend width ``(1 - cos_half) blend``; 3: a point or spot lamp's radius and
    a sun's angle, or an area lamp's X axis times its half size and its half size along Y (its Y axis
    is direction x X, reversed).
    """
    rows = np.zeros((len(lights), TEXELS_PER_LIGHT, 4), np.float32)
    for i, light in enumerate(lights):
        spot = light.kind == "SPOT"
        cos_half = float(np.cos(0.5 * light.spot_size)) if spot else -2.0
        rows[i, 0] = (*np.asarray(light.position, np.float32), KINDS[light.kind])
        rows[i, 1] = (*np.asarray(light.direction, np.float32), cos_half)
        rows[i, 2] = (*light.color, (1.0 - cos_half) * light.spot_blend if spot else 0.0)
        if light.kind == "AREA":
            hx, hy = light.half_sizes()
            rows[i, 3] = (*(np.asarray(light.axis_u, np.float32) * hx), hy)
        else:
            rows[i, 3] = (light.radius, light.angle, 0.0, 0.0)
    return rows
