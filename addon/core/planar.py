"""Planar reflector triangles: the exact mirror pinhole in closed form (no cubic).

A flat patch (all vertex normals equal to the face normal) reflects every eye ray about one plane, so
its reflected rays meet at the mirrored eye: a pinhole camera. A point P shows where the segment from
the mirrored eye to P crosses the plane (Diefenbach's planar reflections).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array, as_index_array
from .c3rc import C3RCSet

__all__ = ["planar_cameras", "project_planar"]


def planar_cameras(vertex_normals: ArrayLike, face_normals: ArrayLike, cos_tol: float = 1e-7) -> np.ndarray:
    """(N,) bool: every vertex normal of the triangle is parallel to its face normal.

    vertex_normals: (N, 3, 3) per camera and vertex; face_normals: (N, 3). Neither needs unit length.
    ``cos_tol``: allowed 1 - cos(angle) (1e-7 is about 0.026 degrees).
    """
    vn = as_float_array(vertex_normals, "vertex_normals", (None, 3, 3), np.float64)
    fn = as_float_array(face_normals, "face_normals", (vn.shape[0], 3), np.float64)
    vl = np.linalg.norm(vn, axis=-1)
    fl = np.linalg.norm(fn, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("nij,nj->ni", vn, fn) / (vl * fl[:, None])
    return np.all(np.nan_to_num(cos, nan=0.0) >= 1.0 - cos_tol, axis=1)


def project_planar(
    cams: C3RCSet, cam_idx: ArrayLike, points: ArrayLike, eye: ArrayLike, *, bary_tol: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mirror-pinhole projection of point k through planar camera ``cam_idx[k]``, seen from ``eye``.

    Returns ``(bary (K, 3), valid (K,), position (K, 3))`` in the cameras' dtype: barycentrics of the
    crossing point in the base, whether the point is in front of the mirror and shows inside the
    base, and that point (scene units). Mirrors gpu_shaders/reflect_points.vert.glsl.
    """
    dt = cams.dtype
    idx = as_index_array(cam_idx, "cam_idx", (None,), cams.count)
    p = as_float_array(points, "points", (idx.shape[0], 3), dt)
    e = as_float_array(eye, "eye", (3,), dt)
    tol = float(64 * np.finfo(dt).eps) if bary_tol is None else float(bary_tol)
    v = cams.v[idx]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    ln = np.linalg.norm(n, axis=1)
    n = n / ln[:, None]
    he = np.einsum("ki,ki->k", e - v[:, 0], n)
    hp = np.einsum("ki,ki->k", p - v[:, 0], n)
    front = (he > 0) & (hp >= 0)
    mirrored = e - 2 * he[:, None] * n
    with np.errstate(invalid="ignore", divide="ignore"):
        x = mirrored + (p - mirrored) * np.where(front, he / (he + hp), 0)[:, None]
    q = v - x[:, None, :]
    abc = (
        np.stack(
            [
                np.einsum("ki,ki->k", np.cross(q[:, 1], q[:, 2]), n),
                np.einsum("ki,ki->k", np.cross(q[:, 2], q[:, 0]), n),
                np.einsum("ki,ki->k", np.cross(q[:, 0], q[:, 1]), n),
            ],
            axis=1,
        )
        / ln[:, None]
    )
    abc = np.where(front[:, None], abc, 0).astype(dt)
    valid = front & np.all((abc >= -tol) & (abc <= 1 + tol), axis=1)
    position = np.einsum("kj,kji->ki", abc, v)
    return abc, valid, position
