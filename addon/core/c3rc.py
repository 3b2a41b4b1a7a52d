"""C3RC construction (paper sec. 5): one continuous 3-ray camera per reflector triangle.

A C3RC with base vertices v1, v2, v3 and unit construction-ray directions d1, d2, d3 (the eye
ray reflected about the vertex normals) holds the rays

    r(a, b, c; t) = (a v1 + b v2 + c v3) + t (a d1 + b d2 + c d3),   a + b + c = 1, t >= 0.

A point P lies on a ray where the sweeping triangle u_i(t) = v_i + t d_i contains it. With
W = (P - v1) / L (L the longest base edge, for conditioning), s = t / L and the normalised
sweeping-triangle normal n(s) = n0 + s n1 + s^2 n2, the cubic is

    c0 = n0.W,  c1 = n1.W - n0.d1,  c2 = n2.W - n1.d1,  c3 = -n2.d1 = -det[d1, d2, d3],

affine in W: ``coef_a[k] . W + coef_b[k]``. Everything but W is precomputed per camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from ._arrays import as_float_array, as_index_array, float_dtype
from ._vec import cross, dot, norm
from .valid_reflection import valid_reflection_normal

__all__ = ["C3RCSet", "reflect_directions", "weld_vertex_normals", "make_c3rcs", "build_c3rcs"]


@dataclass(frozen=True)
class C3RCSet:
    """N cameras, all arrays in one float dtype (float32 or float64); lengths in scene units.

    Attributes:
        v: (N, 3, 3) base vertices [camera, vertex j, xyz].
        d: (N, 3, 3) unit construction-ray directions [camera, ray j, xyz].
        tri: (N,) int64 index of the reflector triangle each camera came from.
        skipped: triangles that made no camera, counted per reason.

    Derived from v and d on first use (``_coefficients``; a frame on the GPU reads few of them: the
    cubic is solved in the shaders), then kept:
        L: (N,) longest base edge length (the normalisation unit for t and W).
        coef_a: (N, 4, 3) and coef_b: (N, 4): cubic coefficients c_k = coef_a[:, k] . W + coef_b[:, k],
            W = (P - v1) / L, variable s = t / L (dimensionless).
        n0, n1, n2: (N, 3) normalised sweeping-triangle normal n(s) = n0 + s n1 + s^2 n2 (dimensionless).
    """

    v: np.ndarray
    d: np.ndarray
    tri: np.ndarray
    skipped: dict[str, int] = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of cameras N."""
        return int(self.v.shape[0])

    @property
    def dtype(self) -> np.dtype:
        """Float dtype of every array (the working precision of projection)."""
        return self.v.dtype

    @cached_property
    def L(self) -> np.ndarray:
        return _longest_edge(self.v)

    @cached_property
    def _cubic(self) -> tuple[np.ndarray, ...]:
        return _coefficients(self.v, self.d, self.L)

    # The cubic's arrays, in _coefficients' order (the class docstring says what each is).
    coef_a = property(lambda self: self._cubic[0])
    coef_b = property(lambda self: self._cubic[1])
    n0 = property(lambda self: self._cubic[2])
    n1 = property(lambda self: self._cubic[3])
    n2 = property(lambda self: self._cubic[4])

    def subset(self, idx: ArrayLike) -> C3RCSet:
        """Cameras ``idx`` (int array or bool mask of length N) as a new set; ``skipped`` is kept, and so
        are the derived arrays already computed (their rows)."""
        idx = np.asarray(idx)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        idx = as_index_array(idx, "idx", (None,), self.count)
        out = C3RCSet(self.v[idx], self.d[idx], self.tri[idx], dict(self.skipped))
        for name in ("L", "_cubic"):  # cached_property keeps them in the instance's __dict__
            if name in self.__dict__:
                got = self.__dict__[name]
                out.__dict__[name] = got[idx] if name == "L" else tuple(a[idx] for a in got)
        return out


