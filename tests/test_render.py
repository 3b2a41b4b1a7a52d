"""The GPU forward phase and compositing, checked against exact references on Mesa llvmpipe."""

from dataclasses import replace

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.projection import project
from c3rc_reflections.addon.core.views import to_pixels
from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.dev.oracle import sphere_reflection_points
from c3rc_reflections.addon.dev.splat import reference_projections, splat

pytestmark = pytest.mark.gpu


@pytest.fixture
def renderer(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer()
    yield r
    r.free()


def shown(out):
    aov = out["position"]
    mask = np.isfinite(aov[..., 0])
    rows, cols = np.nonzero(mask)
    return aov[mask].astype(np.float64), np.stack([cols + 0.5, rows + 0.5], 1)


BOX = shapes.box((0.5, 0.5, 0.5))
BOX_AT = np.array([1.3, -0.6, 0.3])


def sphere_scene(splat_px=1.0, **kw):
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 80000, S.translation(*BOX_AT))
    return S.inputs(
        S.sphere_reflector(), [(src, BOX)], eye=(0, -4, 0.8), target=(0.3, 0, 0), splat_px=splat_px, **kw
    )


def test_planar_mirror_matches_the_analytic_mirror_image(renderer):
    src = S.source("box", *shapes.box((0.6, 0.6, 0.6)), (0.9, 0.1, 0.1), 60000, S.translation(0, 0.5, 0.6))
    inp = S.inputs(
        S.plane_reflector(), [(src, shapes.box((0.6, 0.6, 0.6)))], eye=(0, -4, 2), target=(0, 0.3, 0.2),
        splat_px=1.0, hole_radius=0,
    )  # fmt: skip
    out = renderer.render(inp, aov=True)
    assert out["stats"].planar_cameras == out["stats"].cameras > 0  # the closed-form pinhole path
    P, centre = shown(out)
    assert len(P) > 1000
    mirrored = P * [1, 1, -1]  # the plane is z = 0
    err = np.linalg.norm(to_pixels(mirrored, inp.view_proj, inp.viewport) - centre, axis=1)
    assert err.max() <= 1.0, err.max()


def test_sphere_mirror_matches_alhazen_within_a_pixel_without_holes(renderer):
    inp = sphere_scene(background=(0.0, 0.0, 1.0))
    out = renderer.render(inp, aov=True)
    P, centre = shown(out)
    X, ok = sphere_reflection_points(np.zeros(3), 1.0, inp.eye, P)
    assert ok.all()
    err = np.linalg.norm(to_pixels(X, inp.view_proj, inp.viewport) - centre, axis=1)
    assert np.median(err) <= 1.0 and np.percentile(err, 95) <= 1.0, (np.median(err), np.percentile(err, 95))
    expected = raytrace.sphere_reflection_hits(inp.view_proj, inp.viewport, np.zeros(3), 1.0, BOX_AT - 0.25,
                                               BOX_AT + 0.25)  # fmt: skip
    assert expected.sum() > 300
    green = out["image"][..., 2] < 0.5  # the environment is pure blue
    holes = expected & ~green
    assert holes.sum() < 0.01 * expected.sum()


