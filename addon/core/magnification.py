"""How much a curved reflector magnifies an object: the sampling density its reflection needs.

Section 3.1's rule (``sampling.density_for_splats``) bounds the magnification by a flat mirror's: an
object at distance D from a mirror at distance Z looks as if it stood Z + D away. A concave mirror
breaks that bound: its reflected rays converge, so inside the quasi-convergence region a small patch
of the object fills a large part of the mirror (a dish with an object at its focus).

The C3RC itself measures it. A reflector triangle of ``a`` pixels on screen sees, at ray parameter t,
the sweeping triangle of world area A(t): a patch of area dA facing the rays there covers ``a dA / A(t)``
pixels. Splats of ``s`` pixels at that magnification need ``k a / (s^2 A(t))`` points per unit area
(k = ln(1 / hole fraction), as in ``density_for_splats``; a flat mirror gives exactly that rule). Each
triangle takes the smallest A(t) over the t-range where its sweeping triangle overlaps the object's
box. The density is a quantile of those needs weighted by screen area, the median by default: where
the rays cross inside the object (a caustic) A(t) reaches 0 and no density is enough, and the
compute path's splats grow with the magnification (up to ``r_max_px``) to close what is sparser than
that. Measured on a dish with a cube at its focus (tests/test_concave_dish.py): 60x the flat rule;
against exact rays, holes 3.8 % -> 1.2 % on the compute path and 81 % -> 0.8 % on the vertex path.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .c3rc import reflect_directions
from .culling import box_corners

T_SAMPLES = 24  # ray parameters sampled across the object's t-range per triangle
MAX_TRIANGLES = 1_500  # reflector triangles sampled (a regular stride beyond it): a quantile needs no more

__all__ = ["needed_density"]


def _sweep_area(v: np.ndarray, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(F, T) area of each sweeping triangle v_i + t d_i at its parameters t (F, T): half the norm of
    the quadratic (e1 + t f1) x (e2 + t f2)."""
    e1, e2, f1, f2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0], d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    c0, c2 = np.cross(e1, e2), np.cross(f1, f2)
    c1 = np.cross(e1, f2) + np.cross(f1, e2)
    tt = t[:, :, None]
    return 0.5 * np.linalg.norm(c0[:, None] + tt * (c1[:, None] + tt * c2[:, None]), axis=-1)


def _overlaps(v: np.ndarray, d: np.ndarray, t: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(F, T) bool: the sweeping triangle's bounding box at t overlaps the box [lo, hi]."""
    out = np.ones(t.shape, bool)
    for axis in range(3):  # three axes, not a loop over data
        p0, p1, p2 = (v[:, None, i, axis] + t * d[:, None, i, axis] for i in range(3))  # (F, T) each
        low, high = np.minimum(np.minimum(p0, p1), p2), np.maximum(np.maximum(p0, p1), p2)
        out &= (low <= hi[axis]) & (high >= lo[axis])
    return out


def needed_density(
    vertices: ArrayLike,
    faces: ArrayLike,
    normals: ArrayLike,
    eye: ArrayLike,
    focal_px: float,
    box_lo: ArrayLike,
    box_hi: ArrayLike,
    splat_px: float,
    *,
    two_sided: bool = False,
    hole_fraction: float = 0.02,
    quantile: float = 0.5,
) -> float:
    """Points per unit area an object in the world box [box_lo, box_hi] needs in this reflector.

    vertices (V, 3), faces (F, 3), normals (V, 3): the reflector in world space with its smooth
    normals (the construction rays). eye: (3,). focal_px: the eye's focal length in pixels.
    Returns 0.0 when no front-facing triangle's rays reach the box.
    """
    if not (focal_px > 0 and splat_px > 0 and 0 < hole_fraction < 1 and 0 < quantile <= 1):
        raise ValueError("focal_px and splat_px must be > 0, hole_fraction and quantile in (0, 1]")
    verts = np.asarray(vertices, np.float64)
    tri = np.asarray(faces, np.int64)
    if len(tri) > MAX_TRIANGLES:
        tri = tri[:: -(-len(tri) // MAX_TRIANGLES)]
    e = np.asarray(eye, np.float64)
    lo, hi = np.asarray(box_lo, np.float64), np.asarray(box_hi, np.float64)
    r = reflect_directions(e, verts, np.asarray(normals, np.float64))
    v, d = verts[tri], r[tri]  # (F, 3, 3)
    centre = v.mean(axis=1)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    to_eye = e - centre
    facing = np.abs(np.sum(n * to_eye, axis=1)) if two_sided else np.sum(n * to_eye, axis=1)
    dist2 = np.sum(to_eye * to_eye, axis=1)
    # Screen area of the base: world area x cos(view angle) x (f / distance)^2.
    area_px = 0.5 * facing / np.sqrt(np.maximum(dist2, 1e-300)) * focal_px**2 / np.maximum(dist2, 1e-300)
    keep = area_px > 0
    if not np.any(keep):
        return 0.0
    v, d, area_px = v[keep], d[keep], area_px[keep]
    # The box's t-range along each triangle's rays: its corners' projections on the ray directions.
    corners = box_corners(lo, hi)
    along = np.einsum("cj,fij->fic", corners, d) - np.sum(v * d, axis=-1)[:, :, None]  # (F, 3, 8)
    t0 = np.maximum(along.min(axis=(1, 2)), 0.0)
    t1 = along.max(axis=(1, 2))
    reach = t1 > t0
    if not np.any(reach):
        return 0.0
    v, d, area_px, t0, t1 = v[reach], d[reach], area_px[reach], t0[reach], t1[reach]
    t = t0[:, None] + (t1 - t0)[:, None] * np.linspace(0.0, 1.0, T_SAMPLES)[None, :]
    seen = _overlaps(v, d, t, lo, hi)
    area = np.where(seen, _sweep_area(v, d, t), np.inf)
    a_min = area.min(axis=1)
    sees = np.isfinite(a_min)
    if not np.any(sees):
        return 0.0
    with np.errstate(divide="ignore"):
        need = np.log(1.0 / hole_fraction) * area_px[sees] / (splat_px**2 * a_min[sees])
    order = np.argsort(need)
    weight = np.cumsum(area_px[sees][order])
    at = int(np.searchsorted(weight, quantile * weight[-1]))
    return float(need[order][min(at, len(order) - 1)])
