"""The reflector's Fresnel in the composite (Cycles' Principled BSDF at roughness 0), on the GPU."""

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.color import linear_to_srgb
from c3rc_reflections.addon.core.frame import Reflector
from c3rc_reflections.addon.core.lights import Light, diffuse_irradiance
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu

SKY = np.array([0.3, 0.5, 0.8])
BASE = (0.9, 0.5, 0.2, 1.0)


def schlick(f0, c):
    return f0 + (1 - f0) * (1 - c) ** 5


def fresnel_dielectric(c, eta):
    g = np.sqrt(eta**2 - 1 + c**2)
    a, b = (g - c) / (g + c), (c * (g + c) - 1) / (c * (g - c) + 1)
    return 0.5 * a**2 * (1 + b**2)


def _render(renderer_factory, reflector: Reflector, lights=()):
    box = shapes.box((0.2, 0.2, 0.2))
    src = S.source("box", *box, (0.5, 0.5, 0.5), 2000, S.translation(0.0, 30.0, 0.0))  # behind the sphere
    inp = S.inputs(
        (reflector.vertices, reflector.faces, reflector.normals), [(src, box)], eye=(0, -4, 0.5),
        target=(0, 0, 0), size=(128, 128), background=tuple(SKY), ambient=tuple(SKY), lights=list(lights),
        self_reflection=False,
    )  # fmt: skip
    inp.reflectors = [reflector]
    out = renderer_factory().render(inp, aov=True)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = raytrace.hit_sphere(o, d, np.zeros(3), 1.0)
    hit = np.isfinite(t) & ~np.isfinite(out["position"][..., 0])  # the sphere, showing the sky
    x = o + np.where(np.isfinite(t), t, 0)[..., None] * d
    c = np.abs(np.sum(d * x / np.linalg.norm(x, axis=-1, keepdims=True), axis=-1))
    # Away from the rim, where a pixel's cosine is well defined (the faceted mesh's normals are smooth).
    use = hit & (c > 0.15)
    return out["image"][use][:, :3], c[use], x[use]


@pytest.fixture
def renderer(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    made = []
    yield lambda: made.append(ReflectionRenderer(forward_path="vertex")) or made[-1]
    for r in made:
        r.free()


def _sphere(**kw):
    v, f, n = S.sphere_reflector()
    return Reflector("S", v, f, n, tint=BASE, **kw)


def test_a_metal_follows_schlick_from_its_base_colour(renderer):
    got, c, _ = _render(renderer, _sphere(metallic=1.0))
    want = linear_to_srgb(schlick(np.asarray(BASE[:3]), c[:, None]) * SKY)
    err = np.abs(got - want)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # and the rim is brighter than the centre, as Cycles shows it (not a flat tint)
    assert got[np.argmin(c), 2] > got[np.argmax(c), 2] + 0.1


def test_a_dielectric_reflects_by_its_ior_over_a_lit_diffuse_layer(renderer):
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), np.array([0.0, 0.6, -0.8]))
    got, c, x = _render(renderer, _sphere(metallic=0.0, ior=1.45), lights=[sun])
    f = fresnel_dielectric(c, 1.45)[:, None]
    n = x / np.linalg.norm(x, axis=1, keepdims=True)
    e = np.pi * SKY + diffuse_irradiance([sun], x, n)  # a uniform sky of radiance L gives pi L
    want = linear_to_srgb(f * SKY + (1 - f) * np.asarray(BASE[:3]) * e / np.pi)
    err = np.abs(got - want)
    assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # A mirror tint alone (the old composite) would be far off: the dielectric reflects a few percent.
    assert np.abs(got - linear_to_srgb(np.asarray(BASE[:3]) * SKY)).mean() > 0.05