def test_gpu_projections_match_the_numpy_reference(gpu_info):
    """The vertex path against its numpy model (core-accurate projections, fixed square splats, the
    nearest point wins); the compute path has its own accuracy tests below."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    renderer = ReflectionRenderer(forward_path="vertex")
    inp = sphere_scene()
    out = renderer.render(inp, aov=True)
    plan, reused = renderer.plan(inp)
    assert reused  # same inputs: the previous frame's candidates are reused
    ref = reference_projections(
        plan, [(s.tree, s.drawable()[0], s.matrix_world) for s in inp.sources], inp.eye
    )
    img = splat(ref["P"], ref["B"], inp.view_proj, inp.viewport)
    gpu_mask = np.isfinite(out["position"][..., 0])
    np_mask = np.isfinite(img[..., 0])
    both = gpu_mask & np_mask
    assert both.sum() >= 0.98 * max(gpu_mask.sum(), np_mask.sum())
    diff = np.linalg.norm(out["position"][both] - img[both], axis=1)
    assert np.median(diff) < 1e-4  # the same winning point at (nearly) every pixel
    renderer.free()


def test_concave_reflector_shows_multiple_projections(path_renderer):
    renderer = path_renderer
    # A small cube in the bowl's quasi-convergence region, where single cameras fold over themselves.
    cube = shapes.box((0.2, 0.2, 0.2))
    src = S.source("cube", *cube, (0.9, 0.4, 0.05), 20000, S.translation(0.1, 0.7, 1.5))
    refl = S.bowl_reflector()
    kw = dict(eye=(0, -3, 4.5), target=(0, 0, 0.6), splat_px=1.0, hole_radius=0)
    inp = S.inputs(refl, [(src, cube)], multiple_projections=True, **kw)
    on = renderer.render(inp, aov=True)
    assert on["stats"].multi_cameras > 0
    plan, _ = renderer.plan(S.inputs(refl, [(src, cube)], multiple_projections=True, **kw))
    pairs = plan.sources[0]
    n, cnt = pairs.n_multi, pairs.count[: pairs.n_multi]
    cam = np.repeat(pairs.cam[:n], cnt)
    point = np.repeat(pairs.start[:n] - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    world = src.drawable()[0][point] @ src.matrix_world[:3, :3].T + src.matrix_world[:3, 3]
    assert project(plan.cams, cam, world).count.max() >= 2  # one camera sees one point twice
    off = renderer.render(S.inputs(refl, [(src, cube)], multiple_projections=False, **kw), aov=True)
    on_px, off_px = np.isfinite(on["position"][..., 0]), np.isfinite(off["position"][..., 0])
    assert (off_px & ~on_px).sum() <= 0.01 * off_px.sum()
    # Where the second projections change the frame (a pixel only they fill, or a nearer point than the
    # first root's magnified splat), they show the exact reflection better. The compute path's splats
    # grow with the magnification, so there they change points more than coverage: measured 29 pixels
    # filled and 212 changed, 72 % of them better; the vertex path fills 6 pixels and moves 3, all better.
    exact, _ = raytrace.cap_reflection_points(inp.view_proj, inp.viewport, 2.0, 60.0, (0.0, 0.6, 1.4),
                                              (0.2, 0.8, 1.6))  # fmt: skip
    e_on = np.linalg.norm(on["position"] - exact, axis=-1)
    e_off = np.linalg.norm(off["position"] - exact, axis=-1)
    filled = on_px & ~off_px & np.isfinite(exact[..., 0])
    moved = on_px & off_px & (np.linalg.norm(on["position"] - off["position"], axis=-1) > 0.01)
    better = filled.sum() + (moved & (e_on < e_off)).sum()
    assert filled.sum() + moved.sum() >= 5, (filled.sum(), moved.sum())
    assert better >= 0.6 * (filled.sum() + moved.sum()), (better, filled.sum(), moved.sum())


def test_object_intersecting_the_reflector_reflects_up_to_the_contact(renderer):
    ring = shapes.torus(0.5, 0.15, 64, 16)
    ring = (ring[0][:, [0, 2, 1]], ring[1])
    src = S.source("ring", *ring, (0.9, 0.75, 0.1), 80000, S.translation(0.9, -0.5, 0.0))
    inp = S.inputs(S.sphere_reflector(), [(src, ring)], eye=(0, -4.5, 1.2), target=(0, 0, 0), splat_px=1.0,
                   hole_radius=0)  # fmt: skip
    out = renderer.render(inp, aov=True)
    P, centre = shown(out)
    r = np.linalg.norm(P, axis=1)
    assert r.min() >= 1.0 - 2e-3  # no point inside the mirror is shown
    assert r.min() < 1.02  # reflections reach the contact
    X, ok = sphere_reflection_points(np.zeros(3), 1.0, inp.eye, P)
    near = ok & (r < 1.1)
    assert near.sum() > 20
    err = np.linalg.norm(to_pixels(X[near], inp.view_proj, inp.viewport) - centre[near], axis=1)
    assert np.median(err) <= 1.0


def test_push_back_keeps_the_point_nearest_the_reflector(renderer):
    box = shapes.box((0.6, 0.6, 0.3))
    near_src = S.source("near", *box, (1.0, 0.0, 0.0), 40000, S.translation(0, 0.4, 0.4))
    # Higher and further back: its mirror image lies behind the near box's image along the view rays.
    far_src = S.source("far", *box, (0.0, 0.0, 1.0), 40000, S.translation(0, 1.5, 1.2))
    kw = dict(eye=(0, -4, 2.5), target=(0, 0.3, 0.0), splat_px=1.0, hole_radius=0)
    refl = S.plane_reflector()
    alone_near = renderer.render(S.inputs(refl, [(near_src, box)], **kw), aov=True)["position"]
    alone_far = renderer.render(S.inputs(refl, [(far_src, box)], **kw), aov=True)["position"]
    overlap = np.isfinite(alone_near[..., 0]) & np.isfinite(alone_far[..., 0])
    assert overlap.sum() > 100
    both = renderer.render(S.inputs(refl, [(far_src, box), (near_src, box)], **kw), aov=True)["position"]
    assert np.all(both[overlap][:, 2] < 0.8)  # every contested pixel shows the box nearer the mirror


def test_rigid_moves_reuse_the_uploaded_points(renderer):
    inp = sphere_scene()
    renderer.render(inp)
    uploads = renderer.uploads
    inp.sources[0].matrix_world = S.translation(*(BOX_AT + [0.1, 0.0, 0.0]))
    out = renderer.render(inp)
    assert renderer.uploads == uploads  # object space buffers stay on the GPU
    assert out["stats"].leave_out["reused_candidates"] is False  # but the frame was planned anew


def test_a_forgotten_plan_is_made_again_with_nothing_uploaded(renderer):
    """What ``c3rc bench`` and ``c3rc compare`` time as a camera move: the frame plans again (its
    construction and culling run), the GPU keeps what it holds, and the image is the same."""
    inp = sphere_scene()
    inp.reflectors[0].key = ("R", 1)
    first = renderer.render(inp)
    assert renderer.render(inp)["stats"].leave_out["reused_candidates"]
    uploads, builds = renderer.uploads, renderer.batch_builds
    renderer.forget_plan()
    again = renderer.render(inp)
    assert again["stats"].leave_out["reused_candidates"] is False
    assert again["stats"].times_ms["culling"] > 0.0
    assert (renderer.uploads, renderer.batch_builds) == (uploads, builds)
    assert np.array_equal(again["image"], first["image"])


def test_keyed_meshes_and_the_environment_upload_once(renderer):
    env = np.ones((8, 16, 4), np.float32)
    inp = sphere_scene(environment=env)
    inp.reflectors[0].key = ("R", 1)
    inp.occluders = [S.Occluder(o.vertices, o.faces, ("occ", i)) for i, o in enumerate(inp.occluders)]
    inp.environment_key = "env"
    renderer.render(inp)
    builds, env_tex = renderer.batch_builds, renderer._env[1]
    assert builds >= 3  # the reflector for compositing and as an occluder, the box
    renderer.render(inp)
    assert renderer.batch_builds == builds and renderer._env[1] is env_tex  # nothing changed: no upload
    inp.reflectors[0].key = ("R", 2)  # e.g. the mirror moved
    renderer.render(inp)
    assert renderer.batch_builds > builds


def test_gpu_budget_gives_a_clear_error(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import BudgetError, ReflectionRenderer

    r = ReflectionRenderer(budget_mb=0.5)
    with pytest.raises(BudgetError, match="budget"):
        r.render(sphere_scene())
    r.free()


def test_the_composite_is_compiled_for_what_the_frame_shows(renderer):
    from c3rc_reflections import gpu_shaders
    from c3rc_reflections.addon.core.color import linear_to_srgb

    names = {
        gpu_shaders.composite_name(o, e, d, f, g)
        for o in gpu_shaders.COMPOSITE_OUTPUTS
        for e in (False, True)
        for d in (False, True)
        for f in (False, True)
        for g in (False, True)
    }
    assert len(names) == 48 and names <= set(gpu_shaders.SPECS)
    assert all(n.isidentifier() for n in names)  # it names the shader's GLSL interface
    view = dict(gpu_shaders.SPECS[gpu_shaders.composite_name("view", True, True, rough=True)].defines)
    assert view == {
        "C3RC_OUTPUT": "2",
        "C3RC_ENV_IMAGE": "1",
        "C3RC_DIELECTRIC": "1",
        "C3RC_HOLE_FILL": "0",
        "C3RC_ROUGH": "1",
    }
    with pytest.raises(ValueError, match="not one of"):
        gpu_shaders.composite_name("agx")
    # The same frame written linear and as sRGB: each variant applies its own output.
    inp = sphere_scene(background=(0.2, 0.4, 0.6))
    shown_srgb = renderer.render(inp)["image"][..., :3]
    inp.srgb = False
    out = renderer.render(inp)
    linear = out["image"][..., :3]
    fill = out["stats"].forward_path == "vertex" and inp.hole_radius > 0  # 4.5's vertex path fills gaps
    assert gpu_shaders.composite_name("linear", hole_fill=fill) in gpu_shaders._cache
    mirror = np.any(np.abs(shown_srgb - linear) > 0.01, axis=-1)
    assert mirror.sum() > 1000  # the reflector and the background, cleared in the same output
    assert np.abs(linear_to_srgb(linear[mirror]) - shown_srgb[mirror]).max() < 2e-3


def test_environment_map_shows_where_no_point_lands(renderer):
    h, w = 64, 128
    env = np.zeros((h, w, 4), np.float32)
    env[..., 0] = (np.arange(w) + 0.5)[None, :] / w  # red encodes u
    env[..., 1] = (np.arange(h) + 0.5)[:, None] / h  # green encodes v (row 0 at the bottom)
    env[..., 3] = 1.0
    eye = np.array([0.3, -4.0, 0.8])
    inp = S.inputs(
        S.sphere_reflector(), [], eye=eye, target=(0, 0, 0), environment=env, srgb=False, size=(96, 96)
    )
    image = renderer.render(inp)["image"]
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = raytrace.hit_sphere(o, d, np.zeros(3), 1.0)
    hit = np.isfinite(t) & (t < 10)
    p = o + np.where(hit, t, 0)[..., None] * d
    r = d - 2 * np.sum(d * p, -1, keepdims=True) * p  # unit sphere: the normal is p
    u = np.mod(0.5 - np.arctan2(r[..., 1], r[..., 0]) / (2 * np.pi), 1.0)
    v = 1.0 - np.arccos(np.clip(r[..., 2], -1, 1)) / np.pi
    inner = hit & (np.abs(u - 0.5) < 0.45)  # away from the image's wrap-around seam
    assert inner.sum() > 1000
    assert np.median(np.abs(image[..., 0][inner] - u[inner])) < 0.02
    assert np.median(np.abs(image[..., 1][inner] - v[inner])) < 0.02


def test_points_facing_away_from_the_mirror_are_culled_and_lit_ones_shaded(renderer):
    up_v, up_f = shapes.plane(1.0, 2)  # faces +z: away from the mirror below it
    down = (up_v, up_f[:, ::-1].copy())  # the same square facing the mirror
    kw = dict(eye=(0, -4, 2.5), target=(0, 0.3, 0.0), splat_px=1.0, hole_radius=0)
    refl = S.plane_reflector()
    counts = {}
    for name, mesh in (("up", (up_v, up_f)), ("down", down)):
        src = S.source(name, *mesh, (0.5, 0.5, 0.5), 20000, S.translation(0, 0.5, 1.0))
        for cull in (False, True):
            out = renderer.render(S.inputs(refl, [(src, mesh)], cull_backfacing_points=cull, **kw), aov=True)
            counts[name, cull] = int(np.isfinite(out["position"][..., 0]).sum())
    assert counts["up", False] > 300 and counts["down", False] > 300
    assert counts["up", True] == 0  # its back faces the mirror: nothing to see
    assert counts["down", True] == counts["down", False]

    src = S.source("down", *down, (0.5, 0.5, 0.5), 20000, S.translation(0, 0.5, 1.0))
    lit = {}
    for name, light in (("towards", (0.0, 0.0, -1.0)), ("away", (0.0, 0.0, 1.0))):
        inp = S.inputs(refl, [(src, down)], light_dir=np.array(light), light_color=(2.0, 2.0, 2.0),
                       ambient=(0.1, 0.1, 0.1), srgb=False, background=(0.0, 0.0, 0.0), **kw)  # fmt: skip
        out = renderer.render(inp, aov=True)
        shown = np.isfinite(out["position"][..., 0])
        lit[name] = float(np.median(out["image"][..., 0][shown]))
    # Lambert: albedo 0.5 x (ambient 0.1 + 2 cos) where the sun faces the square, ambient alone otherwise.
    assert abs(lit["towards"] - 0.5 * 2.1) < 0.03
    assert abs(lit["away"] - 0.5 * 0.1) < 0.01


@pytest.mark.gpu
@pytest.mark.parametrize("path", ["vertex", "compute"])
def test_an_emissive_objects_reflection_shows_its_emission_over_its_lit_colour(gpu_info, path):
    """Cycles' Principled Emission adds to the light a surface sends: each reflected point shows
    albedo x the world's light + the emitted radiance (a white metal mirror reflects it whole)."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if path == "compute":
        r = compute_renderer()
    else:
        r = ReflectionRenderer(forward_path="vertex")
    down_v, down_f = shapes.plane(1.0, 2)
    down = (down_v, down_f[:, ::-1].copy())  # facing the mirror below it
    kw = dict(eye=(0, -4, 2.5), target=(0, 0.3, 0.0), splat_px=1.0, hole_radius=0, srgb=False,
              ambient=(0.2, 0.2, 0.2), background=(0.0, 0.0, 0.0))  # fmt: skip
    glow = (1.5, 0.5, 0.25)
    shown = {}
    try:
        for name, emission in (("plain", (0.0, 0.0, 0.0)), ("glowing", glow)):
            src = S.source("sq", *down, (0.5, 0.4, 0.3), 20000, S.translation(0, 0.5, 1.0))
            src = replace(src, emission=emission)
            out = r.render(S.inputs(S.plane_reflector(), [(src, down)], **kw), aov=True)
            mask = np.isfinite(out["position"][..., 0])
            assert mask.sum() > 300
            shown[name] = np.median(out["image"][..., :3][mask], axis=0)
    finally:
        r.free()
    np.testing.assert_allclose(shown["plain"], np.array([0.5, 0.4, 0.3]) * 0.2, atol=0.01)
    np.testing.assert_allclose(shown["glowing"], np.array([0.5, 0.4, 0.3]) * 0.2 + glow, atol=0.02)


