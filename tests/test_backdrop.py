"""The headless backdrop (gpu/backdrop.py): the diffuse meshes as the GPU draws them, coloured as their
sampled points are and shaded as the points are (Cycles' diffuse, the specular layer), against exact
rays and core.specular's reference."""

from dataclasses import replace

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.backdrop import SurfaceLook, corner_arrays
from c3rc_reflections.addon.core.color import linear_to_srgb
from c3rc_reflections.addon.core.frame import Occluder
from c3rc_reflections.addon.core.lights import Light, diffuse_irradiance
from c3rc_reflections.addon.core.sampling import _sample_texture
from c3rc_reflections.addon.dev import shapes

SKY = np.array([0.25, 0.35, 0.5])
FLOOR = (0.7, 0.55, 0.4, 1.0)


@pytest.fixture(scope="module")
def renderer(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer()
    yield r
    r.free()


def _floor_scene(lights, floor_look, box_lo=None, box_hi=None, size=(128, 128)):
    """A 6 x 6 floor at z = 0 seen from above at an angle, a small mirror off to one side, and
    optionally a box on the floor; every diffuse mesh an occluder with its look."""
    fv, ff = shapes.plane(6.0, 8)
    diffuse = [("floor", fv, ff, floor_look)]
    if box_lo is not None:
        bv, bf = shapes.box(tuple(box_hi - box_lo), tuple(0.5 * (box_lo + box_hi)))
        diffuse.append(("box", bv, bf, SurfaceLook(np.tile([0.2, 0.6, 0.3, 1.0], (len(bf), 1)))))
    mv, mf, mn = S.sphere_reflector(0.3, 32, 16)
    mv = mv + MIRROR_AT
    sources = [(S.source(name, v, f, look.face_colors[0, :3], 3000), (v, f)) for name, v, f, look in diffuse]
    inp = S.inputs(
        (mv, mf, mn), sources, eye=(0.3, -4.5, 3.5), target=(0.0, 0.2, 0.0), size=size,
        background=tuple(SKY), ambient=tuple(SKY), lights=lights, self_reflection=False,
    )  # fmt: skip
    inp.occluders = [inp.occluders[0]] + [
        Occluder(v, f, key=("test backdrop", name), look=look) for name, v, f, look in diffuse
    ]
    return inp


MIRROR_AT, MIRROR_R = np.array([2.2, 2.2, 0.3]), 0.3


def _near_the_mirrors_shadow(x, toward_sun):
    """Where the mirror sphere shadows floor points x from the sun, or nearly (PCF softens its edge)."""
    wide = MIRROR_R + 0.1
    inside = np.linalg.norm(x - MIRROR_AT, axis=-1) < wide  # hit_sphere counts hits ahead only
    return inside | np.isfinite(raytrace.hit_sphere(x, np.broadcast_to(toward_sun, x.shape), MIRROR_AT, wide))


def _on_floor(inp):
    """Per pixel: where its ray meets z = 0 (x), within the floor, and the ray's direction."""
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    down = d[..., 2] < 0
    t = np.where(down, -o[..., 2] / np.where(down, d[..., 2], -1.0), np.inf)
    x = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    return x, down & (np.abs(x[..., :2]) < 2.9).all(-1), o, d, t


@pytest.mark.gpu
def test_the_backdrop_lights_the_floor_as_cycles_diffuse_with_the_boxs_shadow(renderer):
    toward_sun = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])
    sun = Light("SUN", (2.5, 2.5, 2.5), np.zeros(3), -toward_sun)
    lo, hi = np.array([-0.6, -0.4, 0.0]), np.array([0.2, 0.4, 0.8])
    inp = _floor_scene([sun], SurfaceLook(np.tile(FLOOR, (128, 1))), lo, hi)
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    mirror = raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R)
    use = (
        floor
        & (raytrace.hit_box(o, d, lo, hi) > t)
        & ~(mirror < t)
        & ~_near_the_mirrors_shadow(x, toward_sun)
    )
    x = x[use]

    def shadowed(p):
        return np.isfinite(
            raytrace.hit_box(p + 1e-6 * toward_sun, np.broadcast_to(toward_sun, p.shape), lo, hi)
        )

    dark = shadowed(x)
    edge = np.zeros(len(x), bool)
    for dx, dy in ((-0.06, -0.06), (-0.06, 0.06), (0.06, -0.06), (0.06, 0.06)):
        edge |= shadowed(x + [dx, dy, 0.0]) != dark
    e_sun = diffuse_irradiance([sun], x, np.tile([0.0, 0.0, 1.0], (len(x), 1)))
    want = linear_to_srgb(np.asarray(FLOOR[:3]) * (SKY + np.where(dark[:, None], 0.0, e_sun) / np.pi))
    got = image[use]
    assert (dark & ~edge).sum() > 100 and (~dark & ~edge).sum() > 1000
    for part in (dark & ~edge, ~dark & ~edge):
        err = np.abs(got[part] - want[part]).max(axis=1)
        assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # The box's top face, lit from straight above its normal (+z) and never shadowed.
    top = ~(mirror < np.inf) & np.isfinite(raytrace.hit_box(o, d, lo, hi))
    p = o + np.nan_to_num(raytrace.hit_box(o, d, lo, hi), posinf=0.0)[..., None] * d
    top &= np.abs(p[..., 2] - hi[2]) < 1e-6
    top &= (
        (p[..., 0] > lo[0] + 0.05)
        & (p[..., 0] < hi[0] - 0.05)
        & (p[..., 1] > lo[1] + 0.05)
        & (p[..., 1] < hi[1] - 0.05)
    )
    assert top.sum() > 30
    e_top = diffuse_irradiance([sun], p[top], np.tile([0.0, 0.0, 1.0], (int(top.sum()), 1)))
    want_top = linear_to_srgb(np.array([0.2, 0.6, 0.3]) * (SKY + e_top / np.pi))
    assert np.percentile(np.abs(image[top] - want_top).max(axis=1), 95) < 3 / 255


