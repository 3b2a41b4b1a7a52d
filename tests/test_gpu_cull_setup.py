"""The GPU culling's per-camera part (cull_setup.comp.glsl: bounds, hull planes, the root box's bound on
the rays) against the float64 reference (core/culling.py) on stiff cameras: diverging, near-parallel,
rays that are never bounded, and a scene far from the origin. The GPU must keep every (camera, leaf)
pair the reference keeps, and not many more."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.culling import cull, t_max_for_box
from c3rc_reflections.addon.core.kdtree import build_kdtree

pytestmark = pytest.mark.gpu


def _cameras(rng: np.random.Generator, n: int, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """Small base triangles on a unit sphere, rays leaving it around the outward normal; ``spread``:
    how far the three rays of a camera differ."""
    centre = rng.normal(size=(n, 3))
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    v = centre[:, None, :] + 0.05 * rng.normal(size=(n, 3, 3))
    d = centre[:, None, :] + 0.5 * rng.normal(size=(n, 1, 3)) + spread * rng.normal(size=(n, 3, 3))
    return v, d / np.linalg.norm(d, axis=2, keepdims=True)


def _pairs(res) -> set[tuple[int, int]]:
    return set(zip(res.cam.tolist(), res.leaf.tolist(), strict=True))


def _needs_compute():
    from c3rc_reflections.addon.gpu.compute_forward import supported

    if not supported():
        pytest.skip("Blender 4.5 culls in numpy only (its compute images store one channel)")


def _gpu_cull(tree, v, d, t_box=None):
    """The GPU's culling with the reference's tests (``cull``: one hull a camera, no slabs)."""
    from c3rc_reflections.addon.gpu.cull import gpu_cull

    _needs_compute()
    return gpu_cull(tree, v, d, t_box=t_box, slabs=False)


@pytest.mark.parametrize("offset", [0.0, 1e3, 1e5])
@pytest.mark.parametrize("spread", [0.2, 1e-6])  # diverging, and near-parallel rays
def test_gpu_setup_keeps_what_the_reference_keeps(gpu_info, offset, spread):
    rng = np.random.default_rng(7)
    o = np.array([offset, -0.5 * offset, 0.25 * offset])
    pts = rng.uniform(-3.0, 3.0, size=(20_000, 3))
    pts = pts[np.linalg.norm(pts, axis=1) > 1.2] + o  # around the unit sphere the cameras sit on
    tree = build_kdtree(pts.astype(np.float32))
    v, d = _cameras(rng, 600, spread)
    v = v + o
    ref = cull(tree, v, d)
    assert len(ref) > 2000
    # The setup computes the root box's bound on the rays itself, or takes the CPU's.
    for t_box in (None, t_max_for_box(v, d, tree.node_lo[0], tree.node_hi[0])):
        gpu = _gpu_cull(tree, v, d, t_box)
        missing = _pairs(ref) - _pairs(gpu)
        assert not missing, f"{len(missing)} pairs lost, e.g. {sorted(missing)[:3]}"
        # Not many more. At 1e5 from the origin float32 coordinates are 0.008 apart and the level
        # test's rounding slack about 0.2 units, against cameras 0.05 across: measured 1.45-1.5x the
        # reference's pairs there (2.1x before the setup moved to the GPU, with its float64 planes).
        assert len(gpu) <= (1.02 * len(ref) + 32 if offset < 1e4 else 1.6 * len(ref))
        assert gpu.stats["levels"][0]["passed"] == ref.stats["levels"][0]["passed"]


def test_gpu_setup_keeps_everything_for_unbounded_cameras(gpu_info):
    """Rays around the origin's direction (the direction triangle holds 0) cannot be bounded: the
    reference keeps every leaf for them, and so must the GPU."""
    rng = np.random.default_rng(3)
    tree = build_kdtree(rng.uniform(-2.0, 2.0, size=(5000, 3)).astype(np.float32))
    v, d = _cameras(rng, 40, 0.2)
    d[:5] = [[1.0, 0.0, 0.0], [-0.5, 0.8, 0.0], [-0.5, -0.8, 0.0]]  # centroid 0
    ref = cull(tree, v, d)
    gpu = _gpu_cull(tree, v, d)
    assert ref.stats["unbounded_cameras"] == gpu.stats["unbounded_cameras"] == 5
    leaves = np.flatnonzero(tree.node_child_count == 0)
    for cam in range(5):
        assert np.array_equal(np.sort(gpu.leaf[gpu.cam == cam]), leaves)
    assert not _pairs(ref) - _pairs(gpu)


@pytest.mark.parametrize("spread", [0.2, 0.02, 1e-6])
def test_gpu_lod_bounds_match_the_reference(gpu_info, spread):
    """The level of detail's binned magnification bounds (cull_lod_bounds.glsl) against
    ``lod.camera_bounds`` in float64: the same terms, the same bins at infinity (folds), and every
    finite bound at least the reference's (up to float32 rounding) and rarely much above it."""
    from c3rc_reflections.addon.core.lod import camera_bounds
    from c3rc_reflections.addon.gpu.cull import LOD_TEXELS, lod_rows, setup_tables

    _needs_compute()
    rng = np.random.default_rng(11)
    pts = rng.uniform(-3.0, 3.0, size=(20_000, 3))
    tree = build_kdtree(pts[np.linalg.norm(pts, axis=1) > 1.2].astype(np.float32))
    v, d = _cameras(rng, 600, spread)
    ppb = rng.uniform(10.0, 100.0, len(v))
    ppb[:10] = np.inf  # base triangles reaching behind the eye
    gpu = setup_tables(tree, v, d, ppb)
    live = gpu["live"]
    assert len(live) > 500
    bounds = camera_bounds(v[live], d[live], ppb[live], tree.node_lo[0], tree.node_hi[0])
    ref = lod_rows(bounds, len(v), live)[live]
    got = gpu["lod"][live]
    assert got.shape[1] == LOD_TEXELS
    # u, u_min; u_max, b_min, b_max, pixels; t0, scale, log ratio.
    np.testing.assert_allclose(got[:, :3], ref[:, :3], rtol=1e-4, atol=1e-5)
    table_ref = ref[:, 3:].reshape(len(live), -1)[:, :80]
    table_got = got[:, 3:].reshape(len(live), -1)[:, :80]
    assert np.array_equal(np.isinf(table_ref), np.isinf(table_got))
    assert np.isinf(table_got).any() and np.isfinite(table_got).mean() > 0.7
    fin = np.isfinite(table_ref)
    ratio = table_got[fin] / table_ref[fin]
    assert ratio.min() >= 1.0 - 2e-5
    assert np.median(ratio) <= 1.001 and np.percentile(ratio, 99) <= 1.01