def compute_renderer():
    """A compute-path renderer, or (Blender 4.5, where compute images are unusable) the check that
    asking for one is refused with a message, then a skip that says why."""
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer(forward_path="compute")
    if not supported():
        with pytest.raises(RuntimeError, match="use the vertex path"):
            _ = r.forward_path
        pytest.skip("the compute path needs Blender 5.0 or newer (4.5 refuses it, checked above)")
    return r


def alhazen_scores(out, inp):
    """(median px, p95 px, hole rate, spurious rate) of a sphere_scene frame against the exact answer."""
    P, centre = shown(out)
    X, ok = sphere_reflection_points(np.zeros(3), 1.0, inp.eye, P)
    err = np.linalg.norm(to_pixels(X[ok], inp.view_proj, inp.viewport) - centre[ok], axis=1)
    expected = raytrace.sphere_reflection_hits(inp.view_proj, inp.viewport, np.zeros(3), 1.0, BOX_AT - 0.25,
                                               BOX_AT + 0.25)  # fmt: skip
    green = out["image"][..., 2] < 0.5  # the environment is pure blue
    n = expected.sum()
    return (
        np.median(err),
        np.percentile(err, 95),
        (expected & ~green).sum() / n,
        (green & ~expected).sum() / n,
    )


def dense_sphere_scene(offset=(0.0, 0.0, 0.0), **kw):
    """sphere_scene with 300k points, everything (eye, mirror, box) moved by ``offset``; the box's
    points one-sided, as a Blender scene's are (view_inputs.build_inputs)."""
    o = np.asarray(offset, np.float64)
    kw.setdefault("cull_backfacing_points", True)
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 300000, S.translation(*(BOX_AT + o)))
    v, f, n = S.sphere_reflector()
    inp = S.inputs((v + o, f, n), [(src, BOX)], eye=o + (0, -4, 0.8), target=o + (0.3, 0, 0), splat_px=1.0,
                   background=(0.0, 0.0, 1.0), **kw)  # fmt: skip
    return inp


