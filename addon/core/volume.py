"""Box / C3RC view-volume intersection (paper sec. 5.2), vectorised over (camera, box) pairs.

The view volume of a camera truncated to t in [t_min, t_max] is V = {sum_j a_j (v_j + t d_j)}.
The test is conservative: it never says False for a box holding a point with a valid projection
(t_min_rel L <= t <= t_max), and it is exact up to a small margin for cameras whose sweeping
triangle does not fold inside [0, t_max]:

1. Convex hull (exact separating-axis test): every sweeping triangle is a convex combination of
   the six points v_j + t d_j at t_min and t_max, so V lies in their hull. A box the hull misses
   is out. Candidate axes: the 3 box axes, the normals of all 20 triangles of the six points and
   the 45 cross products of a box axis with a point-pair direction (a superset of the hull's
   face normals and edge-axis crosses, so the test is exact for the hull).
2. Cameras that may fold in [0, t_max] (sweeping analysis, :mod:`.sweeping`) keep the hull answer:
   a fold surface (Jacobian 0) can bound V, and the wall tests below do not look at it.
3. Otherwise the map (a, b, t) -> point is a local diffeomorphism, so the boundary of V lies in the
   side walls S_i(a, l) = v_i + a (v_j - v_i) + l (d_i + a (d_j - d_i)), the base and the far cap.
   A box meets V iff a corner projects validly (box partly inside), or a box edge crosses a side
   wall (a quadratic in a per edge and wall), or a box edge crosses the base or far cap, or one
   of the 9 boundary segments of the walls (construction-ray segments, base and far-cap edges)
   meets the box (which catches a box fully inside the volume's walls, or holding the base).

All work is in float64 in each camera's normalised frame (origin v1, unit L), whatever the
cameras' dtype; the box is inflated by ``margin`` (units of L, scaled by 1 + t_max / L) so points
that a float32 projection accepts within its barycentric tolerance are not culled.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array, as_index_array
from ._vec import cross as _cross
from ._vec import dot as _dot
from .c3rc import C3RCSet, make_c3rcs
from .contract import T_MIN_REL
from .cubic import solve_cubic
from .projection import default_bary_tol, project
from .sweeping import MultiProjection, multi_projection_intervals

__all__ = ["box_intersects_hull", "box_intersects_view_volume"]

_TRIPLES = np.array(list(combinations(range(6), 3)), dtype=np.int64)  # (20, 3)
_PAIRS = np.array(list(combinations(range(6), 2)), dtype=np.int64)  # (15, 2)
_WALLS = ((0, 1), (1, 2), (2, 0))


def _hull_separated(H: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(K,) True where a separating axis exists between hull points H (K, 6, 3) and box [lo, hi]."""
    k = H.shape[0]
    eye = np.broadcast_to(np.eye(3), (k, 3, 3))
    t = H[:, _TRIPLES]  # (K, 20, 3, 3)
    normals = _cross(t[:, :, 1] - t[:, :, 0], t[:, :, 2] - t[:, :, 0])
    edges = H[:, _PAIRS[:, 1]] - H[:, _PAIRS[:, 0]]  # (K, 15, 3)
    crosses = _cross(eye[:, :, None, :], edges[:, None, :, :]).reshape(k, 45, 3)
    axes = np.concatenate([eye, normals, crosses], axis=1)  # (K, 68, 3)
    nrm = np.sqrt(_dot(axes, axes))
    axes = axes / np.where(nrm > 0, nrm, 1)[..., None]
    proj = np.einsum("kax,kpx->kap", axes, H)
    hmin, hmax = proj.min(-1), proj.max(-1)
    c = 0.5 * (lo + hi)
    r = 0.5 * (hi - lo)
    bc = _dot(axes, c[:, None, :])
    br = np.sum(np.abs(axes) * r[:, None, :], axis=-1)
    sep = (hmax < bc - br - tol[:, None]) | (hmin > bc + br + tol[:, None])
    return np.any(sep & (nrm > 0), axis=1)