def test_gpu_slabs_keep_what_the_reference_slabs_keep(gpu_info):
    """Rays that cross (a concave mirror's): both cullers also test each leaf against the hulls of
    the view volume's slabs (core/slabs.py) and drop far more; the GPU keeps every pair numpy's
    filter keeps, not many more, and every valid projection (float64 brute force)."""
    from c3rc_reflections.addon.core.c3rc import make_c3rcs
    from c3rc_reflections.addon.core.projection import project_all
    from c3rc_reflections.addon.core.slabs import MAX_SLABS, filter_leaf_pairs
    from c3rc_reflections.addon.gpu.cull import SLAB_TEXELS, WIDTH, CullLists, gpu_cull

    _needs_compute()
    rng = np.random.default_rng(5)
    pts = rng.uniform(-3.0, 3.0, size=(20_000, 3))
    tree = build_kdtree(pts.astype(np.float32))
    # Base triangles on the unit sphere, rays aimed through a point near the centre: they cross there.
    v, _ = _cameras(rng, 400, 0.0)
    aim = 0.3 * rng.normal(size=(400, 1, 3)) + 0.02 * rng.normal(size=(400, 3, 3))
    d = aim - v
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    whole = cull(tree, v, d)
    lo, hi = tree.node_lo, tree.node_hi
    ref = filter_leaf_pairs(whole, lo[0], hi[0], lo, hi, v, d)
    lists = CullLists()
    gpu = gpu_cull(tree, v, d, lists=lists)
    # Only cameras with a turn-over or a waist store slabs (up to MAX_SLABS hulls each).
    assert lists.rows("slab_img") * WIDTH >= 300 * SLAB_TEXELS * MAX_SLABS
    spread, _ = _cameras(rng, 400, 0.0)  # rays from the centre through each vertex: they only diverge
    diverging = CullLists()
    gpu_cull(tree, spread, spread / np.linalg.norm(spread, axis=2, keepdims=True), lists=diverging)
    assert diverging.rows("slab_img") == 1
    # Measured: numpy drops 1,624 of 7,534 leaf pairs, the GPU 1,626.
    assert ref.stats["slab_dropped"] > 0.15 * len(whole), (ref.stats["slab_dropped"], len(whole))
    missing = _pairs(ref) - _pairs(gpu)
    assert not missing, f"{len(missing)} pairs lost, e.g. {sorted(missing)[:3]}"
    assert gpu.stats["slab_dropped"] > 0.9 * ref.stats["slab_dropped"]
    assert len(gpu) <= 1.02 * len(ref) + 32
    # Every valid projection of a sample of points stays a candidate of its camera.
    leaves = np.flatnonzero(tree.node_child_count == 0)
    leaves = leaves[np.argsort(tree.node_start[leaves])]
    leaf_of = np.repeat(leaves, tree.node_count[leaves])  # tree position -> leaf
    sample = rng.choice(tree.n_points, 5000, replace=False)
    world = pts[tree.order][sample]
    valid = project_all(make_c3rcs(v, d, dtype=np.float64), world).valid.any(axis=2)  # (cams, sample)
    cam_i, pt_i = np.nonzero(valid)
    assert len(cam_i) > 300
    kept = _pairs(gpu)
    lost = [
        (c, p)
        for c, p in zip(cam_i.tolist(), leaf_of[sample][pt_i].tolist(), strict=True)
        if (c, p) not in kept
    ]
    assert not lost, f"{len(lost)} valid projections lost"
