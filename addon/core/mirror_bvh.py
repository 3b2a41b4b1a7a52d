"""A bounding-volume hierarchy over the reflectors' triangles, for their second hits.

Where a mirror sees itself through a focus of its reflected rays (a concave dish), one sample spacing
of its surface spans hundreds of pixels: its own points (core/mirror_points.py) cannot cover those
pixels. There the frame traces the second bounce instead (gpu_shaders/forward_self.comp.glsl): the
pixel's eye ray hits a reflector, its reflected ray hits a reflector again, and the hit joins the
push-back visibility as the mirror's own splat. The triangles are few (the reflectors' meshes, not the
diffuse points), so a complete binary tree is enough: built in numpy, read by the shader as two tables
(heap order: the children of node i are 2i + 1 and 2i + 2). Each node splits its triangles at the
median along the longest axis of their centres (``median_split_slots``): a reflected ray starts on
the mirror and runs close along it, so it enters every box that overlaps its path, and boxes split
where the triangles spread most overlap less than a Morton curve's cells (measured on the bench's teapot:
42 box tests a ray against 79, 12 triangle tests against 22).

``intersect`` is the float64 reference the shader's output is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LEAF_SIZE = 4  # triangles a leaf holds (the last leaves are padded with empty slots)
EMPTY = 1.0e30  # an empty node's box: lo above hi on every axis


@dataclass(frozen=True)
class MirrorBVH:
    """Node boxes in heap order and, per leaf slot, the triangle it holds (-1: empty)."""

    lo: np.ndarray  # (2 L - 1, 3)
    hi: np.ndarray  # (2 L - 1, 3)
    slots: np.ndarray  # (L * leaf_size,) triangle index of each leaf slot, -1 for padding
    leaf_size: int

    @property
    def n_leaves(self) -> int:
        return len(self.slots) // self.leaf_size

    @property
    def depth(self) -> int:
        """Levels below the root."""
        return int(self.n_leaves).bit_length() - 1


def _reduce_last(op: np.ufunc, x: np.ndarray) -> np.ndarray:
    """``op`` over the last axis by halving it: numpy reduces many short rows one at a time."""
    while x.shape[-1] > 1 and x.shape[-1] % 2 == 0:
        x = op(x[..., 0::2], x[..., 1::2])
    return op.reduce(x, axis=-1)


def median_split_slots(centres: np.ndarray, leaf_size: int, n_leaves: int) -> np.ndarray:
    """The triangle in each leaf slot (-1: empty) of a complete tree of ``n_leaves`` (a power of
    two) leaves of ``leaf_size``, for (F, 3) triangle ``centres``: every node's first child takes
    the half of its slots' triangles lowest along the longest axis of their centres. Empty slots
    rank last on every axis, so they fill the last leaves only. One partition per level."""
    n = len(centres)
    size = n_leaves * leaf_size
    if n > size:
        raise ValueError(f"{n} triangles do not fit {n_leaves} leaves of {leaf_size}")
    low_key = np.full((3, size), np.inf)  # empty slots: last on every axis, and no extent
    low_key[:, :n] = np.asarray(centres, np.float64).T
    high_key = np.where(np.isinf(low_key), -np.inf, low_key)
    order = np.arange(size)
    width = size
    while width > leaf_size:  # one level: each subtree of ``width`` slots split at its median
        c = low_key[:, order].reshape(3, -1, width)
        spread = _reduce_last(np.maximum, high_key[:, order].reshape(3, -1, width)) - _reduce_last(
            np.minimum, c
        )
        axis = np.argmax(np.nan_to_num(spread, nan=0.0, neginf=0.0), axis=0)  # -inf: all empty
        key = c[axis[:, None], np.arange(c.shape[1])[:, None], np.arange(width)]
        low = np.argpartition(key, width // 2 - 1, axis=1)  # a split, not a full sort, is needed
        order = np.take_along_axis(order.reshape(-1, width), low, axis=1).ravel()
        width //= 2
    return np.where(order < n, order, -1)


def build_bvh(vertices: np.ndarray, faces: np.ndarray, leaf_size: int = LEAF_SIZE) -> MirrorBVH:
    """The hierarchy of triangles ``faces`` of ``vertices`` (any space: the shader works in it)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be at least 1, got {leaf_size}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError("faces index vertices that do not exist")
    tri = v[f]  # (F, 3, 3)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    leaves = max(1, -(-len(f) // leaf_size))
    n_leaves = 1 << (leaves - 1).bit_length()  # a power of two: a complete tree
    slots = median_split_slots(0.5 * (tlo + thi), leaf_size, n_leaves)
    full = slots >= 0
    slot_lo = np.full((len(slots), 3), EMPTY)
    slot_hi = np.full((len(slots), 3), -EMPTY)
    slot_lo[full], slot_hi[full] = tlo[slots[full]], thi[slots[full]]
    level_lo = slot_lo.reshape(n_leaves, leaf_size, 3).min(axis=1)
    level_hi = slot_hi.reshape(n_leaves, leaf_size, 3).max(axis=1)
    lo = np.empty((2 * n_leaves - 1, 3))
    hi = np.empty((2 * n_leaves - 1, 3))
    while True:  # one step per level, leaves to root
        n = len(level_lo)
        lo[n - 1 : 2 * n - 1], hi[n - 1 : 2 * n - 1] = level_lo, level_hi
        if n == 1:
            break
        level_lo = np.minimum(level_lo[0::2], level_lo[1::2])
        level_hi = np.maximum(level_hi[0::2], level_hi[1::2])
    return MirrorBVH(lo, hi, slots, leaf_size)


