"""Exact reflection in a sphere mirror (Alhazen's problem): an oracle for projection error.

For a sphere (centre c, radius R), an eye E and a point P outside it, the reflection point X lies
on the great circle in the plane of c, E and P. With X(theta) = c + R (cos theta u + sin theta w)
(u towards E, w towards P in that plane) the reflection law says the normal bisects the unit
vectors towards E and P: h(theta) = n x (e_hat + p_hat) = 0 (a quartic in cos/sin, solved here
by bracketing instead of in closed form). The visible solution, with both E and P in front of the
tangent plane at X, lies in [max(0, theta_P - alpha_P), min(theta_P, alpha_E)] with
alpha = arccos(R / distance); h >= 0 at its lower end and <= 0 at its upper end, so 64 bisection
steps (vectorised over points) reach full float64 precision without any risk of divergence.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..core._arrays import as_float_array

__all__ = ["sphere_reflection_points"]


def _h(theta: np.ndarray, R: float, dE: float, pu: np.ndarray, pw: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    xx, xy = R * c, R * s
    ex, ey = dE - xx, -xy
    px, py = pu - xx, pw - xy
    le = np.hypot(ex, ey)
    lp = np.hypot(px, py)
    return c * (ey / le + py / lp) - s * (ex / le + px / lp)


def sphere_reflection_points(
    center: ArrayLike, radius: float, eye: ArrayLike, points: ArrayLike, *, iterations: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """Visible reflection points on a sphere mirror, float64.

    center: (3,), radius > 0, eye: (3,) outside the sphere, points: (M, 3); scene units.
    Returns ``(X, valid)``: X (M, 3) the point on the sphere where the ray from the eye reflects
    to each point (zeros where invalid), valid (M,) bool: False where the point is inside the
    sphere or its reflection is hidden behind the sphere's silhouette.
    """
    c = as_float_array(center, "center", (3,), np.float64)
    e = as_float_array(eye, "eye", (3,), np.float64)
    p = as_float_array(points, "points", (None, 3), np.float64)
    R = float(radius)
    if not (np.isfinite(R) and R > 0):
        raise ValueError(f"radius must be positive and finite, got {radius}")
    dE = float(np.linalg.norm(e - c))
    if not dE > R:
        raise ValueError("the eye must be outside the sphere")
    u = (e - c) / dE
    q = p - c
    pu = q @ u
    wv = q - pu[:, None] * u
    pw = np.linalg.norm(wv, axis=1)
    # Any unit vector perpendicular to u serves for points on the axis (their theta_P is 0 or pi).
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    perp = np.cross(u, helper)
    perp /= np.linalg.norm(perp)
    w = np.where((pw > 1e-300)[:, None], wv / np.where(pw > 1e-300, pw, 1.0)[:, None], perp)
    dP = np.hypot(pu, pw)
    theta_p = np.arctan2(pw, pu)
    outside = dP > R
    aE = np.arccos(R / dE)
    aP = np.arccos(np.clip(R / np.where(outside, dP, 2 * R), -1.0, 1.0))
    lo = np.maximum(0.0, theta_p - aP)
    hi = np.minimum(theta_p, aE)
    valid = outside & (lo <= hi)
    lo = np.where(valid, lo, 0.0)
    hi = np.where(valid, hi, 0.0)
    for _ in range(int(iterations)):  # bisection steps, each vectorised over all points
        mid = 0.5 * (lo + hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            hm = _h(mid, R, dE, pu, pw)
        up = hm > 0
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    th = 0.5 * (lo + hi)
    X = c + R * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * w)
    X = np.where(valid[:, None], X, 0.0)
    return X, valid