def _prepare(
    cams: C3RCSet,
    cam_idx: ArrayLike,
    box_lo: ArrayLike,
    box_hi: ArrayLike,
    t_max: float | ArrayLike,
    t_min_rel: float,
    margin: float | None,
) -> tuple:
    idx = as_index_array(cam_idx, "cam_idx", (None,), cams.count)
    k = idx.shape[0]
    lo = as_float_array(box_lo, "box_lo", (k, 3), np.float64)
    hi = as_float_array(box_hi, "box_hi", (k, 3), np.float64)
    if np.any(hi < lo):
        raise ValueError("box_hi must be >= box_lo componentwise")
    tm = as_float_array(np.broadcast_to(np.asarray(t_max, dtype=np.float64), (k,)), "t_max", (k,))
    if np.any(tm < 0):
        raise ValueError("t_max must be finite and >= 0")
    v = cams.v[idx].astype(np.float64)
    d = cams.d[idx].astype(np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    L = cams.L[idx].astype(np.float64)
    m = (max(1e-9, 4 * default_bary_tol(cams.dtype)) if margin is None else float(margin)) * np.ones(k)
    o = v[:, 0]
    V = (v - o[:, None]) / L[:, None, None]
    T = tm / L
    s0 = float(t_min_rel) * np.ones(k)
    grow = (m * (1 + T))[:, None]
    blo = (lo - o) / L[:, None] - grow
    bhi = (hi - o) / L[:, None] + grow
    return idx, V, d, L, T, s0, m, blo, bhi


def box_intersects_hull(
    cams: C3RCSet,
    cam_idx: ArrayLike,
    box_lo: ArrayLike,
    box_hi: ArrayLike,
    t_max: float | ArrayLike,
    *,
    t_min_rel: float = T_MIN_REL,
    margin: float | None = None,
) -> np.ndarray:
    """(K,) bool: box k meets the convex hull of camera cam_idx[k]'s truncated view volume.

    cam_idx: (K,) int; box_lo, box_hi: (K, 3) scene units; t_max: scalar or (K,) scene units.
    Conservative superset of :func:`box_intersects_view_volume` (exact for the hull).
    """
    _, V, d, _, T, s0, m, blo, bhi = _prepare(cams, cam_idx, box_lo, box_hi, t_max, t_min_rel, margin)
    H = np.concatenate([V + s0[:, None, None] * d, V + T[:, None, None] * d], axis=1)
    return ~_hull_separated(H, blo, bhi, m)


def _segments_hit_box(p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Slab test: segments p0->p1 (K, S, 3) against boxes lo, hi (K, 3) -> (K, S) bool."""
    dirv = p1 - p0
    lo = lo[:, None, :]
    hi = hi[:, None, :]
    par = np.abs(dirv) <= 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(par, 1.0, dirv)
        ta = (lo - p0) * inv
        tb = (hi - p0) * inv
    tn = np.where(par, -np.inf, np.minimum(ta, tb))
    tf = np.where(par, np.inf, np.maximum(ta, tb))
    inside_par = ~par | ((p0 >= lo) & (p0 <= hi))
    tenter = np.maximum(np.max(tn, axis=-1), 0.0)
    texit = np.minimum(np.min(tf, axis=-1), 1.0)
    return (tenter <= texit) & np.all(inside_par, axis=-1)


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """12 box edges as origins (K, 12, 3) and vectors (K, 12, 3)."""
    k = lo.shape[0]
    org = []
    vec = []
    for ax in range(3):  # fixed 3 axes x 4 edges
        o1, o2 = [a for a in range(3) if a != ax]
        for b1 in (0, 1):
            for b2 in (0, 1):
                p = lo.copy()
                p[:, o1] = hi[:, o1] if b1 else lo[:, o1]
                p[:, o2] = hi[:, o2] if b2 else lo[:, o2]
                e = np.zeros((k, 3))
                e[:, ax] = hi[:, ax] - lo[:, ax]
                org.append(p)
                vec.append(e)
    return np.stack(org, 1), np.stack(vec, 1)


def _edges_hit_triangles(
    oe: np.ndarray, ev: np.ndarray, A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: np.ndarray
) -> np.ndarray:
    """Box edges (K, 12, 3) vs triangles A, B, C (K, 3) -> (K,) any hit (with tolerance)."""
    e1 = (B - A)[:, None]
    e2 = (C - A)[:, None]
    pv = _cross(ev, e2)
    det = _dot(e1, pv)
    scale = np.sqrt(_dot(ev, ev) * _dot(e1, e1) * _dot(e2, e2)) + 1e-300
    ok = np.abs(det) > 1e-12 * scale
    inv = 1.0 / np.where(ok, det, 1.0)
    s = oe - A[:, None]
    beta = _dot(s, pv) * inv
    qv = _cross(s, e1)
    gamma = _dot(ev, qv) * inv
    mu = _dot(e2, qv) * inv
    t = tol[:, None]
    hit = ok & (beta >= -t) & (gamma >= -t) & (beta + gamma <= 1 + t) & (mu >= -t) & (mu <= 1 + t)
    return np.any(hit, axis=1)


def _edges_hit_walls(
    oe: np.ndarray,
    ev: np.ndarray,
    V: np.ndarray,
    d: np.ndarray,
    s0: np.ndarray,
    T: np.ndarray,
    tol: np.ndarray,
) -> np.ndarray:
    """Box edges (K, 12, 3) vs the 3 ruled side walls for l in [s0, T] -> (K,) any hit."""
    k = oe.shape[0]
    hit = np.zeros(k, bool)
    t = tol[:, None, None]
    for i, j in _WALLS:  # fixed 3 walls
        U = (V[:, j] - V[:, i])[:, None]
        G = (d[:, j] - d[:, i])[:, None]
        Di = d[:, i][:, None]
        R0 = V[:, i][:, None] - oe  # (K, 12, 3)
        # det[e, Di + a G, R0 + a U] = q0 + a q1 + a^2 q2
        q0 = _dot(ev, _cross(Di, R0))
        q1 = _dot(ev, _cross(G, R0)) + _dot(ev, _cross(Di, U))
        q2 = _dot(ev, _cross(G, U))
        scale = np.sqrt(_dot(ev, ev)) * (1 + np.sqrt(_dot(R0, R0)) + np.sqrt(_dot(U, U)))
        degenerate = np.maximum(np.maximum(np.abs(q0), np.abs(q1)), np.abs(q2)) <= 1e-12 * scale
        a, real = solve_cubic(q0, q1, q2, np.zeros_like(q0))  # (K, 12, 3)
        a = a[..., :2]
        real = real[..., :2]
        w = Di[..., None, :] + a[..., None] * G[..., None, :]  # (K, 12, 2, 3)
        R = R0[..., None, :] + a[..., None] * U[..., None, :]
        e = ev[..., None, :]
        mvec = _cross(e, w)
        mm = _dot(mvec, mvec)
        ee = _dot(e, e)
        ww = _dot(w, w)
        par = mm <= 1e-18 * ee * ww
        inv = 1.0 / np.where(par, 1.0, mm)
        mu = _dot(_cross(R, w), mvec) * inv
        lam = _dot(_cross(R, e), mvec) * inv
        in_a = (a >= -t) & (a <= 1 + t)
        good = (
            ~par & (mu >= -t) & (mu <= 1 + t) & (lam >= s0[:, None, None] - t) & (lam <= T[:, None, None] + t)
        )
        # Edge parallel to the wall's ray line at a root: hit only if the two lines (nearly) coincide.
        perp = R - (_dot(R, e) / np.where(ee > 0, ee, 1.0))[..., None] * e
        close = par & (np.sqrt(_dot(perp, perp)) <= t)
        hit |= np.any(real & in_a & (good | close), axis=(1, 2)) | np.any(degenerate, axis=1)
    return hit


def box_intersects_view_volume(
    cams: C3RCSet,
    cam_idx: ArrayLike,
    box_lo: ArrayLike,
    box_hi: ArrayLike,
    t_max: float | ArrayLike,
    *,
    t_min_rel: float = T_MIN_REL,
    margin: float | None = None,
    multi: MultiProjection | None = None,
) -> np.ndarray:
    """(K,) bool: box k may hold a point that camera cam_idx[k] projects validly with t <= t_max.

    cam_idx: (K,) int; box_lo, box_hi: (K, 3) scene units; t_max: scalar or (K,) scene units >= 0.
    t_min_rel: the projection's lower t bound in units of L. margin: box inflation in units of L
    (default max(1e-9, 4 x the projection's barycentric tolerance)). multi: precomputed
    :func:`multi_projection_intervals` of ``cams`` (computed here if None).
    Never False for a box holding a validly projecting point (see the module docstring).
    """
    idx, V, d, L, T, s0, m, blo, bhi = _prepare(cams, cam_idx, box_lo, box_hi, t_max, t_min_rel, margin)
    lo_cap = V + s0[:, None, None] * d
    hi_cap = V + T[:, None, None] * d
    result = ~_hull_separated(np.concatenate([lo_cap, hi_cap], axis=1), blo, bhi, m)
    if multi is None:
        multi = multi_projection_intervals(cams)
    with np.errstate(invalid="ignore"):
        fold = np.any(multi.t_lo[idx] <= (T * L)[:, None] * (1 + 1e-9), axis=1)
    todo = np.flatnonzero(result & ~fold)
    if todo.size == 0:
        return result
    V, d, T, s0, m, blo, bhi = V[todo], d[todo], T[todo], s0[todo], m[todo], blo[todo], bhi[todo]
    lo_cap, hi_cap = lo_cap[todo], hi_cap[todo]
    n = todo.size
    # 3a. a box corner projects validly (projection in float64, normalised frame).
    corners = np.stack(
        [np.where(np.array([bx, by, bz], bool), bhi, blo) for bx in (0, 1) for by in (0, 1) for bz in (0, 1)],
        1,
    )  # (n, 8, 3)
    cam64 = make_c3rcs(V, d, dtype=np.float64)
    ci = np.repeat(np.arange(n), 8)
    pr = project(cam64, ci, corners.reshape(-1, 3), t_min_rel=-1e300, bary_tol=float(np.max(m)))
    s = pr.t / cam64.L[ci][:, None]
    tl = np.repeat(m, 8)[:, None]
    ok = pr.valid & (s >= np.repeat(s0, 8)[:, None] - tl) & (s <= np.repeat(T, 8)[:, None] + tl)
    hit = np.any(ok.reshape(n, 8 * 3), axis=1)
    # 3b. the 9 boundary segments of the walls meet the box.
    p0 = np.concatenate([lo_cap, lo_cap, hi_cap], axis=1)
    p1 = np.concatenate([hi_cap, np.roll(lo_cap, -1, axis=1), np.roll(hi_cap, -1, axis=1)], axis=1)
    hit |= np.any(_segments_hit_box(p0, p1, blo, bhi), axis=1)
    # 3c, 3d. box edges against the side walls, the base and the far cap.
    oe, ev = _box_edges(blo, bhi)
    rest = ~hit
    if np.any(rest):
        r = np.flatnonzero(rest)
        h2 = _edges_hit_walls(oe[r], ev[r], V[r], d[r], s0[r], T[r], m[r])
        h2 |= _edges_hit_triangles(oe[r], ev[r], lo_cap[r, 0], lo_cap[r, 1], lo_cap[r, 2], m[r])
        h2 |= _edges_hit_triangles(oe[r], ev[r], hi_cap[r, 0], hi_cap[r, 1], hi_cap[r, 2], m[r])
        hit[r] = h2
    result = result.copy()
    result[todo] = hit
    return result