def _box_entry(
    lo: np.ndarray, hi: np.ndarray, o: np.ndarray, inv: np.ndarray, t_min: np.ndarray, t_max: np.ndarray
) -> np.ndarray:
    """Whether each ray (o, 1 / d = inv) meets its box [lo, hi] within [t_min, t_max] (slabs)."""
    with np.errstate(invalid="ignore", over="ignore"):
        t0, t1 = (lo - o) * inv, (hi - o) * inv
    near = np.nanmax(np.minimum(t0, t1), axis=1)
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    empty = np.any(lo > hi, axis=1)
    return ~empty & (np.maximum(near, t_min) <= np.minimum(far, t_max))


def triangle_hits(
    o: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, t_min: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Möller-Trumbore for rows of rays and triangles: (t, u, v), t = inf where they miss."""
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > 1e-14 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > t_min)
    return np.where(hit, t, np.inf), u, v


def intersect(
    bvh: MirrorBVH,
    vertices: np.ndarray,
    faces: np.ndarray,
    origins: np.ndarray,
    directions: np.ndarray,
    t_min: float | np.ndarray = 0.0,
    skip: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest hit of each ray o + t d (t > t_min, not on triangle ``skip``): (t, triangle, uv).

    t is inf and the triangle -1 where a ray meets none; uv are the hit's barycentrics of the
    triangle's second and third vertices. Vectorised over (ray, node) pairs one level at a time.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    o = np.atleast_2d(np.asarray(origins, np.float64))
    d = np.atleast_2d(np.asarray(directions, np.float64))
    n = len(o)
    tmin = np.broadcast_to(np.asarray(t_min, np.float64), (n,))
    skip_tri = np.full(n, -1, np.int64) if skip is None else np.asarray(skip, np.int64)
    with np.errstate(divide="ignore"):
        inv = 1.0 / d
    ray = np.arange(n)
    node = np.zeros(n, np.int64)
    inf = np.full(n, np.inf)
    for _level in range(bvh.depth + 1):
        keep = _box_entry(bvh.lo[node], bvh.hi[node], o[ray], inv[ray], tmin[ray], inf[ray])
        ray, node = ray[keep], node[keep]
        if _level < bvh.depth:
            ray, node = np.repeat(ray, 2), (2 * node[:, None] + np.array([1, 2])).ravel()
    leaf = node - (bvh.n_leaves - 1)
    slot = (leaf[:, None] * bvh.leaf_size + np.arange(bvh.leaf_size)).ravel()
    ray = np.repeat(ray, bvh.leaf_size)
    tri = bvh.slots[slot]
    keep = (tri >= 0) & (tri != skip_tri[ray])
    ray, tri = ray[keep], tri[keep]
    t, u, w = triangle_hits(o[ray], d[ray], v[f[tri, 0]], v[f[tri, 1]], v[f[tri, 2]], tmin[ray])
    best_t = np.full(n, np.inf)
    best_tri = np.full(n, -1, np.int64)
    uv = np.zeros((n, 2))
    if len(t):
        order = np.lexsort((t, ray))  # by ray, nearest first
        first = order[np.r_[True, ray[order][1:] != ray[order][:-1]]]
        hit = np.isfinite(t[first])
        r = ray[first][hit]
        best_t[r], best_tri[r] = t[first][hit], tri[first][hit]
        uv[r] = np.c_[u[first][hit], w[first][hit]]
    return best_t, best_tri, uv


@dataclass(frozen=True)
class MirrorMesh:
    """The reflectors that can show in a reflector, as one mesh: world-space triangles with their
    smooth vertex normals, and per triangle its reflector's tint and sidedness."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    normals: np.ndarray  # (V, 3)
    tint: np.ndarray  # (F, 3) linear RGB
    two_sided: np.ndarray  # (F,) bool
    bvh: MirrorBVH

    @staticmethod
    def of(reflectors: list) -> MirrorMesh:
        """One mesh of ``reflectors`` (core.frame.Reflector), with its hierarchy."""
        vs, fs, ns, tints, sides = [], [], [], [], []
        base = 0
        for r in reflectors:
            v = np.asarray(r.vertices, np.float64)
            f = np.asarray(r.faces, np.int64).reshape(-1, 3)
            vs.append(v)
            fs.append(f + base)
            ns.append(np.asarray(r.normals, np.float64).reshape(-1, 3))
            tints.append(np.broadcast_to(np.asarray(r.tint, np.float64)[:3], (len(f), 3)))
            sides.append(np.full(len(f), bool(r.two_sided)))
            base += len(v)
        v = np.concatenate(vs) if vs else np.zeros((0, 3))
        f = np.concatenate(fs) if fs else np.zeros((0, 3), np.int64)
        return MirrorMesh(
            v,
            f,
            np.concatenate(ns) if ns else np.zeros((0, 3)),
            np.concatenate(tints) if tints else np.zeros((0, 3)),
            np.concatenate(sides) if sides else np.zeros(0, bool),
            build_bvh(v, f),
        )

    def tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The shader's tables (gpu_shaders/mirror_bvh.glsl), float32 rows of 4:
        nodes: per node lo, hi; slots: per leaf slot p0 (w: the triangle's index, -1 empty),
        p1 (w: 1 two-sided), p2, n0, n1, n2 (w: the tint's r, g, b)."""
        b = self.bvh
        nodes = np.zeros((len(b.lo), 2, 4), np.float32)
        nodes[:, 0, :3], nodes[:, 1, :3] = b.lo, b.hi
        slots = np.zeros((len(b.slots), 6, 4), np.float32)
        slots[:, 0, 3] = -1.0
        full = b.slots >= 0
        tri = b.slots[full]
        f = self.faces[tri]
        slots[full, 0:3, :3] = self.vertices[f]
        slots[full, 3:6, :3] = self.normals[f]
        slots[full, 0, 3] = tri
        slots[full, 1, 3] = self.two_sided[tri]
        slots[full, 3:6, 3] = self.tint[tri]
        return nodes.reshape(-1, 4), slots.reshape(-1, 4)


TABLE_SHIFT = 12  # the shader's tables are 2^12 texels wide (MIRROR_BVH_SHIFT)


def screen_rect(
    lo: np.ndarray, hi: np.ndarray, view_proj: np.ndarray, viewport: tuple[int, int]
) -> tuple[int, int, int, int]:
    """Pixels (x, y, width, height; row 0 at the bottom) that the box [lo, hi] can cover: its eight
    corners projected, or the whole viewport when one lies behind the eye."""
    w, h = int(viewport[0]), int(viewport[1])
    if np.any(np.asarray(lo) > np.asarray(hi)):
        return 0, 0, 0, 0
    corners = np.array([[(lo, hi)[k >> a & 1][a] for a in range(3)] for k in range(8)], np.float64)
    clip = np.c_[corners, np.ones(8)] @ np.asarray(view_proj, np.float64).T
    if np.any(clip[:, 3] <= 1e-9 * np.abs(clip).max()):
        return 0, 0, w, h
    ndc = clip[:, :2] / clip[:, 3:4]
    x0, y0 = np.floor((ndc.min(axis=0) * 0.5 + 0.5) * (w, h)).astype(int)
    x1, y1 = np.ceil((ndc.max(axis=0) * 0.5 + 0.5) * (w, h)).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    return int(x0), int(y0), int(max(x1 - x0, 0)), int(max(y1 - y0, 0))
