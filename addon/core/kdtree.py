"""Eight-way kd-tree over the diffuse points (paper section 4), built level by level with array ops.

Every internal node splits all three axes at once, at the midpoint of the node's tight bounding box,
into up to eight octants; empty octants get no child. Midpoints rather than medians because the split
then needs one comparison per point and no per-node selection, so a whole level is one stable sort of
(node, octant) keys, and the boxes stay compact (near-cubic) around a surface, which is what culling
tests. A node becomes a leaf when it holds at most ``leaf_size`` points, when its largest extent is at
most ``min_extent``, or when the split would leave every point in one octant (coincident points),
which also guarantees termination.

Inside a leaf the points come in a progressive order (:func:`progressive_order`): every prefix of a
leaf is spread over the whole leaf, so the forward phase can draw the first ``m`` of a leaf's points,
each standing for ``count / m`` samples, where the mirror minifies the leaf (``forward_project``).

The tree lives in the object space of the points: a rigid (or any affine) motion of the object needs no
rebuild (paper section 4) — transform the cameras into object space instead (see
:func:`c3rc_reflections.addon.core.culling.to_object_space`), or the boxes out with
:func:`transform_boxes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_float_array

__all__ = ["KDTree", "build_kdtree", "transform_boxes", "DEFAULT_LEAF_SIZE", "MAX_DEPTH"]

#: Default leaf size (points). Chosen with bench_core.bench_culling (teapot + bunny, 37k points, 3,300
#: cameras, 2-core machine): 16 / 32 / 64 / 128 / 256 gave about 31 / 16-28 / 11-21 / 9-14 / 7-15 ms of
#: culling and 84 / 80 / 73 / 69 / 58 % valid candidates. 64 keeps culling cheap with ~250k candidate
#: pairs; 32 trims ~9 % of the pairs for a numpy forward phase at ~1.5x the culling time.
DEFAULT_LEAF_SIZE = 64
#: Hard depth cap (root at depth 0); float64 midpoints stop separating points long before this.
MAX_DEPTH = 48


@dataclass(frozen=True)
class KDTree:
    """An 8-way kd-tree. Nodes are numbered breadth first (root 0); children of a node are contiguous.

    Attributes:
        order: (N,) int64 permutation: reordered point ``i`` is input point ``order[i]``. Every node's
            points are the contiguous range ``node_start .. node_start + node_count`` of the reordered
            points ``points[order]``.
        node_lo, node_hi: (M, 3) float64 tight bounds of the points under each node, object space.
        node_child_start: (M,) int64 id of the first child (meaningless for leaves).
        node_child_count: (M,) int64 number of children, 0 for leaves, 2..8 otherwise.
        node_start, node_count: (M,) int64 point range in the reordered points.
        node_depth: (M,) int64 depth, root 0.
        leaves: (L,) int64 ids of the leaf nodes, in increasing point order.
        leaf_size: the ``leaf_size`` used to build; ``min_extent`` likewise (object units).
    """

    order: np.ndarray
    node_lo: np.ndarray
    node_hi: np.ndarray
    node_child_start: np.ndarray
    node_child_count: np.ndarray
    node_start: np.ndarray
    node_count: np.ndarray
    node_depth: np.ndarray
    leaves: np.ndarray
    leaf_size: int
    min_extent: float

    @property
    def n_points(self) -> int:
        return int(self.order.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.node_depth.shape[0])

    @property
    def depth_avg(self) -> float:
        """Average leaf depth (root = 0), each leaf counted once, as Table 1's "average depth"."""
        return float(self.node_depth[self.leaves].mean())

    @property
    def depth_avg_points(self) -> float:
        """Average depth of the leaf holding each point (point-weighted leaf depth)."""
        leaf = self.leaves
        return float(np.average(self.node_depth[leaf], weights=self.node_count[leaf]))

    @property
    def points_per_leaf_avg(self) -> float:
        """Average number of points a leaf, Table 1's "vertices per leaf"."""
        return self.n_points / len(self.leaves)

    @property
    def max_depth(self) -> int:
        return int(self.node_depth.max())


