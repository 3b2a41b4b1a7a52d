"""The backward phase on the GPU (gpu/cull.py) against the numpy reference (core/culling.py) and a
brute-force projection, on the teapot + bunny stand-ins (generated: every clone runs it)."""

import numpy as np
import pytest

from c3rc_reflections.addon.core.projection import project_all
from c3rc_reflections.addon.dev import bench, bench_core

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def plans(gpu_info):
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 culls in numpy only (its compute images store one channel)")
    scene = bench_core.bench_scene(None, points=8000)
    inputs, _ = bench._frame_inputs(scene, scene["points"])
    inputs.lod_px = bench.DEFAULT_LOD_PX
    out = {}
    for path in ("numpy", "gpu"):
        # The vertex path draws the teapot's own points (the compute path traces its second hits
        # instead), so its plan culls them too.
        r = ReflectionRenderer(cull_path=path, forward_path="vertex")
        plan, _ = r.plan(inputs)
        out[path] = (plan, r.frame_sources(inputs))
        assert plan.stats.cull_path == path
    return out


@pytest.fixture(scope="module")
def faced(gpu_info):
    """The same frame with the bunny's normals and its back faces culled, as in a Blender scene: a plan
    per culling path, and the GPU's without the normal cones (what it kept before they culled it)."""
    from c3rc_reflections.addon.core import frame
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 culls in numpy only (its compute images store one channel)")
    scene = bench_core.bench_scene(None, points=8000)
    inputs, _ = bench._frame_inputs(scene, scene["points"], normals=scene["normals"])
    inputs.lod_px = bench.DEFAULT_LOD_PX
    assert inputs.cull_backfacing_points
    out = {}
    for path in ("numpy", "gpu"):
        r = ReflectionRenderer(cull_path=path, forward_path="vertex")
        out[path] = (r.plan(inputs)[0], r.frame_sources(inputs))
    with pytest.MonkeyPatch.context() as mp:
        cones = frame.Source.node_cones
        mp.setattr(frame.Source, "node_cones", lambda s, cull_backfacing=False: cones(s, s.mirror == 1))
        r = ReflectionRenderer(cull_path="gpu", forward_path="vertex")
        out["gpu, no cones"] = (r.plan(inputs)[0], r.frame_sources(inputs))
    return out


def _covered(pairs, tree, n_cams):
    """(cameras, points) bool: the points each camera's candidates hold, leaves and representatives
    (a thinned leaf's whole range: what culling kept, before the forward phase thins it)."""
    cov = np.zeros((n_cams, tree.n_points), bool)
    rep = pairs.start >= tree.n_points  # a representative of node start - n_points
    node = pairs.start[rep] - tree.n_points
    leaf_count = pairs.count if pairs.leaf_count is None else pairs.leaf_count
    starts = np.r_[pairs.start[~rep], tree.node_start[node]]
    counts = np.r_[leaf_count[~rep], tree.node_count[node]]
    cams = np.r_[pairs.cam[~rep], pairs.cam[rep]]
    owner = np.repeat(np.arange(len(starts)), counts)
    pts = np.repeat(starts - (np.cumsum(counts) - counts), counts) + np.arange(int(counts.sum()))
    cov[cams[owner], pts] = True
    return cov


def test_gpu_culling_keeps_what_numpy_keeps(plans):
    (pn, sn), (pg, sg) = plans["numpy"], plans["gpu"]
    assert np.array_equal(pn.cams.v, pg.cams.v)
    assert len(sn) == len(sg) == 2  # the bunny stand-in, and the teapot's own points
    for a, b, src in zip(pn.sources, pg.sources, sn, strict=True):
        ca, cb = _covered(a, src.tree, pn.cams.count), _covered(b, src.tree, pn.cams.count)
        assert ca.sum() > 1000
        assert not np.any(ca & ~cb), src.name  # every point numpy keeps for a camera, the GPU keeps
        # Its float32 tests are widened by their rounding: a few more, never many.
        assert cb.sum() <= 1.01 * ca.sum() + 64
        # The same split into leaves and representatives (level of detail) up to a few pairs.
        assert abs(b.n_representatives - a.n_representatives) <= 0.01 * a.n_representatives + 4


