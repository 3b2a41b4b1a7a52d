"""The per-frame plan: each leave-out path fires where it should, and the sampled valid ratio is right."""

import numpy as np

from c3rc_reflections.addon.core.c3rc import weld_vertex_normals
from c3rc_reflections.addon.core.frame import Reflector, Source, plan_frame, sample_valid_ratio
from c3rc_reflections.addon.core.kdtree import build_kdtree
from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.sampling import sample_mesh
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes

EYE = np.array([0.0, -5.0, 1.0])
PROJ = perspective(np.radians(40.0), 1.0, 0.1, 100.0)


def sphere():
    v, f = shapes.uv_sphere(1.0, 48, 24)
    return Reflector("sphere", v, f, weld_vertex_normals(v, f)[1])


def box_source(center=(1.6, -0.8, 0.3), n=3000):
    bv, bf = shapes.box((0.5, 0.5, 0.5))
    pts = sample_mesh(bv, bf, count=n, seed=3).positions
    tree = build_kdtree(pts, leaf_size=32)
    m = np.eye(4)
    m[:3, 3] = center
    return Source("box", tree, m, pts[tree.order]), pts[tree.order]


def test_leave_out_paths_fire_where_they_should():
    src, _ = box_source()
    full = plan_frame([sphere()], EYE, PROJ @ look_at(EYE, (0, 0, 0)), (256, 256), [src])
    s = full.stats.to_dict()
    assert s["skipped"]["backfacing"] > 0.3 * s["reflector_triangles"]  # the far side makes no camera
    assert s["skipped"]["off_screen"] == 0 and s["cameras"] > 0
    assert s["candidate_pairs"] > 0 and s["sources_untouched"] == 0
    aside = plan_frame([sphere()], EYE, PROJ @ look_at(EYE, (2.2, 0, 0)), (256, 256), [src])
    assert aside.stats.skipped["off_screen"] > 0  # half the sphere leaves the frame
    tiny = plan_frame([sphere()], EYE, PROJ @ look_at(EYE, (0, 0, 0)), (16, 16), [src])
    assert tiny.stats.skipped["small_footprint"] > 0 and tiny.stats.cameras < s["cameras"]
    far_src, _ = box_source(center=(0.0, 40.0, 0.0))  # behind the sphere, seen by no camera
    hidden = plan_frame([sphere()], EYE, PROJ @ look_at(EYE, (0, 0, 0)), (256, 256), [far_src])
    assert hidden.stats.sources_untouched == 1 and hidden.stats.candidate_pairs == 0
    pv, pf = shapes.plane(4.0, 3)
    plane = Reflector("plane", pv, pf, np.tile([0, 0, 1.0], (len(pv), 1)))
    flat = plan_frame(
        [plane], np.array([0, -4, 2.0]), PROJ @ look_at((0, -4, 2), (0, 0, 0)), (128, 128), [src]
    )
    assert flat.stats.planar_cameras == flat.stats.cameras > 0 and flat.stats.multi_cameras == 0


def test_sampled_valid_ratio_matches_the_exact_ratio_when_it_samples_everything():
    src, pts = box_source()
    plan = plan_frame([sphere()], EYE, PROJ @ look_at(EYE, (0, 0, 0)), (256, 256), [src])
    pairs = plan.sources[0]
    cam = np.repeat(pairs.cam, pairs.count)
    point = np.repeat(pairs.start - (np.cumsum(pairs.count) - pairs.count), pairs.count) + np.arange(
        pairs.n_candidate_points
    )
    world = pts[point].astype(np.float64) + src.matrix_world[:3, 3]
    from c3rc_reflections.addon.core.c3rc import make_c3rcs

    c32 = make_c3rcs(plan.cams.v.astype(np.float32), plan.cams.d.astype(np.float32), plan.cams.tri)
    exact = float(np.mean(project(c32, cam, world.astype(np.float32)).count > 0))
    est = sample_valid_ratio(plan, [pts], [src.matrix_world], EYE, samples=40_000)
    assert abs(est - exact) < 0.015  # about 6 standard deviations at 40k samples
    small = sample_valid_ratio(plan, [pts], [src.matrix_world], EYE, samples=1024, seed=1)
    assert abs(small - exact) < 0.06  # about 3 standard deviations at 1024 samples
    assert 0.0 < exact < 1.0


