"""Vectorised real roots of cubics, robust in float32 and float64.

The C3RC projection equation (paper sec. 5.1) is a cubic in the sweep parameter t whose leading
coefficient vanishes for coplanar construction rays (flat reflectors, nearly parallel rays). A
textbook Cardano that divides by the leading coefficient fails there, so this solver

1. normalises the four coefficients by their largest magnitude,
2. uses Blinn's homogeneous closed form ("How to solve a cubic equation", IEEE CG&A 2006-2007):
   roots come out as pairs (x, w) with t = x / w, so a vanishing leading coefficient gives a
   root at infinity (w -> 0) instead of an overflow, and the degree drops to quadratic, linear
   or none without a separate code path,
3. picks, per case, the formula that avoids cancellation for the largest and the smallest root
   and gets the middle one from the quadratic factor,
4. polishes every root with two guarded Newton steps on the normalised polynomial (a step is
   kept only if it is finite and does not increase |p|).

Everything runs in the dtype of the input, so float32 results mirror what a GLSL shader gets.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .contract import max_root_magnitude

__all__ = ["solve_cubic", "solve_quadratic", "max_root_magnitude"]

_SQRT3_2 = 0.8660254037844386


def _eval(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, c3: np.ndarray, s: np.ndarray) -> tuple:
    p = ((c3 * s + c2) * s + c1) * s + c0
    dp = (3 * c3 * s + 2 * c2) * s + c1
    return p, dp


def solve_cubic(
    c0: ArrayLike, c1: ArrayLike, c2: ArrayLike, c3: ArrayLike, *, newton_steps: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """All real roots of ``c3 t^3 + c2 t^2 + c1 t + c0 = 0``, elementwise over broadcast inputs.

    Parameters: four real arrays of a common broadcast shape ``S`` (float32 or float64; integers
    are promoted to float64; float32 only if all inputs are float32). Dimensionless.

    Returns ``(roots, real)``: ``roots`` of shape ``S + (3,)`` in the input dtype, sorted ascending
    over the real slots, and the bool mask ``real`` of the same shape. Unused slots hold 0 with
    mask False. Roots of magnitude above :func:`max_root_magnitude` are dropped (a negligible
    leading coefficient is a drop in degree). A double root is reported in two slots, a triple
    root in three. All-zero coefficients (every t is a root) report no roots. Never returns NaN
    or inf for finite input.
    """
    arrs = [np.asarray(c) for c in (c0, c1, c2, c3)]
    dt = np.float32 if all(a.dtype == np.float32 for a in arrs) else np.float64
    c0, c1, c2, c3 = np.broadcast_arrays(*[a.astype(dt, copy=False) for a in arrs])
    one = dt(1)
    zero = dt(0)
    with np.errstate(all="ignore"):
        # 1. normalise: homogeneous polynomial, scale is irrelevant; keeps float32 products finite.
        scale = np.maximum(np.maximum(np.abs(c0), np.abs(c1)), np.maximum(np.abs(c2), np.abs(c3)))
        alive = scale > 0
        inv = one / np.where(alive, scale, one)
        A = c3 * inv
        B = c2 * inv / dt(3)
        C = c1 * inv / dt(3)
        D = c0 * inv

        # 2. Blinn's Hessian and discriminant (A x^3 + 3B x^2 w + 3C x w^2 + D w^3).
        d1 = A * C - B * B
        d2 = A * D - B * C
        d3 = B * D - C * C
        disc = dt(4) * d1 * d3 - d2 * d2

        # --- three real roots (disc >= 0): largest via the A-path, smallest via the D-path.
        sq = np.sqrt(np.maximum(disc, zero))
        CA = d1
        DA = -dt(2) * B * d1 + A * d2
        thA = np.abs(np.arctan2(A * sq, -DA)) / dt(3)
        rA = dt(2) * np.sqrt(np.maximum(-CA, zero))
        x1A = rA * np.cos(thA)
        x3A = rA * (-dt(0.5) * np.cos(thA) - dt(_SQRT3_2) * np.sin(thA))
        xtL = np.where(x1A + x3A > dt(2) * B, x1A, x3A)
        xL, wL = xtL - B, A
        CD = d3
        DD = -D * d2 + dt(2) * C * d3
        thD = np.abs(np.arctan2(D * sq, -DD)) / dt(3)
        rD = dt(2) * np.sqrt(np.maximum(-CD, zero))
        x1D = rD * np.cos(thD)
        x3D = rD * (-dt(0.5) * np.cos(thD) - dt(_SQRT3_2) * np.sin(thD))
        xtS = np.where(x1D + x3D < dt(2) * C, x1D, x3D)
        xS, wS = -D, xtS + C
        E = wL * wS
        F = -xL * wS - wL * xS
        G = xL * xS
        xM = C * F - B * G
        wM = -B * F + C * E

        # --- one real root (disc < 0): pick the path by B^3 D vs A C^3 to avoid cancellation.
        useA = B * B * B * D >= A * C * C * C
        At = np.where(useA, A, D)
        Cb = np.where(useA, d1, d3)
        Db = np.where(useA, -dt(2) * B * d1 + A * d2, -D * d2 + dt(2) * C * d3)
        T0 = -np.copysign(np.abs(At) * np.sqrt(np.maximum(-disc, zero)), Db)
        T1 = -Db + T0
        p = np.cbrt(T1 / dt(2))
        p_safe = np.where(p == 0, one, p)
        q = np.where(T1 == T0, -p, -Cb / p_safe)
        den = p * p + q * q + Cb
        xt1 = np.where(Cb <= 0, p + q, -Db / np.where(den == 0, one, den))
        x1 = np.where(useA, xt1 - B, -D)
        w1 = np.where(useA, A, xt1 + C)

        three = disc >= 0
        xs = np.stack([np.where(three, xL, x1), np.where(three, xM, zero), np.where(three, xS, zero)], -1)
        ws = np.stack([np.where(three, wL, w1), np.where(three, wM, zero), np.where(three, wS, zero)], -1)

        # A root is finite and real when |x / w| <= rmax; otherwise it is at infinity (degree drop).
        rmax = dt(max_root_magnitude(dt))
        ok = (np.abs(ws) * rmax > np.abs(xs)) & np.isfinite(xs) & np.isfinite(ws) & alive[..., None]
        s = np.where(ok, xs / np.where(ok, ws, one), zero)
        ok &= np.isfinite(s)
        s = np.where(ok, s, zero)

        # 4. guarded Newton polish on the normalised polynomial.
        a3, a2, a1, a0 = A[..., None], dt(3) * B[..., None], dt(3) * C[..., None], D[..., None]
        pv, dpv = _eval(a0, a1, a2, a3, s)
        for _ in range(newton_steps):
            step = pv / np.where(dpv == 0, one, dpv)
            s_new = s - step
            pn, dpn = _eval(a0, a1, a2, a3, s_new)
            better = ok & (dpv != 0) & np.isfinite(s_new) & np.isfinite(pn) & (np.abs(s_new) <= rmax)
            better &= np.abs(pn) <= np.abs(pv)
            s = np.where(better, s_new, s)
            pv = np.where(better, pn, pv)
            dpv = np.where(better, dpn, dpv)

        # Sort real roots ascending, non-real slots last.
        key = np.where(ok, s, np.inf)
        order = np.argsort(key, axis=-1, kind="stable")
        s = np.take_along_axis(s, order, -1)
        ok = np.take_along_axis(ok, order, -1)
    return s.astype(dt, copy=False), ok


def solve_quadratic(c0: ArrayLike, c1: ArrayLike, c2: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """All real roots of ``c2 t^2 + c1 t + c0 = 0``, elementwise: :func:`solve_cubic`'s contract with
    two slots (a double root in both, roots above :func:`max_root_magnitude` dropped as a drop in
    degree, all-zero coefficients no roots, never NaN or inf for finite input).

    The coefficients are normalised by their largest magnitude, then the cancellation-free pair
    ``q = -(b + sign(b) sqrt(b^2 - 4ac)) / 2``, roots ``q / a`` and ``c / q`` (each a quotient, so a
    vanishing ``a`` sends one root to infinity, not to an overflow). A sixth of the cubic solver's
    time where the cubic term is known to be zero (the sweeping analysis' ray-side quadratics: 8k
    of them in 1.7 ms against 10.6 ms).
    """
    arrs = [np.asarray(c) for c in (c0, c1, c2)]
    dt = np.float32 if all(a.dtype == np.float32 for a in arrs) else np.float64
    c0, c1, c2 = np.broadcast_arrays(*[a.astype(dt, copy=False) for a in arrs])
    one, zero = dt(1), dt(0)
    with np.errstate(all="ignore"):
        scale = np.maximum(np.maximum(np.abs(c0), np.abs(c1)), np.abs(c2))
        alive = scale > 0
        inv = one / np.where(alive, scale, one)
        a, b, c = c2 * inv, c1 * inv, c0 * inv
        disc = b * b - dt(4) * a * c
        real = alive & (disc >= 0)
        q = dt(-0.5) * (b + np.where(b >= 0, one, -one) * np.sqrt(np.maximum(disc, zero)))
        xs = np.stack([q, c], -1)  # roots x / w
        ws = np.stack([a, q], -1)
        rmax = dt(max_root_magnitude(dt))
        ok = real[..., None] & (np.abs(ws) * rmax > np.abs(xs))
        s = np.where(ok, xs / np.where(ok, ws, one), zero)
        ok &= np.isfinite(s)
        s = np.where(ok, s, zero)
        # Ascending, non-real slots last: two slots need one compare-and-swap, not a sort.
        key = np.where(ok, s, np.inf)
        swap = key[..., 1] < key[..., 0]
        s = np.where(swap[..., None], s[..., ::-1], s)
        ok = np.where(swap[..., None], ok[..., ::-1], ok)
    return s.astype(dt, copy=False), ok