def test_gpu_thinning_keeps_at_least_what_numpy_keeps(plans):
    # The GPU's leaf magnification bounds are float32 roundings up of numpy's: thinning by them keeps
    # a prefix at least as long for every pair both keep.
    (pn, _), (pg, _) = plans["numpy"], plans["gpu"]
    a, b = pn.sources[0], pg.sources[0]
    assert pn.stats.thinned_points > 0 and pg.stats.thinned_points > 0
    ka = {(c, s): n for c, s, n in zip(a.cam.tolist(), a.start.tolist(), a.count.tolist(), strict=True)}
    common = [
        (n, ka[(c, s)])
        for c, s, n in zip(b.cam.tolist(), b.start.tolist(), b.count.tolist(), strict=True)
        if (c, s) in ka
    ]
    assert len(common) > 0.9 * len(ka)
    gpu_n, ref_n = np.array(common).T
    assert np.all(gpu_n >= ref_n)
    assert gpu_n.sum() <= 1.01 * ref_n.sum() + 64


def test_gpu_culling_loses_no_valid_projection(plans):
    plan, sources = plans["gpu"]
    src = sources[0]  # the diffuse object: every valid projection must stay a candidate
    assert not src.mirror
    rng = np.random.default_rng(0)
    # Cameras at random, and as many among those that see the object (where losses would show).
    seeing = np.unique(plan.sources[0].cam)
    cams = np.unique(np.r_[rng.choice(plan.cams.count, 300, replace=False), rng.choice(seeing, 300)])
    pts = np.sort(rng.choice(src.tree.n_points, 1000, replace=False))
    world = src.positions[pts] @ src.matrix_world[:3, :3].T + src.matrix_world[:3, 3]
    valid = project_all(plan.cams.subset(cams), world).valid.any(axis=2)
    assert valid.sum() > 500
    cov = _covered(plan.sources[0], src.tree, plan.cams.count)[cams][:, pts]
    assert not np.any(valid & ~cov)


def test_gpu_culling_of_the_mirrors_own_points_loses_nothing_that_shows(plans):
    # A reflector's own points are culled from the self gap on, with both facing tests (core/facing.py):
    # every projection the forward phase keeps (valid, beyond the gap, facing its base point) stays.
    from c3rc_reflections.addon.core.contract import self_gap

    plan, sources = plans["gpu"]
    k, src = next((i, s) for i, s in enumerate(sources) if s.mirror == 1)
    rng = np.random.default_rng(3)
    cams = np.unique(
        np.r_[rng.choice(plan.cams.count, 300, replace=False), rng.choice(plan.sources[k].cam, 300)]
    )
    sub = plan.cams.subset(cams)
    r = project_all(sub, src.positions)  # the mirror's own points are in world space
    x = np.asarray(src.positions)[None, :, None, :] - r.position
    front = np.sum(np.asarray(src.normals)[None, :, None, :] * x, axis=-1) <= 0.0
    beyond = np.linalg.norm(x, axis=-1) >= self_gap(sub.L, src.world_spacing)[:, None, None]
    shows = (r.valid & front & beyond).any(axis=2)
    assert shows.sum() > 200
    cov = _covered(plan.sources[k], src.tree, plan.cams.count)[cams]
    assert not np.any(shows & ~cov)


@pytest.mark.parametrize("path", ["numpy", "gpu"])
def test_culling_back_faces_loses_no_projection_that_shows(faced, path):
    # Where back faces are culled, the forward phase draws a diffuse point through a camera only at a
    # valid projection whose point faces its base point: every such one stays a candidate.
    plan, sources = faced[path]
    src = sources[0]
    assert not src.mirror and src.normals is not None
    rng = np.random.default_rng(5)
    seeing = np.unique(faced["gpu, no cones"][0].sources[0].cam)
    cams = np.unique(np.r_[rng.choice(plan.cams.count, 300, replace=False), rng.choice(seeing, 300)])
    pts = np.sort(rng.choice(src.tree.n_points, 1500, replace=False))
    world = src.positions[pts] @ src.matrix_world[:3, :3].T + src.matrix_world[:3, 3]
    r = project_all(plan.cams.subset(cams), world)
    n = np.asarray(src.normals)[pts] @ src.matrix_world[:3, :3].T
    front = np.sum(n[None, :, None, :] * (world[None, :, None, :] - r.position), axis=-1) <= 0.0
    shows = (r.valid & front).any(axis=2)
    assert shows.sum() > 300
    cov = _covered(plan.sources[0], src.tree, plan.cams.count)[cams][:, pts]
    assert not np.any(shows & ~cov)
    # ... and the pairs whose every point faces away are gone: a good share of the bunny's.
    before = faced["gpu, no cones"][0].sources[0]
    assert plan.sources[0].n_candidate_points <= 0.9 * before.n_candidate_points


