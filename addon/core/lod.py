"""Level of detail in the kd-tree: a representative splat per node, used where a camera shrinks the node
below a pixel (QSplat's idea on the paper's section 4 tree).

A node's representative is the mean of its points (position, normal, colour; the samples are uniform, so
equal weights are area weights) with the radius of the smallest ball around it that holds every point.
Built once with the tree, in object space, so a rigid move needs no rebuild.

During the backward phase a (camera, node) pair that survives culling uses the representative instead of
descending when ``radius x magnification <= threshold`` pixels, where the magnification is an upper
bound of the projection's pixel offset per unit offset over the whole node (:func:`node_magnification`).
The bound follows from the projection's Jacobian (``core/footprint.py``): a point at barycentrics ``w`` and
ray parameter ``t`` moves by ``[dbeta, dgamma] = rows 1-2 of A^-1 dP`` with ``A = [C1, C2, D]``,
``C1 = E1 + t F1``, ``C2 = E2 + t F2`` and ``D = sum w_i d_i``; those rows are ``(C2 x D, D x C1) / det A``.
Over the node's t-range and the whole simplex of ``w``, ``|C x D|`` is largest at a corner (it is convex
in ``t`` and in ``w``) and ``det A = sum w_i q_i(t)`` is smallest at a vertex of the simplex, each
``q_i`` a quadratic in ``t`` whose minimum on an interval is exact. Where the determinant can vanish in
the node (a fold of the view volume, a focus) the bound is infinite and the node is refined.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ._vec import cross, dot
from .kdtree import KDTree

__all__ = [
    "NodeSplats",
    "build_node_splats",
    "CameraBounds",
    "camera_bounds",
    "node_magnification",
    "interval_magnification",
    "pixels_per_bary",
    "DEFAULT_LOD_PX",
    "NORMAL_AGREEMENT",
]

#: Default threshold (pixels) on a representative's error bound (radius x magnification bound). The bound
#: is conservative (measured on a sphere mirror: the exact magnification is 0.4x the bound at the
#: median, 0.66x at most), so a representative lands within about half a pixel of its points. Measured
#: (tests/test_lod.py, docs/BENCHMARKS.md): 1 px moves the median geometric error by about 0.01 px;
#: 2 px by 0.1 px.
DEFAULT_LOD_PX = 1.0
#: A node whose unit normals average to a shorter vector than this (its points face different ways: both
#: sides of a thin part, a sharp edge) has no representative: one normal would shade and cull it wrongly,
#: and its mean lies inside the object, off its surface, so the reflected silhouette moves. Two faces
#: meeting at 90 degrees in equal shares average to 0.71, at 51 degrees to 0.9. Measured (dense box in a
#: sphere mirror, level of detail 1 px): 0.7 gave 0.6 % holes and 0.5 % spurious pixels along the box's
#: reflected silhouette, 0.9 gives 0.3 % / 0.2 % (as with every point drawn) for 5 % more candidates
#: there and 0.5 % more on the bench's teapot + bunny.
NORMAL_AGREEMENT = 0.9


@dataclass(frozen=True)
class NodeSplats:
    """One representative splat per kd-tree node (object space, node order of the tree).

    Attributes:
        position: (M, 3) float32 mean of the node's points.
        normal: (M, 3) float32 unit mean normal, or None when the source has no normals.
        color: (M, 4) float32 mean colour (linear RGBA), or None.
        radius: (M,) float64 distance from ``position`` to the node's farthest point; inf for a node that
            must not be represented (see NORMAL_AGREEMENT).
        scale: (M,) float32 sqrt(points in the node): the representative covers that many samples' area,
            so its splat is that many sample spacings across.
    """

    position: np.ndarray
    normal: np.ndarray | None
    color: np.ndarray | None
    radius: np.ndarray
    scale: np.ndarray

    @property
    def count(self) -> int:
        return int(self.position.shape[0])


def _range_sums(values: np.ndarray, start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Sums of ``values`` (N, k) over the contiguous ranges [start, start + count), in float64."""
    cs = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0, dtype=np.float64)])
    return cs[start + count] - cs[start]


