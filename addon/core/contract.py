"""The projection contract: the numbers that decide a valid projection, one set for numpy and GLSL.

A projection of a point P through a C3RC is *valid* (paper sec. 5) when the root t of the cubic is
real and finite, t >= ``T_MIN_REL`` L (L the base's longest edge; slightly negative so points on the
base plane survive rounding) and the barycentrics lie in [-bary_tol, 1 + bary_tol]. Roots larger than
``max_root_magnitude`` are roots at infinity (the degree drops). ``projection.project`` uses these
defaults; the shaders get the float32 values through ``GPUShaderCreateInfo.define()`` (``glsl_defines``).
"""

from __future__ import annotations

import numpy as np

T_MIN_REL = -1e-4
BARY_TOL_EPS = 64  # barycentric tolerance in units of the working precision's epsilon
# Self-reflection: a reflector's own point nearer its camera's base than the self gap (along the ray:
# t, the rays being unit) lies on that base itself, its own image, and never shows; a neighbouring
# facet that a grazing ray meets a little farther does (as in Cycles). The gap is these parts of the
# base's longest edge plus these sample spacings; the culling and the forward phase use the same one.
# Far above float32 rounding of t, far below where a concave crease shows its other side (the
# teapot example's lid rim: 0.01 and 0.5 left a hole of 5 pixels there, 0.003 and 0.15 none).
SELF_GAP_EDGES = 0.003
SELF_GAP_SPACINGS = 0.15


def bary_tol(dtype: np.dtype | type) -> float:
    """Barycentric tolerance: 64 eps (float64 ~1.4e-14, float32 ~7.6e-6)."""
    return float(BARY_TOL_EPS * np.finfo(dtype).eps)


def max_root_magnitude(dtype: np.dtype | type) -> float:
    """Largest |t| reported as a real root for ``dtype`` (float32: ~1.7e12, float64: ~4.5e21).

    Larger roots are treated as roots at infinity (leading coefficient negligible): they would be
    meaningless in the working precision and ``t**3`` would overflow float32 in the Newton polish.
    """
    fi = np.finfo(dtype)
    return float(min(1e6 / float(fi.eps), (float(fi.max) / 64.0) ** (1.0 / 3.0)))


def self_gap(edge: np.ndarray | float, spacing: float) -> np.ndarray | float:
    """The self gap (world units) of cameras with longest base edge ``edge`` for points ``spacing`` apart."""
    return SELF_GAP_EDGES * edge + SELF_GAP_SPACINGS * spacing


def glsl_defines() -> dict[str, str]:
    """The contract in float32 as GLSL macro values (the shaders compute in float32)."""
    return {
        "C3RC_T_MIN_REL": _glsl_float(T_MIN_REL),
        "C3RC_BARY_TOL": _glsl_float(bary_tol(np.float32)),
        "C3RC_RMAX": _glsl_float(max_root_magnitude(np.float32)),
        "C3RC_SELF_GAP_EDGES": _glsl_float(SELF_GAP_EDGES),
        "C3RC_SELF_GAP_SPACINGS": _glsl_float(SELF_GAP_SPACINGS),
    }


def _glsl_float(x: float) -> str:
    return f"{float(np.float32(x)):.9e}"