def test_compute_splats_are_sub_pixel_accurate_on_the_sphere(gpu_info):
    """The compute path's elliptical splats against the exact (Alhazen) reflection of a box, every point
    drawn (level of detail off: test_level_of_detail_keeps_the_reflection_accurate covers it)."""
    r = compute_renderer()
    inp = dense_sphere_scene(lod_px=None)
    out = r.render(inp, aov=True)
    assert out["stats"].forward_path == "compute" and out["stats"].splat_records > 0
    median, p95, holes, spurious = alhazen_scores(out, inp)
    assert median <= 0.35 and p95 <= 0.8, (median, p95)  # the vertex path: 0.57 / 0.70 at 1-px splats
    # Measured 0.3 % / 0.2 % (2 and 1 of 643 pixels, each half covered by the box).
    assert holes <= 0.005, holes
    assert spurious <= 0.005, spurious
    # Two-sided points: along the silhouettes the back faces' points add their weight to the front
    # faces' (the same depth at a shared edge), and the silhouettes grow (measured 1.9 %).
    two_sided = dense_sphere_scene(lod_px=None, cull_backfacing_points=False)
    assert alhazen_scores(r.render(two_sided, aov=True), two_sided)[3] > spurious
    r.free()


def lod_renderer(path):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    return compute_renderer() if path == "compute" else ReflectionRenderer(forward_path="vertex")