@pytest.mark.gpu
def test_a_glossy_floor_shows_its_specular_layer_as_its_points_would(renderer):
    """A floor of glossy plastic (roughness 0.3, F0 0.04) under a sun and the sky: each pixel
    core.specular.shade's colour for the view from the eye, the sun's highlight included."""
    from c3rc_reflections.addon.core.specular import shade

    toward_sun = np.array([0.0, 0.6, 1.0]) / np.linalg.norm([0.0, 0.6, 1.0])
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), -toward_sun)
    gloss = (0.3, 0.04, 0.0)
    inp = _floor_scene([sun], SurfaceLook(np.tile(FLOOR, (128, 1)), gloss=gloss))
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    use = floor & ~(raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R) < t)
    use &= ~_near_the_mirrors_shadow(x, toward_sun)
    k = int(use.sum())
    n = np.tile([0.0, 0.0, 1.0], (k, 1))
    e_sun = diffuse_irradiance([sun], x[use], n)
    albedo = np.tile(FLOOR[:3], (k, 1))
    linear = shade(albedo, n, -d[use], gloss, SKY, [np.tile(toward_sun, (k, 1))], [e_sun])
    # Display values past 1 (the highlight's core) are clipped when written, as linear_to_srgb clips.
    err = np.abs(np.clip(image[use], 0.0, 1.0) - linear_to_srgb(linear)).max(axis=1)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    matte = linear_to_srgb(albedo * (SKY + e_sun / np.pi))
    assert (image[use] - matte).max() > 0.1  # the highlight: what a diffuse-only floor lacks


@pytest.mark.gpu
def test_a_mesh_on_shared_vertices_draws_as_its_corners(renderer, monkeypatch):
    """The floor again under a sun, once on its corners and once past the corner limit: one colour,
    flat normals, so the two draw the same image."""
    from c3rc_reflections.addon.gpu import backdrop

    sun = Light("SUN", (2.5, 2.5, 2.5), np.zeros(3), -np.array([0.0, 0.0, 1.0]))
    inp = _floor_scene(
        [sun], SurfaceLook(np.tile(FLOOR, (128, 1)), vertex_normals=np.tile([0, 0, 1.0], (81, 1)))
    )
    corners = renderer.render(inp, backdrop=True)["image"]
    built = []

    def shared_vertices(v, f, look):
        built.append(corner_arrays(v, f, look, max_triangles=10))
        return built[-1]

    monkeypatch.setattr(backdrop, "corner_arrays", shared_vertices)
    inp.occluders = [inp.occluders[0]] + [replace(o, key=(o.key, "shared")) for o in inp.occluders[1:]]
    shared = renderer.render(inp, backdrop=True)["image"]
    np.testing.assert_allclose(shared, corners, atol=1 / 255)
    assert built and all(c.indices is not None for c in built)


