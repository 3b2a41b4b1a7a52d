"""View and projection matrices (OpenGL conventions, column vectors, as Blender's region_data uses)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) world-to-view matrix of a camera at ``eye`` looking at ``target`` (view looks down -z)."""
    e, t, u = (np.asarray(x, np.float64) for x in (eye, target, up))
    f = t - e
    if not np.linalg.norm(f) > 0:
        raise ValueError("eye and target must differ")
    f /= np.linalg.norm(f)
    s = np.cross(f, u)
    if not np.linalg.norm(s) > 1e-12:
        raise ValueError("up must not be parallel to the view direction")
    s /= np.linalg.norm(s)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, np.cross(s, f), -f
    m[:3, 3] = -m[:3, :3] @ e
    return m


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) perspective projection; ``fov_y`` in radians, ``aspect`` = width / height."""
    if not (0 < fov_y < np.pi and aspect > 0 and 0 < near < far):
        raise ValueError("need 0 < fov_y < pi, aspect > 0 and 0 < near < far")
    f = 1.0 / np.tan(0.5 * fov_y)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def to_pixels(points: ArrayLike, view_proj: ArrayLike, viewport: tuple[int, int]) -> np.ndarray:
    """(M, 2) pixel coordinates (x right, y down from the top-left corner, pixel centres at +0.5)."""
    p = np.asarray(points, np.float64)
    clip = np.c_[p, np.ones(len(p))] @ np.asarray(view_proj, np.float64).T
    ndc = clip[:, :2] / clip[:, 3:4]
    w, h = viewport
    return np.stack([(ndc[:, 0] + 1) * 0.5 * w, (1 - ndc[:, 1]) * 0.5 * h], axis=1)