def build_kdtree(points: ArrayLike, leaf_size: int = DEFAULT_LEAF_SIZE, min_extent: float = 0.0) -> KDTree:
    """Build the 8-way kd-tree of ``points``.

    The loop runs over tree levels only (about 5 to 10 here); each level's nodes are processed together.

    Args:
        points: (N, 3) float32 or float64, N >= 1, object space.
        leaf_size: a node with at most this many points is a leaf (>= 1).
        min_extent: a node whose largest bounding-box side is at most this is a leaf (object units, >= 0).

    Returns:
        The :class:`KDTree`.
    """
    pts = as_float_array(points, "points", (None, 3)).astype(np.float64, copy=False)
    n = len(pts)
    if n == 0:
        raise ValueError("cannot build a kd-tree of 0 points")
    if isinstance(leaf_size, bool) or int(leaf_size) != leaf_size or leaf_size < 1:
        raise ValueError(f"leaf_size must be an integer >= 1, got {leaf_size!r}")
    leaf_size = int(leaf_size)
    min_extent = float(min_extent)
    if not np.isfinite(min_extent) or min_extent < 0:
        raise ValueError(f"min_extent must be finite and >= 0, got {min_extent}")

    perm = np.empty(n, dtype=np.int64)
    # Current level: node point ranges in the final order, and, compacted to the points still under
    # those nodes, their final positions ``act`` (ascending), input ids ``pid`` and coordinates ``p``.
    # Working on compact arrays keeps every gather sequential; a point's id is written to ``perm``
    # once, when its node becomes a leaf.
    start = np.zeros(1, dtype=np.int64)
    count = np.array([n], dtype=np.int64)
    act = np.arange(n, dtype=np.int64)
    pid = act.copy()
    p = pts
    levels: list[tuple[np.ndarray, ...]] = []
    depth = 0
    while len(start):
        seg = np.concatenate(([0], np.cumsum(count)[:-1]))
        lo = np.minimum.reduceat(p, seg, axis=0)
        hi = np.maximum.reduceat(p, seg, axis=0)
        ext = (hi - lo).max(axis=1)
        split = (count > leaf_size) & (ext > min_extent) & (ext > 0) & (depth < MAX_DEPTH)
        child_count = np.zeros(len(start), dtype=np.int64)
        pmask = np.repeat(split, count)
        done = ~pmask
        perm[act[done]] = pid[done]
        next_start = next_count = np.zeros(0, dtype=np.int64)
        if split.any():
            sid = np.flatnonzero(split)
            ps = np.compress(pmask, p, axis=0)  # np.compress/np.take: faster than fancy indexing
            pos = act[pmask]
            pid_s = pid[pmask]
            cnt_s = count[sid]
            mid = np.repeat(0.5 * (lo[sid] + hi[sid]), cnt_s, axis=0)
            octant = (ps[:, 0] > mid[:, 0]) + 2 * (ps[:, 1] > mid[:, 1]) + 4 * (ps[:, 2] > mid[:, 2])
            key = np.repeat(np.arange(len(sid), dtype=np.int64) * 8, cnt_s) + octant
            # Stable sort keeps nodes grouped (keys grow with the node) and reorders by octant inside;
            # uint16 keys get numpy's radix sort.
            srt = np.argsort(key.astype(np.uint16) if len(sid) <= 8192 else key, kind="stable")
            ks = key[srt]
            ps = np.take(ps, srt, axis=0)
            pid_s = pid_s[srt]
            first = np.concatenate(([0], np.flatnonzero(ks[1:] != ks[:-1]) + 1))
            parent = ks[first] // 8  # index into sid
            nchild = np.bincount(parent, minlength=len(sid))
            # One non-empty octant means the midpoint cannot separate these points: keep a leaf.
            real = nchild >= 2
            child_count[sid[real]] = nchild[real]
            keep_child = real[parent]
            bounds = np.append(first, len(ks))
            next_start = pos[first[keep_child]]
            next_count = (bounds[1:] - bounds[:-1])[keep_child]
            stay = np.repeat(real, cnt_s)
            perm[pos[~stay]] = pid_s[~stay]
            act, pid, p = pos[stay], pid_s[stay], np.compress(stay, ps, axis=0)
        levels.append((start, count, lo, hi, child_count, np.full(len(start), depth, dtype=np.int64)))
        start, count = next_start, next_count
        depth += 1

    node_start = np.concatenate([lv[0] for lv in levels])
    node_count = np.concatenate([lv[1] for lv in levels])
    node_lo = np.concatenate([lv[2] for lv in levels])
    node_hi = np.concatenate([lv[3] for lv in levels])
    child_count = np.concatenate([lv[4] for lv in levels])
    node_depth = np.concatenate([lv[5] for lv in levels])
    # Children of level d are level d+1's nodes in parent order, so the first child id is the running
    # sum of child counts, offset past the root.
    child_start = 1 + np.concatenate(([0], np.cumsum(child_count)[:-1]))
    leaves = np.flatnonzero(child_count == 0)
    leaves = leaves[np.argsort(node_start[leaves], kind="stable")]
    perm = perm[
        progressive_order(pts[perm], node_start[leaves], node_count[leaves], node_lo[leaves], node_hi[leaves])
    ]
    return KDTree(
        order=perm,
        node_lo=node_lo,
        node_hi=node_hi,
        node_child_start=child_start.astype(np.int64),
        node_child_count=child_count,
        node_start=node_start,
        node_count=node_count,
        node_depth=node_depth,
        leaves=leaves.astype(np.int64),
        leaf_size=leaf_size,
        min_extent=min_extent,
    )


