"""C3RC projection of 3D points (paper sec. 5.1): up to three valid projections per (camera, point).

For each pair the cubic in s = t / L is solved (see :mod:`.c3rc`), then for every real root the
barycentrics of P in the sweeping triangle u_i(s) are taken as ratios of the signed sub-triangle
areas (each measured along the sweeping triangle's normal, divided by their sum), which keeps
slivers (height / length down to 1e-6) as accurate as their conditioning allows. A projection is
valid when the root is real, t >= t_min_rel * L and a, b, c lie in [0, 1] within ``bary_tol``.

Root finding, in the working dtype: closed-form roots (:func:`.cubic.solve_cubic`) are polished
by two guarded Newton steps on the *geometric* form f(s) = det[e1(s), e2(s), W - s d1], whose
cross product uses Dekker's exact products, because the monomial coefficients lose float32
accuracy by cancellation (converging rays, slivers). Pairs whose cubic is close to a double root
(|p| at a critical point below 1 % of its terms) are re-solved by bracketing f on both sides of
that critical point, since the closed form may there lose both roots or merge them. Measured in
:mod:`.stability`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array, as_index_array
from ._vec import dot as _dot
from .c3rc import C3RCSet
from .contract import T_MIN_REL, bary_tol
from .cubic import solve_cubic

__all__ = ["ProjectionResult", "default_bary_tol", "project", "project_all", "cubic_coefficients"]


@dataclass(frozen=True)
class ProjectionResult:
    """Projections of K (camera, point) pairs; leading shape ``S`` (K,) or (N, P) for project_all.

    t: S + (3,) sweep parameter per root slot (scene units; 0 in non-real slots).
    bary: S + (3, 3) barycentrics (a, b, c) per root slot (dimensionless, sum 1).
    valid: S + (3,) bool, a valid projection in that slot.
    position: S + (3, 3) point on the reflector base a v1 + b v2 + c v3 (scene units).
    """

    t: np.ndarray
    bary: np.ndarray
    valid: np.ndarray
    position: np.ndarray

    @property
    def count(self) -> np.ndarray:
        """S int64: number of valid projections of each pair (0..3)."""
        return np.count_nonzero(self.valid, axis=-1).astype(np.int64)

    @property
    def total(self) -> int:
        """Total number of valid projections."""
        return int(np.count_nonzero(self.valid))


def default_bary_tol(dtype: np.dtype | type) -> float:
    """Default barycentric tolerance (the contract's, ``contract.bary_tol``)."""
    return bary_tol(dtype)


def cubic_coefficients(cams: C3RCSet, cam_idx: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, ...]:
    """(c0, c1, c2, c3), each (K,), for normalised offsets ``w`` = (P - v1) / L of shape (K, 3)."""
    a = cams.coef_a[cam_idx]
    b = cams.coef_b[cam_idx]
    return tuple(_dot(a[:, k], w) + b[:, k] for k in range(4))


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Veltkamp split a = hi + lo with half-width mantissas, so hi*hi' etc. are exact products."""
    factor = a.dtype.type(4097.0 if a.dtype == np.float32 else 134217729.0)
    c = factor * a
    hi = c - (c - a)
    return hi, a - hi


def _det2(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """a*b - c*d to about one rounding of the result, even under cancellation (Dekker products).

    The nearly collinear edges of a sweeping triangle near a fold or of a sliver make a plain
    cross product lose every digit in float32; this is the shader-portable fix
    (GLSL's c3rc_det2 does the same: software drivers lower fma to a multiply and an add).
    """
    p = a * b
    q = c * d
    ah, al = _split(a)
    bh, bl = _split(b)
    ch, cl = _split(c)
    dh, dl = _split(d)
    ep = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    eq = ((ch * dh - q) + ch * dl + cl * dh) + cl * dl
    return (p - q) + (ep - eq)


# Vectors below are tuples of 3 component arrays (x, y, z): no stacking, fewer temporaries.
Vec = tuple[np.ndarray, np.ndarray, np.ndarray]


def _c_cross(a: Vec, b: Vec, det2: Callable | None = None) -> Vec:
    if det2 is None:
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    return (det2(a[1], b[2], a[2], b[1]), det2(a[2], b[0], a[0], b[2]), det2(a[0], b[1], a[1], b[0]))


def _c_dot(a: Vec, b: Vec) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _c_axpy(a: Vec, s: np.ndarray, x: Vec) -> Vec:
    """a + s * x, componentwise."""
    return (a[0] + s * x[0], a[1] + s * x[1], a[2] + s * x[2])


def _sweep_f(e1b: Vec, e2b: Vec, D1: Vec, D2: Vec, w: Vec, d1: Vec, s: np.ndarray) -> np.ndarray:
    """f(s) = det[e1(s), e2(s), W - s d1] evaluated geometrically, with an accurate cross product."""
    e1 = _c_axpy(e1b, s, D1)
    e2 = _c_axpy(e2b, s, D2)
    q = _c_axpy(w, -s, d1)
    return _c_dot(_c_cross(e1, e2, _det2), q)


def _polish(
    cf: tuple,
    e1b: Vec,
    e2b: Vec,
    D1: Vec,
    D2: Vec,
    w: Vec,
    d1: Vec,
    s: np.ndarray,
    real: np.ndarray,
    steps: int,
) -> np.ndarray:
    """Guarded Newton steps on the geometric form of the projection equation.

    The monomial coefficients lose float32 accuracy when their terms cancel (converging rays,
    slivers); the determinant of the sweeping triangle's edges and P does not. The derivative
    (which needs no such accuracy) comes from the coefficients. A step is kept only where it is
    finite and does not increase |f|, so it never makes a root worse.
    """
    c0, c1, c2, c3 = cf
    one = s.dtype.type(1)
    with np.errstate(all="ignore"):
        f = _sweep_f(e1b, e2b, D1, D2, w, d1, s)
        for _ in range(steps):
            df = (3 * c3 * s + 2 * c2) * s + c1
            s_new = s - f / np.where(df == 0, one, df)
            fn = _sweep_f(e1b, e2b, D1, D2, w, d1, s_new)
            ok = real & (df != 0) & np.isfinite(s_new) & np.isfinite(fn) & (np.abs(fn) <= np.abs(f))
            s = np.where(ok, s_new, s)
            f = np.where(ok, fn, f)
    return s


def _near_double(
    cf: tuple,
    geo: tuple,
    s: np.ndarray,
    real: np.ndarray,
    iters: int = 12,
    suspect_rel: float = 1e-2,
) -> tuple[np.ndarray, np.ndarray]:
    """Re-solve pairs whose cubic has (nearly) a double root, by bracketing on the geometric f.

    Near a double root the closed form is ill-conditioned: float32 rounding can turn two close
    real roots into a complex pair (both lost) or send both slots to one root. Where |p| at a
    critical point c* of the cubic is below ``suspect_rel`` of the size of its terms, the two roots
    next to c* are searched in [c* - D, c*] and [c*, c* + D] (D the distance between the critical
    points): a sign change of the accurate geometric f brackets a root, found by Newton steps
    that fall back to bisection when they leave the bracket. Other roots keep the closed form.
    Inputs: cf 4 arrays (K,), geo the sweep data of :func:`_sweep_f`, s and real (K, 3).
    """
    c0, c1, c2, c3 = cf
    dt = s.dtype
    crit, creal = solve_cubic(c1, 2 * c2, 3 * c3, np.zeros_like(c3))
    two = creal[:, 0] & creal[:, 1]
    ca, cb = crit[:, 0], crit[:, 1]
    with np.errstate(all="ignore"):

        def size(x: np.ndarray) -> np.ndarray:
            ax = np.abs(x)
            return ((np.abs(c3) * ax + np.abs(c2)) * ax + np.abs(c1)) * ax + np.abs(c0)

        def poly(x: np.ndarray) -> np.ndarray:
            return ((c3 * x + c2) * x + c1) * x + c0

        ra = np.abs(poly(ca)) <= suspect_rel * size(ca)
        rb = np.abs(poly(cb)) <= suspect_rel * size(cb)
        sus = np.flatnonzero(two & (ra | rb))
        if sus.size == 0:
            return s, real
        rel_a = np.abs(poly(ca)) / np.where(size(ca) > 0, size(ca), 1)
        rel_b = np.abs(poly(cb)) / np.where(size(cb) > 0, size(cb), 1)
        pick_a = rel_a[sus] <= rel_b[sus]
        cstar = np.where(pick_a, ca[sus], cb[sus])
        span = np.abs(cb[sus] - ca[sus])
        g = tuple(tuple(x[sus] for x in vec) for vec in geo)
        k0, k1, k2, k3 = (c[sus, None] for c in cf)
        lo = np.stack([cstar - span, cstar], -1)  # (M, 2) brackets left and right of c*
        hi = np.stack([cstar, cstar + span], -1)
        flo = _sweep_f(*g, lo)
        fhi = _sweep_f(*g, hi)
        has = np.sign(flo) * np.sign(fhi) <= 0
        # Start from a closed-form root inside the bracket, else from the parabola at c*:
        # p(c* + h) ~ p(c*) + p''(c*) h^2 / 2 puts the near-double pair at h = +-sqrt(2|p| / |p''|).
        curv = np.abs(6 * k3[:, 0] * cstar + 2 * k2[:, 0])
        pc = np.abs(((k3[:, 0] * cstar + k2[:, 0]) * cstar + k1[:, 0]) * cstar + k0[:, 0])
        h = np.minimum(np.sqrt(2 * pc / np.where(curv > 0, curv, 1)), 0.5 * span)
        x = np.stack([cstar - h, cstar + h], -1)
        ss = s[sus]
        for j in range(3):  # the three closed-form slots
            sj = ss[:, j, None]
            use = real[sus][:, j, None] & (sj >= lo) & (sj <= hi)
            x = np.where(use, sj, x)
        fx = _sweep_f(*g, x)
        best, fbest = x, np.abs(fx)
        for _ in range(iters):  # fixed number of safeguarded Newton / bisection steps
            left = np.sign(fx) == np.sign(flo)
            lo = np.where(left, x, lo)
            flo = np.where(left, fx, flo)
            hi = np.where(left, hi, x)
            df = (3 * k3 * x + 2 * k2) * x + k1
            xn = x - fx / np.where(df == 0, dt.type(1), df)
            inside = np.isfinite(xn) & (xn >= lo) & (xn <= hi)
            x = np.where(inside, xn, 0.5 * (lo + hi))
            fx = _sweep_f(*g, x)
            better = np.abs(fx) < fbest  # keep the best point: rounding may flip signs at the end
            best = np.where(better, x, best)
            fbest = np.where(better, np.abs(fx), fbest)
        x = best
        # Keep closed-form roots outside the searched range; replace those inside it.
        ss, rr = s[sus], real[sus]
        outside = rr & ((ss < (cstar - span)[:, None]) | (ss > (cstar + span)[:, None]))
        cand = np.concatenate([x, ss], axis=1)  # (M, 5): two bracketed roots, three closed-form
        cmask = np.concatenate([has, outside], axis=1)
        key = np.where(cmask, cand, np.inf)
        order = np.argsort(key, axis=1, kind="stable")[:, :3]
        new_r = np.take_along_axis(cmask, order, 1)
        new_s = np.where(new_r, np.take_along_axis(cand, order, 1), 0).astype(dt, copy=False)
        s = s.copy()
        real = real.copy()
        s[sus] = new_s
        real[sus] = new_r
    return s, real


def _project(
    cams: C3RCSet, idx: np.ndarray, pts: np.ndarray, t_min_rel: float, bary_tol: float, newton_steps: int = 2
):
    dt = cams.dtype
    v = cams.v[idx]
    d = cams.d[idx]
    L = cams.L[idx]
    wv = (pts - v[:, 0]) / L[:, None]
    c0, c1, c2, c3 = cubic_coefficients(cams, idx, wv)
    s, real = solve_cubic(c0, c1, c2, c3)
    col = lambda a: tuple(a[:, k, None] for k in range(3))  # noqa: E731  (K, 3) -> components (K, 1)
    rel = (v[:, 1:] - v[:, :1]) / L[:, None, None]  # v2 - v1, v3 - v1 in units of L
    e1b, e2b = col(rel[:, 0]), col(rel[:, 1])
    dj = [col(d[:, j]) for j in range(3)]
    D1 = tuple(x - y for x, y in zip(dj[1], dj[0], strict=True))
    D2 = tuple(x - y for x, y in zip(dj[2], dj[0], strict=True))
    w = col(wv)
    s = _polish(
        (c0[:, None], c1[:, None], c2[:, None], c3[:, None]),
        e1b,
        e2b,
        D1,
        D2,
        w,
        dj[0],
        s,
        real,
        newton_steps,
    )
    geo = (e1b, e2b, D1, D2, w, dj[0])
    s, real = _near_double((c0, c1, c2, c3), geo, s, real)
    # Sweeping triangle at s relative to P: q_j = u_j - W, u_1 = s d1, u_j = rel_j + s d_j.
    zero = (dt.type(0),) * 3
    q = [
        tuple(u - ww for u, ww in zip(_c_axpy(base, s, dj[j]), w, strict=True))
        for j, base in enumerate((zero, e1b, e2b))
    ]
    n = _c_cross(
        tuple(b - a for a, b in zip(q[0], q[1], strict=True)),
        tuple(c - a for a, c in zip(q[0], q[2], strict=True)),
    )
    # Signed sub-areas opposite each vertex, measured along n, over their sum (= |n|^2).
    A = _c_dot(_c_cross(q[1], q[2]), n)
    B = _c_dot(_c_cross(q[2], q[0]), n)
    C = _c_dot(_c_cross(q[0], q[1]), n)
    tot = A + B + C
    ok_area = np.abs(tot) > 0
    with np.errstate(all="ignore"):
        inv = np.where(ok_area, 1 / np.where(ok_area, tot, 1), 0).astype(dt, copy=False)
        bary = np.stack([A * inv, B * inv, C * inv], axis=-1)
    fin = np.all(np.isfinite(bary), axis=-1) & ok_area
    bary = np.where(fin[..., None], bary, dt.type(0))
    tol = dt.type(bary_tol)
    inside = np.all((bary >= -tol) & (bary <= 1 + tol), axis=-1)
    valid = real & fin & inside & (s >= dt.type(t_min_rel))
    t = s * L[:, None]
    position = np.einsum("ksj,kjx->ksx", bary, v)
    return t, bary, valid, position


def project(
    cams: C3RCSet,
    cam_idx: ArrayLike,
    points: ArrayLike,
    *,
    t_min_rel: float = T_MIN_REL,
    bary_tol: float | None = None,
) -> ProjectionResult:
    """Project K points, point k through camera ``cam_idx[k]``.

    cams: the cameras (their dtype is the working precision; points are cast to it).
    cam_idx: (K,) int in [0, N). points: (K, 3) scene units.
    t_min_rel: smallest valid t in units of the camera's L (slightly negative so points on the base
    plane survive rounding). bary_tol: barycentric tolerance, default :func:`default_bary_tol`.
    Returns a :class:`ProjectionResult` with leading shape (K,).
    """
    idx = as_index_array(cam_idx, "cam_idx", (None,), cams.count)
    pts = as_float_array(points, "points", (idx.shape[0], 3), cams.dtype)
    tol = default_bary_tol(cams.dtype) if bary_tol is None else float(bary_tol)
    if not (np.isfinite(tol) and tol >= 0 and np.isfinite(t_min_rel)):
        raise ValueError("bary_tol must be >= 0 and t_min_rel finite")
    return ProjectionResult(*_project(cams, idx, pts, t_min_rel, tol))


def project_all(
    cams: C3RCSet,
    points: ArrayLike,
    *,
    chunk_pairs: int = 1 << 17,
    t_min_rel: float = T_MIN_REL,
    bary_tol: float | None = None,
) -> ProjectionResult:
    """Project every point through every camera (brute force, for tests and references).

    points: (P, 3). Pairs are processed ``chunk_pairs`` at a time (memory ~ 1 KB a pair); the
    results do not depend on the chunk size. Returns a :class:`ProjectionResult` with leading
    shape (N, P).
    """
    pts = as_float_array(points, "points", (None, 3), cams.dtype)
    if int(chunk_pairs) < 1:
        raise ValueError("chunk_pairs must be >= 1")
    n, m = cams.count, pts.shape[0]
    k = n * m
    dt = cams.dtype
    t = np.zeros((k, 3), dt)
    bary = np.zeros((k, 3, 3), dt)
    valid = np.zeros((k, 3), bool)
    pos = np.zeros((k, 3, 3), dt)
    tol = default_bary_tol(dt) if bary_tol is None else float(bary_tol)
    for start in range(0, k, int(chunk_pairs)):  # loop over memory chunks, not over pairs
        pair = np.arange(start, min(k, start + int(chunk_pairs)), dtype=np.int64)
        r = _project(cams, pair // m, pts[pair % m], t_min_rel, tol)
        t[pair], bary[pair], valid[pair], pos[pair] = r
    return ProjectionResult(
        t.reshape(n, m, 3), bary.reshape(n, m, 3, 3), valid.reshape(n, m, 3), pos.reshape(n, m, 3, 3)
    )