def test_a_dielectric_layer_is_shadowed_where_rays_to_the_sun_meet_a_box(path_renderer):
    """A glossy plastic floor (the reflector) under a box: its diffuse layer is lit as the reflected
    points are, so the sun's shadow of the box darkens it where Cycles' would (exact rays decide)."""
    toward_sun = -np.array([0.4, 0.3, -1.0]) / np.linalg.norm([0.4, 0.3, -1.0])
    sun = Light("SUN", (3.0, 3.0, 3.0), np.zeros(3), -toward_sun)
    lo, hi = np.array([-0.5, 0.0, 0.3]), np.array([0.5, 1.0, 1.3])
    box = shapes.box(tuple(hi - lo), tuple(0.5 * (lo + hi)))
    v, f, n = S.plane_reflector()
    inp = S.inputs(
        (v, f, n), [(S.source("box", *box, (0.8, 0.2, 0.2), 20000), box)], eye=(0.5, -4.0, 3.0),
        target=(0.0, 0.5, 0.0), size=(160, 160), background=tuple(SKY), ambient=tuple(SKY), lights=[sun],
        self_reflection=False,
    )  # fmt: skip
    inp.reflectors = [Reflector("floor", v, f, n, tint=BASE, metallic=0.0, ior=1.45)]
    out = path_renderer.render(inp, aov=True)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = np.where(d[..., 2] < 0, -o[..., 2] / np.where(d[..., 2] < 0, d[..., 2], -1.0), np.inf)
    x = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    on_floor = np.isfinite(t) & (np.abs(x[..., :2]) < 2.9).all(-1) & (raytrace.hit_box(o, d, lo, hi) > t)
    use = on_floor & ~np.isfinite(out["position"][..., 0])  # the floor, showing the sky
    x = x[use]

    def shadowed(p):
        return np.isfinite(raytrace.hit_box(p, np.broadcast_to(toward_sun, p.shape), lo, hi))

    dark = shadowed(x)
    edge = np.zeros(len(x), bool)
    for dx, dy in ((-0.06, -0.06), (-0.06, 0.06), (0.06, -0.06), (0.06, 0.06)):
        edge |= shadowed(x + [dx, dy, 0.0]) != dark
    c = np.abs(d[use][:, 2])
    fr = fresnel_dielectric(c, 1.45)[:, None]
    e_sun = diffuse_irradiance([sun], x, np.tile([0.0, 0.0, 1.0], (len(x), 1)))
    want = linear_to_srgb(
        fr * SKY + (1 - fr) * np.asarray(BASE[:3]) * (SKY + np.where(dark[:, None], 0.0, e_sun) / np.pi)
    )
    got = out["image"][use][:, :3]
    assert (dark & ~edge).sum() > 200 and (~dark & ~edge).sum() > 200
    for part in (dark & ~edge, ~dark & ~edge):
        err = np.abs(got[part] - want[part])
        assert np.percentile(err, 95) < 3 / 255, np.percentile(err, 95)
    # The shadow is what makes the difference (lit, the layer would be far brighter there).
    lit_want = linear_to_srgb(fr * SKY + (1 - fr) * np.asarray(BASE[:3]) * (SKY + e_sun / np.pi))
    assert (lit_want - want)[dark & ~edge, 0].min() > 0.1


def test_a_dielectric_layer_is_lit_by_the_world_images_irradiance(renderer):
    """Under an environment image the diffuse layer gets the image's irradiance (its SH, as the
    reflected points), not a uniform colour: a sphere lit unevenly, as in Cycles."""
    from c3rc_reflections.addon.core.irradiance import (
        equirect_directions,
        eval_irradiance,
        irradiance_coefficients,
        radiance_sh,
    )

    def sky(d):  # bright low towards +x, bluish above
        return np.exp(3.0 * (d[..., :1] - 1.0)) * [2.0, 1.2, 0.4] + [0.05, 0.1, 0.3] * (1 + d[..., 2:])

    dirs, _ = equirect_directions(128, 256)
    env = np.concatenate([sky(dirs), np.ones((128, 256, 1))], axis=-1).astype(np.float32)
    inp = S.inputs(
        S.sphere_reflector(), [], eye=(0.3, -4.0, 0.8), target=(0, 0, 0), environment=env,
        environment_key="sky", srgb=False, size=(96, 96), self_reflection=False,
    )  # fmt: skip
    v, f, n = S.sphere_reflector()
    inp.reflectors = [Reflector("S", v, f, n, tint=BASE, metallic=0.0, ior=1.45)]
    image = renderer().render(inp)["image"]
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    t = raytrace.hit_sphere(o, d, np.zeros(3), 1.0)
    x = o + np.where(np.isfinite(t), t, 0)[..., None] * d
    c = np.abs(np.sum(d * x, -1))  # unit sphere: the normal is x
    use = np.isfinite(t) & (c > 0.15)
    x, c, d = x[use], c[use], d[use]
    r = d - 2 * np.sum(d * x, -1, keepdims=True) * x
    fr = fresnel_dielectric(c, 1.45)[:, None]
    light = eval_irradiance(irradiance_coefficients(radiance_sh(env)), x)
    want = fr * sky(r) + (1 - fr) * np.asarray(BASE[:3]) * light
    rel = np.abs(image[use][:, :3] - want) / np.maximum(want, 1e-2)
    assert np.median(rel) < 0.02 and np.percentile(rel, 95) < 0.06, (np.median(rel), np.percentile(rel, 95))
    assert light[:, 0].max() > 3 * light[:, 0].min()  # the image lights the sphere unevenly