@pytest.mark.gpu
def test_the_backdrop_reads_an_image_texture_as_the_points_sample_it(renderer):
    """A floor with a 4 x 4 texture (UVs spanning it twice, so it wraps) under the sky alone: each
    pixel the bilinear, wrapping lookup that sampling uses, times the world's light."""
    rng = np.random.default_rng(3)
    tex = np.concatenate([rng.uniform(0.1, 0.9, (4, 4, 3)), np.ones((4, 4, 1))], axis=-1)
    fv, ff = shapes.plane(6.0, 8)
    uv = (fv[ff][..., :2] + 3.0) / 3.0  # 0..2 across the floor
    look = SurfaceLook(np.tile(FLOOR, (len(ff), 1)), corner_uvs=uv, texture=tex)
    inp = _floor_scene([], look)
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    mirror = raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R)
    use = floor & ~(mirror < t)
    want = linear_to_srgb(_sample_texture(tex, (x[use][:, :2] + 3.0) / 3.0)[:, :3] * SKY)
    err = np.abs(image[use] - want).max(axis=1)
    assert use.sum() > 3000
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # Not the material's flat colour: the texture is what shows.
    assert np.abs(image[use] - linear_to_srgb(np.asarray(FLOOR[:3]) * SKY)).mean() > 0.05


@pytest.mark.gpu
def test_a_texture_past_the_upload_limit_is_read_every_few_texels(renderer, monkeypatch):
    """An image larger than MAX_TEXTURE_PX on a side goes up every n-th texel (a context's detail,
    not a gigabyte upload): the floor then shows the image those texels make."""
    from c3rc_reflections.addon.gpu import backdrop

    monkeypatch.setattr(backdrop, "MAX_TEXTURE_PX", 4)
    rng = np.random.default_rng(5)
    tex = np.concatenate([rng.uniform(0.1, 0.9, (8, 8, 3)), np.ones((8, 8, 1))], axis=-1)
    fv, ff = shapes.plane(6.0, 8)
    uv = (fv[ff][..., :2] + 3.0) / 6.0  # once across the floor
    inp = _floor_scene([], SurfaceLook(np.tile(FLOOR, (len(ff), 1)), corner_uvs=uv, texture=tex))
    inp.occluders[1] = replace(inp.occluders[1], key=("test backdrop", "big texture"))
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    use = floor & ~(raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R) < t)
    want = linear_to_srgb(_sample_texture(tex[::2, ::2], (x[use][:, :2] + 3.0) / 6.0)[:, :3] * SKY)
    assert np.percentile(np.abs(image[use] - want).max(axis=1), 95) < 3 / 255


@pytest.mark.gpu
def test_without_the_backdrop_the_frame_shows_the_background_around_the_mirror(renderer):
    inp = _floor_scene([], SurfaceLook(np.tile(FLOOR, (128, 1))))
    plain = renderer.render(inp)["image"][..., :3]
    drawn = renderer.render(inp, backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    mirror = raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R)
    use = floor & ~(mirror < np.inf)
    np.testing.assert_allclose(
        plain[use], np.broadcast_to(linear_to_srgb(SKY), plain[use].shape), atol=1 / 255
    )
    assert np.abs(drawn[use] - plain[use]).max(axis=1).min() > 0.02


@pytest.mark.gpu
def test_an_emissive_floor_adds_its_emission_to_its_light(renderer):
    glow = (0.4, 0.2, 0.1)
    inp = _floor_scene([], SurfaceLook(np.tile(FLOOR, (128, 1)), emission=glow))
    image = renderer.render(replace(inp, srgb=False), backdrop=True)["image"][..., :3]
    x, floor, o, d, t = _on_floor(inp)
    use = floor & ~(raytrace.hit_sphere(o, d, MIRROR_AT, MIRROR_R) < t)
    np.testing.assert_allclose(
        image[use], np.broadcast_to(np.asarray(FLOOR[:3]) * SKY + glow, image[use].shape), atol=1e-3
    )


