"""Sweeping-triangle analysis (paper sec. 5.1): where can a C3RC have multiple projections?

The sweeping triangle u_j(t) = v_j + t d_j contains construction ray j when the ray's direction
lies in its plane: g_j(t) = d_j . n(t) = 0, a quadratic in t (n(t) the sweeping-triangle normal).
The sign of g_j says on which side of the sweeping triangle's plane ray j continues. The mapping
(a, b, c, t) -> point has Jacobian J = a g_1(t) + b g_2(t) + c g_3(t): while every g_j > 0 the
triangle sweeps forward everywhere and cannot fold back over a point. A point with two valid
projections therefore needs a root where J <= 0, i.e. a t where some g_j(t) <= 0.

The paper marks the t-intervals where the rays are not all on one side. This module reports the
(slightly larger, conservative) set of t >= 0 where at least one ray is on the back side
(min_j g_j(t) < 0), which also covers the case of all three rays flipped and of rays that start
below the base (grazing views with smooth normals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .c3rc import C3RCSet
from .cubic import solve_quadratic

__all__ = ["MultiProjection", "ray_side_quadratics", "multi_projection_intervals", "first_fold"]

MAX_INTERVALS = 4  # 6 breakpoints give 7 segments, of which at most 4 alternate as marked runs


@dataclass(frozen=True)
class MultiProjection:
    """Per camera (N cameras, K = MAX_INTERVALS slots).

    possible: (N,) bool, some t >= 0 has a construction ray on the back side of the sweeping
        triangle (multiple projections possible).
    t_lo, t_hi: (N, K) interval ends in scene units (t, not s), ascending, NaN in empty slots;
        t_hi is +inf for an interval that never ends.
    n_intervals: (N,) int64 number of used slots.
    """

    possible: np.ndarray
    t_lo: np.ndarray
    t_hi: np.ndarray
    n_intervals: np.ndarray

    def contains(self, cam_idx: np.ndarray, t: np.ndarray, rel_tol: float = 0.0) -> np.ndarray:
        """Bool of t's shape: t (scene units) of camera cam_idx (broadcast) lies in one interval.

        ``rel_tol`` widens each interval by rel_tol * (1 + |end|) on both sides.
        """
        cam_idx = np.asarray(cam_idx)
        t = np.asarray(t)
        lo = self.t_lo[cam_idx]
        hi = self.t_hi[cam_idx]
        extra = t.ndim - cam_idx.ndim
        lo = lo.reshape(lo.shape[:1] + (1,) * extra + lo.shape[1:])
        hi = hi.reshape(hi.shape[:1] + (1,) * extra + hi.shape[1:])
        tt = t[..., None]
        with np.errstate(invalid="ignore"):
            wl = rel_tol * (1 + np.abs(lo))
            wh = rel_tol * (1 + np.abs(np.where(np.isfinite(hi), hi, 0)))
            inside = (tt >= lo - wl) & (tt <= hi + wh)
        return np.any(inside & ~np.isnan(lo), axis=-1)


def ray_side_quadratics(cams: C3RCSet) -> np.ndarray:
    """(N, 3, 3) coefficients [camera, ray j, power k] of g_j(s) = sum_k q_jk s^k, s = t / L.

    g_j(s) = d_j . n(s) with n(s) = n0 + s n1 + s^2 n2 the normalised sweeping-triangle normal;
    dimensionless, in the cameras' dtype.
    """
    d = cams.d
    return np.stack([np.einsum("nij,nj->ni", d, n) for n in (cams.n0, cams.n1, cams.n2)], axis=-1)


def _min_g(q: np.ndarray, s: np.ndarray) -> np.ndarray:
    # q (N, 3, 3), s (N, M) -> min_j g_j(s) (N, M)
    g = q[:, None, :, 0] + s[..., None] * (q[:, None, :, 1] + s[..., None] * q[:, None, :, 2])
    return np.minimum(np.minimum(g[..., 0], g[..., 1]), g[..., 2])  # a short axis: faster than min()


def multi_projection_intervals(cams: C3RCSet) -> MultiProjection:
    """Sweep intervals (t >= 0) where a camera may show multiple projections; see the module doc.

    Vectorised over cameras: the up to 6 roots of the three quadratics split [0, inf) into at
    most 7 segments; a segment is marked when min_j g_j < 0 at its midpoint, and adjacent marked
    segments merge into one interval. Computed in float64 whatever the cameras' dtype (this is a
    per-camera analysis, not a per-point one).
    """
    q = ray_side_quadratics(cams).astype(np.float64)
    n = q.shape[0]
    roots, real = solve_quadratic(q[..., 0], q[..., 1], q[..., 2])
    r = np.sort(np.where(real & (roots > 0), roots, np.inf).reshape(n, 6), axis=1)
    bp = np.concatenate([np.zeros((n, 1)), r, np.full((n, 1), np.inf)], axis=1)  # (n, 8)
    lo, hi = bp[:, :-1], bp[:, 1:]  # (n, 7) segments
    seg_ok = np.isfinite(lo) & (hi > lo)
    mid = np.where(np.isfinite(hi), 0.5 * (lo + hi), 2 * np.where(np.isfinite(lo), lo, 0) + 1)
    marked = seg_ok & (_min_g(q, np.where(seg_ok, mid, 0)) < 0)
    prev = np.concatenate([np.zeros((n, 1), bool), marked[:, :-1]], axis=1)
    nxt = np.concatenate([marked[:, 1:], np.zeros((n, 1), bool)], axis=1)
    start = marked & ~prev
    end = marked & ~nxt
    # Compact run starts and ends to the front (stable argsort keeps them ascending).
    so = np.argsort(~start, axis=1, kind="stable")[:, :MAX_INTERVALS]
    eo = np.argsort(~end, axis=1, kind="stable")[:, :MAX_INTERVALS]
    used = np.take_along_axis(start, so, 1)
    L = cams.L.astype(np.float64)[:, None]
    t_lo = np.where(used, np.take_along_axis(lo, so, 1) * L, np.nan)
    t_hi = np.where(used, np.take_along_axis(hi, eo, 1) * L, np.nan)
    count = np.count_nonzero(start, axis=1).astype(np.int64)
    return MultiProjection(count > 0, t_lo, t_hi, count)


def first_fold(cams: C3RCSet) -> np.ndarray:
    """(N,) the t (scene units) where each camera's first interval of possible multiple projections
    starts; inf where it has none (what the frame's multiple-projection test needs)."""
    mp = multi_projection_intervals(cams)
    return np.where(mp.possible, mp.t_lo[:, 0], np.inf)