def test_multi_root_flag_is_kept_only_where_a_fold_can_reach_an_object():
    """Cameras whose view volume folds only beyond every diffuse object draw one root: and indeed no
    candidate point of theirs has a second valid projection (float64 brute force)."""
    from c3rc_reflections.addon.core.c3rc import make_c3rcs

    v, f = shapes.teapot_like()
    teapot = Reflector("teapot", v, f, weld_vertex_normals(v, f)[1])
    src, pts = box_source(center=(1.5, -1.3, -0.1), n=4000)
    eye = np.array([2.5, -5.5, 2.0])
    plan = plan_frame([teapot], eye, PROJ @ look_at(eye, (0, 0, 0)), (256, 256), [src])
    assert plan.stats.multi_cameras > 0 and plan.stats.multi_beyond_reach > 0
    pairs = plan.sources[0]
    cam = np.repeat(pairs.cam, pairs.count)
    idx = np.repeat(pairs.start - (np.cumsum(pairs.count) - pairs.count), pairs.count) + np.arange(
        pairs.count.sum()
    )
    single = ~plan.multi[cam] & ~plan.planar[cam]
    world = pts[idx] + src.matrix_world[:3, 3]
    res = project(make_c3rcs(plan.cams.v, plan.cams.d), cam[single], world[single])
    assert single.sum() > 1000 and res.count.max() <= 1


def test_the_valid_ratio_is_sampled_only_when_the_statistics_are_read():
    from dataclasses import replace

    from c3rc_reflections.addon.core.stats import FrameStats

    calls = []
    s = FrameStats(valid_ratio_source=lambda: calls.append(1) or 0.25)
    copy = replace(s)  # the renderer's per-frame copy of the plan's statistics
    assert calls == []
    d = copy.to_dict()
    assert d["valid_ratio"] == 0.25 and "valid_ratio_source" not in d and calls == [1]
    assert copy.to_dict()["valid_ratio"] == 0.25 and calls == [1]  # once per copy


def test_thinned_counts_hold_every_sample_the_forward_phase_keeps():
    from c3rc_reflections.addon.core.frame import MIN_KEPT, thinned_counts

    rng = np.random.default_rng(4)
    count = rng.integers(1, 65, 5000)
    bound = rng.uniform(0.0, 1.2, 5000)  # the spacing on screen's bound, px
    bound[:50] = np.inf
    thin = 0.5
    kept = thinned_counts(count, bound, thin)
    assert np.all((kept >= 1) & (kept <= count))
    assert np.all(kept[:50] == count[:50])  # unbounded: all of them
    assert np.all(kept[bound >= thin] == count[bound >= thin])
    assert kept.sum() < 0.9 * count.sum()
    assert np.all(kept >= np.minimum(count, MIN_KEPT))
    # forward_project keeps rank r of a sample of screen area a <= bound^2 if r < max(ceil(count a /
    # thin^2), min(count, MIN_KEPT)): every such rank lies in the prefix.
    area = bound**2 * rng.uniform(0.0, 1.0, 5000)
    last = np.maximum(np.ceil(count * np.minimum(area / thin**2, 1.0)), np.minimum(count, MIN_KEPT)) - 1
    assert np.all(last < kept)


def test_a_minified_leaf_draws_a_prefix_of_its_points():
    src, _ = box_source(center=(4.0, -1.5, 0.3), n=60000)  # dense, and far from the mirror
    vp = PROJ @ look_at(EYE, (0, 0, 0))
    # A fine level of detail, so that leaves (not only their representatives) are drawn.
    full = plan_frame([sphere()], EYE, vp, (128, 128), [src], lod_px=0.05)
    thin = plan_frame([sphere()], EYE, vp, (128, 128), [src], lod_px=0.05, thin_px=0.5)
    a, b = full.sources[0], thin.sources[0]
    assert np.array_equal(a.cam, b.cam) and np.array_equal(a.start, b.start)
    assert np.array_equal(b.leaf_count, a.count)  # what culling kept is unchanged
    assert np.all(b.count <= b.leaf_count) and np.any(b.count < b.leaf_count)
    assert thin.stats.thinned_points == int(a.count.sum() - b.count.sum()) > 0