@pytest.mark.parametrize("path", ["vertex", "compute"])
def test_level_of_detail_keeps_the_reflection_accurate(gpu_info, path):
    """The dense box with and without level of detail, against the exact (Alhazen) reflection: far fewer
    points projected, the same geometry (median within 0.1 px), holes and spurious pixels close."""
    r = lod_renderer(path)
    scores, stats = {}, {}
    for lod in (None, 1.0):
        inp = dense_sphere_scene(lod_px=lod, thin_px=None)  # the level of detail alone (thinning below)
        out = r.render(inp, aov=True)
        scores[lod], stats[lod] = alhazen_scores(out, inp), out["stats"]
    full, lod = scores[None], scores[1.0]
    # The box's far faces are culled whole by the normal cones (core/facing.py: its points are
    # one-sided), so here the level of detail represents only its near faces' minified nodes.
    assert stats[None].representatives == 0 and stats[1.0].representatives > 300
    assert stats[1.0].candidate_points < 0.97 * stats[None].candidate_points
    assert stats[1.0].represented_points > 5000
    assert abs(lod[0] - full[0]) <= 0.1, (lod, full)  # median geometric error, px
    assert lod[1] <= full[1] + 0.2, (lod, full)  # p95
    assert lod[2] <= full[2] + 0.01, (lod, full)
    assert lod[3] <= full[3] + 0.01, (lod, full)
    if path == "compute":
        # At the default level of detail: measured 0.3 % holes and 0.2 % spurious (2 and 1 of 643
        # pixels), as with every point drawn. Before: 1.9 % spurious with representatives splatted
        # at their points' size and drawn whole by both cameras of a shared edge; 0.6 % / 0.5 % with
        # the box's edge nodes represented by their means, inside the box (lod.NORMAL_AGREEMENT 0.7).
        assert lod[2] <= 0.005 and lod[3] <= 0.005, lod
    # Two-sided points (no cones): with the far faces, the level of detail draws far fewer points.
    two = {
        k: r.render(dense_sphere_scene(lod_px=k, thin_px=None, cull_backfacing_points=False))["stats"]
        for k in (None, 1.0)
    }
    assert two[1.0].representatives > 1000 and two[1.0].represented_points > 100_000
    assert two[1.0].candidate_points < 0.8 * two[None].candidate_points
    r.free()


