"""Tests of the backward phase: hull planes, hierarchical culling, candidate expansion.

The key property is that culling never drops a valid projection. It is checked against points built
inside the view volumes from known (w, t), and against an independent brute-force membership test.
"""

from __future__ import annotations

import numpy as np
import pytest

from c3rc_reflections.addon.core.culling import (
    CullResult,
    box_within_reach,
    cull,
    expand_pairs,
    hull_planes,
    t_max_for_box,
    to_object_space,
)
from c3rc_reflections.addon.core.kdtree import build_kdtree


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def make_cameras(kind: str, n: int, seed: int = 0):
    """(v, d) camera sets: small base triangles scattered in [-2, 2]^3 with various direction fields."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-2, 2, size=(n, 1, 3))
    v = centre + rng.normal(size=(n, 3, 3)) * rng.uniform(0.05, 0.6, size=(n, 1, 1))
    nrm = _unit(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]))[:, None, :]
    if kind == "divergent":  # convex mirror: rays spread away from the normal
        d = _unit(nrm + 0.5 * rng.normal(size=(n, 3, 3)))
    elif kind == "convergent":  # concave mirror: rays cross near a focal point, then diverge
        focus = v.mean(axis=1, keepdims=True) + nrm * rng.uniform(0.2, 1.5, size=(n, 1, 1))
        d = _unit(focus - v + 0.02 * rng.normal(size=(n, 3, 3)))
    elif kind == "parallel":  # flat mirror far away: near-orthographic, c3 ~ 0
        d = _unit(nrm + 1e-7 * rng.normal(size=(n, 3, 3)))
    elif kind == "grazing":  # directions nearly in the base plane
        tang = _unit(v[:, 1:2] - v[:, 0:1])
        d = _unit(tang + 0.05 * nrm + 0.1 * rng.normal(size=(n, 3, 3)))
    else:
        raise AssertionError(kind)
    return v, np.broadcast_to(d, v.shape).copy()


def points_inside(v, d, t_max, per_cam: int, seed: int = 1):
    """Points sum_i w_i (v_i + t d_i) with w in the simplex and 0 <= t <= t_max, and their cameras.
    Half are on the boundary (an edge of the base, t = 0 or t = t_max), where culling is most fragile."""
    rng = np.random.default_rng(seed)
    n = len(v)
    cam = np.repeat(np.arange(n), per_cam)
    w = rng.dirichlet([1.0, 1.0, 1.0], size=len(cam))
    t = rng.uniform(0, 1, size=len(cam)) * np.broadcast_to(t_max, (n,))[cam]
    half = len(cam) // 2
    w[:half:3, rng.integers(0, 3)] = 0.0  # on a side wall
    w[:half] /= w[:half].sum(axis=1, keepdims=True)
    t[1:half:3] = 0.0  # on the base
    t[2:half:3] = np.broadcast_to(t_max, (n,))[cam[2:half:3]]  # on the far cap
    p = np.einsum("ki,kij->kj", w, v[cam] + t[:, None, None] * d[cam])
    return cam, p


def brute_force_inside(v, d, t_max, pts):
    """Independent membership test: (n_cam, n_pts) bool, True where a ray r(w; t), 0 <= t <= t_max, hits P.

    f(t) = det[u2 - u1, u3 - u1, P - u1] (u_i = v_i + t d_i) is expanded into its cubic coefficients,
    its roots are bracketed between the cubic's critical points and refined by bisection, and the
    barycentrics of P in the swept triangle at each root are checked."""
    n, m = len(v), len(pts)
    t_max = np.broadcast_to(np.asarray(t_max, dtype=float), (n,))
    a, b = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    al, be = d[:, 1] - d[:, 0], d[:, 2] - d[:, 0]
    n0, n1, n2 = np.cross(a, b), np.cross(a, be) + np.cross(al, b), np.cross(al, be)
    ci = np.repeat(np.arange(n), m)
    pi = np.tile(np.arange(m), n)
    w = pts[pi] - v[ci, 0]
    d1 = d[ci, 0]
    dot = lambda x, y: np.einsum("kj,kj->k", x, y)  # noqa: E731
    coef = np.stack([-dot(n2[ci], d1), dot(n2[ci], w) - dot(n1[ci], d1), dot(n1[ci], w) - dot(n0[ci], d1),
                     dot(n0[ci], w)], axis=1)  # fmt: skip

    def f(t, c):
        return ((c[:, 0:1] * t + c[:, 1:2]) * t + c[:, 2:3]) * t + c[:, 3:4]

    # The critical points of the cubic split [0, t_max] into monotone pieces, each with at most one root.
    qa, qb, qc = 3 * coef[:, 0], 2 * coef[:, 1], coef[:, 2]
    disc = qb * qb - 4 * qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        q = -0.5 * (qb + np.copysign(np.sqrt(np.maximum(disc, 0)), qb))
        crit = np.stack([q / qa, qc / q], axis=1)
    crit = np.where(np.isfinite(crit) & (disc >= 0)[:, None], crit, 0.0)
    tm = t_max[ci, None]
    ts = np.sort(np.concatenate([np.zeros_like(tm), np.clip(crit, 0, tm), tm], axis=1), axis=1)  # (K, 4)
    vals = f(ts, coef)
    k, s = np.nonzero((np.signbit(vals[:, :-1]) != np.signbit(vals[:, 1:])) | (vals[:, :-1] == 0))
    lo, hi = ts[k, s], ts[k, s + 1]
    flo = vals[k, s]
    ck = coef[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        fm = f(mid[:, None], ck)[:, 0]
        left = np.signbit(fm) != np.signbit(flo)
        hi = np.where(left, mid, hi)
        lo = np.where(left, lo, mid)
        flo = np.where(left, flo, fm)
    t = 0.5 * (lo + hi)
    u = v[ci[k]] + t[:, None, None] * d[ci[k]]
    p = pts[pi[k]]
    nrm = np.cross(u[:, 1] - u[:, 0], u[:, 2] - u[:, 0])
    area = dot(nrm, nrm)
    bary = np.stack(
        [
            dot(np.cross(u[:, (i + 1) % 3] - p, u[:, (i + 2) % 3] - p), nrm) / np.where(area > 0, area, 1)
            for i in range(3)
        ],
        axis=1,
    )
    ok = np.all(bary >= -1e-9, axis=1) & (area > 0)
    inside = np.zeros((n, m), dtype=bool)
    inside[ci[k[ok]], pi[k[ok]]] = True
    return inside


def candidate_set(tree, res: CullResult, n_points: int) -> np.ndarray:
    """Candidate pairs as keys cam * n_points + input point index."""
    ci, pi = expand_pairs(res, tree)
    return ci * n_points + tree.order[pi]


KINDS = ["divergent", "convergent", "parallel", "grazing"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("leaf_size", [1, 8, 64])
def test_never_culls_constructed_points(kind, leaf_size):
    v, d = make_cameras(kind, 60, seed=101 + KINDS.index(kind))  # the same cameras in every process
    t_max = 3.0
    cam, inside = points_inside(v, d, t_max, per_cam=40)
    rng = np.random.default_rng(5)
    pts = np.concatenate([inside, rng.uniform(-4, 4, size=(3000, 3))])
    tree = build_kdtree(pts, leaf_size=leaf_size)
    # The truncation as a number, per camera, and derived from the tree's root box (None).
    for tm in (t_max, np.full(len(v), t_max), None):
        res = cull(tree, v, d, tm)
        keys = candidate_set(tree, res, len(pts))
        need = cam * len(pts) + np.arange(len(inside))
        assert np.all(np.isin(need, keys)), f"{np.count_nonzero(~np.isin(need, keys))} valid pairs culled"
        # Culling does cull: far fewer candidates than all pairs.
        assert len(keys) < 0.5 * len(v) * len(pts)


@pytest.mark.parametrize("kind", ["divergent", "convergent", "parallel", "grazing"])
def test_never_culls_against_brute_force(kind):
    v, d = make_cameras(kind, 40, seed=11)
    rng = np.random.default_rng(12)
    pts = rng.uniform(-4, 4, size=(4000, 3))
    t_max = 4.0
    inside = brute_force_inside(v, d, t_max, pts)
    assert 50 < inside.sum() < 0.2 * inside.size  # the check has teeth
    # The brute force itself finds points built strictly inside (sanity check of the reference).
    rng2 = np.random.default_rng(13)
    w = rng2.dirichlet([2.0, 2.0, 2.0], size=(len(v), 4))
    t = rng2.uniform(0.05, 0.95, size=(len(v), 4)) * t_max
    built = np.einsum("nki,nkij->nkj", w, v[:, None] + t[..., None, None] * d[:, None]).reshape(-1, 3)
    found = brute_force_inside(v, d, t_max, built)
    assert np.mean(found[np.repeat(np.arange(len(v)), 4), np.arange(len(built))]) == 1.0
    tree = build_kdtree(pts, leaf_size=16)
    res = cull(tree, v, d, t_max)
    keys = candidate_set(tree, res, len(pts))
    c, p = np.nonzero(inside)
    assert np.all(np.isin(c * len(pts) + p, keys))
    # With t_max derived from the tree's box (None), every point of the cloud is covered as well.
    res_auto = cull(tree, v, d)
    inside_auto = brute_force_inside(v, d, t_max_for_box(v, d, tree.node_lo[0], tree.node_hi[0]), pts)
    c, p = np.nonzero(inside_auto)
    assert np.all(np.isin(c * len(pts) + p, candidate_set(tree, res_auto, len(pts))))
    assert inside_auto.sum() >= inside.sum()


def test_hull_planes_bound_the_volume_and_are_tight():
    v, d = make_cameras("divergent", 40, seed=3)
    t_max = 2.0
    planes = hull_planes(v, d, t_max)
    assert planes.ndim == 3 and planes.shape[0] == 40 and planes.shape[2] == 4
    norms = np.linalg.norm(planes[..., :3], axis=2)
    real = norms > 0
    np.testing.assert_allclose(norms[real], 1.0, atol=1e-12)
    assert np.all(real.sum(axis=1) >= 4)  # a solid hull has at least 4 faces
    pad = ~real
    np.testing.assert_array_equal(planes[pad], np.tile([0.0, 0.0, 0.0, -1.0], (pad.sum(), 1)))
    cam, p = points_inside(v, d, t_max, per_cam=200)
    val = np.einsum("kpj,kj->kp", planes[cam, :, :3], p) + planes[cam, :, 3]
    assert np.all(val <= 0)
    # Tight: each real plane passes within its margin (plus rounding) of three hull points.
    pts6 = np.concatenate([v, v + t_max * d], axis=1)
    dist = np.einsum("npj,nkj->npk", planes[..., :3], pts6) + planes[..., 3:4]
    close = np.sum(dist > -5e-3, axis=2)
    assert np.all(close[real] >= 3)
    # Points pushed beyond the far cap are outside some plane.
    far = (v + 2.5 * t_max * d).mean(axis=1)
    outside = np.einsum("npj,nj->np", planes[..., :3], far) + planes[..., 3]
    assert np.all(outside.max(axis=1) > 0)


def test_flat_hull_keeps_base_points():
    v, d = make_cameras("divergent", 20, seed=4)
    rng = np.random.default_rng(4)
    w = rng.dirichlet([1, 1, 1], size=20)
    base_pts = np.einsum("ni,nij->nj", w, v)
    pts = np.concatenate([base_pts, rng.uniform(-3, 3, size=(500, 3))])
    tree = build_kdtree(pts, leaf_size=4)
    res = cull(tree, v, d, 0.0)  # t_max = 0: the volume is the base triangle
    keys = candidate_set(tree, res, len(pts))
    assert np.all(np.isin(np.arange(20) * len(pts) + np.arange(20), keys))
    assert len(keys) < 0.2 * 20 * len(pts)


def test_t_max_for_box_bounds_t():
    v, d = make_cameras("convergent", 30, seed=6)
    t_max = 5.0
    cam, p = points_inside(v, d, t_max, per_cam=50)
    lo, hi = p.min(axis=0), p.max(axis=0)
    tb = t_max_for_box(v, d, lo, hi)
    assert tb.shape == (30,) and np.all(tb >= 0)
    # Every constructed point's own t is within the bound for its camera.
    rng = np.random.default_rng(1)
    w = rng.dirichlet([1, 1, 1], size=len(cam))
    t = rng.uniform(0, t_max, size=len(cam))
    q = np.einsum("ki,kij->kj", w, v[cam] + t[:, None, None] * d[cam])
    tb2 = t_max_for_box(v, d, q.min(axis=0), q.max(axis=0))
    assert np.all(t <= tb2[cam] * (1 + 1e-12))
    # Opposite directions cannot be bounded.
    d_bad = d.copy()
    d_bad[0, 1] = -d_bad[0, 0]
    d_bad[0, 2] = -d_bad[0, 0]
    assert np.isinf(t_max_for_box(v, d_bad, lo, hi)[0])
    tree = build_kdtree(p, leaf_size=8)
    res = cull(tree, v, d_bad)  # the unbounded camera keeps every leaf, the others are culled
    assert res.stats["unbounded_cameras"] == 1
    np.testing.assert_array_equal(np.sort(res.leaf[res.cam == 0]), np.sort(tree.leaves))
    assert np.count_nonzero(res.cam != 0) < (len(v) - 1) * len(tree.leaves)
    assert cull(tree, v, d_bad, t_max).stats["unbounded_cameras"] == 0


def test_exact_test_hook_and_stats():
    v, d = make_cameras("divergent", 30, seed=7)
    cam, inside = points_inside(v, d, 3.0, per_cam=30)
    pts = np.concatenate([inside, np.random.default_rng(0).uniform(-4, 4, size=(2000, 3))])
    tree = build_kdtree(pts, leaf_size=16)
    base = cull(tree, v, d, 3.0)
    calls = []

    def exact(c, lo, hi):
        calls.append((c.copy(), lo.copy(), hi.copy()))
        assert c.dtype == np.int64 and lo.shape == hi.shape == (len(c), 3)
        return c % 2 == 0

    res = cull(tree, v, d, 3.0, exact_test=exact)
    assert len(calls) == 1 and len(calls[0][0]) == len(base)

    # The hook sees the same (camera, box) pairs as the unfiltered result, in some order.
    def rows(c, lo, hi):
        r = np.concatenate([c[:, None].astype(float), lo, hi], axis=1)
        return r[np.lexsort(r.T[::-1])]

    np.testing.assert_array_equal(
        rows(*calls[0]), rows(base.cam, tree.node_lo[base.leaf], tree.node_hi[base.leaf])
    )
    assert np.all(res.cam % 2 == 0)
    assert res.stats["prefilter_pairs"] == len(base) and res.stats["exact_pairs"] == len(res)
    assert base.stats["exact_pairs"] == base.stats["prefilter_pairs"] == len(base)
    assert base.stats["candidate_points"] == int(tree.node_count[base.leaf].sum())
    even = base.cam % 2 == 0
    np.testing.assert_array_equal(res.cam, base.cam[even])
    np.testing.assert_array_equal(res.leaf, base.leaf[even])
    for lv in base.stats["levels"]:
        assert 0 <= lv["passed"] <= lv["tested"]
    # Results are sorted by camera, then leaf, and only name leaves.
    assert np.all(tree.node_child_count[base.leaf] == 0)
    key = base.cam * tree.n_nodes + base.leaf
    assert np.all(np.diff(key) > 0)
    with pytest.raises(ValueError, match="exact_test"):
        cull(tree, v, d, 3.0, exact_test=lambda c, lo, hi: np.ones(3, bool))
    with pytest.raises(ValueError, match="max_pairs"):
        cull(tree, v, d, 3.0, max_pairs=5)


def test_expand_pairs_lists_each_leaf_point():
    v, d = make_cameras("divergent", 10, seed=8)
    pts = np.random.default_rng(8).uniform(-3, 3, size=(3000, 3))
    tree = build_kdtree(pts, leaf_size=32)
    res = cull(tree, v, d, 2.0)
    ci, pi = expand_pairs(res, tree)
    assert ci.dtype == pi.dtype == np.int64 and len(ci) == res.stats["candidate_points"]
    for c, leaf in zip(res.cam[:20], res.leaf[:20], strict=True):
        s, n = tree.node_start[leaf], tree.node_count[leaf]
        got = np.sort(pi[ci == c])
        assert np.all(np.isin(np.arange(s, s + n), got))
    assert np.all(np.diff(ci) >= 0)
    empty = CullResult(cam=np.zeros(0, np.int64), leaf=np.zeros(0, np.int64))
    ce, pe = expand_pairs(empty, tree)
    assert len(ce) == len(pe) == 0


def test_camera_order_independence():
    v, d = make_cameras("convergent", 40, seed=9)
    pts = np.random.default_rng(9).uniform(-3, 3, size=(4000, 3))
    tree = build_kdtree(pts, leaf_size=16)
    res = cull(tree, v, d, 3.0)
    perm = np.random.default_rng(1).permutation(40)
    res_p = cull(tree, v[perm], d[perm], 3.0)
    a = np.sort(res.cam * tree.n_nodes + res.leaf)
    b = np.sort(perm[res_p.cam] * tree.n_nodes + res_p.leaf)
    np.testing.assert_array_equal(a, b)
    # Chunking: splitting the cameras in two gives the same pairs.
    r1 = cull(tree, v[:15], d[:15], 3.0)
    r2 = cull(tree, v[15:], d[15:], 3.0)
    c = np.sort(np.concatenate([r1.cam * tree.n_nodes + r1.leaf, (r2.cam + 15) * tree.n_nodes + r2.leaf]))
    np.testing.assert_array_equal(a, c)


def test_moving_object_via_object_space():
    rng = np.random.default_rng(10)
    obj_pts = rng.uniform(-1, 1, size=(3000, 3))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    m = np.eye(4)
    m[:3, :3] = q @ np.diag([1.5, 0.7, 1.2])  # rotation and non-uniform scale
    m[:3, 3] = [0.5, -0.3, 0.2]
    v, d = make_cameras("divergent", 30, seed=10)
    cam, world_inside = points_inside(v, d, 3.0, per_cam=20)
    inv = np.linalg.inv(m)
    obj_inside = world_inside @ inv[:3, :3].T + inv[:3, 3]
    pts = np.concatenate([obj_inside, obj_pts])
    tree = build_kdtree(pts, leaf_size=16)
    vo, do = to_object_space(v, d, m)
    res = cull(tree, vo, do, 3.0)
    keys = candidate_set(tree, res, len(pts))
    assert np.all(np.isin(cam * len(pts) + np.arange(len(cam)), keys))
    # The object-space rays are the world rays mapped back: v' + t d' = M^-1 (v + t d).
    np.testing.assert_allclose(vo + 2.0 * do, (v + 2.0 * d) @ inv[:3, :3].T + inv[:3, 3], atol=1e-12)
    with pytest.raises(ValueError, match="affine"):
        bad = m.copy()
        bad[3, 2] = 1.0
        to_object_space(v, d, bad)


@pytest.mark.parametrize(
    "v_shape, d_shape, t_max",
    [((5, 3, 2), (5, 3, 3), 1.0), ((5, 3, 3), (4, 3, 3), 1.0), ((5, 3, 3), (5, 3, 3), -1.0),
     ((5, 3, 3), (5, 3, 3), np.ones(4)), ((5, 3, 3), (5, 3, 3), np.inf)],
)  # fmt: skip
def test_malformed_cameras(v_shape, d_shape, t_max):
    tree = build_kdtree(np.random.default_rng(0).uniform(size=(100, 3)))
    with pytest.raises(ValueError):
        cull(tree, np.ones(v_shape), np.ones(d_shape), t_max)
    v = np.ones((5, 3, 3))
    v[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        cull(tree, v, np.ones((5, 3, 3)), 1.0)


def test_no_cameras():
    tree = build_kdtree(np.random.default_rng(0).uniform(size=(100, 3)))
    res = cull(tree, np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), 1.0)
    assert len(res) == 0 and res.stats["candidate_points"] == 0


@pytest.mark.parametrize("kind", KINDS)
def test_box_within_reach_is_the_comparison_with_t_max_for_box(kind):
    v, d = make_cameras(kind, 400, seed=11)
    d[0, 1] = d[0, 2] = -d[0, 0]  # unbounded: t_max inf
    lo, hi = np.array([-1.0, -0.5, -2.0]), np.array([1.5, 0.5, 0.0])
    tb = t_max_for_box(v, d, lo, hi)
    # t on either side of the bound, on it, and NaN
    rng = np.random.default_rng(3)
    t = np.where(np.isfinite(tb), tb, 10.0) * rng.choice([0.5, 1.0, 2.0], size=len(tb))
    t[1] = np.nan
    t[2] = tb[2]
    assert np.array_equal(box_within_reach(v, d, lo, hi, t), t <= tb)
    assert box_within_reach(v, d, lo, hi, t).any() and not box_within_reach(v, d, lo, hi, t).all()
    # directions of any length (an object's scale), and t just under the simplex-free bound
    d2 = d * rng.uniform(0.2, 3.0, size=(len(d), 1, 1))
    tb2 = t_max_for_box(v, d2, lo, hi)
    t2 = np.where(np.isfinite(tb2), tb2, 10.0) * rng.choice([0.999, 1.0, 1.001], size=len(tb2))
    assert np.array_equal(box_within_reach(v, d2, lo, hi, t2), t2 <= tb2)