def build_node_splats(
    tree: KDTree,
    positions: np.ndarray,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
) -> NodeSplats:
    """The representatives of every node of ``tree``.

    Args:
        tree: the kd-tree the points were reordered by.
        positions: (N, 3) object-space points in tree order (``points[tree.order]``).
        normals: (N, 3) unit normals in tree order, or None.
        colors: (N, 4) colours in tree order, or None.

    Returns:
        :class:`NodeSplats`. The loop runs over tree depths only (each depth's ranges are disjoint).
    """
    pos = np.asarray(positions, np.float64)
    if pos.shape != (tree.n_points, 3):
        raise ValueError(f"positions must be ({tree.n_points}, 3) in tree order, got {pos.shape}")
    start, count = tree.node_start, tree.node_count
    inv = 1.0 / count[:, None]
    mean = _range_sums(pos, start, count) * inv
    radius = np.zeros(tree.n_nodes)
    for depth in range(tree.max_depth + 1):
        nodes = np.flatnonzero(tree.node_depth == depth)
        cnt = count[nodes]
        # The points of this depth's nodes, node by node (ranges are disjoint within a depth).
        owner = np.repeat(np.arange(len(nodes)), cnt)
        idx = np.repeat(start[nodes] - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
        dist = np.linalg.norm(pos[idx] - mean[nodes][owner], axis=1)
        radius[nodes] = np.maximum.reduceat(dist, np.cumsum(cnt) - cnt)
    normal = None
    if normals is not None:
        nsum = _range_sums(np.asarray(normals, np.float64), start, count) * inv
        length = np.linalg.norm(nsum, axis=1)
        radius[length < NORMAL_AGREEMENT] = np.inf
        normal = (nsum / np.maximum(length, 1e-30)[:, None]).astype(np.float32)
    color = None
    if colors is not None:
        color = (_range_sums(np.asarray(colors, np.float64), start, count) * inv).astype(np.float32)
    return NodeSplats(
        position=mean.astype(np.float32),
        normal=normal,
        color=color,
        radius=radius,
        scale=np.sqrt(count).astype(np.float32),
    )


@dataclass(frozen=True)
class CameraBounds:
    """Per camera, in a kd-tree's object space, what :func:`node_magnification` evaluates per node.

    ``u`` is the unit mean ray direction, ``u_min``/``u_max`` the smallest/largest ``u . d_i`` and
    ``b_min``/``b_max`` those of ``u . v_i`` (they bound a node's t-range); ``q`` (N, 3, 3) the
    coefficients ``(a, b, c)`` of ``q_i(t) = det(C1, C2, d_i)``; ``n1``/``n2`` (N, 3, 3) those of
    ``|C1 x d_i|^2`` and ``|C2 x d_i|^2``; ``pixels`` the pixels per unit of barycentric offset.
    The t-range the source's root box can occupy is cut into BINS geometric bins (finer near the
    mirror, where magnification changes fastest): ``t0``, ``scale`` and ``log_ratio`` place them
    (edge k at ``t0 - scale + scale * ratio^k``) and ``table`` (N, levels, BINS) holds each bin's
    bound as a sparse table, so the largest over any run of bins is two lookups.
    """

    u: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    b_min: np.ndarray
    b_max: np.ndarray
    q: np.ndarray
    n1: np.ndarray
    n2: np.ndarray
    pixels: np.ndarray
    t0: np.ndarray | None = None
    scale: np.ndarray | None = None
    log_ratio: np.ndarray | None = None
    table: np.ndarray | None = None


#: Bins of a camera's t-range (see CameraBounds); a power of two.
BINS = 16


def _quadratic(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Coefficients (..., 3) of |g + t h|^2 = |g|^2 + 2 t g.h + t^2 |h|^2."""
    return np.stack([dot(g, g), 2.0 * dot(g, h), dot(h, h)], axis=-1)


def camera_bounds(
    v: np.ndarray,
    d: np.ndarray,
    pixels_per_bary: np.ndarray,
    root_lo: np.ndarray | None = None,
    root_hi: np.ndarray | None = None,
) -> CameraBounds:
    """Precompute each camera's bound terms, and with a root box its binned bounds.

    Args:
        v, d: (N, 3, 3) base vertices and construction-ray directions in the tree's object space.
        pixels_per_bary: (N,) upper bound of the pixels a unit barycentric offset moves the image on
            the base triangle (the screen Jacobian times the base edges, see :func:`pixels_per_bary`).
        root_lo, root_hi: (3,) the kd-tree's root box; without it :func:`node_magnification` evaluates
            each node's own t-range exactly (slower, tighter).
    """
    v = np.asarray(v, np.float64)
    d = np.asarray(d, np.float64)
    s = d.sum(axis=1)
    u = s / np.maximum(np.linalg.norm(s, axis=1, keepdims=True), 1e-300)
    ud = np.einsum("nj,nij->ni", u, d)
    uv = np.einsum("nj,nij->ni", u, v)
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    f1, f2 = d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    e1b, e2b, f1b, f2b = (x[:, None, :] for x in (e1, e2, f1, f2))
    # det(E1 + t F1, E2 + t F2, d_i) = (C1 x C2) . d_i, with C1 x C2 = E1xE2 + t (E1xF2 + F1xE2) + t^2 F1xF2.
    c0, c1, c2 = cross(e1, e2), cross(e1, f2) + cross(f1, e2), cross(f1, f2)
    q = np.stack([dot(c0[:, None], d), dot(c1[:, None], d), dot(c2[:, None], d)], axis=-1)
    n1 = _quadratic(cross(e1b, d), cross(f1b, d))
    n2 = _quadratic(cross(e2b, d), cross(f2b, d))
    b = CameraBounds(
        u=u,
        u_min=ud.min(axis=1),
        u_max=ud.max(axis=1),
        b_min=uv.min(axis=1),
        b_max=uv.max(axis=1),
        q=q,
        n1=n1,
        n2=n2,
        pixels=np.asarray(pixels_per_bary, np.float64),
    )
    if root_lo is None or root_hi is None:
        return b
    n = len(v)
    cams = np.arange(n)
    lo = np.broadcast_to(np.asarray(root_lo, np.float64), (n, 3))
    hi = np.broadcast_to(np.asarray(root_hi, np.float64), (n, 3))
    t_lo, t_hi, ok = _t_range(b, cams, lo, hi)
    edge = np.maximum(np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1))
    scale = np.maximum(edge, 1e-12 * np.maximum(t_hi, 1.0))
    log_ratio = np.log((np.where(ok, t_hi - t_lo, 0.0) + scale) / scale) / BINS
    k = np.arange(BINS + 1)
    edges = t_lo[:, None] - scale[:, None] + scale[:, None] * np.exp(log_ratio[:, None] * k)
    edges[:, 0], edges[:, -1] = t_lo, np.maximum(t_hi, t_lo)
    per_bin = interval_magnification(
        b, np.repeat(cams, BINS), edges[:, :-1].ravel(), edges[:, 1:].ravel()
    ).reshape(n, BINS)
    per_bin[~ok] = np.inf
    levels = [per_bin]
    width = 1
    while 2 * width <= BINS:  # sparse table: level j holds the max over 2^j bins from k
        prev = levels[-1]
        nxt = prev.copy()
        nxt[:, : BINS - width] = np.maximum(prev[:, : BINS - width], prev[:, width:])
        levels.append(nxt)
        width *= 2
    return replace(b, t0=t_lo, scale=scale, log_ratio=log_ratio, table=np.stack(levels, axis=1))


def pixels_per_bary(v_world: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int]) -> np.ndarray:
    """(N,) bound of the pixel offset per unit barycentric offset on each base triangle (N, 3, 3), world.

    The largest singular value of the screen Jacobian times the base edges at the three vertices, times
    the ratio of the vertices' largest to smallest clip w (perspective varies the Jacobian inside the
    triangle by at most that). Triangles reaching behind the eye get inf.
    """
    from .footprint import screen_jacobian, sigma_max_2x2

    v = np.asarray(v_world, np.float64)
    n = len(v)
    e1, e2 = (v[:, 1] - v[:, 0])[:, None], (v[:, 2] - v[:, 0])[:, None]  # (N, 1, 3)
    jac = screen_jacobian(v.reshape(-1, 3), view_proj, viewport).reshape(n, 3, 2, 3)
    # The 2 x 2 screen offsets per barycentric offset at each vertex, written out (a batched matmul
    # of 2 x 3 by 3 x 2 matrices costs several times more).
    jx, jy = jac[:, :, 0], jac[:, :, 1]
    px = sigma_max_2x2(dot(jx, e1), dot(jx, e2), dot(jy, e1), dot(jy, e2)).max(axis=1)
    w = (np.c_[v.reshape(-1, 3), np.ones(3 * n)] @ np.asarray(view_proj, np.float64)[3]).reshape(n, 3)
    ok = np.all(w > 0, axis=1)
    ratio = w.max(axis=1) / np.where(ok, w.min(axis=1), 1.0)
    return np.where(ok, px * ratio, np.inf)


def _min_on(coef: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Minimum of the quadratics a + b t + c t^2 (coef (K, m, 3)) over t in [lo, hi] (K,)."""
    a, b, c = coef[..., 0], coef[..., 1], coef[..., 2]
    lo2, hi2 = lo[:, None], hi[:, None]
    best = np.minimum(a + b * lo2 + c * lo2 * lo2, a + b * hi2 + c * hi2 * hi2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = -b / (2.0 * c)
    inside = (c > 0) & (ts > lo2) & (ts < hi2)
    at = a + b * ts + c * ts * ts
    return np.where(inside, np.minimum(best, at), best)


def _t_range(
    bounds: CameraBounds, cam: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray parameters (t_lo, t_hi) between which a point of each box can lie in the camera's volume,
    and whether they are bounded (every ray has ``u . d_i > 0``).

    A volume point is ``P = B + t D`` with ``u . B`` in [b_min, b_max] and ``u . D`` in [u_min, u_max].
    """
    u = bounds.u[cam]
    p_hi = np.sum(np.maximum(u * lo, u * hi), axis=1)
    p_lo = np.sum(np.minimum(u * lo, u * hi), axis=1)
    u_min = bounds.u_min[cam]
    ok = u_min > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.maximum((p_lo - bounds.b_max[cam]) / bounds.u_max[cam], 0.0)
        t_hi = (p_hi - bounds.b_min[cam]) / np.where(ok, u_min, 1.0)
    t_lo = np.where(ok, t_lo, 0.0)
    return t_lo, np.where(ok, np.maximum(t_hi, t_lo), 0.0), ok


def _over3(x: np.ndarray, op: np.ufunc) -> np.ndarray:
    """``op`` (np.minimum / np.maximum) over the last axis of length 3 (faster than a reduction)."""
    return op(op(x[..., 0], x[..., 1]), x[..., 2])


def interval_magnification(
    bounds: CameraBounds, cam: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray
) -> np.ndarray:
    """(K,) upper bound of pixels per object unit for points with ray parameter in [t_lo, t_hi] (K,)
    anywhere in the camera ``cam`` (K,); inf where the determinant can vanish (fold, focus)."""
    q = bounds.q[cam]
    # The determinant's sign on this interval: where it could take both signs the minimum of |det| is 0.
    mid = 0.5 * (t_lo + t_hi)
    q_mid = q[..., 0] + q[..., 1] * mid[:, None] + q[..., 2] * (mid * mid)[:, None]
    sign = np.where(q_mid[:, 0] >= 0, 1.0, -1.0)[:, None, None]
    det_min = _over3(_min_on(q * sign, t_lo, t_hi), np.minimum)
    n1, n2 = bounds.n1[cam], bounds.n2[cam]
    hi2, lo2 = t_hi[:, None], t_lo[:, None]

    def at(c: np.ndarray, t: np.ndarray) -> np.ndarray:
        return c[..., 0] + c[..., 1] * t + c[..., 2] * t * t

    # |C x d_i|^2 is a convex quadratic in t: its maximum on the interval is at an end.
    num = _over3(np.maximum(at(n1, lo2), at(n1, hi2)), np.maximum) + _over3(
        np.maximum(at(n2, lo2), at(n2, hi2)), np.maximum
    )
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        mag = bounds.pixels[cam] * np.sqrt(num) / det_min
    return np.where((det_min > 0) & np.isfinite(mag), mag, np.inf)


def node_magnification(bounds: CameraBounds, cam: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K,) upper bound of pixels per object unit over each node box [lo, hi] (K, 3) seen by ``cam`` (K,).

    With binned bounds (``camera_bounds`` given the root box) it is the largest bound of the bins the
    node's t-range overlaps; else the node's own interval. inf where the bound does not exist (the
    camera's rays are not all on one side of a plane, the box reaches a fold or focus of the view
    volume, or the base triangle reaches behind the eye).
    """
    t_lo, t_hi, ok = _t_range(bounds, cam, lo, hi)
    if bounds.table is None:
        return np.where(ok, interval_magnification(bounds, cam, t_lo, t_hi), np.inf)
    scale, lr, t0 = bounds.scale[cam], bounds.log_ratio[cam], bounds.t0[cam]
    with np.errstate(divide="ignore", invalid="ignore"):
        k_lo = np.floor(np.log1p(np.maximum(t_lo - t0, 0.0) / scale) / lr)
        k_hi = np.floor(np.log1p(np.maximum(t_hi - t0, 0.0) / scale) / lr)
    k_lo = np.clip(np.nan_to_num(k_lo, nan=0.0), 0, BINS - 1).astype(np.int64)
    k_hi = np.clip(np.nan_to_num(k_hi, nan=BINS - 1.0), 0, BINS - 1).astype(np.int64)
    k_hi = np.maximum(k_hi, k_lo)
    span = k_hi - k_lo + 1
    level = np.floor(np.log2(span)).astype(np.int64)
    table = bounds.table
    mag = np.maximum(table[cam, level, k_lo], table[cam, level, k_hi - (1 << level) + 1])
    return np.where(ok, mag, np.inf)