MORTON_BITS = 10  # per axis: 2^30 cells of a leaf's cube, far finer than its 64 points


def _spread_bits(q: np.ndarray) -> np.ndarray:
    """The low MORTON_BITS bits of q (uint64) moved to every third bit (a Morton code's one axis)."""
    q = q & 0x3FF
    q = (q | (q << 16)) & 0x030000FF
    q = (q | (q << 8)) & 0x0300F00F
    q = (q | (q << 4)) & 0x030C30C3
    return (q | (q << 2)) & 0x09249249


def _reverse_bits(x: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """x (int64) with its low ``bits`` (per element, 0 to 32) bits in reverse order."""
    out = np.zeros_like(x)
    for b in range(int(bits.max(initial=0))):  # bit positions (about log2(leaf_size)), not data
        out |= np.where(b < bits, ((x >> b) & 1) << np.maximum(bits - 1 - b, 0), 0)
    return out


def progressive_order(
    pts: np.ndarray, start: np.ndarray, count: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Permutation of ``pts`` (N, 3, tree order) that reorders each leaf [start, start + count) so that
    every prefix of it is spread over the leaf's box [lo, hi].

    The leaf's points are ranked along a Morton (Z) curve of the leaf's box, scaled by its largest
    extent so that a flat patch stays two-dimensional, and then taken in the bit-reversed order of
    their ranks (0, n/2, n/4, 3n/4, ...): the first m points lie about n/m apart along the curve, one
    in each of m runs of neighbours. Leaves keep their ranges; only the order inside each changes.
    """
    n = len(pts)
    leaf = np.repeat(np.arange(len(start)), count)
    scale = np.max(hi - lo, axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    cells = (1 << MORTON_BITS) - 1
    q = np.clip((pts - lo[leaf]) / scale[leaf, None] * cells, 0, cells).astype(np.uint64)
    code = _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << 1) | (_spread_bits(q[:, 2]) << 2)
    # One int64 key a sort (the leaf above its 30-bit code): leaves stay in order, each leaf's points
    # along its curve.
    along = np.argsort((leaf.astype(np.int64) << 30) | code.astype(np.int64), kind="stable")
    rank = np.empty(n, np.int64)
    rank[along] = np.arange(n) - start[leaf]  # sorted by leaf first: position j is in leaf[j]
    bits = np.ceil(np.log2(np.maximum(count, 1))).astype(np.int64)[leaf]
    return np.argsort((leaf.astype(np.int64) << 32) | _reverse_bits(rank, bits), kind="stable")


def transform_boxes(lo: ArrayLike, hi: ArrayLike, matrix: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of boxes after an affine transform (e.g. object to world).

    The result contains every transformed point of each box (it is the exact AABB of the transformed
    box): centre ``c' = A c + t`` and half extent ``e' = |A| e``.

    Args:
        lo, hi: (K, 3) box corners, lo <= hi.
        matrix: (4, 4) affine matrix acting on column vectors (Blender's ``matrix_world``); the last row
            must be (0, 0, 0, 1).

    Returns:
        ``(lo', hi')``, each (K, 3) float64.
    """
    lo_a = as_float_array(lo, "lo", (None, 3), dtype=np.float64)
    hi_a = as_float_array(hi, "hi", (len(lo_a), 3), dtype=np.float64)
    m = as_float_array(matrix, "matrix", (4, 4), dtype=np.float64)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise ValueError(f"matrix must be affine (last row 0, 0, 0, 1), got last row {m[3]}")
    a = m[:3, :3]
    c = 0.5 * (lo_a + hi_a) @ a.T + m[:3, 3]
    e = 0.5 * (hi_a - lo_a) @ np.abs(a).T
    return c - e, c + e
