"""How high above its own plane a reflector triangle can see a mirror: which second-hit rays need no trace.

The mirror's second hits (gpu_shaders/forward_self.comp.glsl) trace each pixel's reflected ray R from
the point B where the eye ray meets a reflector triangle T, and almost all of them miss (the bench's
teapot: 436 hits among some 20,000 traced pixels). A hit x lies at least ``t_min`` along the ray (the
trace skips the start's own neighbourhood), so it is seen from B at the elevation

    (x - B) . n_T / |x - B| = (x - c_T) . n_T / |x - B|,  |x - B| >= max(|x - c_T| - r_T, t_min)

above T's plane (unit normal n_T, B within r_T of T's centre c_T). ``elevation_bounds`` bounds that
over every triangle of the mirrors from above, per triangle T: a ray leaving T more steeply
(R . n_T larger) meets no mirror, and the trace is skipped. The bound is exact at the hierarchy's leaves
(the triangles' own heights and bounding spheres) and taken from a node's box where that is already
low; nothing in it depends on the view, so a geometry computes it once.
"""

from __future__ import annotations

import numpy as np

from .mirror_bvh import MirrorBVH

__all__ = ["elevation_bounds", "ACCEPT"]

ROUND = 1e-12  # float64's rounding of a height, relative to the coordinates' size
ACCEPT = 0.05  # a node whose box bounds the elevation this low is not opened (the bound stays valid)
SAMPLE = 256  # target triangles every triangle is bounded against first
CHUNK = 1 << 20  # (triangle, target) pairs at a time
MAX_PAIRS = 4_000_000  # (triangle, node) pairs a level: beyond, the rest keeps the bound 1 (traced)


def elevation_bounds(
    corners: np.ndarray,
    bvh: MirrorBVH,
    target_corners: np.ndarray,
    t_min: float,
) -> np.ndarray:
    """(T,) for each triangle ``corners`` (T, 3, 3) a bound in [-1, 1] on the sine of the elevation above
    its plane (its winding's side) at which a point of it sees a triangle ``target_corners`` (F, 3, 3)
    of hierarchy ``bvh`` at least ``t_min`` away; -1 where nothing of them rises above the plane."""
    p = np.asarray(corners, np.float64)
    tgt = np.asarray(target_corners, np.float64)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(n, axis=1)
    n = n / np.where(length > 0, length, 1.0)[:, None]
    c = p.mean(axis=1)
    r = np.linalg.norm(p - c[:, None], axis=-1).max(axis=1)
    # Heights within float64's rounding of zero count as above: a coplanar neighbour is then seen at
    # about that over its distance (1e-12), not never.
    eps = ROUND * (np.linalg.norm(c, axis=1) + r)
    best = np.full(len(p), -1.0)
    best[~(length > 0)] = 1.0  # no plane: traced
    t_min = max(float(t_min), 1e-300)
    if len(tgt) == 0:
        return best
    tc = tgt.mean(axis=1)
    tr = np.linalg.norm(tgt - tc[:, None], axis=-1).max(axis=1)
    n_inner = len(bvh.lo) - bvh.n_leaves  # heap order: the leaves are the last n_leaves nodes

    def leaf_bound(who: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The bound from target triangle u for triangle who: its vertices' height over the
        distance to its bounding sphere."""
        h = np.einsum("ikj,ij->ik", tgt[u] - c[who][:, None], n[who]).max(axis=1) + eps[who]
        dist = np.linalg.norm(tc[u] - c[who], axis=1) - tr[u]
        return np.where(h > 0, h / np.maximum(dist - r[who], t_min), -1.0)

    # A head start: the leaves' bound from a spread of the targets, so that the hierarchy opens only
    # the nodes that could raise it (most of the mirror is lower than what some of it already shows).
    sample = np.unique(np.linspace(0, len(tgt) - 1, min(len(tgt), SAMPLE)).astype(np.int64))
    for a in range(0, len(p), max(1, CHUNK // len(sample))):
        rows = np.arange(a, min(len(p), a + max(1, CHUNK // len(sample))))
        who, u = np.repeat(rows, len(sample)), np.tile(sample, len(rows))
        best[rows] = np.maximum(best[rows], leaf_bound(who, u).reshape(len(rows), -1).max(axis=1))

    tri = np.flatnonzero(length > 0)
    node = np.zeros(len(tri), np.int64)
    while len(tri):
        if len(tri) > MAX_PAIRS:  # too many to bound here: these triangles are traced
            best[np.unique(tri)] = 1.0
            break
        lo, hi = bvh.lo[node], bvh.hi[node]
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        nn, cc = n[tri], c[tri]
        height = np.einsum("ij,ij->i", centre - cc, nn) + np.einsum("ij,ij->i", half, np.abs(nn)) + eps[tri]
        gap = np.linalg.norm(np.maximum(np.maximum(lo - cc, cc - hi), 0.0), axis=1)  # to the box
        with np.errstate(invalid="ignore"):
            bound = height / np.maximum(gap - r[tri], t_min)
        live = (height > 0) & np.all(lo <= hi, axis=1)  # empty nodes have lo above hi
        leaf = node >= n_inner
        accept = live & ~leaf & (bound <= ACCEPT)
        np.maximum.at(best, tri[accept], bound[accept])
        # A leaf: its triangles, each by its vertices' height and its bounding sphere.
        at = np.flatnonzero(live & leaf)
        if len(at):
            slots = bvh.slots[(node[at] - n_inner)[:, None] * bvh.leaf_size + np.arange(bvh.leaf_size)]
            who = np.repeat(tri[at], bvh.leaf_size)
            u = slots.ravel()
            full = u >= 0
            who, u = who[full], u[full]
            np.maximum.at(best, who, leaf_bound(who, u))
        # Open the rest, unless what they could add is no more than is already known.
        down = live & ~leaf & ~accept
        down &= bound > best[tri]
        tri = np.repeat(tri[down], 2)
        node = (2 * node[down, None] + np.array([1, 2])).ravel()
    return np.minimum(best, 1.0)