def test_gpu_culling_renders_the_same_frame(plans, gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    scene = bench_core.bench_scene(None, points=8000)
    inputs, _ = bench._frame_inputs(scene, scene["points"])
    inputs.viewport = (160, 160)
    images = {}
    for path in ("numpy", "gpu"):
        r = ReflectionRenderer(cull_path=path)
        out = r.render(inputs)
        assert out["stats"].cull_path == path
        images[path] = out["image"]
        r.free()
    diff = np.abs(images["numpy"] - images["gpu"]).max(axis=-1)
    assert np.count_nonzero(diff > 1e-3) <= 2  # the few extra candidates may add a splat, nothing more


def test_slabs_draw_the_same_frame_from_fewer_candidates(gpu_info, monkeypatch):
    """A box seen through a concave bowl's focus: the slab hulls (core/slabs.py) drop a third of the
    candidate points on the GPU, none of which had a valid projection, so the frame is the same,
    bit for bit."""
    import scenes_numpy as S

    from c3rc_reflections.addon.core import slabs
    from c3rc_reflections.addon.core.c3rc import weld_vertex_normals
    from c3rc_reflections.addon.dev import shapes
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    v, f = shapes.bowl(2.0, 24, 8, 60.0)
    bv, bf = shapes.box((0.5, 0.5, 0.5))
    box = S.source("box", bv, bf, (0.8, 0.3, 0.1), 20000, S.translation(0.0, 1.5, 1.5))
    inp = S.inputs((v, f, weld_vertex_normals(v, f)[1]), [(box, (bv, bf))], eye=(0.5, -3.0, 3.5),
                   target=(0.0, 0.0, 0.5), size=(160, 160), background=(0.2, 0.4, 0.9))  # fmt: skip
    out = {}
    for on in (True, False):
        monkeypatch.setattr(slabs, "ENABLED", on)
        r = ReflectionRenderer()
        out[on] = r.render(inp, aov=True)
        r.free()
    with_slabs, without = out[True]["stats"], out[False]["stats"]
    assert with_slabs.cull_path == "gpu" or not _compute()
    assert with_slabs.slab_dropped_pairs > 100 and without.slab_dropped_pairs == 0
    assert with_slabs.candidate_points < 0.8 * without.candidate_points
    shown = np.isfinite(out[False]["position"][..., 0])
    assert shown.sum() > 200  # the box shows in the bowl
    assert np.array_equal(np.isfinite(out[True]["position"][..., 0]), shown)
    assert np.array_equal(out[True]["image"], out[False]["image"])


def _compute():
    from c3rc_reflections.addon.gpu.compute_forward import supported

    return supported()


@pytest.mark.parametrize("forward_path", ["compute", "vertex"])
def test_culling_back_faces_draws_the_same_frame_from_fewer_candidates(gpu_info, monkeypatch, forward_path):
    """A box and a sphere mirror with the box's back faces culled (a Blender scene's default): the
    normal cones drop the pairs whose every point faces away, about half of them, and the frame is
    the same, bit for bit, as each of those projections was dropped one by one before."""
    import scenes_numpy as S

    from c3rc_reflections.addon.core import frame
    from c3rc_reflections.addon.dev import shapes
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if forward_path == "compute" and not _compute():
        pytest.skip("Blender 4.5 has no compute forward phase")
    bv, bf = shapes.box((0.5, 0.4, 0.6))
    box = S.source("box", bv, bf, (0.8, 0.3, 0.1), 20000, S.translation(1.3, -0.6, 0.3))
    inp = S.inputs(S.sphere_reflector(1.0, 64, 32), [(box, (bv, bf))], eye=(0.0, -4.0, 0.8),
                   target=(0.3, 0.0, 0.0), size=(192, 192), background=(0.2, 0.4, 0.9),
                   cull_backfacing_points=True)  # fmt: skip
    cones = frame.Source.node_cones
    out = {}
    for on in (True, False):
        if not on:  # as before: cones for a mirror's own points only
            monkeypatch.setattr(frame.Source, "node_cones", lambda s, cull_backfacing=False: cones(s, False))
        box.lod_cache.clear()
        r = ReflectionRenderer(forward_path=forward_path)
        out[on] = r.render(inp, aov=True)
        r.free()
    faced, before = out[True]["stats"], out[False]["stats"]
    assert faced.candidate_points < 0.7 * before.candidate_points
    shown = np.isfinite(out[False]["position"][..., 0])
    assert shown.sum() > 200  # the box shows in the sphere
    assert np.array_equal(np.isfinite(out[True]["position"][..., 0]), shown)
    assert np.array_equal(out[True]["image"], out[False]["image"])