def test_thinning_keeps_the_reflection_accurate(gpu_info):
    """The dense box (300k points, a few per pixel's width where the sphere minifies it) drawn whole
    and thinned to a sample per half pixel (forward_project), with the default level of detail,
    against the exact (Alhazen) reflection: the geometry stays, and the silhouette moves by at most
    a few pixels (thinned splats are wider, so its edge is drawn from fewer points)."""
    r = compute_renderer()
    scores, stats = {}, {}
    for thin in (None, 0.5):
        inp = dense_sphere_scene(thin_px=thin)
        out = r.render(inp, aov=True)
        scores[thin], stats[thin] = alhazen_scores(out, inp), out["stats"]
    full, thin = scores[None], scores[0.5]
    assert stats[0.5].splat_records < 0.5 * stats[None].splat_records, (
        stats[0.5].splat_records,
        stats[None].splat_records,
    )
    assert abs(thin[0] - full[0]) <= 0.05, (thin, full)  # median geometric error, px
    assert thin[1] <= full[1] + 0.1, (thin, full)  # p95
    # Measured: holes 0.5 % against 0.3 % drawing every point (3 and 2 of 643 pixels), spurious 0.3
    # and 0.2 %, median 0.080 against 0.064 px, p95 0.15 against 0.11, with 25 % of the splats
    # (the probe's representatives included). (With each drawn point weighted 1 / p instead of count / m,
    # the sub-pixel sphere test above showed 3.6 % spurious pixels.)
    assert thin[2] <= full[2] + 0.01 and thin[3] <= full[3] + 0.01, (thin, full)
    r.free()


