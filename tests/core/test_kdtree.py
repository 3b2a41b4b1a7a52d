"""Tests of the 8-way kd-tree: structure invariants, termination, determinism, box transforms."""

from __future__ import annotations

import numpy as np
import pytest

from c3rc_reflections.addon.core.kdtree import KDTree, build_kdtree, transform_boxes


def _sphere_surface(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True) * 0.07 + [0.3, -1.2, 4.0]  # small, off-origin


def _clouds():
    rng = np.random.default_rng(1)
    return {
        "uniform": rng.uniform(-1, 1, size=(5000, 3)),
        "surface": _sphere_surface(8000),
        "clustered": np.concatenate([rng.normal(size=(3000, 3)) * 1e-3, rng.normal(size=(500, 3)) * 10 + 50]),
        "planar": np.concatenate([rng.uniform(0, 1, size=(3000, 2)), np.zeros((3000, 1))], axis=1),
        "gridded": np.stack(np.meshgrid(*[np.arange(12.0)] * 3, indexing="ij"), -1).reshape(-1, 3),
    }


def check_invariants(tree: KDTree, pts: np.ndarray) -> None:
    """Structure checks shared by every test below."""
    n = len(pts)
    assert tree.order.dtype == np.int64
    np.testing.assert_array_equal(np.sort(tree.order), np.arange(n))  # a permutation
    ordered = pts[tree.order].astype(np.float64)
    m = tree.n_nodes
    for arr in (
        tree.node_child_start,
        tree.node_child_count,
        tree.node_start,
        tree.node_count,
        tree.node_depth,
    ):
        assert arr.shape == (m,) and arr.dtype == np.int64
    assert tree.node_lo.shape == tree.node_hi.shape == (m, 3)
    assert tree.node_start[0] == 0 and tree.node_count[0] == n and tree.node_depth[0] == 0

    # Leaves: contiguous ranges that tile 0..N exactly once.
    leaves = tree.leaves
    assert np.all(tree.node_child_count[leaves] == 0)
    assert len(leaves) == np.count_nonzero(tree.node_child_count == 0)
    starts, counts = tree.node_start[leaves], tree.node_count[leaves]
    assert np.all(counts > 0)
    assert starts[0] == 0 and np.all(starts[1:] == starts[:-1] + counts[:-1]) and starts[-1] + counts[-1] == n

    # Tight boxes: contain their points and touch them on every side.
    owner = np.repeat(np.arange(m), tree.node_count)
    idx = np.concatenate([np.arange(s, s + c) for s, c in zip(tree.node_start, tree.node_count, strict=True)])
    assert np.all(ordered[idx] >= tree.node_lo[owner]) and np.all(ordered[idx] <= tree.node_hi[owner])
    lo = np.full((m, 3), np.inf)
    hi = np.full((m, 3), -np.inf)
    np.minimum.at(lo, owner, ordered[idx])
    np.maximum.at(hi, owner, ordered[idx])
    np.testing.assert_array_equal(lo, tree.node_lo)
    np.testing.assert_array_equal(hi, tree.node_hi)

    # Internal nodes: 2..8 contiguous children that partition the parent's range and nest in its box.
    inner = np.flatnonzero(tree.node_child_count > 0)
    assert np.all((tree.node_child_count[inner] >= 2) & (tree.node_child_count[inner] <= 8))
    cc = tree.node_child_count[inner]
    child = np.repeat(tree.node_child_start[inner], cc) + (
        np.arange(cc.sum()) - np.repeat(np.cumsum(cc) - cc, cc)
    )
    parent = np.repeat(inner, cc)
    assert len(np.unique(child)) == len(child) == m - 1  # every node but the root is one node's child
    assert np.all(tree.node_depth[child] == tree.node_depth[parent] + 1)
    assert np.all(tree.node_lo[child] >= tree.node_lo[parent]) and np.all(
        tree.node_hi[child] <= tree.node_hi[parent]
    )
    first = tree.node_child_start[inner]
    last = first + cc - 1
    assert np.all(tree.node_start[first] == tree.node_start[inner])
    assert np.all(
        tree.node_start[last] + tree.node_count[last] == tree.node_start[inner] + tree.node_count[inner]
    )
    sums = np.zeros(m, dtype=np.int64)
    np.add.at(sums, parent, tree.node_count[child])
    np.testing.assert_array_equal(sums[inner], tree.node_count[inner])
    # Breadth-first numbering: depth never decreases with the node id.
    assert np.all(np.diff(tree.node_depth) >= 0)


