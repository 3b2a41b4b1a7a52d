"""How large a point looks where the mirror shows it: the local magnification of a C3RC projection.

A point P = sum_i b_i (v_i + t d_i) seen through a camera moves, when P moves by dP, by
[db2, db3, dt] = A^-1 dP with A = [v2 - v1 + t (d2 - d1), v3 - v1 + t (d3 - d1), sum_i b_i d_i];
its image on the reflector B = sum_i b_i v_i by E [db2, db3] with E = [v2 - v1, v3 - v1]; and its
pixel by S dB, S the screen Jacobian of the view at B. So J = S E A^-1[:2] (2 x 3) maps world
offsets at P to pixel offsets. A sample disc of radius r around P covers r sigma_max(J T) pixels
(T its two tangents); a kd-tree node of radius R at most R sigma_max(J). Near a fold of the view
volume A is singular and the magnification unbounded: callers clamp.
"""

from __future__ import annotations

import numpy as np

from .c3rc import C3RCSet


def screen_jacobian(B: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int]) -> np.ndarray:
    """(K, 2, 3) d(pixel x, pixel y)/dB at world points B (K, 3); y grows downwards as in to_pixels."""
    vp = np.asarray(view_proj, np.float64)
    clip = np.c_[B, np.ones(len(B))] @ vp.T
    w = clip[:, 3:4, None]
    rows = vp[None, :2, :3] * w - clip[:, :2, None] * vp[None, 3:4, :3]  # d(ndc)/dB x w^2
    jac = rows / np.where(np.abs(w) > 0, w, 1.0) ** 2
    half = 0.5 * np.asarray(viewport, np.float64)
    return jac * np.array([half[0], -half[1]])[None, :, None]


def projection_jacobian(
    cams: C3RCSet,
    cam_idx: np.ndarray,
    bary: np.ndarray,
    t: np.ndarray,
    view_proj: np.ndarray,
    viewport: tuple[int, int],
) -> np.ndarray:
    """(K, 2, 3) pixel offset per world offset of the projected points (float64; inf near folds).

    cam_idx (K,), bary (K, 3) and t (K,) of valid projections, as ``projection.project`` returns them.
    """
    v = cams.v[cam_idx].astype(np.float64)
    d = cams.d[cam_idx].astype(np.float64)
    b = np.asarray(bary, np.float64)
    tt = np.asarray(t, np.float64)[:, None]
    E = np.stack([v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]], axis=-1)  # (K, 3, 2)
    A = np.stack(
        [
            E[..., 0] + tt * (d[:, 1] - d[:, 0]),
            E[..., 1] + tt * (d[:, 2] - d[:, 0]),
            np.einsum("kj,kjx->kx", b, d),
        ],
        axis=-1,
    )  # (K, 3, 3)
    det = np.linalg.det(A)
    scale = np.einsum("kij,kij->k", A, A)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300) ** 1.5
    inv = np.linalg.inv(np.where(ok[:, None, None], A, np.eye(3)))
    B = np.einsum("kj,kjx->kx", b, v)
    J = screen_jacobian(B, view_proj, viewport) @ E @ inv[:, :2, :]
    return np.where(ok[:, None, None], J, np.inf)


def sigma_max(m: np.ndarray) -> np.ndarray:
    """(K,) largest singular value of (K, 2, n) matrices (closed form through the 2 x 2 m m^T)."""
    g = m @ np.swapaxes(m, 1, 2)
    return _sigma_from_gram(g[:, 0, 0], g[:, 1, 1], g[:, 0, 1] * g[:, 1, 0])


def sigma_max_2x2(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Largest singular value of the 2 x 2 matrices [[a, b], [c, d]] (arrays of one shape), written out."""
    g01 = a * c + b * d
    return _sigma_from_gram(a * a + b * b, c * c + d * d, g01 * g01)


def _sigma_from_gram(g00: np.ndarray, g11: np.ndarray, g01_g10: np.ndarray) -> np.ndarray:
    """sqrt of the larger eigenvalue of the symmetric 2 x 2 Gram matrix [[g00, g01], [g10, g11]]."""
    tr = g00 + g11
    det = g00 * g11 - g01_g10
    with np.errstate(invalid="ignore"):
        return np.sqrt(np.maximum(0.5 * (tr + np.sqrt(np.maximum(tr * tr - 4 * det, 0.0))), 0.0))


def tangents(normals: np.ndarray) -> np.ndarray:
    """(K, 3, 2) two unit vectors perpendicular to each unit normal (K, 3)."""
    n = np.asarray(normals, np.float64)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return np.stack([t1, np.cross(n, t1)], axis=-1)


def disc_footprint_px(J: np.ndarray, normals: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """(K,) pixel radius of sample discs of ``radius`` (world units) with ``normals``, through J."""
    return np.asarray(radius, np.float64) * sigma_max(J @ tangents(normals))


def sphere_footprint_px(J: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """(K,) pixel radius bound of balls of ``radius`` through J (for kd-tree nodes)."""
    return np.asarray(radius, np.float64) * sigma_max(J)