@pytest.mark.gpu
def test_the_backdrop_shows_the_world_image_where_no_surface_is(renderer):
    """Behind the diffuse objects, each pixel the world image along its view ray, as Cycles' camera
    rays see it (a smooth sky: the image's texels barely matter)."""
    from c3rc_reflections.addon.core.irradiance import equirect_directions

    def sky(d):
        return 0.2 + 0.3 * (d[..., :1] + 1.0) * [1.0, 0.6, 0.3] + 0.25 * (d[..., 2:] + 1.0) * [0.2, 0.4, 0.9]

    dirs, _ = equirect_directions(256, 512)
    env = np.concatenate([sky(dirs), np.ones((256, 512, 1))], axis=-1).astype(np.float32)
    lo, hi = np.array([0.5, -0.3, -0.3]), np.array([1.1, 0.3, 0.3])
    bv, bf = shapes.box(tuple(hi - lo), tuple(0.5 * (lo + hi)))
    mv, mf, mn = S.sphere_reflector(0.4, 32, 16)
    inp = S.inputs((mv, mf, mn), [(S.source("box", bv, bf, (0.5, 0.5, 0.5), 3000), (bv, bf))],
                   eye=(0.0, -4.0, 0.5), target=(0.2, 0.0, 0.2), size=(96, 96), environment=env,
                   self_reflection=False)  # fmt: skip
    inp.occluders[1] = Occluder(bv, bf, key=("test backdrop", "box"), look=SurfaceLook(np.ones((len(bf), 4))))
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    world = ~np.isfinite(raytrace.hit_sphere(o, d, np.zeros(3), 0.42)) & ~np.isfinite(
        raytrace.hit_box(o, d, lo - 0.02, hi + 0.02)
    )
    assert world.sum() > 5000
    err = np.abs(image[world] - linear_to_srgb(sky(d[world]))).max(axis=1)
    assert np.percentile(err, 99) < 2 / 255, np.percentile(err, 99)
    # The box is drawn over it.
    box = np.isfinite(raytrace.hit_box(o, d, lo + 0.02, hi - 0.02))
    assert np.abs(image[box] - linear_to_srgb(sky(d[box]))).max(axis=1).min() > 0.01


@pytest.mark.gpu
def test_a_scaled_objects_normals_turn_as_the_surface_does(renderer):
    """A tilted square (object normal (1, 0, 1) / sqrt 2) stretched 2x along x by its matrix: its world
    normal is the inverse transpose's, (1, 0, 2) / sqrt 5 (the plane x + 2 z = 0), so under a sun
    straight above it is lit by that normal's z, not the stretched normal's ((2, 0, 1) / sqrt 5)."""
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), np.array([0.0, 0.0, -1.0]))
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    tilt = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # turns +z to (1, 0, 1) / sqrt 2
    qv, qf = shapes.plane(1.2, 4)
    obj = qv @ tilt.T
    stretch = np.diag([2.0, 1.0, 1.0, 1.0])
    look = SurfaceLook(np.tile(FLOOR, (len(qf), 1)), vertex_normals=np.tile(tilt[:, 2], (len(qv), 1)))
    mv, mf, mn = S.sphere_reflector(0.3, 32, 16)
    world = obj @ stretch[:3, :3].T
    inp = S.inputs(
        (mv + MIRROR_AT, mf, mn), [(S.source("quad", world, qf, FLOOR[:3], 2000), (world, qf))],
        eye=(0.0, -4.0, 2.0), target=(0.0, 0.0, 0.0), size=(96, 96), background=tuple(SKY),
        ambient=tuple(SKY), lights=[sun], self_reflection=False,
    )  # fmt: skip
    inp.occluders[1] = Occluder(obj, qf, key=("test backdrop", "quad"), matrix=stretch, look=look)
    image = renderer.render(inp, backdrop=True)["image"][..., :3]
    n = np.array([1.0, 0.0, 2.0]) / np.sqrt(5.0)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = -(o @ n) / (d @ n)  # the stretched square's plane passes through the origin
    x = o + t[..., None] * d
    local = (x / [2.0, 1.0, 1.0]) @ tilt  # back to the square's own coordinates
    on = (t > 0) & (np.abs(local[..., :2]) < 0.5).all(-1)
    assert on.sum() > 200
    want = linear_to_srgb(np.asarray(FLOOR[:3]) * (SKY + 3.0 * n[2] / np.pi))
    err = np.abs(image[on] - want).max(axis=1)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