def _unsplittable(tree: KDTree, pts: np.ndarray, node: int) -> bool:
    """True when the midpoint split of ``node`` would put every point in one octant."""
    p = pts[tree.order][tree.node_start[node] : tree.node_start[node] + tree.node_count[node]].astype(
        np.float64
    )
    mid = 0.5 * (tree.node_lo[node] + tree.node_hi[node])
    octant = (p > mid) @ np.array([1, 2, 4])
    return len(np.unique(octant)) == 1


@pytest.mark.parametrize("name", list(_clouds()))
@pytest.mark.parametrize("leaf_size", [1, 16, 64])
def test_invariants_and_termination(name, leaf_size):
    pts = _clouds()[name]
    tree = build_kdtree(pts, leaf_size=leaf_size)
    check_invariants(tree, pts)
    # Leaves respect the termination rule: small enough, or the midpoint cannot separate them.
    big = tree.leaves[tree.node_count[tree.leaves] > leaf_size]
    assert all(_unsplittable(tree, pts, int(x)) for x in big)
    # Internal nodes were large enough to split.
    assert np.all(tree.node_count[tree.node_child_count > 0] > leaf_size)
    assert tree.points_per_leaf_avg == pytest.approx(len(pts) / len(tree.leaves))
    assert 0 <= tree.depth_avg <= tree.max_depth
    assert tree.node_depth[tree.leaves].min() <= tree.depth_avg_points <= tree.max_depth


def test_min_extent_stops_splitting():
    pts = _clouds()["uniform"]
    tree = build_kdtree(pts, leaf_size=1, min_extent=0.25)
    check_invariants(tree, pts)
    ext = (tree.node_hi - tree.node_lo).max(axis=1)
    inner = tree.node_child_count > 0
    assert np.all(ext[inner] > 0.25)
    big = tree.leaves[tree.node_count[tree.leaves] > 1]
    assert np.all((ext[big] <= 0.25) | np.array([_unsplittable(tree, pts, int(x)) for x in big]))
    assert tree.max_depth < build_kdtree(pts, leaf_size=1).max_depth


def test_duplicate_points_terminate():
    pts = np.tile([[1.5, -2.0, 0.25]], (1000, 1))
    tree = build_kdtree(pts, leaf_size=4)
    check_invariants(tree, pts)
    assert tree.n_nodes == 1 and len(tree.leaves) == 1
    # Two clusters of duplicates: one split, then two leaves of duplicates.
    pts2 = np.concatenate([pts, np.tile([[0.0, 0.0, 0.0]], (700, 1))])
    tree2 = build_kdtree(pts2, leaf_size=4)
    check_invariants(tree2, pts2)
    assert len(tree2.leaves) == 2 and sorted(tree2.node_count[tree2.leaves]) == [700, 1000]


def test_nearly_coincident_points_terminate():
    # Points one ulp apart: the midpoint may equal one end, splitting must still stop.
    x = np.nextafter(1.0, 2.0)
    pts = np.array([[1.0, 1.0, 1.0], [x, 1.0, 1.0]] * 50)
    tree = build_kdtree(pts, leaf_size=1)
    check_invariants(tree, pts)
    assert tree.max_depth <= 1


def test_single_point_and_small_sets():
    tree = build_kdtree([[1.0, 2.0, 3.0]])
    check_invariants(tree, np.array([[1.0, 2.0, 3.0]]))
    assert tree.n_nodes == 1 and tree.depth_avg == 0 and tree.points_per_leaf_avg == 1
    pts = np.random.default_rng(0).uniform(size=(9, 3))
    tree = build_kdtree(pts, leaf_size=1)
    check_invariants(tree, pts)
    assert np.all(tree.node_count[tree.leaves] == 1)


def test_deterministic_and_float32():
    pts = _sphere_surface(6000, seed=4)
    a = build_kdtree(pts, leaf_size=32)
    b = build_kdtree(pts.copy(), leaf_size=32)
    for field in (
        "order",
        "node_lo",
        "node_hi",
        "node_child_start",
        "node_child_count",
        "node_start",
        "leaves",
    ):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    p32 = pts.astype(np.float32)
    t32 = build_kdtree(p32, leaf_size=32)
    check_invariants(t32, p32)
    t64 = build_kdtree(p32.astype(np.float64), leaf_size=32)
    np.testing.assert_array_equal(t32.order, t64.order)  # same values give the same tree
    assert t32.node_lo.dtype == np.float64


def test_leaf_size_shapes_the_tree():
    pts = _sphere_surface(20_000, seed=5)
    small = build_kdtree(pts, leaf_size=16)
    large = build_kdtree(pts, leaf_size=256)
    assert small.depth_avg > large.depth_avg
    assert small.points_per_leaf_avg < large.points_per_leaf_avg
    assert np.all(large.node_count[large.leaves] <= 256)