def _normalize(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors along the last axis and the norms; zero vectors stay zero (no NaN)."""
    n = norm(x)
    safe = np.where(n > 0, n, 1)
    return x / safe[..., None], n


def reflect_directions(eye: ArrayLike, positions: ArrayLike, normals: ArrayLike) -> np.ndarray:
    """Unit reflected rays r = i - 2 (i.n) n, i the unit view direction from ``eye`` to each position.

    eye: (3,); positions, normals: (M, 3) (normals need not be unit). Float32 only if all inputs are
    float32. Returns (M, 3) unit directions. A zero normal leaves the ray unreflected (r = i); a
    position equal to the eye uses i = -n (head-on view), so the result is always finite.
    """
    dt = float_dtype(None, np.asarray(eye), np.asarray(positions), np.asarray(normals))
    e = as_float_array(eye, "eye", (3,), dt)
    p = as_float_array(positions, "positions", (None, 3), dt)
    n = as_float_array(normals, "normals", (p.shape[0], 3), dt)
    n, _ = _normalize(n)
    i, il = _normalize(p - e)
    i = np.where((il > 0)[:, None], i, -n)
    r = i - 2 * dot(i, n)[:, None] * n
    r, rl = _normalize(r)
    return r


def degenerate_triangles(p: np.ndarray, dtype: DTypeLike = np.float64) -> np.ndarray:
    """(F,) bool: triangles (F, 3, 3) that make no camera: twice the area <= 4 eps L^2 (eps of
    ``dtype``, L the longest edge), zero or non-finite L. The one rule for every caller."""
    eps = np.finfo(dtype).eps
    area2 = norm(cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    L = _longest_edge(p)
    with np.errstate(invalid="ignore"):
        return ~(area2 > 4 * eps * L * L) | ~(L > 0) | ~np.isfinite(L)


def _longest_edge(p: np.ndarray) -> np.ndarray:
    """(F,) longest edge of triangles (F, 3, 3)."""
    return np.maximum(np.maximum(norm(p[:, 0] - p[:, 2]), norm(p[:, 1] - p[:, 0])), norm(p[:, 2] - p[:, 1]))


def weld_vertex_normals(
    vertices: ArrayLike, faces: ArrayLike, tol: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Smooth area-weighted vertex normals, welded by position.

    vertices: (V, 3) float; faces: (F, 3) int; tol: weld distance in scene units (positions are
    quantised to a grid of cell ``tol``; two copies of a vertex closer than ``tol`` can still fall
    in neighbouring cells, so use a tol far above the mesh's coordinate noise and far below its
    edge lengths). Returns ``(welded, normals)``: ``welded`` (V,) int64, the lowest vertex index with
    the same welded position (so ``welded[faces]`` is the welded mesh), and ``normals`` (V, 3) unit
    normals, identical for all copies of one position, so neighbouring triangles share construction
    rays across patch seams. A welded position with zero accumulated normal gets (0, 0, 0).
    """
    vtx = as_float_array(vertices, "vertices", (None, 3))
    f = as_index_array(faces, "faces", (None, 3), vtx.shape[0])
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive finite distance, got {tol}")
    nv = vtx.shape[0]
    key = np.floor(vtx.astype(np.float64) / float(tol)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    # Lowest original index of each group (np.unique's return_index gives the first occurrence).
    welded = first[inverse].astype(np.int64)
    p = vtx[f]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # |fn| = 2 area: area weighting for free
    acc = np.zeros((first.shape[0], 3), dtype=vtx.dtype)
    np.add.at(acc, inverse[f].reshape(-1), np.repeat(fn, 3, axis=0))
    acc, _ = _normalize(acc)
    normals = acc[inverse] if nv else np.zeros((0, 3), vtx.dtype)
    return welded, normals


def _longest_edge(v: np.ndarray) -> np.ndarray:
    """(N,) each base's longest edge L, in the dtype of v."""
    return np.maximum(np.maximum(norm(v[:, 1] - v[:, 0]), norm(v[:, 2] - v[:, 0])), norm(v[:, 2] - v[:, 1]))


def _coefficients(v: np.ndarray, d: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, ...]:
    """(coef_a, coef_b, n0, n1, n2): per-camera normalised cubic data (see module docstring), in the
    dtype of v and d; ``L`` the longest edges (_longest_edge)."""
    Ls = np.where(L > 0, L, 1)[:, None]
    e1, e2 = (v[:, 1] - v[:, 0]) / Ls, (v[:, 2] - v[:, 0]) / Ls
    D1 = d[:, 1] - d[:, 0]
    D2 = d[:, 2] - d[:, 0]
    n0 = cross(e1, e2)
    n1 = cross(e1, D2) + cross(D1, e2)
    n2 = cross(D1, D2)
    d1 = d[:, 0]
    zero = np.zeros_like(n0)
    coef_a = np.stack([n0, n1, n2, zero], axis=1)
    z = np.zeros(v.shape[0], v.dtype)
    coef_b = np.stack([z, -dot(n0, d1), -dot(n1, d1), -dot(n2, d1)], axis=1)
    return coef_a, coef_b, n0, n1, n2


def make_c3rcs(
    v: ArrayLike, d: ArrayLike, tri: ArrayLike | None = None, *, dtype: DTypeLike | None = None
) -> C3RCSet:
    """C3RCs from explicit base vertices ``v`` (N, 3, 3) and directions ``d`` (N, 3, 3).

    Directions are normalised (a zero direction raises ValueError, as does a base with a zero
    longest edge). ``tri`` (N,) defaults to arange(N). Works in ``dtype`` if given, else float32
    only if v and d are float32. No culling: use :func:`build_c3rcs` for meshes.
    """
    dt = float_dtype(dtype, np.asarray(v), np.asarray(d))
    vv = as_float_array(v, "v", (None, 3, 3), dt)
    dd = as_float_array(d, "d", (vv.shape[0], 3, 3), dt)
    dd, dl = _normalize(dd)
    if np.any(dl == 0):
        raise ValueError("construction-ray directions d must be nonzero")
    n = vv.shape[0]
    t = (
        np.arange(n, dtype=np.int64)
        if tri is None
        else as_index_array(tri, "tri", (n,), np.iinfo(np.int64).max)
    )
    cams = C3RCSet(vv, dd, t, {})
    if np.any(cams.L == 0):
        raise ValueError("every base must have a nonzero edge")
    return cams


def build_c3rcs(
    vertices: ArrayLike,
    faces: ArrayLike,
    eye: ArrayLike,
    normals: ArrayLike | None = None,
    *,
    dtype: DTypeLike | None = None,
    cull_backfacing: bool = True,
    weld_tol: float | None = None,
    valid_reflection: bool = True,
) -> C3RCSet:
    """One C3RC per usable reflector triangle, seen from ``eye``.

    vertices: (V, 3) scene units; faces: (F, 3) int; eye: (3,); normals: (V, 3) vertex normals or
    None (then :func:`weld_vertex_normals` with ``weld_tol``, default 1e-6 x the bounding-box
    diagonal). Works in ``dtype`` if given, else float32 only if vertices are float32.

    Degenerate rules (never NaN; the counts go to ``skipped``):
      * ``degenerate``: twice the area <= 4 eps L^2 (zero-area or collinear triangle): no camera.
      * ``eye_on_plane``: the eye within 4 eps L of the triangle's plane: no camera (every
        construction ray grazes the base).
      * ``backfacing``: the eye behind the plane (the face normal's side is the front): no camera
        when ``cull_backfacing``; otherwise the triangle is a two-sided mirror and its normals are
        turned to the eye's side.
      * a zero vertex normal is replaced by the face normal, and a vertex normal pointing against
        the face normal is negated; both are counted per triangle corner (``skipped['zero_normal']``,
        ``skipped['flipped_normal']``) and the camera is still made.
      * with ``valid_reflection`` (the default), a vertex normal whose mirrored eye ray would point
        into the triangle is tilted towards the face normal as Cycles does
        (``core.valid_reflection``); the count of such corners is ``skipped['tilted_normal']``.
    """
    dt = float_dtype(dtype, np.asarray(vertices))
    vtx = as_float_array(vertices, "vertices", (None, 3), dt)
    f = as_index_array(faces, "faces", (None, 3), vtx.shape[0])
    e = as_float_array(eye, "eye", (3,), dt)
    if normals is None:
        diag = float(np.linalg.norm(np.ptp(vtx, axis=0))) if vtx.shape[0] else 1.0
        tol = weld_tol if weld_tol is not None else 1e-6 * (diag if diag > 0 else 1.0)
        _, nrm = weld_vertex_normals(vtx, f, tol)
        nrm = nrm.astype(dt, copy=False)
    else:
        nrm = as_float_array(normals, "normals", (vtx.shape[0], 3), dt)
    eps = np.finfo(dt).eps
    p = vtx[f]  # (F, 3, 3)
    fn, _ = _normalize(cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    L = _longest_edge(p)
    degenerate = degenerate_triangles(p, dt)
    side = dot(fn, e - p[:, 0])
    on_plane = ~degenerate & (np.abs(side) <= 4 * eps * L)
    back = ~degenerate & ~on_plane & (side < 0)
    keep = ~degenerate & ~on_plane & ~(back & cull_backfacing)

    fk = f[keep]
    pk = p[keep]
    fnk = fn[keep]
    # Two-sided mirrors: the face normal turns towards the eye (only reachable if not culling).
    fnk = np.where(back[keep][:, None], -fnk, fnk)
    vn = nrm[fk]  # (K, 3, 3)
    vn, vl = _normalize(vn)
    zero_n = ~(vl > 0)
    vn = np.where(zero_n[..., None], fnk[:, None, :], vn)
    flipped = dot(vn, fnk[:, None, :]) < 0
    vn = np.where(flipped[..., None], -vn, vn)
    if valid_reflection:
        # Where the ray mirrored about a smooth normal would point into its triangle (a grazing view),
        # Cycles tilts the normal towards the triangle's own (core/valid_reflection.py): so do the
        # construction rays, or the camera would show what lies behind the mirror's surface.
        to_eye, _ = _normalize(e - pk)
        ng = np.repeat(fnk, 3, axis=0)
        tilted_n = valid_reflection_normal(ng, to_eye.reshape(-1, 3), vn.reshape(-1, 3))
        tilted_n = tilted_n.reshape(vn.shape).astype(dt, copy=False)
        tilted = np.any(tilted_n != vn, axis=-1)
        vn = tilted_n
    else:
        tilted = np.zeros(vn.shape[:2], bool)
    d = reflect_directions(e, pk.reshape(-1, 3), vn.reshape(-1, 3)).reshape(-1, 3, 3)
    skipped = {
        "degenerate": int(np.count_nonzero(degenerate)),
        "eye_on_plane": int(np.count_nonzero(on_plane)),
        "backfacing": int(np.count_nonzero(back)) if cull_backfacing else 0,
        "zero_normal": int(np.count_nonzero(zero_n)),
        "flipped_normal": int(np.count_nonzero(flipped)),
        "tilted_normal": int(np.count_nonzero(tilted)),
    }
    tri = np.flatnonzero(keep).astype(np.int64)
    return C3RCSet(pk, d, tri, skipped)