def test_leaves_larger_than_a_work_group_render_the_same(gpu_info):
    """Large kd-tree leaves (`c3rc compare`'s leaf-size sweep, or points the tree cannot split) give
    (camera, leaf) pairs of more points than pass 1a's work groups have invocations, so more groups
    than pairs: the frame draws (it raised once) and shows what the default 64-point leaves show."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer()
    shown = {}
    for leaf in (64, 2048):
        src = S.source(f"box {leaf}", *BOX, (0.1, 0.8, 0.1), 60000, S.translation(*BOX_AT), leaf_size=leaf)
        v, f, n = S.sphere_reflector()
        inp = S.inputs((v, f, n), [(src, BOX)], eye=(0, -4, 0.8), target=(0.3, 0, 0), splat_px=1.0,
                       background=(0.0, 0.0, 1.0), cull_backfacing_points=True, lod_px=None)  # fmt: skip
        out = r.render(inp, aov=True)
        if leaf == 2048:  # the case under test: more groups of 64 candidate points than pairs
            assert out["stats"].candidate_points > 64 * out["stats"].candidate_pairs
        shown[leaf] = np.isfinite(out["position"][..., 0])
    r.free()
    assert shown[64].sum() > 500
    assert (shown[64] ^ shown[2048]).sum() <= 0.02 * shown[64].sum()


def test_a_frame_without_positions_draws_the_same_image(gpu_info):
    """Without the position AOV (the viewport, `c3rc render` without --stats' maps) the compute path
    sums colours only: the image is the same, bit for bit, as the frame that also sums positions."""
    r = compute_renderer()
    inp = dense_sphere_scene()
    with_positions = r.render(inp, aov=True)
    colour_only = r.render(inp)
    r.free()
    assert np.isfinite(with_positions["position"][..., 0]).sum() > 500  # the box shows
    assert colour_only["position"] is None
    assert np.array_equal(colour_only["image"], with_positions["image"])


@pytest.mark.parametrize("per_invocation", [1, 3])
def test_pass_1a_draws_the_same_frame_whatever_its_points_an_invocation(
    gpu_info, monkeypatch, per_invocation
):
    """Pass 1a takes POINTS_PER_INVOCATION of a pair's points an invocation (its row and camera read
    once for them): with 1, or 3 (pairs whose points do not divide by it), the frame is the same."""
    from dataclasses import replace

    from c3rc_reflections import gpu_shaders

    r = compute_renderer()
    inp = dense_sphere_scene()
    default = r.render(inp)
    spec = gpu_shaders.SPECS["forward_project"]
    defines = tuple((k, str(per_invocation) if k == "POINTS_PER_INVOCATION" else v) for k, v in spec.defines)
    assert defines != spec.defines
    monkeypatch.setitem(gpu_shaders.SPECS, "forward_project", replace(spec, defines=defines))
    monkeypatch.setattr(gpu_shaders, "POINTS_PER_INVOCATION", per_invocation)
    monkeypatch.delitem(gpu_shaders._cache, "forward_project")
    r._plan_key = None
    other = r.render(inp)
    r.free()
    gpu_shaders._cache.pop("forward_project", None)  # the next test compiles the default again
    assert default["stats"].splat_records > 1000
    assert other["stats"].splat_records == default["stats"].splat_records
    assert np.array_equal(other["image"], default["image"])


def test_compute_splats_keep_their_accuracy_far_from_the_origin(gpu_info):
    """Everything moved by 1e5: the frame is drawn relative to the reflectors, so float32 holds."""
    r = compute_renderer()
    near = alhazen_scores(r.render(dense_sphere_scene(), aov=True), dense_sphere_scene())
    offset = (1e5, -2e5, 5e4)
    inp = dense_sphere_scene(offset)
    out = r.render(inp, aov=True)
    P, centre = shown(out)
    X, ok = sphere_reflection_points(np.asarray(offset), 1.0, inp.eye, P.astype(np.float64))
    err = np.linalg.norm(to_pixels(X[ok], inp.view_proj, inp.viewport) - centre[ok], axis=1)
    # The same bar as near the origin (the saved float32 positions themselves round to ~0.02 there).
    assert ok.mean() > 0.99 and np.median(err) <= 0.35 and np.percentile(err, 95) <= 0.8, (
        np.median(err),
        near,
    )
    r.free()


def test_both_forward_paths_show_the_same_reflection(gpu_info, monkeypatch):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    compute_renderer().free()  # skips (after checking the refusal) where there is no compute path
    inp = dense_sphere_scene()
    masks = {}
    for path in ("vertex", "compute"):
        monkeypatch.setenv("C3RC_FORWARD_PATH", path)  # "auto" follows the environment
        r = ReflectionRenderer()
        out = r.render(inp, aov=True)
        assert r.forward_path == path and out["stats"].forward_path == path
        masks[path] = np.isfinite(out["position"][..., 0])
        r.free()
    both, either = masks["vertex"] & masks["compute"], masks["vertex"] | masks["compute"]
    assert both.sum() >= 0.9 * either.sum()


def test_a_view_too_wide_for_the_usual_layout_of_the_sums_renders_the_same(gpu_info, monkeypatch):
    """Where the GPU's images are too small for 4 x 2 sums a pixel (a 5K viewport, 16384-texel images),
    the compute path lays them out otherwise and draws the same frame (here the limit is lowered so
    a small view needs it)."""
    from c3rc_reflections.addon.gpu import compute_forward
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not compute_forward.supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")

    inp = sphere_scene(size=(256, 160))
    limit = 4 * 256 - 1  # too narrow for 4 x 2 (1024 x 320), wide enough for 2 x 4 (512 x 640)
    real = compute_forward.accum_layout
    assert real(256, 160, limit) == 2 and real(256, 160, 16384) == 4
    images = {}
    for lowered in (False, True):
        if lowered:
            monkeypatch.setattr(compute_forward, "accum_layout", lambda w, h, _limit: real(w, h, limit))
        r = ReflectionRenderer(forward_path="compute")
        out = r.render(inp, aov=True)
        images[lowered] = out["image"]
        r.free()
    assert np.isfinite(out["position"][..., 0]).sum() > 200  # the box shows in the sphere
    assert np.array_equal(images[False], images[True])


def test_a_view_too_large_for_the_compute_path_is_refused_clearly(gpu_info, monkeypatch):
    from c3rc_reflections.addon.gpu import compute_forward
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not compute_forward.supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")

    inp = sphere_scene()
    real = compute_forward.accum_layout
    monkeypatch.setattr(compute_forward, "accum_layout", lambda w, h, _limit: real(w, h, w))
    r = ReflectionRenderer(forward_path="compute")
    with pytest.raises(RuntimeError, match="make the viewport or --resolution smaller"):
        r.render(inp)
    r.free()


def test_a_grazing_view_of_a_leaning_smooth_normal_reflects_above_the_mirror(renderer):
    """A flat mirror (z up) whose smooth normals lean away from a low eye: mirrored about them, the
    eye rays would point into the mirror and fetch the environment below its horizon. Cycles tilts
    such a normal until the mirror ray just clears the surface (core/valid_reflection.py); so do the
    composite's environment lookups (c3rc_valid.glsl): they show the sky above the horizon."""
    h, w = 64, 128
    env = np.zeros((h, w, 4), np.float32)
    env[h // 2 :, :, 2] = 1.0  # blue above the horizon (rows from the bottom)
    env[: h // 2, :, 0] = 1.0  # red below it
    env[..., 3] = 1.0
    v, f = shapes.plane(4.0, 8)
    lean = np.radians(20.0)
    n = np.tile([0.0, np.sin(lean), np.cos(lean)], (len(v), 1))  # leaning away from the eye (+y)
    eye = np.array([0.0, -6.0, 0.35])  # about 3.5 degrees over the mirror's middle
    inp = S.inputs((v, f, n), [], eye=eye, target=(0.0, 0.0, 0.0), environment=env, srgb=False, size=(96, 64))
    image = renderer.render(inp)["image"]
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[..., 2] / d[..., 2]
    x = o + np.where(t > 0, t, 0.0)[..., None] * d
    on = (t > 0) & (np.abs(x[..., 0]) < 1.8) & (np.abs(x[..., 1]) < 1.8)
    plain = d - 2 * np.sum(d * n[0], -1, keepdims=True) * n[0]
    into = on & (plain[..., 2] < 0)  # where the plain mirror ray would point into the mirror
    assert into.sum() > 100
    px = image[into]
    # Just above the horizon (the filtered lookup blends in some of the row below it); unfixed: red.
    assert np.median(px[:, 2]) > 0.6 and np.median(px[:, 0]) < 0.4, np.median(px, axis=0)


def test_the_accumulation_lanes_only_share_the_work(gpu_info, monkeypatch):
    """Pass 2 (forward_accumulate) with one invocation a record, with ACCUMULATE_LANES and with 8: the
    same sums bit for bit, on a box seen near a bowl's focus, where splats span tens of pixels."""
    from dataclasses import replace

    from c3rc_reflections import gpu_shaders
    from c3rc_reflections.addon.core.c3rc import weld_vertex_normals

    v, f = shapes.bowl(2.0, 24, 8, 60.0)
    bv, bf = shapes.box((0.5, 0.5, 0.5))
    box = S.source("box", bv, bf, (0.8, 0.3, 0.1), 20000, S.translation(0.0, 1.5, 1.5))
    inp = S.inputs((v, f, weld_vertex_normals(v, f)[1]), [(box, (bv, bf))], eye=(0.5, -3.0, 3.5),
                   target=(0.0, 0.0, 0.5), size=(160, 160), background=(0.2, 0.4, 0.9))  # fmt: skip
    spec = gpu_shaders.SPECS["forward_accumulate"]
    out = {}
    try:
        for lanes in (1, gpu_shaders.ACCUMULATE_LANES, 8):
            monkeypatch.setattr(gpu_shaders, "ACCUMULATE_LANES", lanes)
            log2 = (("LANES_LOG2", str(lanes.bit_length() - 1)),)
            monkeypatch.setitem(gpu_shaders.SPECS, "forward_accumulate", replace(spec, defines=log2))
            gpu_shaders._cache.pop("forward_accumulate", None)
            r = compute_renderer()
            out[lanes] = r.render(inp, aov=True)
            r.free()
    finally:
        gpu_shaders._cache.pop("forward_accumulate", None)  # the next use compiles the restored spec
    one = out[1]
    assert np.isfinite(one["position"][..., 0]).sum() > 200  # the box shows in the bowl
    assert one["stats"].splat_records > 1000
    for lanes, o in out.items():
        assert np.array_equal(o["image"], one["image"]), lanes
        assert np.array_equal(o["position"], one["position"], equal_nan=True), lanes