@pytest.mark.parametrize(
    "points, kw",
    [
        (np.zeros((0, 3)), {}),
        (np.zeros((5, 2)), {}),
        (np.array([[0.0, np.nan, 0.0]]), {}),
        (np.zeros((5, 3)), {"leaf_size": 0}),
        (np.zeros((5, 3)), {"leaf_size": 2.5}),
        (np.zeros((5, 3)), {"min_extent": -1.0}),
        (np.array([["a", "b", "c"]]), {}),
    ],
)
def test_malformed_input(points, kw):
    with pytest.raises(ValueError):
        build_kdtree(points, **kw)


def test_transform_boxes_is_the_exact_aabb():
    rng = np.random.default_rng(2)
    lo = rng.uniform(-2, 1, size=(50, 3))
    hi = lo + rng.uniform(0, 2, size=(50, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    m = np.eye(4)
    m[:3, :3] = q @ np.diag([2.0, 0.5, 1.5])
    m[:3, 3] = [3.0, -1.0, 0.5]
    wlo, whi = transform_boxes(lo, hi, m)
    corners = np.stack([np.where(np.array(c)[None, :] == 1, hi, lo) for c in np.ndindex(2, 2, 2)], axis=1)
    wc = corners @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(wc.min(axis=1), wlo, atol=1e-12)
    np.testing.assert_allclose(wc.max(axis=1), whi, atol=1e-12)
    # Any point inside a box maps inside its world box.
    w = rng.uniform(size=(50, 3))
    p = (lo + w * (hi - lo)) @ m[:3, :3].T + m[:3, 3]
    assert np.all(p >= wlo - 1e-12) and np.all(p <= whi + 1e-12)
    bad = m.copy()
    bad[3, 0] = 0.1
    with pytest.raises(ValueError, match="affine"):
        transform_boxes(lo, hi, bad)
    with pytest.raises(ValueError):
        transform_boxes(lo, hi[:3], m)


def test_rigid_motion_needs_no_rebuild():
    """The object-space tree plus transformed boxes bound the moved points (paper section 4)."""
    pts = _sphere_surface(3000, seed=6)
    tree = build_kdtree(pts, leaf_size=32)
    q, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(3, 3)))
    m = np.eye(4)
    m[:3, :3] = q
    m[:3, 3] = [1.0, 2.0, 3.0]
    moved = (pts @ q.T + m[:3, 3])[tree.order]
    wlo, whi = transform_boxes(tree.node_lo[tree.leaves], tree.node_hi[tree.leaves], m)
    owner = np.repeat(np.arange(len(tree.leaves)), tree.node_count[tree.leaves])
    assert np.all(moved >= wlo[owner] - 1e-12) and np.all(moved <= whi[owner] + 1e-12)


def _cover(subset: np.ndarray, pts: np.ndarray) -> float:
    """Largest distance from a point of ``pts`` to its nearest point of ``subset``."""
    d = np.linalg.norm(pts[:, None, :] - subset[None, :, :], axis=-1)
    return float(d.min(axis=1).max())


@pytest.mark.parametrize("fraction", [2, 4, 8])
def test_every_leaf_prefix_spreads_over_the_leaf(fraction):
    # Points on a plane, given in x order (as a mesh's faces come out of sampling, in runs): without
    # the progressive order a leaf's prefix would be a strip along one side of it.
    rng = np.random.default_rng(5)
    pts = np.c_[rng.uniform(0, 4, (40000, 2)), np.zeros(40000)]
    pts = pts[np.argsort(pts[:, 0])]
    tree = build_kdtree(pts, leaf_size=64)
    check_invariants(tree, pts)
    ordered = pts[tree.order]
    prefix, rand = [], []
    for leaf in tree.leaves[::10]:  # a sample of the leaves, for the test's own brute force
        s, c = tree.node_start[leaf], tree.node_count[leaf]
        if c < 32:
            continue
        q, m = ordered[s : s + c], c // fraction
        prefix.append(_cover(q[:m], q))
        rand.append(_cover(q[rng.permutation(c)[:m]], q))
    assert len(prefix) > 30
    # Better spread than a random subset of the same size (measured: 0.55-0.85 of it).
    assert np.mean(prefix) < 0.9 * np.mean(rand)


def test_progressive_order_keeps_each_leafs_points():
    pts = _sphere_surface(8000, seed=2)
    tree = build_kdtree(pts, leaf_size=32)
    check_invariants(tree, pts)
    assert np.array_equal(np.sort(tree.order), np.arange(len(pts)))
